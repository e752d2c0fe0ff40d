#!/usr/bin/env python3
"""Exudyn as the multibody process of a cosim run (docs/PROTOCOL.md, version 3).

The dynamics are Exudyn's (PyPI `exudyn`, 1.13.6): the adapter runs the model
script named by `--model`, maps each scene body to the Exudyn object of the
same name, applies the DEM wrench of every coupling interval as a force and a
torque load on a marker at the body's reference point, and steps one of
Exudyn's integrators with `multibody.substeps` steps per interval
(`--integrator`):

* `generalized-alpha` (the default): the implicit solver
  (`MainSolverImplicitSecondOrder`) on Euler-parameter nodes, with joints as
  constraints; set up once and continued interval after interval, restarted
  from the current state when the wrench changes so that it acts from the
  interval's start.
* `rk4-lie-group`: the explicit solver (`MainSolverExplicit`, RK44) with
  Lie-group integration on rotation-vector nodes (`NodeRigidBodyRotVecLG`),
  for models without constraints (free bodies, spring-dampers). It holds
  no state between steps besides the coordinates, so a changed wrench needs
  no restart, and a constant torque on a body with isotropic inertia gives
  an angular velocity linear in time to round-off.

The protocol itself is `../python/cosim_protocol.py`.

The model script (docs/SOLVERS.md, "Exudyn"): a Python file that defines
`build(mbs)` (or `build(mbs, integrator)`, which receives the `--integrator`
name so that one script can pick the node type for either), which adds nodes, bodies, joints and springs to the empty
Exudyn `MainSystem` `mbs` and gives every coupled body its scene name
(`ObjectRigidBody(name=...)`, or `mbs.CreateRigidBody(name=...)`). The
script adds no gravity and no solver settings; the adapter assembles.

Conventions:

* A scene body is an `ObjectRigidBody` on a `NodeRigidBodyEP` (Euler
  parameters; generalized-alpha) or a `NodeRigidBodyRotVecLG` (rotation
  vector; rk4-lie-group). Its reference point and axes are the node's position and
  orientation; `com_offset` is the body's centre of mass (local axes). Mass,
  centre of mass and inertia must agree with the scene's (0.1 %; Exudyn's
  inertia is about the reference point, the scene's about the centre of
  mass: the adapter converts before comparing).
* The DEM sends the force at the reference point and the torque about it,
  world axes: exactly Exudyn's `LoadForceVector` on a `MarkerBodyRigid` at the
  local origin and `LoadTorqueVector`, both with `bodyFixed=False`, so no
  conversion is needed. Their vectors are set with `mbs.SetLoadParameter`
  before each interval and held over it.
* A free body (no connector uses a marker on it or on its node) starts
  from the scene's state; a body that a connector holds (to the ground or
  to another body) starts where and as the script puts it, which must be
  the scene's pose and velocity.
* Published: the node's position, its orientation as a unit quaternion
  (w, x, y, z) body -> world (a rotation-vector node's from its rotation
  matrix, its sign kept continuous from step to step), the node's velocity and its world angular velocity
  (`OutputVariableType.AngularVelocity`).
* Gravity is the scene's, added by the adapter to every rigid body and mass
  point; the step is the coupling interval over `multibody.substeps`.
* Values: each named `ObjectConnectorSpringDamper`'s force [N], positive in
  tension (Exudyn's sign), as `connector:<name>:force`.
* Checkpoints are unsupported: the generalized-alpha solver keeps algorithmic
  accelerations that its Python interface returns but cannot set, so a
  restored run would not repeat the steps bitwise; with rk4-lie-group the
  adapter does not save Exudyn's state yet.

Usage (the orchestrator appends the last three options):

    python exudyn_solver.py --model FILE.py [--integrator NAME] [--verbose] --run-id ID --scene FILE --out DIR

Units are SI throughout: m, kg, s, N, N*m, rad.
"""

import inspect
import math
import os
import runpy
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
EXUDYN_VERSION = "1.13.6"
SETUP_COMMAND = "solvers/exudyn/setup.sh"

