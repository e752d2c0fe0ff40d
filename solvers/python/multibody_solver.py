#!/usr/bin/env python3
"""A multibody solver process for the cosim co-simulation protocol, version 3.

Written from docs/PROTOCOL.md alone, to show that the multibody side of a run
can be swapped for a process in another language. It integrates free rigid
bodies under gravity and the DEM wrench (held constant over each coupling
interval) with classical fourth-order Runge-Kutta, and speaks the protocol
over iceoryx2 shared memory through the `iceoryx2` Python package, 0.10.0.
It writes no checkpoints: it answers `Checkpoint` with `CheckpointUnsupported`,
so a run with this solver goes on without checkpoints (docs/PROTOCOL.md §3).

Usage (the orchestrator appends the last three options):

    python multibody_solver.py [--verbose] --run-id ID --scene FILE --out DIR

Units are SI throughout: m, kg, s, N, N*m, rad.
"""

import argparse
import ctypes
import hashlib
import json
import math
import os
import re
import struct
import sys
import time

# The orchestrator names itself (docs/PROTOCOL.md §1), so a solver started just
# as it died notices at once.
PARENT_PID = int(os.environ.get("COSIM_ORCHESTRATOR_PID", os.getppid()))

PROTOCOL_VERSION = 3
ROLE_DEM = 0
ROLE_MULTIBODY = 1
ROLE_NAMES = {ROLE_DEM: "dem", ROLE_MULTIBODY: "multibody"}
SOLVER_VERSION = "0.1.0"
ICEORYX2_VERSION = "0.10.0"

# Settings every party uses for every service (docs/PROTOCOL.md, section 2).
MAX_PUBLISHERS = 2
MAX_SUBSCRIBERS = 4
MAX_NODES = 8
SUBSCRIBER_BUFFER = 16
HISTORY = 0
EVENT_MAX_NOTIFIERS = 4
EVENT_MAX_LISTENERS = 2
CONTROL_SLICE_HINT = 4096

# Longest single block on the wake listener [s]; the parent check runs at
# least this often, well inside the 100 ms the protocol allows an orphan.
WAKE_SLICE_S = 0.020

# How long the ports stay open after an Error is sent [s]. A sample can
# vanish with its publisher, so exiting at once can take the Error with it
# before the orchestrator has read it.
ERROR_LINGER_S = 0.5

# Control-plane variant indices (docs/PROTOCOL.md, section 3).
(
    HELLO,
    READY,
    ADVANCE,
    DONE,
    SHUTDOWN,
    ERROR,
    CHECKPOINT,
    CHECKPOINT_DONE,
    CHECKPOINT_UNSUPPORTED,
    RESTORE,
    RESTORED,
) = range(11)
KIND_NAMES = [
    "Hello",
    "Ready",
    "Advance",
    "Done",
    "Shutdown",
    "Error",
    "Checkpoint",
    "CheckpointDone",
    "CheckpointUnsupported",
    "Restore",
    "Restored",
]


def log(msg):
    print(f"[multibody-python] {msg}", file=sys.stderr, flush=True)


class ProtocolFailure(Exception):
    """This process cannot go on; the reason goes to the orchestrator."""


class RemoteError(Exception):
    """The orchestrator sent Error; nothing is answered."""


class Orphaned(Exception):
    """The parent process (the orchestrator) is gone."""


# --------------------------------------------------------------------------
# Control plane: bincode 2, little endian, fixed-width integers, by hand.
# --------------------------------------------------------------------------


class DecodeError(Exception):
    pass


class _Reader:
    def __init__(self, data):
        self.data = data
        self.pos = 0

    def take(self, n, what):
        if n > len(self.data) - self.pos:
            raise DecodeError(
                f"truncated: {what} needs {n} bytes at offset {self.pos}, "
                f"{len(self.data) - self.pos} left"
            )
        chunk = self.data[self.pos:self.pos + n]
        self.pos += n
        return chunk

    def u32(self, what):
        return struct.unpack("<I", self.take(4, what))[0]

    def u64(self, what):
        return struct.unpack("<Q", self.take(8, what))[0]

    def f64(self, what):
        return struct.unpack("<d", self.take(8, what))[0]

    def role(self, what):
        index = self.u32(what)
        if index not in ROLE_NAMES:
            raise DecodeError(f"unknown Role variant {index} in {what}")
        return index

    def string(self, what):
        n = self.u64(f"length of {what}")
        raw = self.take(n, what)
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise DecodeError(f"{what} is not UTF-8: {e}") from None


