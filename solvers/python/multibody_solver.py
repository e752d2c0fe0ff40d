#!/usr/bin/env python3
"""A multibody solver process for the cosim co-simulation protocol, version 3.

Written from docs/PROTOCOL.md alone, to show that the multibody side of a run
can be swapped for a process in another language. It integrates free rigid
bodies under gravity and the DEM wrench (held constant over each coupling
interval) with classical fourth-order Runge-Kutta; the protocol itself (wire
format, iceoryx2 transport, session) is `cosim_protocol.py` beside it.
It writes no checkpoints: it answers `Checkpoint` with `CheckpointUnsupported`,
so a run with this solver goes on without checkpoints (docs/PROTOCOL.md §3).

Usage (the orchestrator appends the last three options):

    python multibody_solver.py [--verbose] --run-id ID --scene FILE --out DIR

Units are SI throughout: m, kg, s, N, N*m, rad.
"""

import math
import sys

from cosim_protocol import (  # noqa: F401 (Transport: for tests/fixtures/)
    ICEORYX2_VERSION,
    BodyPose,
    Model,
    Transport,
    log,
    run_multibody,
    set_log_tag,
)

SOLVER_VERSION = "0.1.0"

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


class FreeBodySystem(Model):
    """The free bodies of a scene, integrated with RK4."""

    checkpoint_unsupported_reason = "the Python multibody solver writes no checkpoints"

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
        self.names = [b.name for b in self.bodies]
        self.work_external = 0.0
        self.energy0 = self.kinetic_energy() + self.potential_energy()

    def description(self):
        return (
            f"cosim-python-multibody {SOLVER_VERSION} (free bodies, rk4, "
            f"{len(self.bodies)} bodies, Python {sys.version.split()[0]}, "
            f"iceoryx2 {ICEORYX2_VERSION})"
        )

    def kinetic_energy(self):
        return sum(b.kinetic_energy() for b in self.bodies)

    def potential_energy(self):
        return sum(b.potential_energy(self.gravity) for b in self.bodies)

    def advance(self, t, dt, wrenches):
        """Advances all bodies from t by dt [s] under the given constant wrenches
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


def main(argv):
    set_log_tag("multibody-python")
    return run_multibody(
        argv,
        "Multibody solver process (free rigid bodies, RK4) for the cosim protocol, version 3.",
        lambda scene, args: FreeBodySystem(scene),
    )


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
