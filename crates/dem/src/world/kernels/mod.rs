//! The per-chunk kernels of a step: kick–drift, pass 1 over the pairs
//! (portable, and four contacts per instruction with AVX), pass 2 gathering
//! the reactions and the body contacts; and what they share.
//!
//! Each kernel also has a copy compiled with AVX (`*_avx`), chosen at run
//! time; FMA is not enabled, so every operation rounds as in the portable
//! copy and results are bitwise the same. The AVX copies and the lane
//! kernel take an [`Avx`] token, the proof that the CPU has AVX.

mod gather;
mod kick_drift;
mod pair_forces;
#[cfg(target_arch = "x86_64")]
pub(super) mod pair_lanes;

#[cfg(target_arch = "x86_64")]
pub(super) use gather::gather_chunk_avx;
pub(super) use gather::{gather_chunk, GatherCtx};
#[cfg(target_arch = "x86_64")]
pub(super) use kick_drift::kick_drift_chunk_avx;
pub(super) use kick_drift::{kick_drift_chunk, KickCtx};
#[cfg(target_arch = "x86_64")]
pub(super) use pair_forces::pair_rows_avx;
pub(super) use pair_forces::{pair_rows, PairCtx};

use super::V3;
use crate::contact::PairCoeffs;
use crate::contact::{self, ContactGeometry, ContactHistory, Features, NormalLaw, RollingLaw};
#[cfg(target_arch = "x86_64")]
pub(super) use crate::simd::Avx;

/// Pair-independent values of a world whose particles all have the same
/// radius and mass (the same formulas as the per-pair ones, so the values
/// are identical).
#[derive(Clone, Copy)]
pub(super) struct UniformPair {
    r: f64,
    inv_m: f64,
    cut2: f64,
    r_eff: f64,
    m_eff: f64,
    rolling_inertia: f64,
    weight: V3,
}

impl UniformPair {
    pub(super) fn new<F: Features>(r: f64, inv_m: f64, g: V3) -> Self {
        let cut = r + r;
        UniformPair {
            r,
            inv_m,
            cut2: cut * cut,
            r_eff: r * r / (r + r),
            m_eff: 1.0 / (inv_m + inv_m),
            rolling_inertia: rolling_inertia::<F>(r, r, inv_m, inv_m),
            weight: g / inv_m,
        }
    }
}

/// Equivalent rolling inertia of a pair (1.4 r²/m of both, harmonic mean).
#[inline(always)]
pub(super) fn rolling_inertia<F: Features>(ri: f64, rj: f64, mi: f64, mj: f64) -> f64 {
    if F::Rolling::HAS_STATE {
        let a1 = 1.4 * ri * ri / mi;
        let a2 = 1.4 * rj * rj / mj;
        a1 * a2 / (a1 + a2)
    } else if F::Rolling::ENABLED {
        // With one division.
        let (a1, a2) = (ri * ri * mj, rj * rj * mi);
        1.4 * ri * ri * rj * rj / (a1 + a2)
    } else {
        0.0
    }
}

/// No AVX off x86-64: the token has no value.
#[cfg(not(target_arch = "x86_64"))]
#[derive(Clone, Copy, Debug)]
pub(super) enum Avx {}

/// The token for the AVX kernels where the CPU has AVX (checked once,
/// cached), else `None` (the portable kernels run, with the same bits).
#[inline]
pub(super) fn avx_available() -> Option<Avx> {
    #[cfg(target_arch = "x86_64")]
    {
        Avx::detect()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        None
    }
}

/// Elastic energy a contact stores after its step, with history `h` as
/// stored; for a law without cohesion the bond is δ > 0 (the force pass
/// and [`World::energy`](crate::world::World::energy) both sum it this way) \[J\].
#[inline(always)]
pub(super) fn stored_after<F: Features>(
    c: &PairCoeffs,
    geom: &ContactGeometry,
    h: &ContactHistory,
) -> f64 {
    let h = ContactHistory {
        bonded: if F::Normal::COHESIVE {
            h.bonded
        } else {
            geom.delta > 0.0
        },
        ..*h
    };
    contact::stored_energy::<F>(c, geom, &h)
}
