//! Pass 2 over one chunk of particles: the reactions of their pairs in
//! transposed order, then their body contacts (and, fused, the next
//! step's kick–drift).

use super::{kick_drift_chunk, stored_after, KickCtx};
use crate::body::Body;
use crate::contact::PairCoeffs;
use crate::contact::{self, ContactGeometry, Features};
use crate::geometry::SurfaceContact;
use crate::world::raw::Ptr;
use crate::world::{BodySlot, ChunkAcc, BODY_SLOTS, CHUNK, V3};

const MAX_EMIT: usize = 16;

/// Transposed entries pass 2 adds per particle without a loop test (a
/// particle has 3.1 on average in a settled bed; more take a loop); 4 was
/// chosen over 3 and 6 by `cosim bench dem --particles 10000`.
const UNROLLED_REACTIONS: usize = 4;

/// Everything pass 2 reads and writes.
pub(in crate::world) struct GatherCtx<'a> {
    pub(in crate::world) n: usize,
    pub(in crate::world) dt: f64,
    pub(in crate::world) nb: usize,
    pub(in crate::world) acc: Ptr<ChunkAcc>,
    pub(in crate::world) cw: Ptr<[V3; 2]>,
    pub(in crate::world) near: &'a [u64],
    pub(in crate::world) always: u64,
    pub(in crate::world) cullable: u64,
    pub(in crate::world) force: Ptr<V3>,
    pub(in crate::world) torque: Ptr<V3>,
    pub(in crate::world) slots: Ptr<[BodySlot; BODY_SLOTS]>,
    pub(in crate::world) trans_ptr: &'a [u32],
    pub(in crate::world) trans_pair: &'a [u32],
    /// Reactions, two slots past the pairs holding NO_REACTION (`spare` is
    /// the first).
    pub(in crate::world) fj: Ptr<V3>,
    pub(in crate::world) tj: Ptr<V3>,
    pub(in crate::world) spare: usize,
    pub(in crate::world) pos: Ptr<V3>,
    pub(in crate::world) vel: Ptr<V3>,
    pub(in crate::world) omega: Ptr<V3>,
    pub(in crate::world) radius: &'a [f64],
    pub(in crate::world) inv_m: &'a [f64],
    pub(in crate::world) bodies: &'a [Body],
    pub(in crate::world) body_gap: &'a [f64],
    pub(in crate::world) body_bound: &'a [f64],
    pub(in crate::world) bcoef: &'a [PairCoeffs],
    /// The next step's kick–drift, fused (see
    /// [`World::compute_forces`](crate::world::World::compute_forces)).
    pub(in crate::world) kick: Option<KickCtx>,
}

/// [`gather_chunk`] compiled for AVX (see [`pair_rows_avx`](super::pair_rows_avx)).
///
/// # Safety
/// As [`gather_chunk`] (`_avx` proves that the CPU supports AVX).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub(in crate::world) unsafe fn gather_chunk_avx<F: Features>(
    _avx: super::Avx,
    ctx: &GatherCtx,
    ch: usize,
) {
    gather_chunk::<F, true>(ctx, ch)
}

/// Calls `add` with the reaction slot of each of a particle's transposed
/// entries `q0..q1`, in order: a fixed number of entries, the ones past
/// the particle's giving the spare slot (which holds NO_REACTION), so there
/// is no branch on how many it has, which varies from particle to
/// particle; then the rare rest.
///
/// # Safety
/// `q0..q1` lie in `trans_pair`, whose entries are pair indices < `spare`.
#[inline(always)]
unsafe fn each_reaction(
    trans_pair: &[u32],
    spare: usize,
    q0: usize,
    q1: usize,
    mut add: impl FnMut(usize),
) {
    if let Some(last) = trans_pair.len().checked_sub(1) {
        for l in 0..UNROLLED_REACTIONS {
            let q = q0 + l;
            let k = *trans_pair.get_unchecked(q.min(last)) as usize;
            add(if q < q1 { k } else { spare });
        }
    }
    for q in q0 + UNROLLED_REACTIONS..q1 {
        add(*trans_pair.get_unchecked(q) as usize);
    }
}

/// Particle `i`'s force and torque after its pair sums (pass 1) plus the
/// reactions of its transposed entries `q0..q1`, as the portable loop of
/// [`gather_chunk`] adds them: the same adds per component, three lanes of
/// one register each (the fourth, the next stored x, is discarded), which
/// is why the reaction arrays have a second slot past the pairs.
///
/// # Safety
/// As [`gather_chunk`]; the CPU supports AVX.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn reactions_avx(ctx: &GatherCtx, i: usize, q0: usize, q1: usize) -> (V3, V3) {
    use crate::simd::F4;
    let (fj, tj) = (ctx.fj.0 as *const f64, ctx.tj.0 as *const f64);
    let mut f = F4::load3(ctx.force.at(i).as_ptr());
    let mut t = F4::load3(ctx.torque.at(i).as_ptr());
    each_reaction(ctx.trans_pair, ctx.spare, q0, q1, |k| {
        f += F4::load4(fj.add(3 * k));
        t += F4::load4(tj.add(3 * k));
    });
    let (f, t) = (f.to_array(), t.to_array());
    (V3::new(f[0], f[1], f[2]), V3::new(t[0], t[1], t[2]))
}

