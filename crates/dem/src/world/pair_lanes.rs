//! Pass 1 with four contacts per AVX instruction (Hertz–Mindlin with
//! tangential history, CDT rolling or none, no energy tracking).
//!
//! Three stages per batch of up to [`BATCH`] touching pairs of consecutive
//! rows, with the same results as [`super::pair_rows`]:
//! 1. scalar, over the listed pairs in row order: the distance test (a pair
//!    that does not touch is reset as in `pair_rows`), and the inputs of a
//!    touching pair copied into lane arrays (x_j − x_i, |x_j − x_i|²,
//!    v_i − v_j, ω_i, ω_j, ξ, radii and 1/m); each row's force starts at its
//!    weight;
//! 2. [`resolve4`] over the batch, four contacts per instruction;
//! 3. scalar, in pair order: each active pair's force and torque added to
//!    its row (so every row sums gravity, then its pairs in order, as
//!    `pair_rows` does), its reaction and history stored.

use super::{PairCtx, CHUNK, V3};
use crate::contact::lanes::{resolve4, Coeffs4, Geometry4};
use crate::contact::{ConstantDirectionalTorque, Features, HertzMindlin, NoRolling};
use crate::simd::{F4, V4};
use std::any::TypeId;

/// Touching pairs per batch (a multiple of 4).
const BATCH: usize = 64;

/// Lane arrays of one batch.
#[repr(C, align(32))]
struct Batch {
    d: [[f64; BATCH]; 3],
    d2: [f64; BATCH],
    dv: [[f64; BATCH]; 3],
    wi: [[f64; BATCH]; 3],
    wj: [[f64; BATCH]; 3],
    xi: [[f64; BATCH]; 3],
    ri: [f64; BATCH],
    rj: [f64; BATCH],
    mi: [f64; BATCH],
    mj: [f64; BATCH],
    force: [[f64; BATCH]; 3],
    torque_i: [[f64; BATCH]; 3],
    torque_j: [[f64; BATCH]; 3],
    xi_new: [[f64; BATCH]; 3],
    delta: [f64; BATCH],
    pair: [u32; BATCH],
    row: [u32; BATCH],
    /// Bit c set when contact c is active.
    active: u64,
    len: usize,
}

/// Whether `F` has a lane kernel, and with rolling (`Some(true)`) or not.
pub(super) fn lane_rolling<F: Features>() -> Option<bool> {
    let hm = TypeId::of::<F::Normal>() == TypeId::of::<HertzMindlin>();
    let rolling = TypeId::of::<F::Rolling>();
    if !hm || F::ENERGY {
        None
    } else if rolling == TypeId::of::<ConstantDirectionalTorque>() {
        Some(true)
    } else if rolling == TypeId::of::<NoRolling>() {
        Some(false)
    } else {
        None
    }
}

/// Running reductions of one chunk (as in `pair_rows`).
struct Acc {
    mo_num: f64,
    mo_den: f64,
    active: u32,
}

