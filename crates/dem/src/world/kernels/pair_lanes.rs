//! Pass 1 with four contacts per AVX instruction (Hertz–Mindlin with
//! tangential history, CDT rolling or none, with or without energy
//! tracking).
//!
//! Two stages per batch of up to [`BATCH`] touching pairs, with the same
//! results as [`super::pair_rows`]:
//! 1. the listed pairs of the chunk four consecutive ones at a time (a
//!    group may span rows): positions gathered, |x_j − x_i|² against
//!    (r_i + r_j)² per lane; a pair that does not touch is reset as in
//!    `pair_rows`, a touching one appends its slot and row to the batch;
//! 2. [`resolve_lanes`] over the batch, [`GROUP`] touching pairs at a time
//!    (two registers per value; the pairs past the last whole group wait
//!    for the next batch, except at the chunk's end): the states of both
//!    particles gathered again, ξ loaded as is (it is zero where
//!    `on == 0`, the `PairStore` invariant), each pair's reaction
//!    (`NO_REACTION` when it is not active), history and flag stored, and
//!    each lane's force and torque added to its row in pair order, so
//!    every row sums gravity, then its pairs in order.
//!    A lane that is not active adds −0, which leaves a sum bitwise
//!    unchanged (x + (−0) = x, also for x = ±0): no branch on activity.
//!    With energy tracking each lane's (damping, friction, rolling, 0)
//!    dissipation is added to the chunk's ledger in pair order, as
//!    `pair_rows` adds them (an inactive lane adds −0 where `pair_rows`
//!    adds +0: the same, since a sum started at +0 is never −0), and each
//!    active lane's stored elastic energy to the chunk's, in pair order.

use super::PairCtx;
use crate::contact::lanes::{resolve_lanes, Coeffs, Geometry};
use crate::contact::{ConstantDirectionalTorque, Features, HertzMindlin, NoRolling, RollingLaw};
use crate::simd::{Avx, Offsets, F4, M4, V4};
use crate::world::raw::Ptr;
use crate::world::{CHUNK, NO_REACTION, V3};
use std::any::TypeId;

/// Whether `F` has a lane kernel: Hertz–Mindlin with CDT rolling or none.
pub(in crate::world) fn has_lane_kernel<F: Features>() -> bool {
    let rolling = TypeId::of::<F::Rolling>();
    TypeId::of::<F::Normal>() == TypeId::of::<HertzMindlin>()
        && (rolling == TypeId::of::<ConstantDirectionalTorque>()
            || rolling == TypeId::of::<NoRolling>())
}

/// Touching pairs per batch (a multiple of 4).
const BATCH: usize = 128;

/// The touching pairs of one batch: pair slot and row, in pair order.
struct Batch {
    k: [u32; BATCH],
    row: [u32; BATCH],
    len: usize,
}

/// Running results of one chunk (as in `pair_rows`).
struct Acc {
    /// Largest active δ per lane (one size).
    mo_u: F4,
    /// Largest δ/r_min as mo_num / mo_den (general radii).
    mo_num: f64,
    mo_den: f64,
    active: u32,
    /// Dissipation ledger (damping, friction, rolling, adhesion) \[J\].
    diss: F4,
    /// Elastic energy stored in the chunk's pairs, in pair order \[J\].
    stored: f64,
    sums: RowSums,
}