/// Pass 2 over the particles of chunk `ch`: adds the reactions of its
/// pairs in transposed order (−0 for pairs not active) and evaluates the
/// body contacts.
///
/// # Safety
/// Array lengths as asserted in
/// [`World::force_passes`](crate::world::World::force_passes); chunks run
/// concurrently write disjoint particles and their own accumulators.
#[inline(always)]
pub(in crate::world) unsafe fn gather_chunk<F: Features, const AVX: bool>(
    ctx: &GatherCtx,
    ch: usize,
) {
    let GatherCtx {
        n,
        dt,
        nb,
        acc,
        cw,
        near,
        always,
        cullable,
        force,
        torque,
        slots,
        trans_ptr,
        trans_pair,
        fj,
        tj,
        spare,
        pos,
        vel,
        omega,
        radius,
        inv_m,
        bodies,
        body_gap,
        body_bound,
        bcoef,
        kick,
    } = *ctx;
    let a = acc.at(ch);
    for b in 0..nb {
        *cw.at(ch * nb + b) = [V3::zeros(); 2];
    }
    let mut d = a.diss;
    let mut mo = a.max_overlap_ratio;
    let mut active = a.active;
    let mut wb = 0.0;
    let mut stored = a.stored;
    let mut finite_probe = V3::zeros();
    for i in ch * CHUNK..((ch + 1) * CHUNK).min(n) {
        let (q0, q1) = (
            *trans_ptr.get_unchecked(i) as usize,
            *trans_ptr.get_unchecked(i + 1) as usize,
        );
        let (mut f, mut t) = if AVX {
            #[cfg(target_arch = "x86_64")]
            {
                reactions_avx(ctx, i, q0, q1)
            }
            #[cfg(not(target_arch = "x86_64"))]
            unreachable!()
        } else {
            let (mut f, mut t) = (*force.at(i), *torque.at(i));
            each_reaction(trans_pair, spare, q0, q1, |k| {
                f += fj.get(k);
                t += tj.get(k);
            });
            (f, t)
        };
        let mask = always | (*near.get_unchecked(i) & cullable);
        // Bodies from index 64 on are never culled.
        if nb > 0 && (mask != 0 || nb > 64) {
            let old: &[BodySlot; BODY_SLOTS] = slots.at(i);
            let mut new = [BodySlot::default(); BODY_SLOTS];
            let mut used = 0usize;
            let (x, r) = (*pos.at(i), radius[i]);
            for (b, body) in bodies.iter().enumerate() {
                if b < 64 && (mask >> b) & 1 == 0 {
                    continue;
                }
                let st = &body.state;
                let rel = x - st.pose.position;
                let bound = body_bound[b];
                if rel.norm_squared() > (bound + r + body_gap[b]).powi(2) {
                    continue;
                }
                let local = st.pose.orientation.inverse_transform_vector(&rel);
                let mut buf = [None::<SurfaceContact>; MAX_EMIT];
                let mut ne = 0usize;
                body.surface
                    .sphere_contacts(&local, r, body_gap[b], &mut |sc| {
                        if ne < MAX_EMIT {
                            buf[ne] = Some(sc);
                            ne += 1;
                        }
                    });
                for sc in buf.iter().take(ne).flatten() {
                    let key = ((b as u64) << 32) | sc.feature as u64;
                    let mut h = old
                        .iter()
                        .find(|s| s.key == key)
                        .map(|s| s.hist)
                        .unwrap_or_default();
                    let ns = st.pose.orientation * sc.normal;
                    let nrm = -ns;
                    let delta = sc.overlap;
                    let rc = r - 0.5 * delta;
                    let pc = x + nrm * rc;
                    let vb = st.point_velocity(&pc);
                    let (vi, wi) = (*vel.at(i), *omega.at(i));
                    let v_rel = vi + (wi * rc).cross(&nrm) - vb;
                    let geom = ContactGeometry {
                        n: nrm,
                        delta,
                        r_eff: sc.effective_radius(r),
                        m_eff: 1.0 / inv_m[i],
                        v_rel,
                        w_rel: wi - st.angular_velocity,
                        rolling_inertia: 1.4 * r * r / inv_m[i],
                    };
                    let out = contact::resolve::<F>(&bcoef[b], &geom, &mut h, dt);
                    if !out.active {
                        continue;
                    }
                    active += 1;
                    mo = mo.max(delta / r);
                    f += out.force;
                    t += nrm.cross(&out.tangential) * rc + out.rolling_torque;
                    let w = cw.at(ch * nb + b);
                    w[0] -= out.force;
                    w[1] += (pc - st.pose.position).cross(&(-out.force)) - out.rolling_torque;
                    if F::ENERGY {
                        d[0] += out.dissipated_damping;
                        d[1] += out.dissipated_friction;
                        d[2] += out.dissipated_rolling;
                        d[3] += out.dissipated_adhesion;
                        wb += out.force.dot(&vb) * dt
                            + out.rolling_torque.dot(&st.angular_velocity) * dt;
                    }
                    if used < BODY_SLOTS {
                        new[used] = BodySlot { key, hist: h };
                        used += 1;
                        if F::ENERGY {
                            stored += stored_after::<F>(&bcoef[b], &geom, &h);
                        }
                    }
                }
            }
            *slots.at(i) = new;
        }
        // x − x is 0 for finite x and NaN otherwise, and NaN stays.
        #[allow(clippy::eq_op)]
        {
            finite_probe += (f - f) + (t - t);
        }
        *force.at(i) = f;
        *torque.at(i) = t;
    }
    a.diss = d;
    a.max_overlap_ratio = mo;
    a.active = active;
    a.work_bodies = wb;
    a.stored = stored;
    a.nonfinite = finite_probe != V3::zeros();
    if let Some(k) = &kick {
        (a.work_gravity, a.max_disp2) = kick_drift_chunk::<F, true>(k, ch);
    }
}
