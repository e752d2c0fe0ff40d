"""The steel sphere of configs/sphere_drop_small_exudyn.toml as an Exudyn rigid body.

The Exudyn adapter (solvers/exudyn/exudyn_solver.py) calls `build(mbs)` on an
empty system. The body's name is the scene body's; its node (Euler
parameters for the adapter's generalized-alpha, a rotation vector for its
rk4-lie-group) is the reference point and axes. The adapter checks the mass
properties against the scene, sets the initial state of this free body from
the scene, and adds gravity and the DEM wrench; the DEM server owns the
contact with the soil.
"""

import exudyn as exu
from exudyn.utilities import InertiaSphere


NODE_TYPES = {
    "generalized-alpha": exu.NodeType.RotationEulerParameters,
    "rk4-lie-group": exu.NodeType.RotationRotationVector,
}


def build(mbs, integrator="generalized-alpha"):
    mbs.CreateRigidBody(
        name="sphere",
        inertia=InertiaSphere(mass=0.5105, radius=0.025),
        nodeType=NODE_TYPES[integrator],
    )
