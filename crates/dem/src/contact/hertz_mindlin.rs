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
//!
//! The formulas are written once, over [`Real`] ([`HertzMindlin::response`],
//! [`HertzMindlin::stiffness`], [`HertzMindlin::elastic_energy`]): the
//! scalar kernel ([`NormalLaw`] below, used by [`crate::contact::resolve`])
//! evaluates them in `f64`, the AVX lane kernel (`contact::lanes`) four
//! contacts per register, with the same bits.

use super::PairCoeffs;
use super::{NormalLaw, NormalResponse, Real};

/// Hertz normal spring with Mindlin no-slip tangential stiffness.
#[derive(Clone, Copy, Debug, Default)]
pub struct HertzMindlin;

/// The Hertz–Mindlin coefficients of one interaction class in `T` (from
/// [`PairCoeffs`]).
#[derive(Clone, Copy, Debug)]
pub struct HertzCoeffs<T> {
    /// 2E* \[Pa\].
    pub sn_factor: T,
    /// 8G* \[Pa\].
    pub st_factor: T,
    /// −2√(5/6) β [-].
    pub hm_damp: T,
    /// √(4G*/E*) [-].
    pub st_sn_root: T,
    /// E* \[Pa\].
    pub e_star: T,
}

impl<T: Real> HertzCoeffs<T> {
    /// The coefficients of `c` (in every lane).
    #[inline(always)]
    pub fn of(c: &PairCoeffs) -> Self {
        HertzCoeffs {
            sn_factor: T::splat(c.sn_factor),
            st_factor: T::splat(c.st_factor),
            hm_damp: T::splat(c.hm_damp),
            st_sn_root: T::splat(c.st_sn_root),
            e_star: T::splat(c.e_star),
        }
    }
}

impl HertzMindlin {
    /// Normal force and tangential coefficients at overlap δ = `delta` > 0
    /// \[m\] and approach rate vₙ = `vn` [m/s], with a = √(R*δ):
    /// Sₙ = 2E*a, Sₜ = 8G*a [N/m]; Fₙ,e = ⅔ Sₙ δ; cₙ = −2√(5/6) β √(Sₙm*),
    /// Fₙ,d = cₙ vₙ \[N\]; cₜ = cₙ √(Sₜ/Sₙ) [N·s/m].
    #[inline(always)]
    pub fn response<T: Real>(
        c: &HertzCoeffs<T>,
        r_eff: T,
        m_eff: T,
        delta: T,
        vn: T,
    ) -> NormalResponse<T> {
        let a = (r_eff * delta).sqrt();
        let sn = c.sn_factor * a;
        let st = c.st_factor * a;
        // √(Sₜm*) = √(Sₙm*)·√(4G*/E*): one square root per contact (the
        // constant ones are precomputed in the coefficients).
        let root_n = (sn * m_eff).sqrt();
        let cn = c.hm_damp * root_n;
        NormalResponse {
            elastic: T::splat(2.0 / 3.0) * sn * delta,
            damping: cn * vn,
            kt: st,
            ct: cn * c.st_sn_root,
            kn: sn,
        }
    }

    /// Tangential stiffness kₜ = 8G* √(R* max(δ, 0)) [N/m].
    #[inline(always)]
    pub fn stiffness<T: Real>(c: &HertzCoeffs<T>, r_eff: T, delta: T) -> T {
        c.st_factor * (r_eff * delta.max_zero()).sqrt()
    }

    /// Normal tangent stiffness dFₙ,e/dδ = Sₙ = 2E* √(R* max(δ, 0)) [N/m].
    #[inline(always)]
    pub fn normal_stiffness<T: Real>(c: &HertzCoeffs<T>, r_eff: T, delta: T) -> T {
        c.sn_factor * (r_eff * delta.max_zero()).sqrt()
    }

    /// U = 8/15 E* √R* δ^{5/2} \[J\] for δ > 0.
    #[inline(always)]
    pub fn elastic_energy<T: Real>(c: &HertzCoeffs<T>, r_eff: T, delta: T) -> T {
        // δ^{5/2} as δ²√δ: a square root instead of `powf`, which took
        // half the time of the energy report in the flagship run.
        T::splat(8.0 / 15.0) * c.e_star * r_eff.sqrt() * (delta * delta * delta.sqrt())
    }
}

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
        HertzMindlin::response(&HertzCoeffs::of(c), r_eff, m_eff, delta, vn)
    }

    #[inline(always)]
    fn tangential_stiffness(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        HertzMindlin::stiffness(&HertzCoeffs::of(c), r_eff, delta)
    }

    #[inline(always)]
    fn normal_stiffness(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        HertzMindlin::normal_stiffness(&HertzCoeffs::of(c), r_eff, delta)
    }

    /// U = 8/15 E* √R* δ^{5/2} \[J\] (0 when apart).
    #[inline(always)]
    fn stored_energy(c: &PairCoeffs, r_eff: f64, delta: f64) -> f64 {
        if delta <= 0.0 {
            return 0.0;
        }
        HertzMindlin::elastic_energy(&HertzCoeffs::of(c), r_eff, delta)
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
