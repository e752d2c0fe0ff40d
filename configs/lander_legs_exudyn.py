"""The lander of configs/lander_legs.toml as an Exudyn model (configs/lander_legs_exudyn.toml).

The body: a 12 kg rigid body. Each leg: a 0.5 kg rigid body whose node sits at the footpad centre
(the scene body's reference point), held to the body by a prismatic joint
along z and carried by a spring-damper strut (2e4 N/m, 300 N s/m) from the
body's plane 0.3 m above the footpad to the footpad centre, relaxed at t = 0
(its free length is the length at t = 0). The joints and struts hold every
body, so all start where and as this script puts them, at the scene's
positions and its descent of 1 m/s; the adapter checks both. No stroke limits: the strokes stay below 1 cm of the 10 cm allowed.
"""

import exudyn as exu
import numpy as np
from exudyn.itemInterface import MarkerBodyRigid, ObjectConnectorSpringDamper
from exudyn.utilities import RigidBodyInertia

BODY_Z = 0.62  # m
LEG_DROP = 0.30  # m: footpad centre below the body's reference point
DESCENT = [0.0, 0.0, -1.0]  # m/s
STRUT_STIFFNESS = 2e4  # N/m
STRUT_DAMPING = 300.0  # N s/m
LEGS = {"ne": (0.3, 0.3), "nw": (-0.3, 0.3), "sw": (-0.3, -0.3), "se": (0.3, -0.3)}


def build(mbs):
    ep = exu.NodeType.RotationEulerParameters
    body = mbs.CreateRigidBody(
        name="lander",
        inertia=RigidBodyInertia(mass=12.0, inertiaTensor=np.diag([0.6, 0.6, 1.0])),
        referencePosition=[0.0, 0.0, BODY_Z],
        initialVelocity=DESCENT,
        nodeType=ep,
    )
    for leg, (x, y) in LEGS.items():
        foot = [x, y, BODY_Z - LEG_DROP]
        pad = mbs.CreateRigidBody(
            name=f"leg_{leg}",
            inertia=RigidBodyInertia(mass=0.5, inertiaTensor=np.diag([2e-3, 2e-3, 1e-3])),
            referencePosition=foot,
            initialVelocity=DESCENT,
            nodeType=ep,
        )
        mbs.CreatePrismaticJoint(name=f"slide_{leg}", itemNumbers=[body, pad], position=foot, axis=[0.0, 0.0, 1.0])
        top = mbs.AddMarker(MarkerBodyRigid(bodyNumber=body, localPosition=[x, y, 0.0]))
        bottom = mbs.AddMarker(MarkerBodyRigid(bodyNumber=pad, localPosition=[0.0, 0.0, 0.0]))
        mbs.AddObject(ObjectConnectorSpringDamper(
            name=f"strut_{leg}",
            markerNumbers=[top, bottom],
            referenceLength=LEG_DROP,
            stiffness=STRUT_STIFFNESS,
            damping=STRUT_DAMPING,
        ))
