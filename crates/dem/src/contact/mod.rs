//! Contact force laws and the generic pair kernel.
//!
//! A contact between body *i* and body *j* is described by a [`ContactGeometry`]
//! (unit normal **n** from *i* to *j*, overlap δ, relative velocity at the
//! contact point) and carries a [`ContactHistory`] (tangential spring ξ,
//! rolling spring torque, JKR bond flag). [`resolve`] turns both into the
//! force and torques on *i*; *j* receives the reaction.
//!
//! The kernel is generic over a [`Features`] set (normal law × rolling law ×
//! energy tracking): every combination is a separate monomorphised function,
//! so a scene without cohesion or rolling resistance never evaluates those
//! branches.
//!
//! Sign conventions: δ = rᵢ + rⱼ − |xⱼ − xᵢ| \[m\], positive when touching;
//! vₙ = **v**ᵣₑₗ·**n** [m/s], positive when approaching; the normal force
//! magnitude Fₙ \[N\] is positive when repulsive and acts on *i* as −Fₙ**n**.
//!
//! **Tension at the end of a damped contact is allowed**: the contact lasts
//! while δ > 0 (Hertz, linear), and during restitution the damping force may
//! make the total normal force attractive. With this choice the damping
//! ratio β = ln e / √(ln²e + π²) reproduces the input restitution e exactly at
//! every impact speed (tested in `tests/chung_ooi.rs`). Clipping Fₙ at zero
//! would raise the effective e (≈0.68 for an input of 0.66).

mod coeffs;
pub mod hertz_mindlin;
pub mod jkr;
#[cfg(target_arch = "x86_64")]
pub(crate) mod lanes;
pub mod linear;
mod real;
pub mod rolling;
pub mod tangential;

use nalgebra::Vector3;
use std::marker::PhantomData;

pub use coeffs::PairCoeffs;
pub use hertz_mindlin::HertzMindlin;
pub use jkr::HertzMindlinJkr;
pub use linear::LinearSpringDashpot;
pub use real::{Real, Select, Vector};
pub use rolling::{ConstantDirectionalTorque, Epsd, NoRolling};
pub use tangential::project_keep_length;

type V3 = Vector3<f64>;

/// The 2√(5/6) prefactor of the Hertz–Mindlin damping force.
pub const HM_DAMPING_PREFACTOR: f64 = 1.825_741_858_350_553_8;

/// History of one contact, carried from step to step (and across neighbour
/// list rebuilds and particle reordering, keyed by particle ids).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactHistory {
    /// Tangential spring displacement ξ of *i* relative to *j* \[m\].
    pub xi: V3,
    /// Elastic rolling spring torque on *i* [N·m] (EPSD only).
    pub roll: V3,
    /// Contact is established (JKR: persists into tension until the
    /// separation gap is exceeded).
    pub bonded: bool,
}

/// Kinematics of one contact (in `f64`), or of one per lane (in the lane
/// type, see [`Real`]).
#[derive(Clone, Copy, Debug)]
pub struct ContactGeometry<T: Real = f64> {
    /// Unit normal from *i* towards *j*.
    pub n: T::Vec,
    /// Overlap δ \[m\] (negative: gap).
    pub delta: T,
    /// Effective radius R* \[m\].
    pub r_eff: T,
    /// Effective mass m* \[kg\].
    pub m_eff: T,
    /// Velocity of *i* relative to *j* at the contact point [m/s].
    pub v_rel: T::Vec,
    /// ωᵢ − ωⱼ [rad/s].
    pub w_rel: T::Vec,
    /// Equivalent rolling inertia Iᵣ [kg·m²] (EPSD damping and the CDT
    /// cap only).
    pub rolling_inertia: T,
}

/// Result of one contact evaluation.
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactOutput {
    /// Total force on *i* \[N\].
    pub force: V3,
    /// Tangential part of the force on *i* \[N\] (its lever gives the torques).
    pub tangential: V3,
    /// Rolling resistance torque on *i* [N·m] (−this on *j*).
    pub rolling_torque: V3,
    /// Normal force magnitude Fₙ \[N\], positive repulsive.
    pub normal_force: f64,
    /// Energy dissipated by normal and tangential damping this step \[J\].
    pub dissipated_damping: f64,
    /// Energy dissipated by Coulomb sliding this step \[J\].
    pub dissipated_friction: f64,
    /// Energy dissipated by rolling resistance this step \[J\].
    pub dissipated_rolling: f64,
    /// Energy released by JKR bond formation/breakage this step \[J\].
    pub dissipated_adhesion: f64,
    /// The contact is active.
    pub active: bool,
}

/// Normal response of a normal law at one state (of one contact in `f64`,
/// of one per lane in the lane type, see [`Real`]).
#[derive(Clone, Copy, Debug)]
pub struct NormalResponse<T = f64> {
    /// Elastic (conservative) normal force \[N\], positive repulsive.
    pub elastic: T,
    /// Viscous normal force \[N\], positive repulsive.
    pub damping: T,
    /// Tangential stiffness kₜ [N/m].
    pub kt: T,
    /// Tangential damping coefficient cₜ [N·s/m] (≥ 0).
    pub ct: T,
    /// Normal stiffness used by EPSD rolling kₙ [N/m].
    pub kn: T,
}

