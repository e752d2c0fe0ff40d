//! Hertz–Mindlin with JKR cohesion (seed paper eqs. 2–6).
//!
//! Convention: the input is EDEM's surface energy γ [J/m²]
//! ([`crate::material::PairProperties::surface_energy`]); the work of
//! adhesion is Δγ = w = 2γ. With s = √(2πw/E*) and contact radius a:
//! * δ(a) = a²/R* − s √a \[m\]
//! * Fₙ(a) = 4E*a³/(3R*) − 2E* s a^{3/2} = 4E*a³/(3R*) − √(8πwE*a³)
//!   = 4E*a³/(3R*) − √(16πγE*a³) \[N\]
//! * maximum tension (pull-off) 3πwR*/2 = 3πγR*
//! * a contact forms at δ = 0 and persists in tension until the gap
//!   δc = ¾ (π²w²R*/E*²)^{1/3} is exceeded (where dδ/da = 0).
//!
//! Damping and tangential stiffness use the contact radius: Sₙ = 2E*a,
//! Sₜ = 8G*a, which stays real in tension (no square roots of negative δ).
//! The Coulomb limit uses |Fₙ| of the total (JKR + damping) normal force.

use super::PairCoeffs;
use super::{NormalLaw, NormalResponse};

/// Hertz–Mindlin + JKR cohesion.
#[derive(Clone, Copy, Debug, Default)]
pub struct HertzMindlinJkr;

#[inline(always)]
fn s_param(c: &PairCoeffs) -> f64 {
    (2.0 * std::f64::consts::PI * c.work_of_adhesion / c.e_star).sqrt()
}

/// Contact radius a \[m\] on the stable JKR branch at overlap `delta` \[m\].
#[inline]
pub fn contact_radius(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
    let s = s_param(c);
    if s == 0.0 {
        return (r_eff * delta.max(0.0)).sqrt();
    }
    // Solve x⁴/R − s x − δ = 0 for x = √a by Newton from the right: the
    // function is convex, so iterates decrease monotonically to the root.
    let b = (s * r_eff).cbrt();
    let x_min = 0.25f64.cbrt() * b;
    let mut x = (r_eff * delta.max(0.0)).sqrt().sqrt() + b;
    for _ in 0..40 {
        let f = x * x * x * x / r_eff - s * x - delta;
        let fp = 4.0 * x * x * x / r_eff - s;
        if fp <= 0.0 {
            x = x_min;
            break;
        }
        let dx = f / fp;
        x -= dx;
        if dx.abs() <= 1e-14 * x {
            break;
        }
    }
    let x = x.max(x_min);
    x * x
}

/// JKR normal force Fₙ(a) \[N\], positive repulsive.
#[inline]
pub fn jkr_force(c: &PairCoeffs, r_eff: f64, a: f64) -> f64 {
    let s = s_param(c);
    4.0 * c.e_star * a * a * a / (3.0 * r_eff) - 2.0 * c.e_star * s * a * a.sqrt()
}

/// Separation gap δc \[m\] at which a JKR contact breaks.
#[inline]
pub fn separation_gap(c: &PairCoeffs, r_eff: f64) -> f64 {
    let w = c.work_of_adhesion;
    let pi = std::f64::consts::PI;
    0.75 * (pi * pi * w * w * r_eff / (c.e_star * c.e_star)).cbrt()
}

impl NormalLaw for HertzMindlinJkr {
    const COHESIVE: bool = true;

    fn separation_gap(c: &PairCoeffs, r_eff: f64) -> f64 {
        separation_gap(c, r_eff)
    }

    #[inline(always)]
    fn in_contact(c: &PairCoeffs, r_eff: f64, delta: f64, bonded: bool) -> bool {
        if bonded {
            delta > -separation_gap(c, r_eff)
        } else {
            delta > 0.0
        }
    }

    #[inline(always)]
    fn respond(c: &PairCoeffs, r_eff: f64, m_eff: f64, delta: f64, vn: f64) -> NormalResponse {
        let a = contact_radius(c, r_eff, delta);
        let sn = c.sn_factor * a;
        let st = c.st_factor * a;
        let damp = c.hm_damp;
        NormalResponse {
            elastic: jkr_force(c, r_eff, a),
            damping: damp * (sn * m_eff).sqrt() * vn,
            kt: st,
            ct: damp * (st * m_eff).sqrt(),
            kn: sn,
        }
    }

    fn tangential_stiffness(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        c.st_factor * contact_radius(c, r_eff, delta)
    }

    /// dFₙ/dδ = (dFₙ/da)/(dδ/da) along the JKR curve
    /// = (8E*a^{5/2} − 6E*s a R*)/(4a^{3/2} − s R*) [N/m]; 0 where the
    /// curve turns (dδ/da ≤ 0, at the pull-off point).
    fn normal_stiffness(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        let s = s_param(c);
        let a = contact_radius(c, r_eff, delta);
        let den = 4.0 * a * a.sqrt() - s * r_eff;
        if den <= 0.0 {
            return 0.0;
        }
        (8.0 * c.e_star * a * a * a.sqrt() - 6.0 * c.e_star * s * a * r_eff) / den
    }

    /// U(a) = ∫F dδ along the JKR curve from a = 0:
    /// 8E*a⁵/(15R*²) − (4/3)(E*s/R*) a^{7/2} + E*s²a²/2 \[J\].
    fn stored_energy(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        let s = s_param(c);
        let a = contact_radius(c, r_eff, delta);
        let e = c.e_star;
        8.0 * e * a.powi(5) / (15.0 * r_eff * r_eff) - (4.0 / 3.0) * e * s / r_eff * a.powf(3.5)
            + 0.5 * e * s * s * a * a
    }
}
