"""The four bodies of `cosim conformance multibody` (crates/orchestrator/src/conformance.rs)
as free Exudyn rigid bodies: names, masses and inertias as the kit's scene gives them. The
kit's scene sets the initial state and gravity (zero). The node type follows the adapter's
`--integrator`: Euler parameters for generalized-alpha, rotation vectors (Lie group) for
rk4-lie-group."""

import exudyn as exu
import numpy as np
from exudyn.utilities import RigidBodyInertia

BODIES = {
    "free": (2.0, [0.1, 0.1, 0.1]),
    "pushed": (3.0, [0.2, 0.2, 0.2]),
    "spun": (1.0, [0.02, 0.02, 0.02]),
    "tumbler": (4.0, [1.0, 2.0, 2.5]),
}
NODE_TYPES = {
    "generalized-alpha": exu.NodeType.RotationEulerParameters,
    "rk4-lie-group": exu.NodeType.RotationRotationVector,
}


def build(mbs, integrator="generalized-alpha"):
    for name, (mass, inertia) in BODIES.items():
        mbs.CreateRigidBody(
            name=name,
            inertia=RigidBodyInertia(mass=mass, inertiaTensor=np.diag(inertia)),
            nodeType=NODE_TYPES[integrator],
        )