/// [`super::pair_rows`] for the feature sets of [`has_lane_kernel`], `U`
/// as in `pair_rows`.
///
/// # Safety
/// As `pair_rows`; `has_lane_kernel::<F>()` (`_avx` proves that the CPU
/// supports AVX).
#[target_feature(enable = "avx")]
pub(in crate::world) unsafe fn pair_rows_lanes<F: Features, const U: bool>(
    _avx: Avx,
    ctx: &PairCtx,
    ch: usize,
) -> ([f64; 4], f64, u32, f64) {
    let PairCtx {
        n,
        row_ptr,
        partner,
        pair_row,
        pos,
        radius,
        inv_m,
        xi,
        on,
        force,
        torque,
        g,
        u,
        ..
    } = *ctx;
    let c = Coeffs::new(&ctx.c, ctx.dt);
    let (r0, r1) = (ch * CHUNK, ((ch + 1) * CHUNK).min(n));
    // The row sums always stand on a row of the chunk (they are flushed to
    // it): a chunk without rows, the one chunk of a world without
    // particles, has nothing to add or store, as in `pair_rows`.
    if r0 >= r1 {
        return ([0.0; 4], 0.0, 0, 0.0);
    }
    // SAFETY (whole function): rows r0..r1 < n are this chunk's; row_ptr
    // has n + 1 entries; partners < n; pair slots kb..ke are this chunk's.
    for i in r0..r1 {
        *force.at(i) = if U {
            u.weight
        } else {
            g / *inv_m.get_unchecked(i)
        };
        *torque.at(i) = V3::zeros();
    }
    let (kb, ke) = (
        *row_ptr.get_unchecked(r0) as usize,
        *row_ptr.get_unchecked(r1) as usize,
    );
    let pos = pos.0 as *const f64;
    let mut b = Batch {
        k: [0; BATCH],
        row: [0; BATCH],
        len: 0,
    };
    let mut acc = Acc {
        mo_u: F4::zero(),
        mo_num: 0.0,
        mo_den: 1.0,
        active: 0,
        diss: F4::zero(),
        stored: 0.0,
        sums: RowSums::new::<U>(r0, ctx),
    };
    for k in (kb..ke).step_by(4) {
        let lanes = (ke - k).min(4);
        // Rows and partners of the lanes (lanes past `ke` repeat the last pair).
        let (mut li, mut lj) = ([0usize; 4], [0usize; 4]);
        for l in 0..4 {
            let kk = (k + l).min(ke - 1);
            li[l] = *pair_row.get_unchecked(kk) as usize;
            lj[l] = *partner.get_unchecked(kk) as usize;
        }
        let d = V4::gather(pos, [lj]) - V4::gather(pos, [li]);
        let cut2 = if U {
            F4::splat(u.cut2)
        } else {
            let cut = F4::gather4(radius.as_ptr(), li) + F4::gather4(radius.as_ptr(), lj);
            cut * cut
        };
        let all = (1u32 << lanes) - 1;
        let touching = d.norm_squared().lt(cut2).bits() & all;
        // Pairs that were active and no longer touch (rare: one branch per
        // group that is almost always not taken).
        let mut was_on = 0u32;
        for l in 0..4 {
            was_on |= ((*on.at((k + l).min(ke - 1)) != 0) as u32) << l;
        }
        let mut parted = !touching & all & was_on;
        while parted != 0 {
            let kk = k + parted.trailing_zeros() as usize;
            *on.at(kk) = 0;
            *xi.at(kk) = V3::zeros();
            *ctx.fj.at(kk) = NO_REACTION;
            *ctx.tj.at(kk) = NO_REACTION;
            parted &= parted - 1;
        }
        let mut len = b.len;
        // The lane index also picks the pair (k + l) and its bit of `touching`.
        #[allow(clippy::needless_range_loop)]
        for l in 0..4 {
            *b.k.get_unchecked_mut(len) = (k + l) as u32;
            *b.row.get_unchecked_mut(len) = li[l] as u32;
            len += (touching >> l) as usize & 1;
        }
        b.len = len;
        if len > BATCH - 4 {
            evaluate::<F, U>(&mut b, ctx, &c, &mut acc, false);
        }
    }
    if b.len > 0 {
        evaluate::<F, U>(&mut b, ctx, &c, &mut acc, true);
    }
    acc.sums.flush(ctx);
    let mo = if U {
        acc.mo_u.max_lane() / u.r
    } else {
        acc.mo_num / acc.mo_den
    };
    (acc.diss.to_array(), mo, acc.active, acc.stored)
}

/// Registers per lane value in stage 2: two groups of four contacts run
/// in interleaved instruction pairs, so one group's long chain of square
/// roots and divisions overlaps the other's; three registers spill (the
/// measurements are in the benchmark log, BENCHMARKS.md).
const EVAL_W: usize = 2;
/// Contacts per stage-2 group.
const GROUP: usize = 4 * EVAL_W;
/// Stage-2 lane values.
type Fe = crate::simd::F<EVAL_W>;
/// Stage-2 lane vectors.
type Ve = crate::simd::V<EVAL_W>;

