#!/usr/bin/env python3
"""MuJoCo as the multibody process of a cosim run (docs/PROTOCOL.md, version 3).

The dynamics are MuJoCo's (PyPI `mujoco`, 4.2.0): the adapter loads the MJCF
model named by `--model`, maps each scene body to the MJCF body of the same
name, applies the DEM wrench of every coupling interval through
`xfrc_applied`, steps MuJoCo with the integrator of the MJCF's `<option>` and
`multibody.substeps` steps per interval, and publishes poses and velocities in
our conventions. The protocol itself is `../python/cosim_protocol.py`.

Conventions (docs/SOLVERS.md):

* A scene body's reference point and axes are the MJCF body's frame (its
  origin, not its centre of mass); `com_offset` is the MJCF `body_ipos`.
  Mass, centre of mass and inertia of scene and MJCF must agree (0.1 %).
* The DEM sends the force at the reference point and the torque about it,
  world axes. `xfrc_applied` acts at the centre of mass, world axes, so the
  torque sent there is torque_ref - (com - ref) x force, recomputed every
  substep as the body turns.
* A body with a free joint starts from the scene's state; a body without one
  (a leg on a hinge) starts where the MJCF puts it, which must be the scene's
  pose.
* Published: position of the body frame origin, orientation (w, x, y, z)
  body -> world (MuJoCo's order), velocity of that origin and the angular
  velocity, both in world axes (MuJoCo's free-joint `qvel` holds the angular
  velocity in body axes; the adapter converts).
* Gravity is the scene's; the timestep is the coupling interval divided by
  `multibody.substeps`; the MJCF's own timestep and gravity are not used.
* Values: each named slide or hinge joint's coordinate and passive (spring
  and damper) force, `joint:<name>:position` and `joint:<name>:passive_force`.
* Checkpoints: MuJoCo's integration state (`mj_getState`,
  `mjSTATE_INTEGRATION`) plus the adapter's work counter.

Usage (the orchestrator appends the last three options):

    python mujoco_solver.py --model FILE.xml [--verbose] --run-id ID --scene FILE --out DIR

Units are SI throughout: m, kg, s, N, N*m, rad.
"""

import math
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "python"))

from cosim_protocol import (  # noqa: E402
    ICEORYX2_VERSION,
    BodyPose,
    Model,
    ModelError,
    log,
    run_multibody,
    set_log_tag,
)

ADAPTER_VERSION = "0.1.0"
MUJOCO_VERSION = "4.2.0"
SETUP_COMMAND = "solvers/mujoco/setup.sh"

# Scene and MJCF mass properties must agree to this relative tolerance: wide
# enough for rounded inputs, far too narrow for a wrong unit, axis or frame.
MASS_PROPERTY_TOLERANCE = 1e-3
# How far the MJCF may place a body without a free joint from the scene's
# initial pose [m], and the matching tolerance on |q_mjcf . q_scene|.
POSE_TOLERANCE_M = 1e-6
ORIENTATION_TOLERANCE = 1e-9

# Bound in `prepare`; imported there so that a missing package is one line.
mujoco = None
np = None


def prepare(args):
    """Imports numpy and mujoco; a one-line reason when they are missing."""
    global mujoco, np
    try:
        import numpy
        import mujoco as mj
    except ImportError as e:
        return (
            f"the MuJoCo adapter's environment is missing: {sys.executable} cannot import "
            f"{e.name or 'mujoco'}; create it with `{SETUP_COMMAND}` and name "
            f"target/venv-mujoco/bin/python in the scene's [multibody] command"
        )
    mujoco, np = mj, numpy
    if mujoco.__version__ != MUJOCO_VERSION:
        log(f"note: MuJoCo {mujoco.__version__}; this adapter is tested with {MUJOCO_VERSION}")
    if args.model is None:
        return "the MuJoCo adapter needs --model FILE.xml in the scene's [multibody] command"
    if not os.path.isfile(args.model):
        return f"the MJCF model {args.model} (--model) is not a file"
    return None


