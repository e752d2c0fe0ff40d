//! Rolling resistance laws (Ai, Chen, Rotter & Ooi 2011).
//!
//! The relative rolling velocity is ωᵣ = (ωᵢ − ωⱼ) projected onto the
//! tangent plane of the contact (twisting is not resisted); the rolling
//! radius is R*.
//!
//! * [`ConstantDirectionalTorque`] (CDT, Ai's type A, EDEM's default):
//!   **M**ᵣ = −μᵣ R* |Fₙ| ωᵣ/|ωᵣ| [N·m].
//!   The magnitude is capped at Iᵣ|ωᵣ|/Δt, the torque that stops the
//!   relative rolling in one step, so the torque does not reverse ωᵣ and
//!   chatter at rest.
//!   For a sphere of radius R rolling without slip on a plane under gravity,
//!   I ω̇ = −M − F R and m u̇ = F give u̇ = −(5/7) μᵣ g (tested).
//!   Written once over [`Real`] ([`constant_directional_torque`]), for the
//!   scalar and the lane kernel.
//! * [`Epsd`] (elastic–plastic spring–dashpot, Ai's type C): spring
//!   **M**ₖ ← P(**M**ₖ) − kᵣ ωᵣ Δt, kᵣ = 2.25 kₙ μᵣ² R*², capped at
//!   Mₘ = μᵣ R* |Fₙ|; viscous part **M**_d = −Cᵣ ωᵣ with
//!   Cᵣ = 2ηᵣ √(Iᵣ kᵣ) while the spring is below the cap, zero at the cap.

use super::real::choose;
use super::PairCoeffs;
use super::{project_keep_length, ContactGeometry, Real, RollingLaw, Vector};
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// No rolling resistance.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoRolling;

impl RollingLaw for NoRolling {
    const HAS_STATE: bool = false;
    const ENABLED: bool = false;
    #[inline(always)]
    fn torque(
        _: &PairCoeffs,
        _: &ContactGeometry,
        _: f64,
        _: f64,
        _: &mut V3,
        _: f64,
    ) -> (V3, f64) {
        (V3::zeros(), 0.0)
    }
    fn stored_energy(_: &PairCoeffs, _: f64, _: f64, _: &V3) -> f64 {
        0.0
    }
}

/// ωᵣ: ωᵢ − ωⱼ projected onto the tangent plane [rad/s].
#[inline(always)]
fn rolling_velocity<T: Real>(g: &ContactGeometry<T>) -> T::Vec {
    g.w_rel - g.n.scale(g.w_rel.dot(g.n))
}

/// The constant directional torque on *i* [N·m] and the energy it
/// dissipates this step \[J\], with rolling friction coefficient `mu_r`,
/// normal force `normal_force` \[N\] and step `dt` \[s\]: zero where
/// |ωᵣ| ≤ 1e-300 rad/s.
#[inline(always)]
pub fn constant_directional_torque<T: Real>(
    mu_r: T,
    g: &ContactGeometry<T>,
    normal_force: T,
    dt: T,
) -> (T::Vec, T) {
    let wr = rolling_velocity(g);
    let w = wr.norm_squared().sqrt();
    let still = w.le(T::splat(1e-300));
    let limit = mu_r * g.r_eff * normal_force.abs();
    let stop = g.rolling_inertia * w;
    // min(limit, stop/Δt) without a division when the limit applies.
    let mag: T = choose!((limit * dt).le(stop), limit, stop / dt);
    let zero = T::splat(0.0);
    (
        choose!(still, <T::Vec>::zero(), wr.scale(-mag / w)),
        choose!(still, zero, mag * w * dt),
    )
}

/// Constant directional torque (Ai's model A).
#[derive(Clone, Copy, Debug, Default)]
pub struct ConstantDirectionalTorque;

impl RollingLaw for ConstantDirectionalTorque {
    const HAS_STATE: bool = false;
    const ENABLED: bool = true;
    #[inline(always)]
    fn torque(
        c: &PairCoeffs,
        g: &ContactGeometry,
        normal_force: f64,
        _kn: f64,
        _roll: &mut V3,
        dt: f64,
    ) -> (V3, f64) {
        constant_directional_torque(c.mu_r, g, normal_force, dt)
    }
    fn stored_energy(_: &PairCoeffs, _: f64, _: f64, _: &V3) -> f64 {
        0.0
    }
}

/// Elastic–plastic spring–dashpot (Ai's model C).
#[derive(Clone, Copy, Debug, Default)]
pub struct Epsd;

impl Epsd {
    /// Rolling stiffness kᵣ = 2.25 kₙ μᵣ² R*² [N·m/rad].
    #[inline(always)]
    pub fn stiffness(c: &PairCoeffs, kn: f64, r_eff: f64) -> f64 {
        2.25 * kn * c.mu_r * c.mu_r * r_eff * r_eff
    }
}

impl RollingLaw for Epsd {
    const HAS_STATE: bool = true;
    const ENABLED: bool = true;
    #[inline(always)]
    fn torque(
        c: &PairCoeffs,
        g: &ContactGeometry,
        normal_force: f64,
        kn: f64,
        roll: &mut V3,
        dt: f64,
    ) -> (V3, f64) {
        let wr = rolling_velocity(g);
        let kr = Epsd::stiffness(c, kn, g.r_eff);
        let old = project_keep_length::<f64>(*roll, g.n);
        let mut mk = old - wr * (kr * dt);
        let mm = c.mu_r * g.r_eff * normal_force.abs();
        let mk2 = mk.norm_squared();
        let at_limit = mk2 > mm * mm;
        let md = if at_limit {
            mk *= mm / mk2.sqrt();
            V3::zeros()
        } else {
            wr * (-2.0 * c.eta_rolling * (g.rolling_inertia * kr).sqrt())
        };
        *roll = mk;
        let m = mk + md;
        let w_in = -m.dot(wr) * dt;
        let du = if kr > 0.0 {
            0.5 * (mk.norm_squared() - old.norm_squared()) / kr
        } else {
            0.0
        };
        (m, w_in - du)
    }
    fn stored_energy(c: &PairCoeffs, kn: f64, r_eff: f64, roll: &V3) -> f64 {
        let kr = Epsd::stiffness(c, kn, r_eff);
        if kr > 0.0 {
            0.5 * roll.norm_squared() / kr
        } else {
            0.0
        }
    }
}