/// Stage 2 over the batch, [`GROUP`] pairs at a time. Unless `last`, only
/// whole groups are evaluated and the rest of the batch is moved to its
/// front; with `last` a final group of fewer repeats its last pair (the
/// repeats store the same values to the same slot and add nothing) and the
/// batch is emptied.
#[target_feature(enable = "avx")]
#[inline(never)]
unsafe fn evaluate<F: Features, const U: bool>(
    b: &mut Batch,
    ctx: &PairCtx,
    c: &Coeffs<EVAL_W>,
    acc: &mut Acc,
    last: bool,
) {
    let PairCtx {
        partner,
        pos,
        vel,
        omega,
        radius,
        inv_m,
        xi,
        on,
        fj,
        tj,
        u,
        ..
    } = *ctx;
    let f64s = |p: Ptr<V3>| p.0 as *const f64;
    let (pos, vel, omega) = (f64s(pos), f64s(vel), f64s(omega));
    let (radius, inv_m) = (radius.as_ptr(), inv_m.as_ptr());
    let (xi, fj, tj) = (xi.0 as *mut f64, fj.0 as *mut f64, tj.0 as *mut f64);
    let half = Fe::splat(0.5);
    let one = Fe::splat(1.0);
    let neg0 = Ve::splat(-0.0);
    let end = if last { b.len } else { b.len / GROUP * GROUP };
    for at in (0..end).step_by(GROUP) {
        let valid = ((1u64 << (end - at).min(GROUP)) - 1) as u32;
        let mut lk: Offsets<EVAL_W> = [[0; 4]; EVAL_W];
        let (mut li, mut lj) = (lk, lk);
        for g in 0..EVAL_W {
            for l in 0..4 {
                let e = (at + 4 * g + l).min(end - 1);
                lk[g][l] = *b.k.get_unchecked(e) as usize;
                li[g][l] = *b.row.get_unchecked(e) as usize;
                lj[g][l] = *partner.get_unchecked(lk[g][l]) as usize;
            }
        }
        let d = Ve::gather(pos, lj) - Ve::gather(pos, li);
        let dist = d.norm_squared().sqrt();
        let (ri, rj, mi, mj) = if U {
            let (r, m) = (Fe::splat(u.r), Fe::splat(u.inv_m));
            (r, r, m, m)
        } else {
            (
                Fe::gather(radius, li),
                Fe::gather(radius, lj),
                Fe::gather(inv_m, li),
                Fe::gather(inv_m, lj),
            )
        };
        let nrm = d.scale(one / dist);
        let delta = ri + rj - dist;
        let (rci, rcj) = (ri - half * delta, rj - half * delta);
        let (wi, wj) = (Ve::gather(omega, li), Ve::gather(omega, lj));
        let dv = Ve::gather(vel, li) - Ve::gather(vel, lj);
        let v_rel = dv + (wi.scale(rci) + wj.scale(rcj)).cross(nrm);
        let geom = Geometry {
            n: nrm,
            delta,
            r_eff: if U {
                Fe::splat(u.r_eff)
            } else {
                ri * rj / (ri + rj)
            },
            m_eff: if U {
                Fe::splat(u.m_eff)
            } else {
                one / (mi + mj)
            },
            v_rel,
            w_rel: wi - wj,
            rolling_inertia: if !F::Rolling::ENABLED {
                Fe::zero()
            } else if U {
                Fe::splat(u.rolling_inertia)
            } else {
                // super::rolling_inertia for a law without rolling state.
                let (a1, a2) = (ri * ri * mj, rj * rj * mi);
                Fe::splat(1.4) * ri * ri * rj * rj / (a1 + a2)
            },
        };
        let out = resolve_lanes::<F, EVAL_W>(c, &geom, Ve::gather(xi, lk));
        let arm = nrm.cross(out.tangential);
        out.active.select_v(-out.force, neg0).scatter(fj, lk);
        out.active
            .select_v(arm.scale(rcj) - out.rolling_torque, neg0)
            .scatter(tj, lk);
        out.active.select_v(out.xi, Ve::zero()).scatter(xi, lk);
        let bits = out.active.bits();
        for (e, &k) in lk.as_flattened().iter().enumerate() {
            *on.at(k) = (bits >> e) as u8 & 1;
        }
        let bits = bits & valid;
        let active = Fe::lane_mask(bits);
        for g in 0..EVAL_W {
            let nib = (bits >> (4 * g)) & 15;
            acc.active += (0x4332_3221_3221_2110u64 >> (4 * nib)) as u32 & 0xf;
        }
        if U {
            // δ/r is largest where δ is (every active δ > 0).
            let top = active.select(delta, Fe::zero());
            for g in 0..EVAL_W {
                acc.mo_u = acc.mo_u.max(top.part(g));
            }
        } else {
            // Largest δ/r_min as a fraction, without a division, in pair order.
            let rmin = ri.min(rj);
            for g in 0..EVAL_W {
                let (dl, rm) = (delta.part(g).to_array(), rmin.part(g).to_array());
                for l in 0..4 {
                    if (bits >> (4 * g + l)) & 1 != 0 && dl[l] * acc.mo_den > acc.mo_num * rm[l] {
                        (acc.mo_num, acc.mo_den) = (dl[l], rm[l]);
                    }
                }
            }
        }
        if F::ENERGY {
            let [damping, friction, rolling] = out.dissipated;
            let e = active.select_v(
                Ve {
                    x: damping,
                    y: friction,
                    z: rolling,
                },
                neg0,
            );
            for g in 0..EVAL_W {
                for el in e.part(g).lanes() {
                    acc.diss += el;
                }
                let u = out.stored.part(g).to_array();
                for (l, u) in u.iter().enumerate() {
                    if (bits >> (4 * g + l)) & 1 != 0 {
                        acc.stored += u;
                    }
                }
            }
        }
        let f = active.select_v(out.force, neg0);
        let t = active.select_v(arm.scale(rci) + out.rolling_torque, neg0);
        // The group index also picks the part of `f` and `t`.
        #[allow(clippy::needless_range_loop)]
        for g in 0..EVAL_W {
            let (fl, tl) = (f.part(g).lanes(), t.part(g).lanes());
            for l in 0..4 {
                acc.sums.add::<U>(li[g][l], fl[l], tl[l], ctx);
            }
        }
    }
    let rest = b.len - end;
    for e in 0..rest {
        *b.k.get_unchecked_mut(e) = *b.k.get_unchecked(end + e);
        *b.row.get_unchecked_mut(e) = *b.row.get_unchecked(end + e);
    }
    b.len = rest;
}

