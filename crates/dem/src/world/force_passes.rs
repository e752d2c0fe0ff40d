//! The force passes of a step: pass 1 over the pairs and pass 2 over the
//! particles, chunk by chunk in the order of the schedule (or as a group
//! of steps), and the sums of their per-chunk results.

#[cfg(target_arch = "x86_64")]
use super::kernels::pair_lanes;
use super::kernels::{
    avx_available, gather_chunk, pair_rows, GatherCtx, KickCtx, PairCtx, UniformPair,
};
#[cfg(target_arch = "x86_64")]
use super::kernels::{gather_chunk_avx, pair_rows_avx};
use super::raw::Ptr;
use super::{wavefront, ChunkAcc, World, CHUNK, V3};
use crate::contact::{Features, NormalLaw, RollingLaw};
use crate::stability::StabilityError;

impl World {
    /// Passes 1 and 2 at the current positions/velocities, chunk by chunk
    /// in the order of [`Schedule`](super::schedule::Schedule). Pass 1
    /// ([`pair_rows`]) takes the pairs by rows of i: the force/torque on i
    /// goes straight into particle i (gravity first, then the row in
    /// order), the reaction on j into the pair's slot. Pass 2 ([`gather_chunk`]) adds the reactions and the
    /// body contacts; with `fuse` it also gives each particle, once its
    /// force is complete, this step's second half kick and the next step's
    /// first half kick and drift (the next step's kick–drift pass, done
    /// while the chunk is in cache: bitwise the same operations).
    pub(super) fn compute_forces<F: Features>(&mut self, fuse: bool) -> Result<(), StabilityError> {
        self.force_passes::<F>(fuse, 1, false);
        self.finish_step::<F>(fuse, None)
    }