/// [`super::pair_rows`] for the feature sets of [`lane_rolling`]: `ROLL`
/// as it returns, `U` as in `pair_rows`.
///
/// # Safety
/// As `pair_rows`; the CPU supports AVX.
#[target_feature(enable = "avx")]
pub(super) unsafe fn pair_rows_lanes<const U: bool, const ROLL: bool>(
    ctx: &PairCtx,
    ch: usize,
) -> ([f64; 4], f64, u32) {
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
        on,
        force,
        torque,
        g,
        u,
        ..
    } = *ctx;
    let coeffs = Coeffs4::new(&ctx.c, ctx.dt);
    // SAFETY: every field is a number; zero is valid.
    let mut b: Batch = std::mem::zeroed();
    let mut acc = Acc {
        mo_num: 0.0,
        mo_den: 1.0,
        active: 0,
    };
    for i in ch * CHUNK..((ch + 1) * CHUNK).min(n) {
        // SAFETY: i < n; row_ptr has n + 1 entries; partners < n.
        let xi_i = *pos.get_unchecked(i);
        let (ri, mi) = if U {
            (u.r, u.inv_m)
        } else {
            (*radius.get_unchecked(i), *inv_m.get_unchecked(i))
        };
        let (vi, wi) = (*vel.get_unchecked(i), *omega.get_unchecked(i));
        *force.at(i) = if U { u.weight } else { g / mi };
        *torque.at(i) = V3::zeros();
        let (k0, k1) = (
            *row_ptr.get_unchecked(i) as usize,
            *row_ptr.get_unchecked(i + 1) as usize,
        );
        for k in k0..k1 {
            let j = *partner.get_unchecked(k) as usize;
            let pj = *pos.get_unchecked(j);
            let rj = if U { ri } else { *radius.get_unchecked(j) };
            let dvec = pj - xi_i;
            let dist2 = dvec.norm_squared();
            let cut2 = if U {
                u.cut2
            } else {
                let cut = ri + rj;
                cut * cut
            };
            let on_k = on.at(k);
            if dist2 >= cut2 {
                if *on_k != 0 {
                    *on_k = 0;
                    *xi.at(k) = V3::zeros();
                }
                continue;
            }
            let c = b.len;
            let dv = vi - *vel.get_unchecked(j);
            let wj = *omega.get_unchecked(j);
            let h = if *on_k != 0 { *xi.at(k) } else { V3::zeros() };
            for a in 0..3 {
                *b.d[a].get_unchecked_mut(c) = dvec[a];
                *b.dv[a].get_unchecked_mut(c) = dv[a];
                *b.wi[a].get_unchecked_mut(c) = wi[a];
                *b.wj[a].get_unchecked_mut(c) = wj[a];
                *b.xi[a].get_unchecked_mut(c) = h[a];
            }
            *b.d2.get_unchecked_mut(c) = dist2;
            if !U {
                *b.ri.get_unchecked_mut(c) = ri;
                *b.rj.get_unchecked_mut(c) = rj;
                *b.mi.get_unchecked_mut(c) = mi;
                *b.mj.get_unchecked_mut(c) = *inv_m.get_unchecked(j);
            }
            *b.pair.get_unchecked_mut(c) = k as u32;
            *b.row.get_unchecked_mut(c) = i as u32;
            b.len = c + 1;
            if b.len == BATCH {
                flush::<U, ROLL>(&mut b, ctx, &coeffs, &mut acc);
            }
        }
    }
    if b.len > 0 {
        flush::<U, ROLL>(&mut b, ctx, &coeffs, &mut acc);
    }
    if U {
        acc.mo_den = u.r;
    }
    ([0.0; 4], acc.mo_num / acc.mo_den, acc.active)
}

/// Stages 2 and 3 (one copy, out of line: the collecting loop keeps its
/// registers).
#[target_feature(enable = "avx")]
#[inline(never)]
unsafe fn flush<const U: bool, const ROLL: bool>(
    b: &mut Batch,
    ctx: &PairCtx,
    c: &Coeffs4,
    acc: &mut Acc,
) {
    evaluate::<U, ROLL>(b, ctx, c);
    apply::<U>(b, ctx, acc);
}