def rotation(q):
    """Rotation matrix body -> world of a unit quaternion (w, x, y, z)."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=float))
    return m.reshape(3, 3)


def scene_inertia(spec):
    ixx, iyy, izz = (float(v) for v in spec["inertia"])
    ixy, ixz, iyz = (float(v) for v in spec.get("inertia_products", [0.0, 0.0, 0.0]))
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def body_names(m):
    return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) or f"#{i}" for i in range(1, m.nbody)]


class MujocoSystem(Model):
    """The MJCF model, its state, and the map from scene body to MJCF body."""

    checkpoint_unsupported_reason = None

    def __init__(self, scene, model_path):
        mb = scene.get("multibody") or {}
        ours = [k for k in ("joints", "springs", "rotational_springs", "bushings", "drivers") if mb.get(k)]
        if ours:
            raise ModelError(
                f"the scene's multibody.{', multibody.'.join(ours)} are for our own solver; "
                f"with MuJoCo, put joints, springs and actuators in the MJCF model {model_path}"
            )
        self.substeps = int(mb.get("substeps", 1))
        if self.substeps < 1:
            raise ModelError(f"multibody.substeps must be at least 1, got {self.substeps}")
        try:
            self.m = mujoco.MjModel.from_xml_path(model_path)
        except Exception as e:
            detail = " ".join(str(e).split())
            raise ModelError(f"cannot load the MJCF model {model_path}: {detail}") from None
        self.path = model_path
        m = self.m
        m.opt.gravity[:] = [float(g) for g in scene.get("gravity", [0.0, 0.0, 0.0])]
        m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
        # Set before the first mj_forward (and again by every Advance), so a
        # restored state is recomputed exactly as the running one was.
        self.timestep = float(scene["coupling"]["interval"]) / self.substeps
        m.opt.timestep = self.timestep
        self.d = mujoco.MjData(m)
        specs = scene.get("bodies", [])
        self.names = [b["name"] for b in specs]
        self.ids = []
        for index, spec in enumerate(specs):
            self.ids.append(self._map_body(spec, index))
        mujoco.mj_forward(m, self.d)
        for spec, bid in zip(specs, self.ids):
            if self._free_joint(bid) is None:
                self._check_initial_pose(spec, bid)
        self.work_external = 0.0
        # Named one-degree-of-freedom joints (a leg's slide, a hinge): their
        # coordinate and passive (spring and damper) force go out as values.
        one_dof = (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))
        self.joints = [
            (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j), m.jnt_qposadr[j], m.jnt_dofadr[j])
            for j in range(m.njnt)
            if int(m.jnt_type[j]) in one_dof and mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        ]
        integrator = mujoco.mjtIntegrator(m.opt.integrator).name.removeprefix("mjINT_")
        self.integrator = integrator
        if mb.get("integrator", "rk4").replace("_", "").lower() != integrator.lower():
            log(
                f"note: MuJoCo integrates with the MJCF's {integrator}; the scene's "
                f"multibody.integrator '{mb.get('integrator')}' is our solver's setting"
            )

    def _map_body(self, spec, index):
        """The MJCF body id of a scene body, after checking its mass
        properties; a free body gets the scene's initial state."""
        name = spec["name"]
        bid = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid <= 0:
            raise ModelError(
                f"the MJCF model {self.path} has no body named '{name}' (scene body "
                f"bodies[{index}]); its bodies: {', '.join(body_names(self.m)) or 'none'}"
            )
        m = self.m

        def differ(what, scene_value, mjcf_value, unit, scale):
            if np.max(np.abs(np.asarray(scene_value) - np.asarray(mjcf_value))) > MASS_PROPERTY_TOLERANCE * scale:
                raise ModelError(
                    f"body '{name}': the scene's {what} is {np.asarray(scene_value).tolist()} {unit}, "
                    f"the MJCF model {self.path} gives {np.asarray(mjcf_value).tolist()} {unit} "
                    f"(they must agree within {MASS_PROPERTY_TOLERANCE:.1%}; the MJCF body's "
                    f"frame is the scene body's reference point and axes)"
                )

        mass = float(spec["mass"])
        differ("mass", mass, m.body_mass[bid], "kg", mass)
        com = np.array([float(v) for v in spec.get("com_offset", [0.0, 0.0, 0.0])])
        inertia = scene_inertia(spec)
        # A length scale for the centre of mass: the radius of gyration.
        gyration = math.sqrt(np.trace(inertia) / mass)
        differ("com_offset (MJCF inertial pos)", com, m.body_ipos[bid], "m", gyration)
        principal = rotation(m.body_iquat[bid])
        mjcf_inertia = principal @ np.diag(m.body_inertia[bid]) @ principal.T
        differ("inertia tensor about the centre of mass", inertia, mjcf_inertia, "kg m^2", np.trace(inertia))

        joint = self._free_joint(bid)
        if joint is not None:
            q = np.array([float(v) for v in spec.get("orientation", [1.0, 0.0, 0.0, 0.0])])
            q /= np.linalg.norm(q)
            omega = np.array([float(v) for v in spec.get("angular_velocity", [0.0, 0.0, 0.0])])
            qadr, vadr = m.jnt_qposadr[joint], m.jnt_dofadr[joint]
            self.d.qpos[qadr:qadr + 3] = [float(v) for v in spec["position"]]
            self.d.qpos[qadr + 3:qadr + 7] = q
            # Free joint: velocity of the body frame origin in world axes,
            # then the angular velocity in body axes.
            self.d.qvel[vadr:vadr + 3] = [float(v) for v in spec.get("velocity", [0.0, 0.0, 0.0])]
            self.d.qvel[vadr + 3:vadr + 6] = rotation(q).T @ omega
        return bid

    def _free_joint(self, bid):
        m = self.m
        for j in range(m.body_jntadr[bid], m.body_jntadr[bid] + m.body_jntnum[bid]):
            if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):
                return j
        return None

    def _check_initial_pose(self, spec, bid):
        name = spec["name"]
        want_p = np.array([float(v) for v in spec["position"]])
        want_q = np.array([float(v) for v in spec.get("orientation", [1.0, 0.0, 0.0, 0.0])])
        want_q /= np.linalg.norm(want_q)
        got_p, got_q = self.d.xpos[bid], self.d.xquat[bid]
        if (
            np.linalg.norm(got_p - want_p) > POSE_TOLERANCE_M
            or abs(float(np.dot(got_q, want_q))) < 1.0 - ORIENTATION_TOLERANCE
        ):
            raise ModelError(
                f"body '{name}' has no free joint, so the MJCF model {self.path} sets its "
                f"initial pose: position {got_p.tolist()}, orientation {got_q.tolist()}; the "
                f"scene says {want_p.tolist()}, {want_q.tolist()} (make them agree)"
            )

    def description(self):
        return (
            f"cosim-mujoco {ADAPTER_VERSION} (MuJoCo {mujoco.__version__}, {self.integrator}, "
            f"{self.substeps} substeps, {self.path}, {len(self.ids)} bodies, "
            f"iceoryx2 {ICEORYX2_VERSION})"
        )

    def _reference_state(self, bid):
        """Reference point [m], its velocity [m/s] and the angular velocity
        [rad/s], world axes, from the last mj_forward."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.m, self.d, mujoco.mjtObj.mjOBJ_XBODY, bid, vel, 0)
        return self.d.xpos[bid].copy(), vel[3:].copy(), vel[:3].copy()

    def advance(self, t, dt, wrenches):
        m, d = self.m, self.d
        m.opt.timestep = dt / self.substeps
        d.time = t
        d.xfrc_applied[:] = 0.0
        if wrenches is None:
            loads = [(np.zeros(3), np.zeros(3))] * len(self.ids)
        else:
            loads = [(np.array(w.force[:]), np.array(w.torque[:])) for w in wrenches]
        before = [self._reference_state(bid) for bid in self.ids]
        moment = np.zeros(3)
        for _ in range(self.substeps):
            for bid, (force, torque_ref) in zip(self.ids, loads):
                mujoco.mju_cross(moment, d.xipos[bid] - d.xpos[bid], force)
                d.xfrc_applied[bid, :3] = force
                d.xfrc_applied[bid, 3:] = torque_ref - moment
            mujoco.mj_step(m, d)
            # mj_step leaves positions and velocities of an intermediate stage
            # in xpos, cvel, ...; recompute them from the new state.
            mujoco.mj_forward(m, d)
        d.time = t + dt
        for bid, (force, torque), (p0, _, w0) in zip(self.ids, loads, before):
            p1, _, w1 = self._reference_state(bid)
            self.work_external += float(force @ (p1 - p0)) + 0.5 * dt * float(torque @ (w0 + w1))

    def poses(self):
        out = []
        for i, bid in enumerate(self.ids):
            p, v, w = self._reference_state(bid)
            out.append(BodyPose(i, 0, tuple(p), tuple(self.d.xquat[bid]), tuple(v), tuple(w)))
        return out

    def diagnostics(self):
        return {
            "kinetic_energy": float(self.d.energy[1]),
            "dissipated_energy": 0.0,
            "contacts": 0,
            "max_overlap_ratio": 0.0,
            "constraint_violation": 0.0,
            "step_wall_s": 0.0,
            "values": [
                ("potential_energy", float(self.d.energy[0])),
                ("work_external", self.work_external),
                ("mujoco_contacts", float(self.d.ncon)),
            ]
            + [(f"joint:{name}:position", float(self.d.qpos[q])) for name, q, _ in self.joints]
            + [(f"joint:{name}:passive_force", float(self.d.qfrc_passive[v])) for name, _, v in self.joints],
        }

    def save_state(self):
        kind = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.zeros(mujoco.mj_stateSize(self.m, kind))
        mujoco.mj_getState(self.m, self.d, state, kind)
        return struct.pack("<d", self.work_external) + state.astype("<f8").tobytes()

    def load_state(self, data):
        kind = mujoco.mjtState.mjSTATE_INTEGRATION
        size = mujoco.mj_stateSize(self.m, kind)
        if len(data) != 8 * (size + 1):
            raise ValueError(
                f"it holds {len(data) // 8 - 1} MuJoCo state values, this model has {size}"
            )
        (self.work_external,) = struct.unpack("<d", data[:8])
        mujoco.mj_setState(self.m, self.d, np.frombuffer(data[8:], dtype="<f8").copy(), kind)
        self.m.opt.timestep = self.timestep
        mujoco.mj_forward(self.m, self.d)


def add_arguments(parser):
    parser.add_argument(
        "--model",
        help="the MJCF file, required (relative paths: from the working directory of cosim)",
    )


def main(argv):
    set_log_tag("multibody-mujoco")
    return run_multibody(
        argv,
        "MuJoCo as the multibody process of the cosim protocol, version 3.",
        lambda scene, args: MujocoSystem(scene, args.model),
        add_arguments=add_arguments,
        prepare=prepare,
    )


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
