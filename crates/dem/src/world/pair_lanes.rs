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
//! 2. [`resolve4`] over the batch, four touching pairs per instruction (the
//!    states of both particles gathered again, ξ loaded as is: it is zero
//!    where `on == 0`, the `PairStore` invariant), each pair's reaction
//!    (`NO_REACTION` when it is not active), history and flag stored, and
//!    each lane's force and torque added to its
//!    row in pair order, so every row sums gravity, then its pairs in order.
//!    A lane that is not active adds −0, which leaves a sum bitwise
//!    unchanged (x + (−0) = x, also for x = ±0): no branch on activity.
//!    With energy tracking each lane's (damping, friction, rolling, 0)
//!    dissipation is added to the chunk's ledger in pair order, as
//!    `pair_rows` adds them (an inactive lane adds −0 where `pair_rows`
//!    adds +0: the same, since a sum started at +0 is never −0), and each
//!    active lane's stored elastic energy to the chunk's, in pair order.

use super::{PairCtx, CHUNK, NO_REACTION, V3};
use crate::contact::lanes::{resolve4, Coeffs4, Geometry4};
use crate::contact::{ConstantDirectionalTorque, Features, HertzMindlin, NoRolling, RollingLaw};
use crate::simd::{F4, M4, V4};
use std::any::TypeId;

/// Whether `F` has a lane kernel: Hertz–Mindlin with CDT rolling or none.
pub(super) fn has_lane_kernel<F: Features>() -> bool {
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
    /// Dissipation ledger (damping, friction, rolling, adhesion) [J].
    diss: F4,
    /// Elastic energy stored in the chunk's pairs, in pair order [J].
    stored: f64,
    sums: RowSums,
}

/// [`super::pair_rows`] for the feature sets of [`has_lane_kernel`], `U`
/// as in `pair_rows`.
///
/// # Safety
/// As `pair_rows`; the CPU supports AVX; `has_lane_kernel::<F>()`.
#[target_feature(enable = "avx")]
pub(super) unsafe fn pair_rows_lanes<F: Features, const U: bool>(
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
    let c = Coeffs4::new(&ctx.c, ctx.dt);
    let (r0, r1) = (ch * CHUNK, ((ch + 1) * CHUNK).min(n));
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
        let d = V4::gather(pos, lj) - V4::gather(pos, li);
        let cut2 = if U {
            F4::splat(u.cut2)
        } else {
            let cut = F4::gather(radius.as_ptr(), li) + F4::gather(radius.as_ptr(), lj);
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
        for l in 0..4 {
            *b.k.get_unchecked_mut(len) = (k + l) as u32;
            *b.row.get_unchecked_mut(len) = li[l] as u32;
            len += (touching >> l) as usize & 1;
        }
        b.len = len;
        if len > BATCH - 4 {
            evaluate::<F, U>(&mut b, ctx, &c, &mut acc);
        }
    }
    if b.len > 0 {
        evaluate::<F, U>(&mut b, ctx, &c, &mut acc);
    }
    acc.sums.flush(ctx);
    let mo = if U {
        acc.mo_u.max_lane() / u.r
    } else {
        acc.mo_num / acc.mo_den
    };
    (acc.diss.to_array(), mo, acc.active, acc.stored)
}

