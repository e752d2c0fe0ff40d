//! Material and pair (interaction) properties, and the effective quantities
//! of Hertz–Mindlin contact mechanics.
//!
//! * 1/E* = (1−ν₁²)/E₁ + (1−ν₂²)/E₂ \[Pa\]
//! * 1/G* = (2−ν₁)/G₁ + (2−ν₂)/G₂ \[Pa\]
//! * 1/R* = 1/R₁ + 1/R₂ \[m\] (a rigid plane has 1/R = 0)
//! * 1/m* = 1/m₁ + 1/m₂ \[kg\] (a kinematic body has 1/m = 0)
//! * β = ln e / √(ln²e + π²) (dimensionless damping ratio from restitution e)

use serde::{Deserialize, Serialize};

/// Bulk elastic material of a particle or a body.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Density ρ [kg/m³].
    pub density: f64,
    /// Shear modulus G \[Pa\].
    pub shear_modulus: f64,
    /// Poisson's ratio ν [-].
    pub poisson: f64,
}

impl Material {
    /// Young's modulus E = 2G(1+ν) \[Pa\].
    pub fn youngs_modulus(&self) -> f64 {
        2.0 * self.shear_modulus * (1.0 + self.poisson)
    }

    /// Builds a material from Young's modulus E \[Pa\], ν and ρ [kg/m³].
    pub fn from_youngs(youngs: f64, poisson: f64, density: f64) -> Self {
        Material {
            density,
            shear_modulus: youngs / (2.0 * (1.0 + poisson)),
            poisson,
        }
    }
}

/// Interaction properties of one pair of material classes
/// (particle–particle, or particle–body).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairProperties {
    /// Coefficient of restitution e ∈ (0, 1] [-].
    pub restitution: f64,
    /// Coefficient of static (Coulomb) friction μs [-].
    pub friction: f64,
    /// Coefficient of rolling friction μr [-] (used only if a rolling model is on).
    pub rolling_friction: f64,
    /// Surface energy γ [J/m²] in EDEM's convention: the JKR work of adhesion
    /// is Δγ = 2γ and the pull-off force is 3πγR* (used only by the JKR model).
    pub surface_energy: f64,
}

/// Effective Young's modulus E* \[Pa\] of two materials.
pub fn effective_youngs(a: &Material, b: &Material) -> f64 {
    1.0 / ((1.0 - a.poisson * a.poisson) / a.youngs_modulus()
        + (1.0 - b.poisson * b.poisson) / b.youngs_modulus())
}

/// Effective shear modulus G* \[Pa\] of two materials (Mindlin).
pub fn effective_shear(a: &Material, b: &Material) -> f64 {
    1.0 / ((2.0 - a.poisson) / a.shear_modulus + (2.0 - b.poisson) / b.shear_modulus)
}

/// Damping ratio β = ln e / √(ln²e + π²) (negative for e < 1, zero for e = 1).
pub fn damping_beta(restitution: f64) -> f64 {
    let l = restitution.ln();
    l / (l * l + std::f64::consts::PI * std::f64::consts::PI).sqrt()
}

/// Effective radius R* = R₁R₂/(R₁+R₂) \[m\].
pub fn effective_radius(r1: f64, r2: f64) -> f64 {
    r1 * r2 / (r1 + r2)
}

/// Parameters of the linear spring–dashpot model and of EPSD rolling damping.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinearParams {
    /// Normal stiffness kn [N/m] (linear model only).
    pub kn: f64,
    /// Tangential/normal stiffness ratio kt/kn [-] (linear model only).
    pub kt_over_kn: f64,
    /// EPSD rolling viscous damping ratio ηr [-] (EPSD rolling only).
    pub eta_rolling: f64,
}

impl Default for LinearParams {
    fn default() -> Self {
        LinearParams {
            kn: 1e5,
            kt_over_kn: 2.0 / 7.0,
            eta_rolling: 0.3,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_zero_for_elastic_and_negative_for_inelastic() {
        assert_eq!(damping_beta(1.0), 0.0);
        assert!(damping_beta(0.5) < 0.0);
    }

    #[test]
    fn effective_youngs_of_identical_materials_is_half_plane_strain_modulus() {
        let m = Material::from_youngs(48e9, 0.2, 2800.0);
        let es = effective_youngs(&m, &m);
        assert!((es - 48e9 / (2.0 * (1.0 - 0.04))).abs() < 1.0);
    }
}