/// Stage 2: the contact law over the batch's lanes (the lanes past `len`
/// hold stale or zero inputs; their results are not used).
#[inline(always)]
unsafe fn evaluate<const U: bool, const ROLL: bool>(b: &mut Batch, ctx: &PairCtx, c: &Coeffs4) {
    let u = ctx.u;
    let half = F4::splat(0.5);
    b.active = 0;
    for at in (0..b.len).step_by(4) {
        let d = V4::load(&b.d, at);
        let dist = F4::load(b.d2.as_ptr().add(at)).sqrt();
        let (ri, rj, mi, mj) = if U {
            let (r, m) = (F4::splat(u.r), F4::splat(u.inv_m));
            (r, r, m, m)
        } else {
            (
                F4::load(b.ri.as_ptr().add(at)),
                F4::load(b.rj.as_ptr().add(at)),
                F4::load(b.mi.as_ptr().add(at)),
                F4::load(b.mj.as_ptr().add(at)),
            )
        };
        let nrm = d.scale(F4::splat(1.0) / dist);
        let delta = ri + rj - dist;
        let (rci, rcj) = (ri - half * delta, rj - half * delta);
        let (wi, wj) = (V4::load(&b.wi, at), V4::load(&b.wj, at));
        let v_rel = V4::load(&b.dv, at) + (wi.scale(rci) + wj.scale(rcj)).cross(nrm);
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
                F4::splat(1.0) / (mi + mj)
            },
            v_rel,
            w_rel: wi - wj,
            rolling_inertia: if !ROLL {
                F4::zero()
            } else if U {
                F4::splat(u.rolling_inertia)
            } else {
                // super::rolling_inertia for a law without rolling state.
                let (a1, a2) = (ri * ri * mj, rj * rj * mi);
                F4::splat(1.4) * ri * ri * rj * rj / (a1 + a2)
            },
        };
        let out = resolve4::<ROLL>(c, &geom, V4::load(&b.xi, at));
        let arm = nrm.cross(out.tangential);
        out.force.store(&mut b.force, at);
        (arm.scale(rci) + out.rolling_torque).store(&mut b.torque_i, at);
        (arm.scale(rcj) - out.rolling_torque).store(&mut b.torque_j, at);
        out.xi.store(&mut b.xi_new, at);
        delta.store(b.delta.as_mut_ptr().add(at));
        b.active |= (out.active.bits() as u64) << at;
    }
}

/// Stage 3: each contact of the batch in order, as the end of the pair
/// loop of `pair_rows`; empties the batch.
#[inline(always)]
unsafe fn apply<const U: bool>(b: &mut Batch, ctx: &PairCtx, acc: &mut Acc) {
    let (xi, on, fj, tj, force, torque) = (ctx.xi, ctx.on, ctx.fj, ctx.tj, ctx.force, ctx.torque);
    let col = |a: &[[f64; BATCH]; 3], c: usize| {
        V3::new(
            *a[0].get_unchecked(c),
            *a[1].get_unchecked(c),
            *a[2].get_unchecked(c),
        )
    };
    // The sums of the row in hand (rows come in ascending order).
    let mut row = usize::MAX;
    let (mut f_i, mut t_i) = (V3::zeros(), V3::zeros());
    for c in 0..b.len {
        let k = *b.pair.get_unchecked(c) as usize;
        if (b.active >> c) & 1 == 0 {
            *xi.at(k) = V3::zeros();
            *on.at(k) = 0;
            continue;
        }
        let i = *b.row.get_unchecked(c) as usize;
        if i != row {
            if row != usize::MAX {
                *force.at(row) = f_i;
                *torque.at(row) = t_i;
            }
            row = i;
            (f_i, t_i) = (*force.at(i), *torque.at(i));
        }
        let f = col(&b.force, c);
        f_i += f;
        t_i += col(&b.torque_i, c);
        *fj.at(k) = -f;
        *tj.at(k) = col(&b.torque_j, c);
        *xi.at(k) = col(&b.xi_new, c);
        *on.at(k) = 1;
        acc.active += 1;
        let delta = *b.delta.get_unchecked(c);
        if U {
            acc.mo_num = acc.mo_num.max(delta);
        } else {
            let rm = b.ri.get_unchecked(c).min(*b.rj.get_unchecked(c));
            if delta * acc.mo_den > acc.mo_num * rm {
                (acc.mo_num, acc.mo_den) = (delta, rm);
            }
        }
    }
    if row != usize::MAX {
        *force.at(row) = f_i;
        *torque.at(row) = t_i;
    }
    b.len = 0;
}