# Scene and model mass properties must agree to this relative tolerance: wide
# enough for rounded inputs, far too narrow for a wrong unit, axis or frame.
MASS_PROPERTY_TOLERANCE = 1e-3
# How far the script may place a held body from the scene's initial pose
# [m], and the matching tolerance on |q_model . q_scene|.
POSE_TOLERANCE_M = 1e-6
ORIENTATION_TOLERANCE = 1e-9
# How far its initial velocity [m/s] and angular velocity [rad/s] may differ.
VELOCITY_TOLERANCE = 1e-6
# Object types that receive the scene's gravity as a mass-proportional load.
MASSIVE_OBJECTS = ("RigidBody", "MassPoint")
# `--integrator` choices and the node type each needs for a scene body.
GENERALIZED_ALPHA = "generalized-alpha"
RK4_LIE_GROUP = "rk4-lie-group"
NODE_TYPES = {
    GENERALIZED_ALPHA: ("RigidBodyEP", "exu.NodeType.RotationEulerParameters, NodeRigidBodyEP"),
    RK4_LIE_GROUP: ("RigidBodyRotVecLG", "exu.NodeType.RotationRotationVector, NodeRigidBodyRotVecLG"),
}

# Bound in `prepare`; imported there so that a missing package is one line.
exu = None
np = None


def prepare(args):
    """Imports numpy and exudyn; a one-line reason when they are missing."""
    global exu, np
    try:
        import numpy
        import exudyn
        import exudyn.itemInterface
        import exudyn.rigidBodyUtilities
    except ImportError as e:
        return (
            f"the Exudyn adapter's environment is missing: {sys.executable} cannot import "
            f"{e.name or 'exudyn'}; create it with `{SETUP_COMMAND}` and name "
            f"target/venv-exudyn/bin/python in the scene's [multibody] command"
        )
    exu, np = exudyn, numpy
    if exu.__version__ != EXUDYN_VERSION:
        log(f"note: Exudyn {exu.__version__}; this adapter is tested with {EXUDYN_VERSION}")
    if args.model is None:
        return "the Exudyn adapter needs --model FILE.py in the scene's [multibody] command"
    if not os.path.isfile(args.model):
        return f"the Exudyn model script {args.model} (--model) is not a file"
    return None


