//! The kick–drift pass: first half kick (after the previous step's
//! deferred second one) and drift of one chunk of particles.

use crate::contact::Features;
use crate::integrate::{drift, half_kick};
use crate::world::raw::Ptr;
use crate::world::{Particles, CHUNK, V3};

/// Everything the kick–drift pass reads and writes.
#[derive(Clone, Copy)]
pub(in crate::world) struct KickCtx {
    pub(in crate::world) n: usize,
    pub(in crate::world) dt: f64,
    pub(in crate::world) g: V3,
    pub(in crate::world) pos: Ptr<V3>,
    pub(in crate::world) vel: Ptr<V3>,
    pub(in crate::world) omega: Ptr<V3>,
    pub(in crate::world) force: Ptr<V3>,
    pub(in crate::world) torque: Ptr<V3>,
    pub(in crate::world) inv_m: Ptr<f64>,
    pub(in crate::world) inv_i: Ptr<f64>,
    pub(in crate::world) pab: Ptr<V3>,
}

impl KickCtx {
    /// The arrays of `ps` the kick–drift reads and writes, lengths checked;
    /// valid while `ps` is not resized.
    pub(in crate::world) fn of(ps: &mut Particles, dt: f64, g: V3) -> Self {
        let n = ps.len();
        assert!(
            ps.vel.len() == n
                && ps.omega.len() == n
                && ps.force.len() == n
                && ps.torque.len() == n
                && ps.inv_mass.len() == n
                && ps.inv_inertia.len() == n
                && ps.pos_at_build.len() == n
        );
        KickCtx {
            n,
            dt,
            g,
            pos: Ptr(ps.pos.as_mut_ptr()),
            vel: Ptr(ps.vel.as_mut_ptr()),
            omega: Ptr(ps.omega.as_mut_ptr()),
            force: Ptr(ps.force.as_mut_ptr()),
            torque: Ptr(ps.torque.as_mut_ptr()),
            inv_m: Ptr(ps.inv_mass.as_mut_ptr()),
            inv_i: Ptr(ps.inv_inertia.as_mut_ptr()),
            pab: Ptr(ps.pos_at_build.as_mut_ptr()),
        }
    }
}

/// First half kick (after the previous step's deferred second one when
/// `PENDING`) and drift of the particles of chunk `c`; returns (work of
/// gravity, largest squared displacement since the last rebuild, NaN where
/// a position is not finite).
///
/// # Safety
/// Lengths as asserted in `step_impl`; concurrent chunks are disjoint.
#[inline(always)]
pub(in crate::world) unsafe fn kick_drift_chunk<F: Features, const PENDING: bool>(
    k: &KickCtx,
    c: usize,
) -> (f64, f64) {
    let KickCtx {
        n,
        dt,
        g,
        pos,
        vel,
        omega,
        force,
        torque,
        inv_m,
        inv_i,
        pab,
    } = *k;
    let mut wg = 0.0;
    let mut md = 0.0f64;
    // The sum of the squared displacements is finite unless one is not
    // (`max` drops NaN).
    let mut sum = 0.0f64;
    // Every load of a particle comes before its stores: where the arrays
    // lie a multiple of 4 KiB apart, a load after a store to another array
    // at the same offset waits for it.
    for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
        let (mut x, mut v, mut w) = (*pos.at(i), *vel.at(i), *omega.at(i));
        let (f, t) = (*force.at(i), *torque.at(i));
        let (im, ii) = (*inv_m.at(i), *inv_i.at(i));
        let built = *pab.at(i);
        if PENDING {
            half_kick(&mut v, &f, im, dt);
            half_kick(&mut w, &t, ii, dt);
        }
        half_kick(&mut v, &f, im, dt);
        half_kick(&mut w, &t, ii, dt);
        let dx = drift(&mut x, &v, dt);
        *vel.at(i) = v;
        *omega.at(i) = w;
        *pos.at(i) = x;
        if F::ENERGY {
            wg += g.dot(&dx) / im;
        }
        let d2 = (x - built).norm_squared();
        md = md.max(d2);
        sum += d2;
    }
    // x − x is +0 for finite x and NaN otherwise; md + 0 is md.
    #[allow(clippy::eq_op)]
    (wg, md + (sum - sum))
}

/// [`kick_drift_chunk`] compiled for AVX (see [`pair_rows_avx`](super::pair_rows_avx)).
///
/// # Safety
/// As [`kick_drift_chunk`] (`_avx` proves that the CPU supports AVX).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub(in crate::world) unsafe fn kick_drift_chunk_avx<F: Features, const PENDING: bool>(
    _avx: super::Avx,
    k: &KickCtx,
    c: usize,
) -> (f64, f64) {
    kick_drift_chunk::<F, PENDING>(k, c)
}
