//! One velocity Verlet step and `advance`: the kick–drift pass, the
//! rebuild check, the bodies' motion, the force passes, the deferred
//! second half kick, and the guard.

use super::kernels::kick_drift_chunk;
#[cfg(target_arch = "x86_64")]
use super::kernels::kick_drift_chunk_avx;
use super::kernels::{avx_available, KickCtx};
use super::raw::Ptr;
use super::{ChunkAcc, World, CHUNK, V3};
use crate::body::BodyMotion;
use crate::contact::Features;
use crate::energy::EnergyReport;
use crate::integrate::half_kick;
use crate::stability::StabilityError;
use rayon::prelude::*;

/// Diagnostics of the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepDiagnostics {
    /// Number of active particle–particle and particle–body contacts.
    pub active_contacts: usize,
    /// Largest overlap ÷ radius.
    pub max_overlap_ratio: f64,
    /// Neighbour-list rebuilds so far.
    pub rebuilds: u64,
    /// Steps so far.
    pub steps: u64,
    /// Pairs in the Verlet list.
    pub listed_pairs: usize,
}

impl World {
    /// Takes `n` steps. Coupled bodies move from their interval start state
    /// to their target over the `n` steps; each body's
    /// [`IntervalWrench`](crate::body::IntervalWrench) covers exactly these
    /// steps.
    pub fn advance(&mut self, n: usize) -> Result<(), StabilityError> {
        if self.clumps.is_some() {
            return dispatch!(self, advance_clumps(n));
        }
        if !self.forces_valid {
            self.rebuild();
            dispatch!(self, compute_forces(false))?;
            self.forces_valid = true;
        }
        for b in &mut self.bodies {
            b.wrench = Default::default();
        }
        let t0 = self.time;
        let dt = self.config.dt;
        // A state saved by an earlier advance may since have been changed
        // through the public arrays.
        self.wave.saved_valid = false;
        let mut k = 0;
        while k < n {
            let group = self.group_len(k, n);
            if group > 1 {
                match dispatch!(self, step_group(k, group, n, t0)) {
                    Ok(None) => {
                        k += group;
                        continue;
                    }
                    Ok(Some(from)) => {
                        k = from;
                        continue;
                    }
                    Err(e) => {
                        self.wave.saved_valid = false;
                        // The overlap check failed after a group's step:
                        // the state is not used further.
                        self.drifted = false;
                        return Err(e);
                    }
                }
            }
            let s = (k + 1) as f64 / n as f64;
            let t = t0 + (k + 1) as f64 * dt;
            let last = k + 1 == n;
            let r = dispatch!(self, step_impl(s, t, last));
            if r.is_err() {
                // A fused drift has only happened on a step that failed
                // with non-finite forces or the overlap check: the state is
                // not used further.
                self.drifted = false;
                if self.kick_pending {
                    self.finish_kick();
                }
            }
            r?;
            k += 1;
        }
        self.wave.saved_valid = false;
        for b in &mut self.bodies {
            if let BodyMotion::Coupled = b.motion {
                b.state = b.interval_end;
                b.interval_start = b.interval_end;
            }
        }
        Ok(())
    }

    pub(super) fn ensure_chunks(&mut self) {
        let n = self.particles.len();
        let nc = n.div_ceil(CHUNK).max(1);
        self.chunk_acc.resize(nc, ChunkAcc::default());
        self.chunk_wrench
            .resize(nc * self.bodies.len().max(1), [V3::zeros(); 2]);
    }