def quaternion_product(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def rotation(q):
    """Rotation matrix body -> world of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def scene_inertia(spec):
    ixx, iyy, izz = (float(v) for v in spec["inertia"])
    ixy, ixz, iyz = (float(v) for v in spec.get("inertia_products", [0.0, 0.0, 0.0]))
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def exudyn_inertia(six):
    """Exudyn's [Jxx, Jyy, Jzz, Jyz, Jxz, Jxy] as a 3x3 tensor."""
    xx, yy, zz, yz, xz, xy = (float(v) for v in six)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


class ExudynSystem(Model):
    """The Exudyn system, its solver, and the map from scene body to object."""

    def __init__(self, scene, script, integrator):
        mb = scene.get("multibody") or {}
        ours = [k for k in ("joints", "springs", "rotational_springs", "bushings", "drivers") if mb.get(k)]
        if ours:
            raise ModelError(
                f"the scene's multibody.{', multibody.'.join(ours)} are for our own solver; "
                f"with Exudyn, build joints and springs in the model script {script}"
            )
        self.substeps = int(mb.get("substeps", 1))
        if self.substeps < 1:
            raise ModelError(f"multibody.substeps must be at least 1, got {self.substeps}")
        self.path = script
        self.integrator = integrator
        self.sc = exu.SystemContainer()
        self.mbs = self.sc.AddSystem()
        self._run_script()
        mbs = self.mbs
        for i in range(mbs.systemData.NumberOfLoads()):
            if mbs.GetLoad(i)["loadType"] == "MassProportional":
                raise ModelError(
                    f"the model script {script} adds a mass-proportional load "
                    f"('{mbs.GetLoad(i)['name']}'); gravity is the scene's, and the adapter adds it"
                )
        held = self._held_bodies()
        gravity = [float(g) for g in scene.get("gravity", [0.0, 0.0, 0.0])]
        for i in range(mbs.systemData.NumberOfObjects()):
            if mbs.GetObject(i)["objectType"] in MASSIVE_OBJECTS:
                marker = mbs.AddMarker(exu.itemInterface.MarkerBodyMass(bodyNumber=i))
                mbs.AddLoad(exu.itemInterface.LoadMassProportional(markerNumber=marker, loadVector=gravity))
        self.gravity = np.array(gravity)
        specs = scene.get("bodies", [])
        self.names = [b["name"] for b in specs]
        self.bodies = []
        self.free = []
        for index, spec in enumerate(specs):
            obj, node = self._map_body(spec, index)
            self.bodies.append((obj, node))
            self.free.append(obj not in held)
            if obj not in held:
                self._set_initial_state(spec, node)
        # The DEM wrench: a force at the reference point and a torque, world axes.
        self.loads = []
        for obj, _ in self.bodies:
            marker = mbs.AddMarker(exu.itemInterface.MarkerBodyRigid(bodyNumber=obj, localPosition=[0.0, 0.0, 0.0]))
            force = mbs.AddLoad(exu.itemInterface.LoadForceVector(markerNumber=marker, loadVector=[0.0] * 3, bodyFixed=False))
            torque = mbs.AddLoad(exu.itemInterface.LoadTorqueVector(markerNumber=marker, loadVector=[0.0] * 3, bodyFixed=False))
            self.loads.append((force, torque))
        try:
            mbs.Assemble()
        except Exception as e:
            raise ModelError(f"Exudyn cannot assemble the model of {script}: {' '.join(str(e).split())}") from None
        constraints = len(mbs.systemData.GetAECoordinates())
        if integrator == RK4_LIE_GROUP and constraints:
            raise ModelError(
                f"the model script {script} has {constraints} algebraic equations (joints, or the "
                f"unit norm of Euler-parameter nodes), which Exudyn's explicit --integrator "
                f"{RK4_LIE_GROUP} does not enforce; use --integrator {GENERALIZED_ALPHA}"
            )
        # The quaternion last published per body, for a continuous sign.
        self.last_q = {}
        for spec, (obj, node), free in zip(specs, self.bodies, self.free):
            if not free:
                self._check_initial_pose(spec, node)
        self.mass = [self._mass_properties(obj) for obj, _ in self.bodies]
        # Named spring-dampers (a leg's strut): their force goes out as a value.
        self.springs = [
            (o["name"], i)
            for i, o in enumerate(mbs.GetObject(k) for k in range(mbs.systemData.NumberOfObjects()))
            if o["objectType"] == "ConnectorSpringDamper" and o["name"]
        ]
        self.interval = float(scene["coupling"]["interval"])
        self.settings = self._settings(self.interval)
        if integrator == RK4_LIE_GROUP:
            self.solver = exu.MainSolverExplicit()
            self.checkpoint_unsupported_reason = (
                "the Exudyn adapter does not save the state of Exudyn's explicit solver yet"
            )
        else:
            self.solver = exu.MainSolverImplicitSecondOrder()
        if not self.solver.InitializeSolver(mbs, self.settings):
            raise ModelError(f"Exudyn's solver cannot start on the model of {script}: {self.solver.GetErrorString()}")
        # The solver's own step, kept across restarts (see `_restart_at`).
        self.step_size = self.solver.it.maxStepSize
        # The wrench the solver's accelerations were last computed with.
        self.held = [([0.0] * 3, [0.0] * 3)] * len(self.bodies)
        self.work_external = 0.0
        if mb.get("integrator") is not None:
            log(
                f"note: Exudyn integrates with {integrator} (--integrator); the scene's "
                f"multibody.integrator '{mb.get('integrator')}' is our solver's setting"
            )

    def _run_script(self):
        try:
            namespace = runpy.run_path(self.path)
        except Exception as e:
            raise ModelError(f"the model script {self.path} failed: {e!r}") from None
        build = namespace.get("build")
        if not callable(build):
            raise ModelError(f"the model script {self.path} defines no function build(mbs)")
        takes_integrator = "integrator" in inspect.signature(build).parameters
        try:
            if takes_integrator:
                build(self.mbs, integrator=self.integrator)
            else:
                build(self.mbs)
        except Exception as e:
            raise ModelError(f"build(mbs) of the model script {self.path} failed: {e!r}") from None

    def _held_bodies(self):
        """Objects that a connector (joint, spring) uses through a marker on
        the body or on its node."""
        mbs = self.mbs
        objects = [mbs.GetObject(i) for i in range(mbs.systemData.NumberOfObjects())]
        of_node = {int(o["nodeNumber"]): i for i, o in enumerate(objects) if "nodeNumber" in o}
        owner = {}
        for i in range(mbs.systemData.NumberOfMarkers()):
            marker = mbs.GetMarker(i)
            if "bodyNumber" in marker:
                owner[i] = int(marker["bodyNumber"])
            elif int(marker.get("nodeNumber", -1)) in of_node:
                owner[i] = of_node[int(marker["nodeNumber"])]
        held = set()
        for o in objects:
            for m in o.get("markerNumbers", []):
                if int(m) in owner:
                    held.add(owner[int(m)])
        return held

    def _map_body(self, spec, index):
        """The Exudyn object and node of a scene body, after checking its
        mass properties."""
        name = spec["name"]
        mbs = self.mbs
        objects = [mbs.GetObject(i) for i in range(mbs.systemData.NumberOfObjects())]
        matches = [i for i, o in enumerate(objects) if o["name"] == name]
        if not matches:
            rigid = [o["name"] for o in objects if o["objectType"] == "RigidBody"]
            raise ModelError(
                f"the model script {self.path} has no object named '{name}' (scene body "
                f"bodies[{index}]); its rigid bodies: {', '.join(rigid) or 'none'}"
            )
        obj = matches[0]
        if objects[obj]["objectType"] != "RigidBody":
            raise ModelError(
                f"'{name}' in the model script {self.path} is an Exudyn {objects[obj]['objectType']}; "
                f"a scene body must be a RigidBody"
            )
        node = int(objects[obj]["nodeNumber"])
        node_type, how = NODE_TYPES[self.integrator]
        if mbs.GetNode(node)["nodeType"] != node_type:
            raise ModelError(
                f"body '{name}': its node is {mbs.GetNode(node)['nodeType']}; the Exudyn adapter's "
                f"--integrator {self.integrator} needs {how}"
            )

        def differ(what, scene_value, model_value, unit, scale):
            if np.max(np.abs(np.asarray(scene_value) - np.asarray(model_value))) > MASS_PROPERTY_TOLERANCE * scale:
                raise ModelError(
                    f"body '{name}': the scene's {what} is {np.asarray(scene_value).tolist()} {unit}, "
                    f"the model script {self.path} gives {np.asarray(model_value).tolist()} {unit} "
                    f"(they must agree within {MASS_PROPERTY_TOLERANCE:.1%}; the body's node is "
                    f"the scene body's reference point and axes)"
                )

        mass = float(spec["mass"])
        differ("mass", mass, objects[obj]["mass"], "kg", mass)
        com = np.array([float(v) for v in spec.get("com_offset", [0.0, 0.0, 0.0])])
        inertia = scene_inertia(spec)
        gyration = math.sqrt(np.trace(inertia) / mass)
        model_com = np.asarray(objects[obj]["centerOfMass"], dtype=float)
        differ("com_offset (Exudyn centerOfMass)", com, model_com, "m", gyration)
        # Exudyn's inertia is about the reference point: back to the centre of mass.
        about_ref = exudyn_inertia(objects[obj]["inertia"])
        about_com = about_ref - mass * (model_com @ model_com * np.eye(3) - np.outer(model_com, model_com))
        differ("inertia tensor about the centre of mass", inertia, about_com, "kg m^2", np.trace(inertia))
        return obj, node

    def _set_initial_state(self, spec, node):
        q = np.array([float(v) for v in spec.get("orientation", [1.0, 0.0, 0.0, 0.0])])
        q /= np.linalg.norm(q)
        omega = np.array([float(v) for v in spec.get("angular_velocity", [0.0, 0.0, 0.0])])
        # dq/dt = 1/2 (0, omega_world) * q
        q_t = 0.5 * quaternion_product(np.concatenate(([0.0], omega)), q)
        p = [float(v) for v in spec["position"]]
        v = [float(x) for x in spec.get("velocity", [0.0, 0.0, 0.0])]
        if self.integrator == RK4_LIE_GROUP:
            # Rotation vector; its velocity coordinates are the body-frame
            # angular velocity.
            r = rotation(q)
            rotation_vector = exu.rigidBodyUtilities.RotationMatrix2RotationVector(r)
            self.mbs.SetNodeParameter(node, "referenceCoordinates", p + list(rotation_vector))
            self.mbs.SetNodeParameter(node, "initialCoordinates", [0.0] * 6)
            self.mbs.SetNodeParameter(node, "initialVelocities", v + (r.T @ omega).tolist())
            return
        self.mbs.SetNodeParameter(node, "referenceCoordinates", p + q.tolist())
        self.mbs.SetNodeParameter(node, "initialCoordinates", [0.0] * 7)
        self.mbs.SetNodeParameter(node, "initialVelocities", v + q_t.tolist())

    def _check_initial_pose(self, spec, node):
        name = spec["name"]
        want_p = np.array([float(v) for v in spec["position"]])
        want_q = np.array([float(v) for v in spec.get("orientation", [1.0, 0.0, 0.0, 0.0])])
        want_q /= np.linalg.norm(want_q)
        want_v = np.array([float(v) for v in spec.get("velocity", [0.0, 0.0, 0.0])])
        want_w = np.array([float(v) for v in spec.get("angular_velocity", [0.0, 0.0, 0.0])])
        got_p, got_q, got_v, got_w = self._node_state(node)
        if (
            np.linalg.norm(got_p - want_p) > POSE_TOLERANCE_M
            or abs(float(np.dot(got_q, want_q))) < 1.0 - ORIENTATION_TOLERANCE
        ):
            raise ModelError(
                f"body '{name}' is held by a connector, so the model script {self.path} sets its "
                f"initial pose: position {got_p.tolist()}, orientation {got_q.tolist()}; the "
                f"scene says {want_p.tolist()}, {want_q.tolist()} (make them agree)"
            )
        if np.linalg.norm(got_v - want_v) > VELOCITY_TOLERANCE or np.linalg.norm(got_w - want_w) > VELOCITY_TOLERANCE:
            raise ModelError(
                f"body '{name}' is held by a connector, so the model script {self.path} sets its "
                f"initial velocity: {got_v.tolist()} m/s, angular velocity {got_w.tolist()} rad/s; "
                f"the scene says {want_v.tolist()}, {want_w.tolist()} (make them agree)"
            )

    def _mass_properties(self, obj):
        o = self.mbs.GetObject(obj)
        return float(o["mass"]), np.asarray(o["centerOfMass"], dtype=float), exudyn_inertia(o["inertia"])

    def _settings(self, interval):
        s = exu.SimulationSettings()
        ti = s.timeIntegration
        ti.startTime = 0.0
        ti.endTime = interval
        ti.numberOfSteps = self.substeps
        ti.verboseMode = 0
        if self.integrator == RK4_LIE_GROUP:
            ti.solverType = exu.DynamicSolverType.RK44
            ti.explicit.useLieGroupIntegration = True
        s.solution.file.write = False
        s.solution.sensors.active = False
        s.show.computationTime = False
        return s

    def description(self):
        if self.integrator == RK4_LIE_GROUP:
            method = "rk4-lie-group"
        else:
            method = f"generalized-alpha rho_inf {self.settings.timeIntegration.generalizedAlpha.spectralRadius}"
        return (
            f"cosim-exudyn {ADAPTER_VERSION} (Exudyn {exu.__version__}, {method}, "
            f"{self.substeps} substeps, {self.path}, {len(self.bodies)} bodies, "
            f"iceoryx2 {ICEORYX2_VERSION})"
        )

    def _node_state(self, node):
        """Reference point [m], unit quaternion (w, x, y, z), its velocity
        [m/s] and the angular velocity [rad/s], world axes."""
        out = exu.OutputVariableType
        mbs = self.mbs
        coordinates = mbs.GetNodeOutput(node, out.Coordinates) + mbs.GetNodeParameter(node, "referenceCoordinates")
        if self.integrator == RK4_LIE_GROUP:
            r = np.asarray(mbs.GetNodeOutput(node, out.RotationMatrix), dtype=float).reshape(3, 3)
            q = np.asarray(exu.rigidBodyUtilities.RotationMatrix2EulerParameters(r), dtype=float)
            q /= np.linalg.norm(q)
            last = self.last_q.get(node)
            if last is not None and float(np.dot(q, last)) < 0.0:
                q = -q
            self.last_q[node] = q
        else:
            q = coordinates[3:7] / np.linalg.norm(coordinates[3:7])
        return (
            coordinates[:3].copy(),
            q,
            np.asarray(mbs.GetNodeOutput(node, out.Velocity), dtype=float),
            np.asarray(mbs.GetNodeOutput(node, out.AngularVelocity), dtype=float),
        )

    def _restart_at(self, t, dt):
        """Starts the integrator afresh from the current state at time `t`
        [s], with accelerations computed under the loads set now.

        Generalized-alpha carries the accelerations of the last step's end
        into the next step, and those were computed under the previous
        interval's wrench: continuing with them would ramp a changed wrench
        in over the first step (half a step's impulse lost) instead of
        holding it from the interval's start. Exudyn computes consistent
        initial accelerations (with the constraint forces) when it sets up
        initial conditions, so the current state becomes the initial one."""
        data = self.mbs.systemData
        configuration = exu.ConfigurationType
        data.SetSystemState(data.GetSystemState(configuration.Current), configuration.Initial)
        ti = self.settings.timeIntegration
        ti.startTime = t
        ti.endTime = t + dt
        self.solver.InitializeSolverInitialConditions(self.mbs, self.settings)
        self.solver.it.maxStepSize = self.step_size

    def advance(self, t, dt, wrenches):
        mbs = self.mbs
        if wrenches is None:
            values = [([0.0] * 3, [0.0] * 3)] * len(self.bodies)
        else:
            values = [(list(w.force[:]), list(w.torque[:])) for w in wrenches]
        for (force, torque), (f, m) in zip(self.loads, values):
            mbs.SetLoadParameter(force, "loadVector", f)
            mbs.SetLoadParameter(torque, "loadVector", m)
        if values != self.held and self.integrator == GENERALIZED_ALPHA:
            self._restart_at(t, dt)
        self.held = values
        before = [self._node_state(node) for _, node in self.bodies]
        it = self.solver.it
        it.currentTime = t
        it.endTime = t + dt
        if not self.solver.SolveSteps(mbs, self.settings):
            raise RuntimeError(f"Exudyn's solver failed at t = {t} s: {self.solver.GetErrorString()}")
        for (_, node), (f, m), (p0, _, _, w0) in zip(self.bodies, values, before):
            p1, _, _, w1 = self._node_state(node)
            self.work_external += float(np.dot(f, p1 - p0)) + 0.5 * dt * float(np.dot(m, w0 + w1))

    def poses(self):
        out = []
        for i, (_, node) in enumerate(self.bodies):
            p, q, v, w = self._node_state(node)
            out.append(BodyPose(i, 0, tuple(p), tuple(q), tuple(v), tuple(w)))
        return out

    def _energies(self):
        """Kinetic and gravitational potential energy of the scene's bodies [J]."""
        kinetic = potential = 0.0
        for (_, node), (mass, com, about_ref) in zip(self.bodies, self.mass):
            p, q, v, w = self._node_state(node)
            r = rotation(q)
            arm = r @ com
            v_com = v + np.cross(w, arm)
            about_com = about_ref - mass * (com @ com * np.eye(3) - np.outer(com, com))
            inertia_world = r @ about_com @ r.T
            kinetic += 0.5 * mass * float(v_com @ v_com) + 0.5 * float(w @ inertia_world @ w)
            potential -= mass * float(self.gravity @ (p + arm))
        return kinetic, potential

    def _spring_tension(self, obj):
        """A spring-damper's force along the line from its first marker to
        its second [N], positive in tension."""
        out = exu.OutputVariableType
        m0, m1 = (int(m) for m in self.mbs.GetObject(obj)["markerNumbers"])
        line = self.mbs.GetMarkerOutput(m1, out.Position) - self.mbs.GetMarkerOutput(m0, out.Position)
        force = self.mbs.GetObjectOutput(obj, out.Force)
        return float(np.dot(force, line) / np.linalg.norm(line))

    def diagnostics(self):
        kinetic, potential = self._energies()
        return {
            "kinetic_energy": kinetic,
            "dissipated_energy": 0.0,
            "contacts": 0,
            "max_overlap_ratio": 0.0,
            "constraint_violation": 0.0,
            "step_wall_s": 0.0,
            "values": [
                ("potential_energy", potential),
                ("work_external", self.work_external),
                ("exudyn_newton_iterations", float(self.solver.it.newtonStepsCount)),
            ]
            + [(f"connector:{name}:force", self._spring_tension(i)) for name, i in self.springs],
        }

    checkpoint_unsupported_reason = (
        "Exudyn's generalized-alpha solver keeps algorithmic accelerations that its Python "
        "interface cannot set, so a restored run would not repeat the steps bitwise"
    )


def add_arguments(parser):
    parser.add_argument(
        "--model",
        help="the model script defining build(mbs), required (relative paths: from the working directory of cosim)",
    )
    parser.add_argument(
        "--integrator",
        choices=sorted(NODE_TYPES),
        default=GENERALIZED_ALPHA,
        help=f"Exudyn's time integration (default {GENERALIZED_ALPHA}; {RK4_LIE_GROUP} needs "
        f"rotation-vector nodes and a model without joints)",
    )


def main(argv):
    set_log_tag("multibody-exudyn")
    return run_multibody(
        argv,
        "Exudyn as the multibody process of the cosim protocol, version 3.",
        lambda scene, args: ExudynSystem(scene, args.model, args.integrator),
        add_arguments=add_arguments,
        prepare=prepare,
    )


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