/// A normal contact law (with the tangential stiffness it implies).
pub trait NormalLaw: Copy + Send + Sync + 'static {
    /// Whether the law can hold a contact in tension beyond touching.
    const COHESIVE: bool;
    /// Largest gap \[m\] at which an established contact still acts
    /// (0 for non-cohesive laws). Neighbour lists must reach this far.
    fn separation_gap(c: &PairCoeffs, r_eff: f64) -> f64;
    /// Whether a contact acts at overlap `delta`, given whether it was
    /// established before.
    fn in_contact(c: &PairCoeffs, r_eff: f64, delta: f64, bonded: bool) -> bool;
    /// Normal force and tangential coefficients at overlap `delta`, normal
    /// approach rate `vn` [m/s].
    fn respond(c: &PairCoeffs, r_eff: f64, m_eff: f64, delta: f64, vn: f64) -> NormalResponse;
    /// Elastic energy stored in the normal spring \[J\].
    fn stored_energy(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64;
    /// Tangential stiffness kₜ [N/m] at overlap `delta` (0 when apart).
    fn tangential_stiffness(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64;
    /// Normal tangent stiffness dFₙ,e/dδ [N/m] of the elastic normal force at
    /// overlap `delta` (0 when apart), as the interface Jacobian needs.
    fn normal_stiffness(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64;
}

/// A rolling resistance law.
pub trait RollingLaw: Copy + Send + Sync + 'static {
    /// Whether the law keeps a rolling spring in [`ContactHistory::roll`].
    const HAS_STATE: bool;
    /// Whether any torque is produced at all.
    const ENABLED: bool;
    /// Rolling torque on *i* [N·m] and energy it dissipated this step \[J\].
    fn torque(
        c: &PairCoeffs,
        g: &ContactGeometry,
        normal_force: f64,
        kn: f64,
        roll: &mut V3,
        dt: f64,
    ) -> (V3, f64);
    /// Elastic energy stored in the rolling spring \[J\].
    fn stored_energy(c: &PairCoeffs, kn: f64, r_eff: f64, roll: &V3) -> f64;
}

/// The feature set a scene enables; selects one monomorphised kernel.
pub trait Features: Send + Sync + 'static {
    /// Normal law.
    type Normal: NormalLaw;
    /// Rolling resistance law.
    type Rolling: RollingLaw;
    /// Whether to compute per-contact dissipation for energy accounting.
    const ENERGY: bool;
}

/// A concrete feature set `Model<Normal, Rolling, ENERGY>`.
pub struct Model<N, R, const E: bool>(PhantomData<(N, R)>);

impl<N: NormalLaw, R: RollingLaw, const E: bool> Features for Model<N, R, E> {
    type Normal = N;
    type Rolling = R;
    const ENERGY: bool = E;
}

/// Evaluates one contact with feature set `F`, updating its history:
/// the normal law, the tangential spring with history and Coulomb cap
/// ([`tangential::pair_force`], where the tangential law is stated), and
/// the rolling law.
#[inline(always)]
pub fn resolve<F: Features>(
    c: &PairCoeffs,
    g: &ContactGeometry,
    h: &mut ContactHistory,
    dt: f64,
) -> ContactOutput {
    if !F::Normal::in_contact(c, g.r_eff, g.delta, h.bonded) {
        let mut out = ContactOutput::default();
        if F::Normal::COHESIVE && F::ENERGY && h.bonded {
            let u = F::Normal::stored_energy(c, g.r_eff, g.delta);
            out.dissipated_adhesion = u;
        }
        *h = ContactHistory::default();
        return out;
    }
    let mut out = ContactOutput {
        active: true,
        ..Default::default()
    };
    if F::Normal::COHESIVE && F::ENERGY && !h.bonded {
        out.dissipated_adhesion = -F::Normal::stored_energy(c, g.r_eff, g.delta);
    }
    h.bonded = true;
    let p = tangential::pair_force(
        g,
        h.xi,
        #[inline(always)]
        |delta, vn| F::Normal::respond(c, g.r_eff, g.m_eff, delta, vn),
        #[inline(always)]
        |delta| F::Normal::tangential_stiffness(c, g.r_eff, delta),
        c.mu,
        dt,
        F::ENERGY,
    );
    h.xi = p.xi;
    out.normal_force = p.normal_force;
    out.tangential = p.tangential;
    out.force = p.force;
    out.dissipated_damping = p.dissipated_damping;
    out.dissipated_friction = p.dissipated_friction;

    if F::Rolling::ENABLED {
        let (m, d) = F::Rolling::torque(c, g, p.normal_force, p.normal.kn, &mut h.roll, dt);
        out.rolling_torque = m;
        out.dissipated_rolling = d;
    }
    out
}

/// Stored elastic energy of one contact in its current state \[J\]:
/// normal spring + ½kₜ|ξ|² + rolling spring. Reads only.
pub fn stored_energy<F: Features>(c: &PairCoeffs, g: &ContactGeometry, h: &ContactHistory) -> f64 {
    if !F::Normal::in_contact(c, g.r_eff, g.delta, h.bonded) || !h.bonded {
        return 0.0;
    }
    let resp = F::Normal::respond(c, g.r_eff, g.m_eff, g.delta, 0.0);
    let mut u =
        F::Normal::stored_energy(c, g.r_eff, g.delta) + tangential::spring_energy(resp.kt, h.xi);
    if F::Rolling::HAS_STATE {
        u += F::Rolling::stored_energy(c, resp.kn, g.r_eff, &h.roll);
    }
    u
}
