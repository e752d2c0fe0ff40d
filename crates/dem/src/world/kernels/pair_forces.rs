//! Pass 1 over the rows of one chunk: each pair's force and torque on *i*
//! added to particle *i*, its history updated, its reaction on *j* stored.

#[cfg(target_arch = "x86_64")]
use super::Avx;
use super::{rolling_inertia, stored_after, UniformPair};
use crate::contact::PairCoeffs;
use crate::contact::{self, ContactGeometry, ContactHistory, Features, NormalLaw, RollingLaw};
use crate::world::raw::Ptr;
use crate::world::{CHUNK, NO_REACTION, V3};

/// Everything pass 1 reads and writes.
pub(in crate::world) struct PairCtx<'a> {
    pub(in crate::world) n: usize,
    pub(in crate::world) row_ptr: &'a [u32],
    pub(in crate::world) partner: &'a [u32],
    pub(in crate::world) pair_row: &'a [u32],
    /// Kinematics, read only (raw: pass 2 of other chunks updates theirs
    /// meanwhile, see
    /// [`World::compute_forces`](crate::world::World::compute_forces)).
    pub(in crate::world) pos: Ptr<V3>,
    pub(in crate::world) vel: Ptr<V3>,
    pub(in crate::world) omega: Ptr<V3>,
    pub(in crate::world) radius: &'a [f64],
    pub(in crate::world) inv_m: &'a [f64],
    pub(in crate::world) xi: Ptr<V3>,
    pub(in crate::world) roll: Ptr<V3>,
    pub(in crate::world) bonded: Ptr<bool>,
    pub(in crate::world) fj: Ptr<V3>,
    pub(in crate::world) tj: Ptr<V3>,
    pub(in crate::world) on: Ptr<u8>,
    pub(in crate::world) force: Ptr<V3>,
    pub(in crate::world) torque: Ptr<V3>,
    pub(in crate::world) c: PairCoeffs,
    pub(in crate::world) gap: f64,
    pub(in crate::world) g: V3,
    pub(in crate::world) dt: f64,
    pub(in crate::world) u: UniformPair,
}