    /// Passes 1 and 2 of [`Self::compute_forces`] for `fronts` steps: one
    /// in the order of [`Schedule`](super::schedule::Schedule), results in `chunk_acc` and
    /// `chunk_wrench`; more as a group on one thread (see [`wavefront`]),
    /// each step fused, results per front in `wave`, which first saves the
    /// state where `save`.
    pub(super) fn force_passes<F: Features>(&mut self, fuse: bool, fronts: usize, save: bool) {
        let dt = self.config.dt;
        let n = self.particles.len();
        self.ensure_chunks();
        let nb = self.bodies.len();
        let nc = self.chunk_acc.len();
        let g = V3::from(self.config.gravity);
        let uniform = if self.uniform_kernel {
            self.uniform
        } else {
            None
        };
        let u = uniform.unwrap_or((1.0, 1.0));
        let is_uniform = uniform.is_some();
        let avx = if self.simd_kernel {
            avx_available()
        } else {
            None
        };
        // Four contacts per instruction where `F` has a lane kernel.
        #[cfg(target_arch = "x86_64")]
        let lanes = avx.filter(|_| pair_lanes::has_lane_kernel::<F>());
        #[cfg(not(target_arch = "x86_64"))]
        let lanes = avx;
        let gap = F::Normal::separation_gap(&self.pp_coeffs, 0.5 * self.rmax);
        let (ps, pr) = (&mut self.particles, &mut self.pairs);
        let k = KickCtx::of(ps, dt, g);
        let np = pr.list.partner.len();
        assert!(pr.list.row_ptr.len() == n + 1 && pr.list.trans_ptr.len() == n + 1);
        assert!(pr.list.pair_row.len() == np && pr.list.chunk_reach.len() == nc);
        assert!(pr.xi.len() == np && pr.on.len() == np);
        // Two slots past the pairs: NO_REACTION for pass 2's unrolled loop,
        // and the fourth lane of its load of the last.
        assert!(pr.fj.len() == np + 2 && pr.tj.len() == np + 2);
        assert!(!F::Rolling::HAS_STATE || pr.roll.len() == np);
        assert!(!F::Normal::COHESIVE || pr.bonded.len() == np);
        assert!(ps.body_slots.len() == n && ps.radius.len() == n && self.body_near.len() == n);
        let (fj, tj) = (Ptr(pr.fj.as_mut_ptr()), Ptr(pr.tj.as_mut_ptr()));
        let pctx = PairCtx {
            n,
            row_ptr: &pr.list.row_ptr[..],
            partner: &pr.list.partner[..],
            pair_row: &pr.list.pair_row[..],
            pos: k.pos,
            vel: k.vel,
            omega: k.omega,
            radius: &ps.radius[..],
            inv_m: &ps.inv_mass[..],
            xi: Ptr(pr.xi.as_mut_ptr()),
            roll: Ptr(pr.roll.as_mut_ptr()),
            bonded: Ptr(pr.bonded.as_mut_ptr()),
            fj,
            tj,
            on: Ptr(pr.on.as_mut_ptr()),
            force: k.force,
            torque: k.torque,
            c: self.pp_coeffs,
            gap,
            g,
            dt,
            u: UniformPair::new::<F>(u.0, u.1, g),
        };
        let all_bodies: u64 = if nb >= 64 { u64::MAX } else { (1u64 << nb) - 1 };
        let acc = Ptr(self.chunk_acc.as_mut_ptr());
        let gctx = GatherCtx {
            n,
            dt,
            nb,
            acc,
            cw: Ptr(self.chunk_wrench.as_mut_ptr()),
            near: &self.body_near[..],
            always: all_bodies & !self.body_cullable,
            cullable: self.body_cullable,
            force: k.force,
            torque: k.torque,
            slots: Ptr(ps.body_slots.as_mut_ptr()),
            trans_ptr: &pr.list.trans_ptr[..],
            trans_pair: &pr.list.trans_pair[..],
            fj,
            tj,
            spare: np,
            pos: k.pos,
            vel: k.vel,
            omega: k.omega,
            radius: &ps.radius[..],
            inv_m: &ps.inv_mass[..],
            bodies: &self.bodies[..],
            body_gap: &self.body_gaps[..],
            body_bound: &self.body_bounds[..],
            bcoef: &self.body_coeffs[..],
            kick: fuse.then_some(k),
        };
        let pass1 = |acc: Ptr<ChunkAcc>, ch: usize| {
            // SAFETY: each chunk writes only its own accumulator, the force
            // and torque of its own rows and the pair slots of its own rows;
            // it reads the kinematics of chunks whose pass 2 the schedule
            // has not run; array lengths were checked above; the AVX
            // kernels run only with the token that proves the CPU has AVX.
            let a = unsafe { acc.at(ch) };
            let (d, mo, active, stored) = unsafe {
                #[cfg(target_arch = "x86_64")]
                use pair_lanes::pair_rows_lanes as lanes4;
                match (lanes, is_uniform, avx) {
                    #[cfg(target_arch = "x86_64")]
                    (Some(t), true, _) => lanes4::<F, true>(t, &pctx, ch),
                    #[cfg(target_arch = "x86_64")]
                    (Some(t), false, _) => lanes4::<F, false>(t, &pctx, ch),
                    #[cfg(target_arch = "x86_64")]
                    (None, true, Some(t)) => pair_rows_avx::<F, true>(t, &pctx, ch),
                    #[cfg(target_arch = "x86_64")]
                    (None, false, Some(t)) => pair_rows_avx::<F, false>(t, &pctx, ch),
                    (_, true, _) => pair_rows::<F, true>(&pctx, ch),
                    (_, false, _) => pair_rows::<F, false>(&pctx, ch),
                }
            };
            a.diss = d;
            a.max_overlap_ratio = mo;
            a.active = active;
            a.stored = stored;
        };
        let gather = |gctx: &GatherCtx, ch: usize| {
            // SAFETY: each chunk writes only its own accumulators, body
            // wrench slots and particles, after pass 1 of every chunk with
            // a pair into it; lengths as asserted above.
            unsafe {
                #[cfg(target_arch = "x86_64")]
                if let Some(t) = avx {
                    gather_chunk_avx::<F>(t, gctx, ch);
                    return;
                }
                gather_chunk::<F, false>(gctx, ch)
            }
        };
        let reach = &pr.list.chunk_reach[..];
        if fronts == 1 {
            self.schedule
                .plan(reach, &pr.list.row_ptr, CHUNK, rayon::current_num_threads());
            self.schedule
                .run(reach, &|ch| pass1(acc, ch), &|ch| gather(&gctx, ch));
            return;
        }
        assert!(fuse && nb <= 64 && gctx.always == 0);
        let w = &mut self.wave;
        w.prepare(
            fronts,
            n,
            np,
            nc,
            nb,
            F::Rolling::HAS_STATE,
            F::Normal::COHESIVE,
            save,
        );
        let (wacc, wcw) = (w.acc.as_mut_ptr(), w.wrench.as_mut_ptr());
        let lag = wavefront::lag(reach);
        for c in 0..nc + (fronts - 1) * lag {
            for f in 0..fronts {
                let Some(ch) = c.checked_sub(f * lag) else {
                    break;
                };
                if ch >= nc {
                    continue;
                }
                // SAFETY: front f's regions lie inside the prepared
                // buffers; front 0 saves each chunk before any pass of the
                // group touches it; the order of the fronts is that of
                // separate steps for every chunk (module documentation of
                // `wavefront`).
                unsafe {
                    if f == 0 && save {
                        w.save_chunk(&pctx, &gctx, ch);
                    }
                    let fa = Ptr(wacc.add(f * nc));
                    let fg = GatherCtx {
                        acc: fa,
                        cw: Ptr(wcw.add(f * nc * nb.max(1))),
                        ..gctx
                    };
                    pass1(fa, ch);
                    gather(&fg, ch);
                }
            }
        }
        wavefront::fence();
    }

