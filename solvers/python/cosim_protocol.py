"""The multibody role of the cosim co-simulation protocol, version 3, in Python.

Everything a multibody solver process needs except its dynamics, written from
docs/PROTOCOL.md: the bincode control plane (by hand, with `struct`), the
fixed-layout data-plane records (ctypes), the iceoryx2 transport (the
`iceoryx2` PyPI package, 0.10.0), the session (handshake, steps, checkpoints,
shutdown, errors, the orphan check) and the command line the orchestrator
uses. A solver supplies a model object (see `Model` below) and calls
`run_multibody`; `multibody_solver.py` (free rigid bodies, RK4) and
`../mujoco/mujoco_solver.py` (MuJoCo) are the two users. docs/SOLVERS.md
explains how to write a third.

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
import zlib

# The orchestrator names itself (docs/PROTOCOL.md §1), so a solver started just
# as it died notices at once.
PARENT_PID = int(os.environ.get("COSIM_ORCHESTRATOR_PID", os.getppid()))

PROTOCOL_VERSION = 4
ROLE_DEM = 0
ROLE_MULTIBODY = 1
ROLE_NAMES = {ROLE_DEM: "dem", ROLE_MULTIBODY: "multibody"}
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


# Prefix of every log line; a solver names itself with `set_log_tag`.
_log_tag = "multibody"


def set_log_tag(tag):
    """Names the solver in every log line, e.g. `multibody-python`."""
    global _log_tag
    _log_tag = tag


def log(msg):
    print(f"[{_log_tag}] {msg}", file=sys.stderr, flush=True)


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
        # Interface Jacobian at the interval's end (6x6 row-major over
        # x, y, z, thx, thy, thz); zero when the DEM side sends none.
        ("stiffness", (ctypes.c_double * 6) * 6),
        ("damping", (ctypes.c_double * 6) * 6),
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
            640,
            {"body_id": 0, "reserved": 4, "force": 8, "torque": 32, "peak_force": 56,
             "stiffness": 64, "damping": 352},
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
        for field in ("stiffness", "damping"):
            if not all(math.isfinite(x) for row in getattr(w, field) for x in row):
                raise ProtocolFailure(
                    f"wrench sample for step {header.step}: non-finite {field} "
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
# The solver's side: what a model supplies.
# --------------------------------------------------------------------------


class ModelError(Exception):
    """The model cannot be built from the scene and the solver's inputs; the
    message is sent to the orchestrator as it is."""


class Model:
    """What the session asks of a solver's dynamics. Subclass it and fill in
    the methods; bodies are always in scene order (`body_id` = index).

    * `names`: the scene's body names, in scene order.
    * `description()`: one line for `Ready.solver` (name, version, settings).
    * `advance(t, dt, wrenches)`: advance from time `t` by `dt` [s] (both
      from the orchestrator; never accumulate your own time) under the DEM
      wrench of the previous step, a list of `BodyWrench` (force [N] and torque [N*m] about
      each body's reference point, world frame, held constant over the
      interval), or None for zero load.
    * `poses()`: a `BodyPose` per body at the end of the interval: reference
      point [m], orientation (w, x, y, z) body -> world, reference-point
      velocity [m/s], angular velocity in the world frame [rad/s].
    * `diagnostics()`: the `Done` fields as a dict (`step_wall_s` is filled in
      by the session).
    * Checkpoints (optional): leave `checkpoint_unsupported_reason` set and
      the session answers `CheckpointUnsupported` with it; set it to None and
      give `save_state()` (bytes) and `load_state(bytes)` to support them.
    """

    names = []
    checkpoint_unsupported_reason = "this solver writes no checkpoints"

    def description(self):
        raise NotImplementedError

    def advance(self, t, dt, wrenches):
        raise NotImplementedError

    def poses(self):
        raise NotImplementedError

    def diagnostics(self):
        raise NotImplementedError

    def save_state(self):
        raise NotImplementedError

    def load_state(self, data):
        raise NotImplementedError


# --------------------------------------------------------------------------
# Checkpoint files of the Python solvers (docs/SOLVERS.md, "Checkpoints").
# --------------------------------------------------------------------------

CHECKPOINT_MAGIC = b"COSIMPYC"
CHECKPOINT_FORMAT_VERSION = 1


def encode_checkpoint(step, digest, solver_kind, state, wrenches):
    """The file's bytes: header, the model's state, the held wrench sample
    (or none), then the CRC-32 of everything before it."""
    out = [
        CHECKPOINT_MAGIC,
        struct.pack("<II", CHECKPOINT_FORMAT_VERSION, PROTOCOL_VERSION),
        _enc_string(ROLE_NAMES[ROLE_MULTIBODY]),
        struct.pack("<Q", step),
        _enc_string(digest),
        _enc_string(solver_kind),
        struct.pack("<Q", len(state)),
        bytes(state),
    ]
    if wrenches is None:
        out.append(b"\x00")
    else:
        out.append(b"\x01" + struct.pack("<Q", len(wrenches)))
        out.extend(bytes(w) for w in wrenches)
    body = b"".join(out)
    return body + struct.pack("<I", zlib.crc32(body))


def decode_checkpoint(data, path, step, digest, solver_kind):
    """(state bytes, wrench list or None) of a file written by
    `encode_checkpoint` for this step, scene and solver; ProtocolFailure
    naming the file and the reason otherwise."""
    def refuse(reason):
        return ProtocolFailure(f"cannot restore from {path}: {reason}")

    if len(data) < 20 or data[:8] != CHECKPOINT_MAGIC:
        raise refuse(f"not a checkpoint of this solver (no {CHECKPOINT_MAGIC.decode()} magic)")
    fmt, proto = struct.unpack("<II", data[8:16])
    if (fmt, proto) != (CHECKPOINT_FORMAT_VERSION, PROTOCOL_VERSION):
        raise refuse(
            f"format version {fmt}, protocol version {proto}; this solver reads "
            f"format {CHECKPOINT_FORMAT_VERSION}, protocol {PROTOCOL_VERSION}"
        )
    body, (crc,) = data[:-4], struct.unpack("<I", data[-4:])
    if zlib.crc32(body) != crc:
        raise refuse("the checksum does not match (the file is corrupt)")
    r = _Reader(body)
    r.pos = 16
    try:
        owner = r.string("owner")
        file_step = r.u64("step")
        file_digest = r.string("scene digest")
        file_kind = r.string("solver")
        state = r.take(r.u64("state length"), "state")
        wrenches = None
        if r.take(1, "wrench flag") == b"\x01":
            n = r.u64("wrench count")
            raw = r.take(n * ctypes.sizeof(BodyWrench), "wrenches")
            wrenches = list((BodyWrench * n).from_buffer_copy(raw))
    except DecodeError as e:
        raise refuse(str(e)) from None
    if r.pos != len(body):
        raise refuse(f"{len(body) - r.pos} trailing bytes")
    for what, got, want in (
        ("owner", owner, ROLE_NAMES[ROLE_MULTIBODY]),
        ("step", file_step, step),
        ("scene digest", file_digest, digest),
        ("solver", file_kind, solver_kind),
    ):
        if got != want:
            raise refuse(f"it holds {what} {got!r}, expected {want!r}")
    return state, wrenches


def write_atomically(path, data):
    """A temporary file in the same folder, flushed, then renamed to `path`."""
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# --------------------------------------------------------------------------
# The session.
# --------------------------------------------------------------------------


def _handshake(transport, digest, startup_s):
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


def _check_poses(poses, model, step):
    for pose in poses:
        for field in ("position", "orientation", "velocity", "angular_velocity"):
            if not all(math.isfinite(c) for c in getattr(pose, field)):
                raise ProtocolFailure(
                    f"solver failed at step {step}: non-finite {field} of body "
                    f"{pose.body_id} ('{model.names[pose.body_id]}')"
                )


def serve(transport, build_model, digest, startup_s, step_s, dem_present):
    """One session: Hello, build the model, Ready, then steps, checkpoints and
    restores until Shutdown."""
    _handshake(transport, digest, startup_s)
    try:
        model = build_model()
    except ModelError as e:
        raise ProtocolFailure(str(e)) from None
    except (ValueError, KeyError, TypeError) as e:
        raise ProtocolFailure(f"solver failed at step 0: {e}") from None
    if len(model.names) != transport.n_bodies:
        raise ProtocolFailure(
            f"model has {len(model.names)} bodies, the scene {transport.n_bodies}"
        )
    solver = model.description()
    solver_kind = type(model).__name__
    transport.send_control(encode_ready(digest, solver))
    log(f"ready: {solver}")

    expected = 0
    # The wrench of step expected - 1 when it was already received (for a
    # checkpoint) or read from a checkpoint file.
    held = None
    # CPU time of this process [s]: since Ready, and inside the model.
    cpu_at_ready = time.process_time()
    model_cpu = 0.0
    steps_run = 0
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
                wrenches = held if held is not None else transport.wait_for(
                    lambda: transport.try_wrenches(step - 1), step_s,
                    f"peer data for step {step - 1}",
                )
            held = None
            cpu = time.process_time()
            model.advance(t, dt, wrenches)
            poses = model.poses()
            model_cpu += time.process_time() - cpu
            steps_run += 1
            _check_poses(poses, model, step)
            transport.send_poses(step, t + dt, poses)
            diag = model.diagnostics()
            diag["step_wall_s"] = time.monotonic() - clock
            transport.send_control(encode_done(step, diag))
            expected += 1
        elif kind == CHECKPOINT:
            step = fields["step"]
            reason = model.checkpoint_unsupported_reason
            if reason is not None:
                transport.send_control(encode_checkpoint_unsupported(reason))
                log(f"checkpoint of step {step} refused: unsupported")
                continue
            if step != expected:
                raise ProtocolFailure(
                    f"protocol violation: Checkpoint for step {step} after {expected} steps"
                )
            if dem_present and step > 0 and held is None:
                held = transport.wait_for(
                    lambda: transport.try_wrenches(step - 1), step_s,
                    f"peer data for step {step - 1}",
                )
            data = encode_checkpoint(step, digest, solver_kind, model.save_state(), held)
            try:
                write_atomically(fields["path"], data)
            except OSError as e:
                raise ProtocolFailure(f"cannot write the checkpoint {fields['path']}: {e}") from None
            transport.send_control(struct.pack("<IQ", CHECKPOINT_DONE, step))
            log(f"checkpoint of step {step} written to {fields['path']}")
        elif kind == RESTORE:
            step, path = fields["step"], fields["path"]
            if expected != 0:
                raise ProtocolFailure(f"protocol violation: Restore after {expected} steps")
            if model.checkpoint_unsupported_reason is not None:
                raise ProtocolFailure(
                    f"cannot restore from {path}: {model.checkpoint_unsupported_reason}"
                )
            try:
                with open(path, "rb") as f:
                    data = f.read()
            except OSError as e:
                raise ProtocolFailure(f"cannot restore from {path}: {e}") from None
            state, held = decode_checkpoint(data, path, step, digest, solver_kind)
            try:
                model.load_state(state)
            except ValueError as e:
                raise ProtocolFailure(f"cannot restore from {path}: {e}") from None
            expected = step
            transport.send_control(struct.pack("<IQ", RESTORED, step))
            log(f"restored step {step} from {path}")
        elif kind == SHUTDOWN:
            session_cpu = time.process_time() - cpu_at_ready
            per_step = f"{session_cpu / steps_run * 1e6:.0f}" if steps_run else "-"
            in_model = f"{model_cpu / steps_run * 1e6:.0f}" if steps_run else "-"
            log(
                f"shutdown after {expected} steps; CPU per step since Ready: {per_step} us, "
                f"of which {in_model} us in the model"
            )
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


def parse_args(argv, description, add_arguments=None):
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--verbose", action="store_true", help="log iceoryx2 warnings too")
    if add_arguments is not None:
        add_arguments(p)
    p.add_argument("--run-id", required=True, help="run id (1-40 ASCII letters and digits)")
    p.add_argument("--scene", required=True, help="the resolved scene JSON")
    p.add_argument("--out", required=True, help="the run's output folder")
    return p.parse_args(argv)


def run_multibody(argv, description, build_model, add_arguments=None, prepare=None):
    """The whole process: parse the command line, load the resolved scene,
    open the ports, serve one session, release everything; the exit code.

    `add_arguments(parser)` adds the solver's own flags. `prepare(args)` runs
    before any port is opened (import heavy packages, check inputs); it
    returns None, or a one-line reason to stop, which answers `Hello` as an
    `Error` (or only goes to the log when iceoryx2 is missing too). `build_model(scene, args)`
    runs after Hello and returns a `Model`.
    """
    args = parse_args(argv, description, add_arguments)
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
    unprepared = prepare(args) if prepare is not None else None
    if unprepared is not None:
        log(unprepared)
    try:
        import iceoryx2 as iox2
    except ImportError as e:
        log(f"cannot import the iceoryx2 package (pip install iceoryx2=={ICEORYX2_VERSION}): {e}")
        return 1
    if unprepared is not None:
        # The session still runs, to answer Hello with the reason: the
        # orchestrator then prints it, not just an exit code.
        def build_model(scene, args, reason=unprepared):
            raise ModelError(reason)
    iox2.set_log_level(iox2.LogLevel.Warn if args.verbose else iox2.LogLevel.Error)

    try:
        transport = Transport(iox2, args.run_id, n_bodies, dem_present, spin_s)
    except Exception as e:
        log(f"cannot open the iceoryx2 ports of run {args.run_id}: {e!r}")
        return 1
    try:
        serve(transport, lambda: build_model(scene, args), digest, startup_s, step_s, dem_present)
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
        reason = f"internal error in {_log_tag}: {e!r}"
        log(reason)
        try:
            transport.send_error_and_linger(reason)
        except Exception as send_error:
            log(f"cannot send Error to the orchestrator: {send_error!r}")
        return 1
    finally:
        transport.close()
