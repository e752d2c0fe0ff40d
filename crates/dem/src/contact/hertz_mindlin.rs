//! Hertz–Mindlin (no slip) contact law, as in EDEM (seed paper eq. 1).
//!
//! With contact radius a = √(R*δ):
//! * Fₙ = 4/3 E* √R* δ^{3/2} \[N\]
//! * Sₙ = 2E* a, Sₜ = 8G* a [N/m]
//! * Fₙ,d = −2√(5/6) β √(Sₙ m*) vₙ, Fₜ,d = −2√(5/6) β √(Sₜ m*) vₜ \[N\]
//! * β = ln e / √(ln²e + π²)
//!
//! The tangential spring uses kₜ = Sₜ on the incremental history (see
//! [`crate::contact::resolve`]).

use super::PairCoeffs;
use super::{NormalLaw, NormalResponse};

/// Hertz normal spring with Mindlin no-slip tangential stiffness.
#[derive(Clone, Copy, Debug, Default)]
pub struct HertzMindlin;

impl NormalLaw for HertzMindlin {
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
    fn respond(c: &PairCoeffs, r_eff: f64, m_eff: f64, delta: f64, vn: f64) -> NormalResponse {
        let a = (r_eff * delta).sqrt();
        let sn = c.sn_factor * a;
        let st = c.st_factor * a;
        // √(Sₜm*) = √(Sₙm*)·√(4G*/E*): one square root per contact (the
        // constant ones are precomputed in the coefficients).
        let root_n = (sn * m_eff).sqrt();
        let cn = c.hm_damp * root_n;
        NormalResponse {
            elastic: (2.0 / 3.0) * sn * delta,
            damping: cn * vn,
            kt: st,
            ct: cn * c.st_sn_root,
            kn: sn,
        }
    }

    #[inline(always)]
    fn tangential_stiffness(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        c.st_factor * (r_eff * delta.max(0.0)).sqrt()
    }

    /// U = 8/15 E* √R* δ^{5/2} \[J\].
    #[inline(always)]
    fn stored_energy(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        if delta <= 0.0 {
            return 0.0;
        }
        // δ^{5/2} as δ²√δ: a square root instead of `powf`, which took
        // half the time of the energy report in the flagship run.
        (8.0 / 15.0) * c.e_star * r_eff.sqrt() * (delta * delta * delta.sqrt())
    }
}

/// Hertz closed forms for a normal elastic impact at speed `v` [m/s]:
/// (δmax \[m\], Fmax \[N\], contact time tc \[s\]).
///
/// δmax = (15 m* v² / (16 E* √R*))^{2/5}, Fmax = 4/3 E* √R* δmax^{3/2},
/// tc = 2.943 δmax / v.
pub fn hertz_impact(e_star: f64, r_eff: f64, m_eff: f64, v: f64) -> (f64, f64, f64) {
    let dmax = (15.0 * m_eff * v * v / (16.0 * e_star * r_eff.sqrt())).powf(0.4);
    let fmax = 4.0 / 3.0 * e_star * r_eff.sqrt() * dmax.powf(1.5);
    let tc = 2.943_275 * dmax / v;
    (dmax, fmax, tc)
}