/// Stage 2 over the batch, four pairs at a time (a last group of fewer
/// repeats its last pair; the repeats store the same values to the same
/// slot and add nothing); empties the batch.
#[target_feature(enable = "avx")]
#[inline(never)]
unsafe fn evaluate<F: Features, const U: bool>(
    b: &mut Batch,
    ctx: &PairCtx,
    c: &Coeffs4,
    acc: &mut Acc,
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
    let f64s = |p: super::Ptr<V3>| p.0 as *const f64;
    let (pos, vel, omega) = (f64s(pos), f64s(vel), f64s(omega));
    let (radius, inv_m) = (radius.as_ptr(), inv_m.as_ptr());
    let (xi, fj, tj) = (xi.0 as *mut f64, fj.0 as *mut f64, tj.0 as *mut f64);
    let half = F4::splat(0.5);
    let one = F4::splat(1.0);
    let neg0 = V4::splat(-0.0);
    for at in (0..b.len).step_by(4) {
        let valid = (1u32 << (b.len - at).min(4)) - 1;
        let (mut lk, mut li, mut lj) = ([0usize; 4], [0usize; 4], [0usize; 4]);
        for l in 0..4 {
            let e = (at + l).min(b.len - 1);
            lk[l] = *b.k.get_unchecked(e) as usize;
            li[l] = *b.row.get_unchecked(e) as usize;
            lj[l] = *partner.get_unchecked(lk[l]) as usize;
        }
        let d = V4::gather(pos, lj) - V4::gather(pos, li);
        let dist = d.norm_squared().sqrt();
        let (ri, rj, mi, mj) = if U {
            let (r, m) = (F4::splat(u.r), F4::splat(u.inv_m));
            (r, r, m, m)
        } else {
            (
                F4::gather(radius, li),
                F4::gather(radius, lj),
                F4::gather(inv_m, li),
                F4::gather(inv_m, lj),
            )
        };
        let nrm = d.scale(one / dist);
        let delta = ri + rj - dist;
        let (rci, rcj) = (ri - half * delta, rj - half * delta);
        let (wi, wj) = (V4::gather(omega, li), V4::gather(omega, lj));
        let dv = V4::gather(vel, li) - V4::gather(vel, lj);
        let v_rel = dv + (wi.scale(rci) + wj.scale(rcj)).cross(nrm);
        let geom = Geometry4 {
            n: nrm,
            delta,
            r_eff: if U {
                F4::splat(u.r_eff)
            } else {
                ri * rj / (ri + rj)
            },
            m_eff: if U {
                F4::splat(u.m_eff)
            } else {
                one / (mi + mj)
            },
            v_rel,
            w_rel: wi - wj,
            rolling_inertia: if !F::Rolling::ENABLED {
                F4::zero()
            } else if U {
                F4::splat(u.rolling_inertia)
            } else {
                // super::rolling_inertia for a law without rolling state.
                let (a1, a2) = (ri * ri * mj, rj * rj * mi);
                F4::splat(1.4) * ri * ri * rj * rj / (a1 + a2)
            },
        };
        let out = resolve4::<F>(c, &geom, V4::gather(xi, lk));
        let arm = nrm.cross(out.tangential);
        out.active.select_v(-out.force, neg0).scatter(fj, lk);
        out.active
            .select_v(arm.scale(rcj) - out.rolling_torque, neg0)
            .scatter(tj, lk);
        out.active.select_v(out.xi, V4::zero()).scatter(xi, lk);
        let bits = out.active.bits();
        for l in 0..4 {
            *on.at(lk[l]) = (bits >> l) as u8 & 1;
        }
        let bits = bits & valid;
        let active = F4::lane_mask(bits);
        acc.active += (0x4332_3221_3221_2110u64 >> (4 * bits)) as u32 & 0xf;
        if U {
            // δ/r is largest where δ is (every active δ > 0).
            acc.mo_u = acc.mo_u.max(active.select(delta, F4::zero()));
        } else {
            // Largest δ/r_min as a fraction, without a division, in pair order.
            let (dl, rm) = (delta.to_array(), ri.min(rj).to_array());
            for l in 0..4 {
                if (bits >> l) & 1 != 0 && dl[l] * acc.mo_den > acc.mo_num * rm[l] {
                    (acc.mo_num, acc.mo_den) = (dl[l], rm[l]);
                }
            }
        }
        if F::ENERGY {
            let [damping, friction, rolling] = out.dissipated;
            let e = active.select_v(
                V4 {
                    x: damping,
                    y: friction,
                    z: rolling,
                },
                neg0,
            );
            for el in e.lanes() {
                acc.diss += el;
            }
            let u = out.stored.to_array();
            for (l, u) in u.iter().enumerate() {
                if (bits >> l) & 1 != 0 {
                    acc.stored += u;
                }
            }
        }
        let fl = active.select_v(out.force, neg0).lanes();
        let tl = active
            .select_v(arm.scale(rci) + out.rolling_torque, neg0)
            .lanes();
        for l in 0..4 {
            acc.sums.add::<U>(li[l], fl[l], tl[l], ctx);
        }
    }
    b.len = 0;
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
    #[inline(always)]
    unsafe fn new<const U: bool>(i: usize, ctx: &PairCtx) -> Self {
        RowSums {
            row: i,
            f: Self::weight::<U>(i, ctx),
            t: F4::zero(),
        }
    }
    /// Gravity on particle `i` [N], computed as `pair_rows_lanes` sets it.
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
