"""The steel sphere of configs/sphere_drop_small_exudyn.toml as an Exudyn rigid body.

The Exudyn adapter (solvers/exudyn/exudyn_solver.py) calls `build(mbs)` on an
empty system. The body's name is the scene body's; its node (Euler
parameters) is the reference point and axes. The adapter checks the mass
properties against the scene, sets the initial state of this free body from
the scene, and adds gravity and the DEM wrench; the DEM server owns the
contact with the soil.
"""

import exudyn as exu
from exudyn.utilities import InertiaSphere


def build(mbs):
    mbs.CreateRigidBody(
        name="sphere",
        inertia=InertiaSphere(mass=0.5105, radius=0.025),
        nodeType=exu.NodeType.RotationEulerParameters,
    )
