//! Force elements, gravity and external wrenches (the generalised force `Q`).
//!
//! * Translational spring–damper–actuator between points `P_i`, `P_j`:
//!   `l = |P_j − P_i|`, `n = (P_j − P_i)/l`, `l̇ = n·(v_Pj − v_Pi)` and
//!   `f = −K (l − l0) − C l̇ + F_a(t)` \[N\] (positive pushes the points apart);
//!   body j receives `f n` at `P_j`, body i `−f n` at `P_i`.
//!   Potential `½ K (l − l0)²`, dissipation `C l̇²`, actuator power `F_a l̇`.
//! * Rotational spring–damper about an axis `e` fixed in body i:
//!   `θ = e·log(R_iᵀ R_j R_rel0ᵀ)`, `τ = −K (θ − θ0) − C (ω_j − ω_i)·e` [N·m],
//!   `+τ e` on j and `−τ e` on i.
//! * 6-DOF bushing at a marker of body i (axes `A`): translational deflection
//!   `δ = Aᵀ R_iᵀ (P_j − P_i)`, rotation `φ = Aᵀ log(R_iᵀ R_j R_rel0ᵀ)`, diagonal
//!   stiffness/damping: `f = −K δ − C δ̇`, `τ = −K_r φ − C_r φ̇`, applied at `P_j`.
//! * Gravity `m g` at every COM (system-wide, potential `−m g·x`).
//! * External wrench (Adams GFORCE equivalent): force `F` \[N\] and torque `T`
//!   [N·m] about the reference point, world frame, held constant over an
//!   [`System::advance`](crate::System::advance) call; about the COM the torque
//!   is `T − (R c) × F`, its power `F·v_ref + T·ω`.
//! * Joint limits ([`JointLimit`](crate::JointLimit)): one-sided penalty
//!   springs on a joint coordinate, see `force/joint_limit.rs`.

mod element;
pub(crate) mod joint_limit;

pub(crate) use element::{eval_elements, Element};

use crate::body::{BodyId, State};
use crate::time_function::TimeFunction;
use nalgebra::{UnitQuaternion, Vector3};

/// A force element between two bodies (either may be the ground, `None`).
/// Points are given in world coordinates at assembly and attached to the
/// bodies using their initial poses.
#[derive(Debug, Clone)]
pub enum ForceElement {
    /// Translational spring–damper–actuator (a strut).
    TranslationalSpringDamper {
        /// Name used in reports.
        name: String,
        /// Body i, `None` = ground.
        body_i: Option<BodyId>,
        /// Attachment point on body i, world at assembly \[m\].
        point_i: Vector3<f64>,
        /// Body j, `None` = ground.
        body_j: Option<BodyId>,
        /// Attachment point on body j, world at assembly \[m\].
        point_j: Vector3<f64>,
        /// Stiffness K [N/m].
        stiffness: f64,
        /// Damping C [N·s/m].
        damping: f64,
        /// Free length l0 \[m\].
        free_length: f64,
        /// Actuator force F_a(t) \[N\], positive pushes apart.
        actuator: TimeFunction,
    },
    /// Rotational (torsional) spring–damper about an axis.
    RotationalSpringDamper {
        /// Name used in reports.
        name: String,
        /// Body i, `None` = ground.
        body_i: Option<BodyId>,
        /// Body j, `None` = ground.
        body_j: Option<BodyId>,
        /// Axis, world at assembly (fixed in body i afterwards).
        axis: Vector3<f64>,
        /// Stiffness K [N·m/rad].
        stiffness: f64,
        /// Damping C [N·m·s/rad].
        damping: f64,
        /// Free angle θ0 relative to the assembly configuration \[rad\].
        free_angle: f64,
    },
    /// Six-component linear bushing.
    Bushing {
        /// Name used in reports.
        name: String,
        /// Body i, `None` = ground.
        body_i: Option<BodyId>,
        /// Body j, `None` = ground.
        body_j: Option<BodyId>,
        /// Bushing location, world at assembly \[m\].
        point: Vector3<f64>,
        /// Bushing axes, world at assembly.
        orientation: UnitQuaternion<f64>,
        /// Translational stiffness along the bushing axes [N/m].
        stiffness: Vector3<f64>,
        /// Translational damping [N·s/m].
        damping: Vector3<f64>,
        /// Rotational stiffness about the bushing axes [N·m/rad].
        rot_stiffness: Vector3<f64>,
        /// Rotational damping [N·m·s/rad].
        rot_damping: Vector3<f64>,
    },
}

/// Force of a translational spring–damper, reported after every step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpringForce {
    /// Element name.
    pub name: String,
    /// Axial force f \[N\], positive pushes the attachment points apart.
    pub force: f64,
    /// Current length l \[m\].
    pub length: f64,
    /// Length rate l̇ [m/s].
    pub rate: f64,
}

/// Accumulators filled by [`eval_elements`] and [`joint_limit::eval_limits`].
#[derive(Debug, Clone, Default)]
pub(crate) struct ForceWork {
    /// Force at the COM \[N\].
    pub f: Vec<Vector3<f64>>,
    /// Torque about the COM [N·m].
    pub tau: Vec<Vector3<f64>>,
    /// Elastic potential of all elements \[J\].
    pub spring_energy: f64,
    /// Dissipated power \[W\].
    pub dissipation: f64,
    /// Actuator power \[W\].
    pub actuator_power: f64,
    /// Spring reports.
    pub springs: Vec<SpringForce>,
}

/// Adds force `f` applied at world point `p` plus a pure torque `tau`.
pub(crate) fn apply(
    fw: &mut ForceWork,
    st: &State,
    body: Option<usize>,
    p: &Vector3<f64>,
    f: &Vector3<f64>,
    tau: &Vector3<f64>,
) {
    if let Some(b) = body {
        fw.f[b] += f;
        fw.tau[b] += (p - st.x[b]).cross(f) + tau;
    }
}