/// Pass 1 over the rows of chunk `ch`: returns (dissipation, largest
/// δ/r_min, active pairs). With `U` every particle has radius `ctx.u.r` and
/// inverse mass `ctx.u.inv_m` (same results as `U = false`, with the
/// pair-independent values taken from `ctx.u`).
///
/// # Safety
/// Array lengths as asserted in
/// [`World::force_passes`](crate::world::World::force_passes); partners
/// < n; chunks run concurrently write disjoint rows.
#[inline(always)]
pub(in crate::world) unsafe fn pair_rows<F: Features, const U: bool>(
    ctx: &PairCtx,
    ch: usize,
) -> ([f64; 4], f64, u32, f64) {
    let PairCtx {
        n,
        row_ptr,
        partner,
        pos,
        vel,
        omega,
        radius,
        inv_m,
        xi,
        roll,
        bonded,
        fj,
        tj,
        on,
        force,
        torque,
        gap,
        g,
        dt,
        u,
        ..
    } = *ctx;
    let c = &ctx.c;
    let mut d = [0.0; 4];
    let mut stored = 0.0;
    let (mut mo_num, mut mo_den) = (0.0f64, 1.0f64);
    let mut active = 0u32;
    for i in ch * CHUNK..((ch + 1) * CHUNK).min(n) {
        // SAFETY: i < n; row_ptr has n + 1 entries; partners < n.
        let xi_i = pos.get(i);
        let (ri, mi) = if U {
            (u.r, u.inv_m)
        } else {
            (*radius.get_unchecked(i), *inv_m.get_unchecked(i))
        };
        let (vi, wi) = (vel.get(i), omega.get(i));
        let mut f_i = if U { u.weight } else { g / mi };
        let mut t_i = V3::zeros();
        let (k0, k1) = (
            *row_ptr.get_unchecked(i) as usize,
            *row_ptr.get_unchecked(i + 1) as usize,
        );
        for k in k0..k1 {
            let j = *partner.get_unchecked(k) as usize;
            let pj = pos.get(j);
            let rj = if U { ri } else { *radius.get_unchecked(j) };
            let dvec = pj - xi_i;
            let dist2 = dvec.norm_squared();
            let was_bonded = F::Normal::COHESIVE && *bonded.at(k);
            let cut2 = if U && !was_bonded {
                u.cut2
            } else {
                let cut = ri + rj + if was_bonded { gap } else { 0.0 };
                cut * cut
            };
            let on_k = on.at(k);
            if dist2 >= cut2 {
                if *on_k != 0 {
                    *on_k = 0;
                    *fj.at(k) = NO_REACTION;
                    *tj.at(k) = NO_REACTION;
                    *xi.at(k) = V3::zeros();
                    if F::Rolling::HAS_STATE {
                        *roll.at(k) = V3::zeros();
                    }
                    if F::Normal::COHESIVE {
                        *bonded.at(k) = false;
                    }
                }
                continue;
            }
            let (vj, wj) = (vel.get(j), omega.get(j));
            let mj = if U { mi } else { *inv_m.get_unchecked(j) };
            let dist = dist2.sqrt();
            let nrm = dvec * (1.0 / dist);
            let delta = ri + rj - dist;
            let (rci, rcj) = (ri - 0.5 * delta, rj - 0.5 * delta);
            let v_rel = vi - vj + (wi * rci + wj * rcj).cross(&nrm);
            let geom = ContactGeometry {
                n: nrm,
                delta,
                r_eff: if U { u.r_eff } else { ri * rj / (ri + rj) },
                m_eff: if U { u.m_eff } else { 1.0 / (mi + mj) },
                v_rel,
                w_rel: wi - wj,
                rolling_inertia: if U {
                    u.rolling_inertia
                } else {
                    rolling_inertia::<F>(ri, rj, mi, mj)
                },
            };
            let mut h = if *on_k != 0 {
                ContactHistory {
                    xi: *xi.at(k),
                    roll: if F::Rolling::HAS_STATE {
                        *roll.at(k)
                    } else {
                        V3::zeros()
                    },
                    bonded: was_bonded,
                }
            } else {
                ContactHistory::default()
            };
            let out = contact::resolve::<F>(c, &geom, &mut h, dt);
            *xi.at(k) = h.xi;
            if F::Rolling::HAS_STATE {
                *roll.at(k) = h.roll;
            }
            if F::Normal::COHESIVE {
                *bonded.at(k) = h.bonded;
            }
            if F::ENERGY {
                d[0] += out.dissipated_damping;
                d[1] += out.dissipated_friction;
                d[2] += out.dissipated_rolling;
                d[3] += out.dissipated_adhesion;
                stored += stored_after::<F>(c, &geom, &h);
            }
            if !out.active {
                *on_k = 0;
                *fj.at(k) = NO_REACTION;
                *tj.at(k) = NO_REACTION;
                continue;
            }
            *on_k = 1;
            let arm = nrm.cross(&out.tangential);
            f_i += out.force;
            t_i += arm * rci + out.rolling_torque;
            *fj.at(k) = -out.force;
            *tj.at(k) = arm * rcj - out.rolling_torque;
            active += 1;
            if U {
                // δ/r is largest where δ is.
                mo_num = mo_num.max(delta);
            } else {
                // Largest δ/r_min as a fraction, without a division.
                let rm = ri.min(rj);
                if delta * mo_den > mo_num * rm {
                    (mo_num, mo_den) = (delta, rm);
                }
            }
        }
        *force.at(i) = f_i;
        *torque.at(i) = t_i;
    }
    if U {
        mo_den = u.r;
    }
    (d, mo_num / mo_den, active, stored)
}

/// [`pair_rows`] compiled for AVX (three-operand SSE forms, fewer register
/// copies). FMA is not enabled, so every operation rounds as in the
/// portable copy and results are bitwise the same.
///
/// # Safety
/// As [`pair_rows`] (`_avx` proves that the CPU supports AVX).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub(in crate::world) unsafe fn pair_rows_avx<F: Features, const U: bool>(
    _avx: Avx,
    ctx: &PairCtx,
    ch: usize,
) -> ([f64; 4], f64, u32, f64) {
    pair_rows::<F, U>(ctx, ch)
}
