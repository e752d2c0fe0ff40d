//! Linear spring–dashpot contact law.
//!
//! * Fₙ = kₙ δ + cₙ vₙ, cₙ = 2ζ√(kₙ m*) \[N\]
//! * kₜ = (kₜ/kₙ) kₙ, cₜ = 2ζ√(kₜ m*)
//! * ζ = −ln e / √(ln²e + π²), which gives restitution e exactly
//!   (tension allowed at the end of the contact).

use super::PairCoeffs;
use super::{NormalLaw, NormalResponse};

/// Linear spring–dashpot (kₙ, kₜ from [`crate::material::LinearParams`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct LinearSpringDashpot;

impl NormalLaw for LinearSpringDashpot {
    const COHESIVE: bool = false;

    #[inline(always)]
    fn separation_gap(_c: &PairCoeffs, _r_eff: f64) -> f64 {
        0.0
    }

    #[inline(always)]
    fn in_contact(_c: &PairCoeffs, _r_eff: f64, delta: f64, _bonded: bool) -> bool {
        delta > 0.0
    }

    #[inline(always)]
    fn respond(c: &PairCoeffs, _r_eff: f64, m_eff: f64, delta: f64, vn: f64) -> NormalResponse {
        let kn = c.kn_linear;
        let kt = kn * c.kt_ratio_linear;
        NormalResponse {
            elastic: kn * delta,
            damping: 2.0 * c.zeta * (kn * m_eff).sqrt() * vn,
            kt,
            ct: 2.0 * c.zeta * (kt * m_eff).sqrt(),
            kn,
        }
    }

    #[inline(always)]
    fn tangential_stiffness(c: &PairCoeffs, _r_eff: f64, delta: f64) -> f64 {
        if delta > 0.0 {
            c.kn_linear * c.kt_ratio_linear
        } else {
            0.0
        }
    }

    /// dFₙ,e/dδ = kₙ [N/m] in contact.
    #[inline(always)]
    fn normal_stiffness(c: &PairCoeffs, _r_eff: f64, delta: f64) -> f64 {
        if delta > 0.0 {
            c.kn_linear
        } else {
            0.0
        }
    }

    /// U = ½ kₙ δ² \[J\].
    #[inline(always)]
    fn stored_energy(c: &PairCoeffs, _r_eff: f64, delta: f64) -> f64 {
        if delta <= 0.0 {
            return 0.0;
        }
        0.5 * c.kn_linear * delta * delta
    }
}