    /// Applies a pending second half kick (velocities at the full step).
    pub(super) fn finish_kick(&mut self) {
        let dt = self.config.dt;
        let ps = &mut self.particles;
        let (force, torque, inv_m, inv_i) = (&ps.force, &ps.torque, &ps.inv_mass, &ps.inv_inertia);
        ps.vel
            .par_chunks_mut(CHUNK)
            .zip(ps.omega.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (vc, wc))| {
                for (l, (v, w)) in vc.iter_mut().zip(wc.iter_mut()).enumerate() {
                    let i = c * CHUNK + l;
                    half_kick(v, &force[i], inv_m[i], dt);
                    half_kick(w, &torque[i], inv_i[i], dt);
                }
            });
        self.kick_pending = false;
    }

    /// One velocity Verlet step. The second half kick is deferred into the
    /// next step's first pass (same operations in the same order, so the
    /// result is bitwise that of separate passes) unless this is the `last`
    /// step of the `advance` or the guard needs full-step velocities.
    fn step_impl<F: Features>(&mut self, s: f64, t: f64, last: bool) -> Result<(), StabilityError> {
        let dt = self.config.dt;
        self.ensure_chunks();
        let half_skin2 = 0.25 * self.skin * self.skin;
        if !self.drifted {
            self.kick_drift_pass::<F>();
        }
        if self.chunk_acc.iter().any(|a| a.max_disp2.is_nan()) {
            return Err(StabilityError::NonFinite {
                step: self.steps + 1,
            });
        }
        let max_disp2 = self
            .chunk_acc
            .iter()
            .fold(0.0f64, |m, a| m.max(a.max_disp2));
        let wg: f64 = self.chunk_acc.iter().map(|a| a.work_gravity).sum();
        if max_disp2 > half_skin2 || self.needs_rebuild {
            self.rebuild();
            self.ensure_chunks();
        }
        for b in &mut self.bodies {
            b.update_state(s, t, dt);
        }
        self.kick_pending = false;
        self.drifted = false;
        let every = self.config.guard.every.max(1) as u64;
        let guard_due = (self.steps + 1).is_multiple_of(every);
        // The next step's kicks and drift ride on pass 2 unless the step
        // ends the advance or the guard checks its energy (full-step
        // velocities); after a failed check the state is not used further.
        let full_step = guard_due && F::ENERGY && self.config.guard.check_energy_growth;
        let fuse = !last && !full_step;
        self.compute_forces::<F>(fuse)?;
        self.ledger.work_gravity += wg;
        self.time = t;
        self.steps += 1;
        self.diag.steps = self.steps;
        if fuse {
            self.drifted = true;
        } else {
            self.kick_pending = true;
            if last || full_step {
                self.finish_kick();
            }
        }
        if guard_due {
            self.guard_check::<F>()?;
        }
        Ok(())
    }

    /// The kick–drift pass of a step (the pending second half kick where
    /// there is one, the first half kick and the drift), chunk by chunk;
    /// each chunk's gravity work and largest squared displacement since
    /// the last rebuild go to its accumulator, the others are zeroed.
    pub(super) fn kick_drift_pass<F: Features>(&mut self) {
        let dt = self.config.dt;
        let g = V3::from(self.config.gravity);
        self.ensure_chunks();
        let acc = Ptr(self.chunk_acc.as_mut_ptr());
        let pending = self.kick_pending;
        let k = KickCtx::of(&mut self.particles, dt, g);
        let avx = if self.simd_kernel {
            avx_available()
        } else {
            None
        };
        (0..self.chunk_acc.len()).into_par_iter().for_each(|c| {
            // SAFETY: each chunk writes its own particles and accumulator
            // (one per chunk, sized by ensure_chunks above).
            let a = unsafe { acc.at(c) };
            *a = ChunkAcc::default();
            let (wg, md) = unsafe {
                match (pending, avx) {
                    #[cfg(target_arch = "x86_64")]
                    (true, Some(t)) => kick_drift_chunk_avx::<F, true>(t, &k, c),
                    #[cfg(target_arch = "x86_64")]
                    (false, Some(t)) => kick_drift_chunk_avx::<F, false>(t, &k, c),
                    (true, _) => kick_drift_chunk::<F, true>(&k, c),
                    (false, _) => kick_drift_chunk::<F, false>(&k, c),
                }
            };
            a.work_gravity = wg;
            a.max_disp2 = md;
        });
    }

    pub(super) fn guard_check<F: Features>(&mut self) -> Result<(), StabilityError> {
        self.guard_check_with::<F>(|w| w.energy_report_impl::<F>(true))
    }

    /// The stability guard: the largest overlap against its limit and, when
    /// energies are tracked, the energy balance against its growth
    /// tolerance, with `energy` the world's energy report (one process or
    /// reduced over ranks).
    pub(super) fn guard_check_with<F: Features>(
        &mut self,
        energy: impl FnOnce(&Self) -> EnergyReport,
    ) -> Result<(), StabilityError> {
        let gc = self.config.guard;
        if self.diag.max_overlap_ratio > gc.max_overlap_ratio {
            return Err(StabilityError::ExcessiveOverlap {
                step: self.steps,
                overlap_ratio: self.diag.max_overlap_ratio,
                limit: gc.max_overlap_ratio,
            });
        }
        if F::ENERGY && gc.check_energy_growth {
            let r = energy(self);
            let e = r.kinetic_total() + r.stored_elastic - r.work_gravity - r.work_bodies;
            if let Some(prev) = self.guard_last_energy {
                let scale = r.kinetic_total().abs()
                    + r.stored_elastic.abs()
                    + r.work_gravity.abs()
                    + r.work_bodies.abs()
                    + r.dissipated_total().abs();
                if e > prev + gc.energy_growth_tolerance * scale + 1e-300 {
                    return Err(StabilityError::EnergyGrowth {
                        step: self.steps,
                        previous: prev,
                        current: e,
                    });
                }
            }
            self.guard_last_energy = Some(e);
        }
        Ok(())
    }
}
