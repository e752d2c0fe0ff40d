//! Kinematics of body-fixed points and directions at the current state.
//!
//! For a point fixed in body `b` at offset `s` from the COM (body frame \[m\]):
//!
//! ```text
//! arm = R s,   P = x + arm,   v_P = v + ω × arm
//! ```
//!
//! and for a unit vector `e` fixed in the body, `e_w = R e`, `ė_w = ω × e_w`.
//! Points and directions on the ground are given in world coordinates and do
//! not move.

use crate::body::{RigidBody, State};
use nalgebra::{Matrix3, Vector3};

/// Per-body kinematic cache: rotation matrices `R` (body → world), inverse
/// masses `1/m` [1/kg] and world inverse inertias `J_w⁻¹` [1/(kg·m²)].
#[derive(Debug, Clone, Default)]
pub(crate) struct Kin {
    pub rot: Vec<Matrix3<f64>>,
    pub inv_mass: Vec<f64>,
    pub jinv_w: Vec<Matrix3<f64>>,
}

impl Kin {
    /// Identity rotations for `n` bodies (filled by [`update_kin`]).
    pub fn with_len(n: usize) -> Self {
        Kin {
            rot: vec![Matrix3::identity(); n],
            inv_mass: vec![0.0; n],
            jinv_w: vec![Matrix3::identity(); n],
        }
    }
}

/// Updates rotation matrices, inverse masses and world inverse inertias.
pub(crate) fn update_kin(kin: &mut Kin, bodies: &[RigidBody], st: &State) {
    for (b, body) in bodies.iter().enumerate() {
        let r = st.p[b].to_rotation_matrix().into_inner();
        kin.rot[b] = r;
        kin.inv_mass[b] = 1.0 / body.mass;
        kin.jinv_w[b] = body.inertia_inv_world(&r);
    }
}

/// A point fixed in a body (`s` from the COM, body frame) or the ground (world).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Attach {
    pub body: Option<usize>,
    pub s: Vector3<f64>,
}

/// A unit vector fixed in a body (body frame) or the ground (world).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dir {
    pub body: Option<usize>,
    pub e: Vector3<f64>,
}

/// World position, arm `R s` \[m\], body angular velocity [rad/s] and velocity
/// [m/s] of an [`Attach`] point.
pub(crate) struct PointKin {
    pub p: Vector3<f64>,
    pub arm: Vector3<f64>,
    pub w: Vector3<f64>,
    pub vel: Vector3<f64>,
}

/// Kinematics of the point `a` at the state `st`.
pub(crate) fn point(st: &State, kin: &Kin, a: &Attach) -> PointKin {
    match a.body {
        Some(b) => {
            let arm = kin.rot[b] * a.s;
            let w = st.w[b];
            PointKin {
                p: st.x[b] + arm,
                arm,
                w,
                vel: st.v[b] + w.cross(&arm),
            }
        }
        None => PointKin {
            p: a.s,
            arm: Vector3::zeros(),
            w: Vector3::zeros(),
            vel: Vector3::zeros(),
        },
    }
}

/// World direction of `d` and the angular velocity of its body [rad/s].
pub(crate) fn dir(st: &State, kin: &Kin, d: &Dir) -> (Vector3<f64>, Vector3<f64>) {
    match d.body {
        Some(b) => (kin.rot[b] * d.e, st.w[b]),
        None => (d.e, Vector3::zeros()),
    }
}