/// The force and torque sums of the row in hand, as (x, y, z, 0) (rows
/// come in ascending order). No branch on a change of row: each lane first
/// stores the sums in hand to their row (a partial sum is overwritten by a
/// later store) and starts a new row's sums from its gravity and zero
/// torque, as the chunk's rows were set up, by a select.
struct RowSums {
    row: usize,
    f: F4,
    t: F4,
}

impl RowSums {
    /// Sums for row `i` with no pair added yet.
    ///
    /// # Safety
    /// `i` is a row of the chunk (< n): [`Self::flush`] stores to it.
    #[inline(always)]
    unsafe fn new<const U: bool>(i: usize, ctx: &PairCtx) -> Self {
        RowSums {
            row: i,
            f: Self::weight::<U>(i, ctx),
            t: F4::zero(),
        }
    }
    /// Gravity on particle `i` \[N\], computed as `pair_rows_lanes` sets it.
    #[inline(always)]
    unsafe fn weight<const U: bool>(i: usize, ctx: &PairCtx) -> F4 {
        let w = if U {
            ctx.u.weight
        } else {
            ctx.g / *ctx.inv_m.get_unchecked(i)
        };
        F4::load3(w.as_ptr())
    }
    /// Adds a lane's force and torque to row `i`.
    #[inline(always)]
    unsafe fn add<const U: bool>(&mut self, i: usize, f: F4, t: F4, ctx: &PairCtx) {
        self.flush(ctx);
        let new = M4::splat(i != self.row);
        self.f = new.select(Self::weight::<U>(i, ctx), self.f) + f;
        self.t = new.select(F4::zero(), self.t) + t;
        self.row = i;
    }
    /// Writes the sums in hand to their row.
    #[inline(always)]
    unsafe fn flush(&self, ctx: &PairCtx) {
        self.f.store3(ctx.force.at(self.row).as_mut_ptr());
        self.t.store3(ctx.torque.at(self.row).as_mut_ptr());
    }
}