def decode_message(data):
    """One whole control message as (kind index, dict of fields)."""
    r = _Reader(bytes(data))
    kind = r.u32("variant index")
    if kind == HELLO:
        fields = {
            "protocol_version": r.u32("protocol_version"),
            "role": r.role("role"),
            "run_id": r.string("run_id"),
            "scene_digest": r.string("scene_digest"),
        }
    elif kind == READY:
        fields = {
            "protocol_version": r.u32("protocol_version"),
            "role": r.role("role"),
            "scene_digest": r.string("scene_digest"),
            "solver": r.string("solver"),
        }
    elif kind == ADVANCE:
        fields = {"step": r.u64("step"), "t": r.f64("t"), "dt": r.f64("dt")}
        t, dt = fields["t"], fields["dt"]
        if not (math.isfinite(t) and math.isfinite(dt) and dt > 0.0):
            raise DecodeError(f"Advance with t = {t}, dt = {dt}")
    elif kind == DONE:
        step = r.u64("step")
        diag = {
            "kinetic_energy": r.f64("kinetic_energy"),
            "dissipated_energy": r.f64("dissipated_energy"),
            "contacts": r.u64("contacts"),
            "max_overlap_ratio": r.f64("max_overlap_ratio"),
            "constraint_violation": r.f64("constraint_violation"),
            "step_wall_s": r.f64("step_wall_s"),
        }
        n = r.u64("length of values")
        values = []
        for _ in range(n):
            values.append((r.string("value name"), r.f64("value")))
        diag["values"] = values
        fields = {"step": step, "diagnostics": diag}
    elif kind == SHUTDOWN:
        fields = {}
    elif kind in (ERROR, CHECKPOINT_UNSUPPORTED):
        fields = {"reason": r.string("reason")}
    elif kind in (CHECKPOINT, RESTORE):
        fields = {"step": r.u64("step"), "path": r.string("path")}
        if not fields["path"]:
            raise DecodeError(f"{KIND_NAMES[kind]} with an empty path")
    elif kind in (CHECKPOINT_DONE, RESTORED):
        fields = {"step": r.u64("step")}
    else:
        raise DecodeError(f"unknown ControlMessage variant {kind}")
    if r.pos != len(r.data):
        raise DecodeError(
            f"{len(r.data) - r.pos} trailing bytes after a complete "
            f"{KIND_NAMES[kind]} message"
        )
    return kind, fields


def _enc_string(s):
    raw = s.encode("utf-8")
    return struct.pack("<Q", len(raw)) + raw


def encode_ready(scene_digest, solver):
    return (
        struct.pack("<III", READY, PROTOCOL_VERSION, ROLE_MULTIBODY)
        + _enc_string(scene_digest)
        + _enc_string(solver)
        + b"\x00"  # bed: None (a multibody solver has no bed)
    )


def encode_done(step, diag):
    out = [
        struct.pack("<IQ", DONE, step),
        struct.pack(
            "<ddQddd",
            diag["kinetic_energy"],
            diag["dissipated_energy"],
            diag["contacts"],
            diag["max_overlap_ratio"],
            diag["constraint_violation"],
            diag["step_wall_s"],
        ),
        struct.pack("<Q", len(diag["values"])),
    ]
    for name, value in diag["values"]:
        out.append(_enc_string(name))
        out.append(struct.pack("<d", value))
    return b"".join(out)


def encode_error(reason):
    return struct.pack("<I", ERROR) + _enc_string(reason)


def encode_checkpoint_unsupported(reason):
    return struct.pack("<I", CHECKPOINT_UNSUPPORTED) + _enc_string(reason)


# --------------------------------------------------------------------------
# Data plane: fixed-layout records (docs/PROTOCOL.md, section 4).
# --------------------------------------------------------------------------