    /// Sums the chunks' results of the step just passed (front `front` of a
    /// group, else `chunk_acc` and `chunk_wrench`) into the bodies'
    /// wrenches, the ledger and the diagnostics; fails on non-finite
    /// forces.
    pub(super) fn finish_step<F: Features>(
        &mut self,
        fuse: bool,
        front: Option<usize>,
    ) -> Result<(), StabilityError> {
        let dt = self.config.dt;
        let nb = self.bodies.len();
        let nc = self.chunk_acc.len();
        let (accs, wrench) = match front {
            Some(f) => self.wave.front(f, nc, nb),
            None => (&self.chunk_acc[..], &self.chunk_wrench[..]),
        };
        let mut active = 0usize;
        let mut mo = 0.0f64;
        let mut nonfinite = false;
        let mut d = [0.0; 4];
        let mut wb = 0.0;
        for a in accs {
            active += a.active as usize;
            mo = mo.max(a.max_overlap_ratio);
            nonfinite |= a.nonfinite;
            for (x, y) in d.iter_mut().zip(a.diss) {
                *x += y;
            }
            wb += a.work_bodies;
        }
        if nonfinite {
            return Err(StabilityError::NonFinite {
                step: self.steps + 1,
            });
        }
        for (b, body) in self.bodies.iter_mut().enumerate() {
            let mut fsum = V3::zeros();
            let mut tsum = V3::zeros();
            for ch in 0..nc {
                let w = wrench[ch * nb + b];
                fsum += w[0];
                tsum += w[1];
            }
            let acc = &mut body.wrench;
            acc.last_force = fsum;
            acc.last_torque = tsum;
            acc.impulse += fsum * dt;
            acc.angular_impulse += tsum * dt;
            acc.duration += dt;
            acc.peak = acc.peak.max(fsum.norm());
        }
        // Valid for the state the step ends in unless the next step's
        // drift was fused in.
        self.pass_stored = (F::ENERGY && !fuse).then(|| accs.iter().map(|a| a.stored).sum());
        if F::ENERGY {
            self.ledger.dissipated_damping += d[0];
            self.ledger.dissipated_friction += d[1];
            self.ledger.dissipated_rolling += d[2];
            self.ledger.dissipated_adhesion += d[3];
            self.ledger.work_bodies += wb;
        }
        self.diag.active_contacts = active;
        self.diag.max_overlap_ratio = mo;
        self.diag.rebuilds = self.rebuilds;
        self.diag.listed_pairs = self.pairs.list.len();
        Ok(())
    }
}
