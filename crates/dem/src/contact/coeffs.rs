//! The coefficients of one interaction class (a pair of materials with
//! their pair properties), computed once from [`crate::material`] and
//! read by every contact law:
//!
//! * 1/E* = (1−ν₁²)/E₁ + (1−ν₂²)/E₂, 1/G* = (2−ν₁)/G₁ + (2−ν₂)/G₂ \[Pa\]
//! * β = ln e / √(ln²e + π²) (damping ratio from restitution e)
//! * Hertz–Mindlin factors 2E*, 8G*, −2√(5/6) β and √(4G*/E*).

use super::HM_DAMPING_PREFACTOR;
use crate::material::{damping_beta, effective_shear, effective_youngs};
use crate::material::{LinearParams, Material, PairProperties};

/// Everything a pair kernel needs about one interaction class, precomputed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairCoeffs {
    /// E* \[Pa\].
    pub e_star: f64,
    /// G* \[Pa\].
    pub g_star: f64,
    /// β [-] (≤ 0).
    pub beta: f64,
    /// ζ = −β, damping ratio of the linear model [-].
    pub zeta: f64,
    /// μs [-].
    pub mu: f64,
    /// μr [-].
    pub mu_r: f64,
    /// Work of adhesion Δγ = 2γ [J/m²].
    pub work_of_adhesion: f64,
    /// Linear model normal stiffness kn [N/m].
    pub kn_linear: f64,
    /// Linear model ratio kt/kn [-].
    pub kt_ratio_linear: f64,
    /// EPSD viscous rolling damping ratio ηr [-].
    pub eta_rolling: f64,
    /// 2E* \[Pa\] (Hertz Sₙ = 2E* a).
    pub sn_factor: f64,
    /// 8G* \[Pa\] (Mindlin Sₜ = 8G* a).
    pub st_factor: f64,
    /// −2√(5/6) β [-] (Hertz–Mindlin damping prefactor).
    pub hm_damp: f64,
    /// √(Sₜ/Sₙ) = √(4G*/E*) [-].
    pub st_sn_root: f64,
}

impl PairCoeffs {
    /// Precomputes the coefficients of a pair of materials with properties `p`.
    pub fn new(a: &Material, b: &Material, p: &PairProperties, linear: &LinearParams) -> Self {
        let beta = damping_beta(p.restitution);
        let e_star = effective_youngs(a, b);
        let g_star = effective_shear(a, b);
        PairCoeffs {
            e_star,
            g_star,
            beta,
            zeta: -beta,
            mu: p.friction,
            mu_r: p.rolling_friction,
            work_of_adhesion: 2.0 * p.surface_energy,
            kn_linear: linear.kn,
            kt_ratio_linear: linear.kt_over_kn,
            eta_rolling: linear.eta_rolling,
            sn_factor: 2.0 * e_star,
            st_factor: 8.0 * g_star,
            hm_damp: -HM_DAMPING_PREFACTOR * beta,
            st_sn_root: (4.0 * g_star / e_star).sqrt(),
        }
    }
}