class StepHeader(ctypes.LittleEndianStructure):
    _fields_ = [
        ("step", ctypes.c_uint64),
        ("time", ctypes.c_double),
        ("n_bodies", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "cosim::StepHeader"


class BodyPose(ctypes.LittleEndianStructure):
    _fields_ = [
        ("body_id", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("position", ctypes.c_double * 3),
        ("orientation", ctypes.c_double * 4),
        ("velocity", ctypes.c_double * 3),
        ("angular_velocity", ctypes.c_double * 3),
    ]

    @staticmethod
    def type_name():
        return "cosim::BodyPose"


class BodyWrench(ctypes.LittleEndianStructure):
    _fields_ = [
        ("body_id", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("force", ctypes.c_double * 3),
        ("torque", ctypes.c_double * 3),
        ("peak_force", ctypes.c_double),
    ]

    @staticmethod
    def type_name():
        return "cosim::BodyWrench"


def _check_layout():
    expected = {
        StepHeader: (24, {"step": 0, "time": 8, "n_bodies": 16, "reserved": 20}),
        BodyPose: (
            112,
            {"body_id": 0, "reserved": 4, "position": 8, "orientation": 32,
             "velocity": 64, "angular_velocity": 88},
        ),
        BodyWrench: (
            64,
            {"body_id": 0, "reserved": 4, "force": 8, "torque": 32, "peak_force": 56},
        ),
    }
    for t, (size, offsets) in expected.items():
        if ctypes.sizeof(t) != size or ctypes.alignment(t) != 8:
            raise RuntimeError(
                f"{t.type_name()} is {ctypes.sizeof(t)} bytes aligned to "
                f"{ctypes.alignment(t)}, the protocol says {size} aligned to 8"
            )
        for name, off in offsets.items():
            if getattr(t, name).offset != off:
                raise RuntimeError(f"{t.type_name()}.{name} at offset "
                                   f"{getattr(t, name).offset}, expected {off}")


def check_wrenches(header, items, expected_step, n_bodies):
    """Refuses a wrench sample as the protocol asks; returns nothing."""
    if header.step != expected_step:
        raise ProtocolFailure(
            f"wrench sample for step {header.step}, expected step {expected_step}"
        )
    for got in (header.n_bodies, len(items)):
        if got != n_bodies:
            raise ProtocolFailure(
                f"wrench sample for step {header.step} carries {got} bodies, "
                f"expected {n_bodies}"
            )
    for index, w in enumerate(items):
        if w.body_id != index:
            raise ProtocolFailure(
                f"wrench sample for step {header.step}: element {index} names "
                f"body {w.body_id}, expected {index}"
            )
        for field in ("force", "torque"):
            if not all(math.isfinite(x) for x in getattr(w, field)):
                raise ProtocolFailure(
                    f"wrench sample for step {header.step}: non-finite {field} "
                    f"of body {index}"
                )
        if not math.isfinite(w.peak_force):
            raise ProtocolFailure(
                f"wrench sample for step {header.step}: non-finite peak_force "
                f"of body {index}"
            )


# --------------------------------------------------------------------------
# Transport over iceoryx2.
# --------------------------------------------------------------------------


class Transport:
    """The multibody party's node and ports, created in the documented order."""

    def __init__(self, iox2, run_id, n_bodies, dem_present, spin_s):
        self.iox2 = iox2
        self.n_bodies = n_bodies
        self.spin_s = spin_s
        self.parent = PARENT_PID
        self.ports = []
        root = f"cosim/{run_id}"

        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(f"cosim_{run_id}_")
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new("cosim-multibody"))
            .config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )

        # 1. Data plane: wrenches in, poses out (waking orchestrator and DEM).
        wrench_service = self._pubsub(f"{root}/data/wrenches", BodyWrench, StepHeader)
        self.wrenches_in = self._port(wrench_service.subscriber_builder().create())
        pose_service = self._pubsub(f"{root}/data/poses", BodyPose, StepHeader)
        self.poses_out = self._port(
            pose_service.publisher_builder()
            .initial_max_slice_len(max(n_bodies, 1))
            .create()
        )
        self.pose_readers = []
        if dem_present:
            self.pose_readers.append(self._port(
                self._event(f"{root}/wake/dem").notifier_builder().create()
            ))
        # 2. Replies and the orchestrator's wake-up (shared with the poses).
        reply_service = self._pubsub(f"{root}/ctl/multibody/reply", ctypes.c_uint8, None)
        self.reply_out = self._port(
            reply_service.publisher_builder()
            .initial_max_slice_len(CONTROL_SLICE_HINT)
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create()
        )
        self.wake_orchestrator = self._port(
            self._event(f"{root}/wake/orchestrator").notifier_builder().create()
        )
        self.pose_readers.insert(0, self.wake_orchestrator)
        # 3. Commands.
        cmd_service = self._pubsub(f"{root}/ctl/multibody/cmd", ctypes.c_uint8, None)
        self.commands_in = self._port(cmd_service.subscriber_builder().create())
        # 4. Last: our own wake listener; its existence tells the orchestrator
        # that every other port exists.
        self.listener = self._port(
            self._event(f"{root}/wake/multibody").listener_builder().create()
        )

    def _port(self, port):
        self.ports.append(port)
        return port

    def _pubsub(self, name, element, header):
        builder = self.node.service_builder(self.iox2.ServiceName.new(name))
        builder = builder.publish_subscribe(self.iox2.Slice[element])
        if header is not None:
            builder = builder.user_header(header)
        return (
            builder.max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .history_size(HISTORY)
            .open_or_create()
        )

    def _event(self, name):
        return (
            self.node.service_builder(self.iox2.ServiceName.new(name))
            .event()
            .max_nodes(MAX_NODES)
            .max_notifiers(EVENT_MAX_NOTIFIERS)
            .max_listeners(EVENT_MAX_LISTENERS)
            .open_or_create()
        )

    def close(self):
        """Releases every port in reverse creation order, then the node."""
        for port in reversed(self.ports):
            try:
                port.delete()
            except Exception as e:
                log(f"releasing a port failed: {e!r}")
        self.ports = []
        # The binding has no explicit release for a node; dropping the last
        # reference removes it.
        self.node = None

    # -- sending ----------------------------------------------------------

    def send_control(self, payload):
        sample = self.reply_out.loan_slice_uninit(len(payload))
        if payload:
            ctypes.memmove(sample.payload_ptr, payload, len(payload))
        sample.assume_init().send()
        self.wake_orchestrator.notify()

    def send_poses(self, step, time_s, poses):
        n = len(poses)
        sample = self.poses_out.loan_slice_uninit(n)
        header = sample.user_header().contents
        header.step = step
        header.time = time_s
        header.n_bodies = n
        header.reserved = 0
        array = (BodyPose * n)(*poses)
        ctypes.memmove(sample.payload_ptr, array, ctypes.sizeof(array))
        sample.assume_init().send()
        for notifier in self.pose_readers:
            notifier.notify()

    # -- receiving --------------------------------------------------------

    def try_command(self):
        sample = self.commands_in.receive()
        if sample is None:
            return None
        try:
            # The binding's slice length counts bytes for non-byte elements;
            # the header's element count is right for every element type.
            n = sample.header.number_of_elements
            data = ctypes.string_at(sample.payload_ptr, n)
        finally:
            sample.delete()
        try:
            return decode_message(data)
        except DecodeError as e:
            raise ProtocolFailure(f"malformed control message ({len(data)} bytes): {e}") from None

    def try_wrenches(self, expected_step):
        sample = self.wrenches_in.receive()
        if sample is None:
            return None
        try:
            header = StepHeader.from_buffer_copy(sample.user_header().contents)
            n = sample.header.number_of_elements
            items = list((BodyWrench * n).from_buffer_copy(
                ctypes.string_at(sample.payload_ptr, n * ctypes.sizeof(BodyWrench))
            ))
        finally:
            sample.delete()
        check_wrenches(header, items, expected_step, self.n_bodies)
        return items

    def send_error_and_linger(self, reason):
        """Sends Error, then keeps the ports open for ERROR_LINGER_S, or until
        the orchestrator answers or disappears."""
        self.send_control(encode_error(reason))
        until = time.monotonic() + ERROR_LINGER_S
        while time.monotonic() < until:
            if os.getppid() != self.parent:
                return
            try:
                if self.commands_in.receive() is not None:
                    return
                self.listener.timed_wait(self.iox2.Duration.from_secs_f64(WAKE_SLICE_S))
            except Exception:
                return

    def check_parent(self):
        if os.getppid() != self.parent:
            raise Orphaned(f"the orchestrator (pid {self.parent}) is gone")

    def wait_for(self, poll, within_s, what):
        """Drain, wait on the wake listener at most WAKE_SLICE_S, drain again,
        until `poll` yields or `within_s` seconds pass. Only data decides."""
        start = time.monotonic()
        deadline = start + within_s
        if self.spin_s > 0.0:
            until = start + self.spin_s
            while True:
                value = poll()
                if value is not None:
                    self.listener.try_wait()
                    return value
                if time.monotonic() >= until:
                    break
        while True:
            value = poll()
            if value is not None:
                return value
            self.check_parent()
            now = time.monotonic()
            if now >= deadline:
                raise ProtocolFailure(f"no {what} within {within_s} s")
            slice_s = min(WAKE_SLICE_S, deadline - now)
            try:
                self.listener.timed_wait(self.iox2.Duration.from_secs_f64(slice_s))
            except Exception:
                # An interrupted wait is an early wake-up; the data decides.
                pass


# --------------------------------------------------------------------------
# Physics: free rigid bodies, Newton-Euler, classical RK4.
# --------------------------------------------------------------------------


def add(a, b):
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def scale(a, s):
    return [a[0] * s, a[1] * s, a[2] * s]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]


def matvec(m, v):
    return [dot(m[0], v), dot(m[1], v), dot(m[2], v)]


def transpose(m):
    return [[m[j][i] for j in range(3)] for i in range(3)]


def matmul(a, b):
    bt = transpose(b)
    return [[dot(a[i], bt[j]) for j in range(3)] for i in range(3)]


def inverse3(m, what):
    (a, b, c), (d, e, f), (g, h, i) = m
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not math.isfinite(det) or det <= 0.0:
        raise ValueError(f"{what} is singular or not positive definite (det {det})")
    inv = [
        [e * i - f * h, c * h - b * i, b * f - c * e],
        [f * g - d * i, a * i - c * g, c * d - a * f],
        [d * h - e * g, b * g - a * h, a * e - b * d],
    ]
    return [[x / det for x in row] for row in inv]


def normalized(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [q[0] / n, q[1] / n, q[2] / n, q[3] / n]


def rotation(q):
    """Rotation matrix body -> world of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def quat_rate(q, omega):
    """dq/dt = 1/2 (0, omega) * q for a world-frame angular velocity."""
    w, x, y, z = q
    ox, oy, oz = omega
    return [
        0.5 * (-ox * x - oy * y - oz * z),
        0.5 * (ox * w + oy * z - oz * y),
        0.5 * (oy * w + oz * x - ox * z),
        0.5 * (oz * w + ox * y - oy * x),
    ]


class RigidBody:
    """One free body. State: centre of mass x and its velocity v (world),
    orientation q (body -> world) and angular velocity w (world)."""

    def __init__(self, spec, index):
        name = spec.get("name", f"bodies[{index}]")
        self.name = name
        self.mass = float(spec["mass"])
        if not (math.isfinite(self.mass) and self.mass > 0.0):
            raise ValueError(f"body '{name}': mass must be positive, got {self.mass}")
        ixx, iyy, izz = (float(v) for v in spec["inertia"])
        ixy, ixz, iyz = (float(v) for v in spec.get("inertia_products", [0.0, 0.0, 0.0]))
        self.inertia_body = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
        self.inertia_body_inv = inverse3(self.inertia_body, f"inertia of body '{name}'")
        self.com_body = [float(v) for v in spec.get("com_offset", [0.0, 0.0, 0.0])]
        q = [float(v) for v in spec.get("orientation", [1.0, 0.0, 0.0, 0.0])]
        if math.sqrt(sum(c * c for c in q)) < 1e-12:
            raise ValueError(f"body '{name}': zero orientation quaternion")
        self.q = normalized(q)
        self.w = [float(v) for v in spec.get("angular_velocity", [0.0, 0.0, 0.0])]
        r = matvec(rotation(self.q), self.com_body)
        self.x = add([float(v) for v in spec["position"]], r)
        self.v = add([float(v) for v in spec.get("velocity", [0.0, 0.0, 0.0])], cross(self.w, r))

    def derivative(self, x, v, q, w, force, torque_ref, gravity):
        """Time derivative of (x, v, q, w) under a force applied at the
        reference point and a torque about it, both constant in the world."""
        rot = rotation(normalized(q))
        r = matvec(rot, self.com_body)
        accel = add(scale(force, 1.0 / self.mass), gravity)
        torque_com = sub(torque_ref, cross(r, force))
        inertia = matmul(matmul(rot, self.inertia_body), transpose(rot))
        inertia_inv = matmul(matmul(rot, self.inertia_body_inv), transpose(rot))
        gyro = cross(w, matvec(inertia, w))
        alpha = matvec(inertia_inv, sub(torque_com, gyro))
        return v, accel, quat_rate(q, w), alpha

    def rk4(self, h, force, torque_ref, gravity):
        x0, v0, q0, w0 = self.x, self.v, self.q, self.w

        def stage(k, c):
            dx, dv, dq, dw = k
            return (
                add(x0, scale(dx, c)),
                add(v0, scale(dv, c)),
                [q0[i] + dq[i] * c for i in range(4)],
                add(w0, scale(dw, c)),
            )

        k1 = self.derivative(x0, v0, q0, w0, force, torque_ref, gravity)
        k2 = self.derivative(*stage(k1, 0.5 * h), force, torque_ref, gravity)
        k3 = self.derivative(*stage(k2, 0.5 * h), force, torque_ref, gravity)
        k4 = self.derivative(*stage(k3, h), force, torque_ref, gravity)
        sixth = h / 6.0

        def combine(y0, i, n):
            return [
                y0[j] + sixth * (k1[i][j] + 2.0 * k2[i][j] + 2.0 * k3[i][j] + k4[i][j])
                for j in range(n)
            ]

        self.x = combine(x0, 0, 3)
        self.v = combine(v0, 1, 3)
        self.q = normalized(combine(q0, 2, 4))
        self.w = combine(w0, 3, 3)

    def reference(self):
        """Position and velocity of the reference point."""
        r = matvec(rotation(self.q), self.com_body)
        return sub(self.x, r), sub(self.v, cross(self.w, r))

    def kinetic_energy(self):
        rot = rotation(self.q)
        inertia = matmul(matmul(rot, self.inertia_body), transpose(rot))
        return 0.5 * self.mass * dot(self.v, self.v) + 0.5 * dot(self.w, matvec(inertia, self.w))

    def potential_energy(self, gravity):
        return -self.mass * dot(gravity, self.x)


class FreeBodySystem:
    def __init__(self, scene):
        mb = scene.get("multibody") or {}
        joints = mb.get("joints") or []
        springs = mb.get("springs") or []
        if joints or springs:
            raise ValueError(
                f"this solver integrates free rigid bodies only; the scene has "
                f"{len(joints)} joint(s) and {len(springs)} spring(s)"
            )
        integrator = mb.get("integrator", "rk4")
        if integrator != "rk4":
            log(f"the scene asks for integrator '{integrator}'; this solver uses rk4")
        self.substeps = int(mb.get("substeps", 1))
        if self.substeps < 1:
            raise ValueError(f"multibody.substeps must be at least 1, got {self.substeps}")
        self.gravity = [float(g) for g in scene.get("gravity", [0.0, 0.0, 0.0])]
        self.bodies = [RigidBody(b, i) for i, b in enumerate(scene.get("bodies", []))]
        self.work_external = 0.0
        self.energy0 = self.kinetic_energy() + self.potential_energy()

    def kinetic_energy(self):
        return sum(b.kinetic_energy() for b in self.bodies)

    def potential_energy(self):
        return sum(b.potential_energy(self.gravity) for b in self.bodies)

    def advance(self, dt, wrenches):
        """Advances all bodies by dt [s] under the given constant wrenches
        (force, torque about the reference point), or none."""
        h = dt / self.substeps
        for i, body in enumerate(self.bodies):
            if wrenches is None:
                force, torque = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            else:
                force, torque = list(wrenches[i].force), list(wrenches[i].torque)
            p_before, _ = body.reference()
            w_before = body.w
            for _ in range(self.substeps):
                body.rk4(h, force, torque, self.gravity)
            p_after, _ = body.reference()
            # A constant force at the reference point does F . dp exactly; the
            # couple's work is integrated with the trapezoidal rule.
            self.work_external += dot(force, sub(p_after, p_before))
            self.work_external += 0.5 * dt * (dot(torque, w_before) + dot(torque, body.w))

    def poses(self):
        out = []
        for i, body in enumerate(self.bodies):
            p, v = body.reference()
            out.append(BodyPose(i, 0, tuple(p), tuple(body.q), tuple(v), tuple(body.w)))
        return out

    def diagnostics(self):
        ke = self.kinetic_energy()
        pe = self.potential_energy()
        return {
            "kinetic_energy": ke,
            "dissipated_energy": 0.0,
            "contacts": 0,
            "max_overlap_ratio": 0.0,
            "constraint_violation": 0.0,
            "step_wall_s": 0.0,
            "values": [
                ("potential_energy", pe),
                ("work_external", self.work_external),
                ("energy_balance_error", ke + pe - self.energy0 - self.work_external),
            ],
        }


# --------------------------------------------------------------------------
# The multibody role.
# --------------------------------------------------------------------------


def serve(transport, scene, digest, startup_s, step_s, dem_present):
    kind, fields = transport.wait_for(transport.try_command, startup_s, "Hello from the orchestrator")
    if kind == ERROR:
        raise RemoteError(fields["reason"])
    if kind != HELLO:
        raise ProtocolFailure(f"expected Hello, got {KIND_NAMES[kind]}")
    if fields["protocol_version"] != PROTOCOL_VERSION:
        raise ProtocolFailure(
            f"refused handshake: protocol version mismatch: ours {PROTOCOL_VERSION}, "
            f"peer's {fields['protocol_version']}"
        )
    if fields["role"] != ROLE_MULTIBODY:
        raise ProtocolFailure(
            f"refused handshake: role mismatch: this process is multibody, the peer "
            f"addressed {ROLE_NAMES[fields['role']]}"
        )
    if fields["scene_digest"] != digest:
        raise ProtocolFailure(
            f"refused handshake: scene digest mismatch: ours {digest}, "
            f"peer's {fields['scene_digest']}"
        )
    try:
        system = FreeBodySystem(scene)
    except (ValueError, KeyError, TypeError) as e:
        raise ProtocolFailure(f"solver failed at step 0: {e}") from None
    if len(system.bodies) != transport.n_bodies:
        raise ProtocolFailure(
            f"model has {len(system.bodies)} bodies, the scene {transport.n_bodies}"
        )
    solver = (
        f"cosim-python-multibody {SOLVER_VERSION} (free bodies, rk4, "
        f"{len(system.bodies)} bodies, Python {sys.version.split()[0]}, "
        f"iceoryx2 {ICEORYX2_VERSION})"
    )
    transport.send_control(encode_ready(digest, solver))
    log(f"ready: {solver}")

    expected = 0
    while True:
        kind, fields = transport.wait_for(transport.try_command, step_s, "command")
        if kind == ADVANCE:
            step, t, dt = fields["step"], fields["t"], fields["dt"]
            if step != expected:
                raise ProtocolFailure(
                    f"protocol violation: Advance for step {step}, expected step {expected}"
                )
            clock = time.monotonic()
            wrenches = None
            if dem_present and step > 0:
                wrenches = transport.wait_for(
                    lambda: transport.try_wrenches(step - 1), step_s,
                    f"peer data for step {step - 1}",
                )
            system.advance(dt, wrenches)
            poses = system.poses()
            for pose in poses:
                for field in ("position", "orientation", "velocity", "angular_velocity"):
                    if not all(math.isfinite(c) for c in getattr(pose, field)):
                        raise ProtocolFailure(
                            f"solver failed at step {step}: non-finite {field} of body "
                            f"{pose.body_id} ('{system.bodies[pose.body_id].name}')"
                        )
            transport.send_poses(step, t + dt, poses)
            diag = system.diagnostics()
            diag["step_wall_s"] = time.monotonic() - clock
            transport.send_control(encode_done(step, diag))
            expected += 1
        elif kind == CHECKPOINT:
            transport.send_control(
                encode_checkpoint_unsupported(
                    "the Python multibody solver writes no checkpoints"
                )
            )
            log(f"checkpoint of step {fields['step']} refused: unsupported")
        elif kind == SHUTDOWN:
            log(f"shutdown after {expected} steps")
            return
        elif kind == ERROR:
            raise RemoteError(fields["reason"])
        else:
            raise ProtocolFailure(
                f"protocol violation: unexpected {KIND_NAMES[kind]} during the run"
            )


def scene_digest(data):
    """Lower-case hex of the first 16 bytes of the SHA-256 of the file."""
    return hashlib.sha256(data).digest()[:16].hex()


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="Multibody solver process (free rigid bodies, RK4) for the "
        "cosim protocol, version 3."
    )
    p.add_argument("--verbose", action="store_true", help="log iceoryx2 warnings too")
    p.add_argument("--run-id", required=True, help="run id (1-40 ASCII letters and digits)")
    p.add_argument("--scene", required=True, help="the resolved scene JSON")
    p.add_argument("--out", required=True, help="the run's output folder")
    return p.parse_args(argv)


def main(argv):
    args = parse_args(argv)
    if not re.fullmatch(r"[A-Za-z0-9]{1,40}", args.run_id):
        log(f"run id must be 1-40 ASCII letters and digits, got {args.run_id!r}")
        return 1
    try:
        with open(args.scene, "rb") as f:
            data = f.read()
        scene = json.loads(data)
    except (OSError, ValueError) as e:
        log(f"cannot load the scene {args.scene}: {e}")
        return 1
    digest = scene_digest(data)
    try:
        coupling = scene["coupling"]
        startup_s = float(coupling["startup_deadline_s"])
        step_s = float(coupling["step_deadline_s"])
        spin_s = float(coupling.get("spin_us", 0)) * 1e-6 if coupling.get("wait") == "spin" else 0.0
        n_bodies = len(scene["bodies"])
    except (KeyError, TypeError, ValueError) as e:
        log(f"the scene {args.scene} lacks a resolved field: {e!r}")
        return 1
    dem_present = scene.get("dem") is not None

    _check_layout()
    try:
        import iceoryx2 as iox2
    except ImportError as e:
        log(f"cannot import the iceoryx2 package (pip install iceoryx2=={ICEORYX2_VERSION}): {e}")
        return 1
    iox2.set_log_level(iox2.LogLevel.Warn if args.verbose else iox2.LogLevel.Error)

    try:
        transport = Transport(iox2, args.run_id, n_bodies, dem_present, spin_s)
    except Exception as e:
        log(f"cannot open the iceoryx2 ports of run {args.run_id}: {e!r}")
        return 1
    try:
        serve(transport, scene, digest, startup_s, step_s, dem_present)
        return 0
    except ProtocolFailure as e:
        log(f"error: {e}")
        try:
            transport.send_error_and_linger(str(e))
        except Exception as send_error:
            log(f"cannot send Error to the orchestrator: {send_error!r}")
        return 1
    except RemoteError as e:
        log(f"the orchestrator reported an error: {e}")
        return 1
    except Orphaned as e:
        log(str(e))
        return 1
    except Exception as e:
        reason = f"internal error in the Python multibody solver: {e!r}"
        log(reason)
        try:
            transport.send_error_and_linger(reason)
        except Exception as send_error:
            log(f"cannot send Error to the orchestrator: {send_error!r}")
        return 1
    finally:
        transport.close()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
