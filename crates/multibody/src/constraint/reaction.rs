//! Reaction wrenches from the Lagrange multipliers: the rows `r` of a joint
//! or driver act on body `b` with `F = Σ_r G_t,r λ_r` [N] and, about the COM,
//! `τ_c = Σ_r G_r,r λ_r`; about the marker origin at arm `a = R s` the torque
//! is `τ = τ_c − a × F` [N·m]. Driver reactions are reported about the
//! driven body's reference point, `τ_ref = τ_c + (R c) × F`.

use super::ConstraintWork;
use crate::body::{BodyId, RigidBody};
use crate::dynamics::DriverRows;
use crate::joint::{Joint, ResolvedMarker};
use crate::kinematics::Kin;
use nalgebra::Vector3;

/// Reaction wrench that a joint (or driver) applies on one of its bodies,
/// world frame, from the current Lagrange multipliers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointReaction {
    /// Body the wrench acts on (body j, or body i when j is the ground).
    pub body: Option<BodyId>,
    /// Reaction force \[N\].
    pub force: Vector3<f64>,
    /// Reaction torque about the marker origin on that body [N·m].
    pub torque: Vector3<f64>,
}

impl JointReaction {
    /// No wrench on no body.
    pub(crate) fn none() -> Self {
        JointReaction {
            body: None,
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
        }
    }
}

/// The reactions reported after a step, in `add_joint` and `add_driver` order.
#[derive(Debug, Clone)]
pub(crate) struct Reactions {
    pub joints: Vec<JointReaction>,
    pub drivers: Vec<JointReaction>,
}

impl Reactions {
    /// Zero reactions for `joints` joints and `drivers` drivers.
    pub fn new(joints: usize, drivers: usize) -> Self {
        Reactions {
            joints: vec![JointReaction::none(); joints],
            drivers: vec![JointReaction::none(); drivers],
        }
    }
}

/// The wrench of rows `r0..r0 + nr` on their second body (or on the first
/// when the second is the ground), torque about that body's marker if given.
fn reaction_of(
    cw: &ConstraintWork,
    kin: &Kin,
    r0: usize,
    nr: usize,
    marker_j: Option<&ResolvedMarker>,
    marker_i: Option<&ResolvedMarker>,
) -> JointReaction {
    let slot = if cw
        .rows
        .get(r0)
        .map(|r| r.body[1].is_some())
        .unwrap_or(false)
    {
        1
    } else {
        0
    };
    let body = cw.rows.get(r0).and_then(|r| r.body[slot]);
    let mut f = Vector3::zeros();
    let mut tau = Vector3::zeros();
    for r in r0..r0 + nr {
        let row = &cw.rows[r];
        let lam = cw.lambda[r];
        f += row.jt[slot] * lam;
        tau += row.jr[slot] * lam;
    }
    let s = if slot == 1 {
        marker_j.map(|m| m.s)
    } else {
        marker_i.map(|m| m.s)
    };
    if let (Some(b), Some(s)) = (body, s) {
        let arm = kin.rot[b] * s;
        tau -= arm.cross(&f);
    }
    JointReaction {
        body: body.map(BodyId),
        force: f,
        torque: tau,
    }
}

/// Recomputes all joint and driver reactions from the current multipliers.
pub(crate) fn update_reactions(
    out: &mut Reactions,
    cw: &ConstraintWork,
    kin: &Kin,
    bodies: &[RigidBody],
    joints: &[Joint],
    drivers: &[DriverRows],
) {
    for (k, j) in joints.iter().enumerate() {
        out.joints[k] = reaction_of(cw, kin, j.row0, j.rows, Some(&j.mj), Some(&j.mi));
    }
    for (k, (_, r0, nr)) in drivers.iter().enumerate() {
        let mut r = reaction_of(cw, kin, *r0, *nr, None, None);
        if let Some(b) = r.body {
            let arm = kin.rot[b.0] * bodies[b.0].com_offset;
            r.torque += arm.cross(&r.force);
        }
        out.drivers[k] = r;
    }
}
