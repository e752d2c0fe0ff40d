//! Groups of steps swept together on one thread (see [`super::wavefront`]):
//! whether to run one, running it, and rolling it back.

use super::{wavefront, BodySlot, World, BODY_SLOTS, NO_REACTION};
use crate::body::BodyMotion;
use crate::contact::Features;
use crate::stability::StabilityError;

impl World {
    /// Steps of `advance(n)` from its step `k` on to run as one group (see
    /// [`wavefront`]); 0 for none. A group runs on one thread, among
    /// static bodies only, after a fused step that needs no rebuild; it
    /// holds only fused steps (neither the advance's last nor one whose
    /// guard checks energy) and runs only where the displacement since the
    /// last rebuild, extrapolated linearly over the group, stays under half
    /// the skin.
    pub(super) fn group_len(&mut self, k: usize, n: usize) -> usize {
        let steps = self.wave.steps.unwrap_or_else(|| {
            if self.memory_bytes() >= wavefront::AUTO_MIN_STATE_BYTES {
                wavefront::AUTO_STEPS
            } else {
                1
            }
        });
        let eligible = steps > 1
            && rayon::current_num_threads() == 1
            && self.drifted
            && !self.needs_rebuild
            && !self.wave.hold
            && self.bodies.len() <= 64
            && self
                .bodies
                .iter()
                .all(|b| matches!(b.motion, BodyMotion::Static));
        let since = self.steps - self.rebuild_step;
        // A non-finite position stops the next single step.
        let finite = !self.chunk_acc.iter().any(|a| a.max_disp2.is_nan());
        if !eligible || since == 0 || !finite {
            return 0;
        }
        let every = self.config.guard.every.max(1) as u64;
        let energy_guard = self.config.track_energy && self.config.guard.check_energy_growth;
        let mut g = 0;
        while g < steps
            && k + g + 1 < n
            && !(energy_guard && (self.steps + g as u64 + 1).is_multiple_of(every))
        {
            g += 1;
        }
        let disp = self
            .chunk_acc
            .iter()
            .fold(0.0f64, |m, a| m.max(a.max_disp2))
            .sqrt();
        let predicted = disp * (since + g as u64) as f64 > 0.5 * self.skin * since as f64;
        if g < 2 || (predicted && !self.wave.try_all) {
            return 0;
        }
        g
    }

    /// Runs steps `k..k + count` of `advance(n)` from `t0` as one group
    /// (see [`wavefront`]). Returns `None` when done, or the step to go on
    /// from, one by one, when a step of the group needed a rebuild first or
    /// had non-finite forces and the saved state was put back.
    pub(super) fn step_group<F: Features>(
        &mut self,
        k: usize,
        count: usize,
        n: usize,
        t0: f64,
    ) -> Result<Option<usize>, StabilityError> {
        self.ensure_chunks();
        let save = !self.wave.saved_valid || self.wave.saved.groups >= wavefront::SAVE_EVERY;
        if save {
            let s = &mut self.wave.saved;
            s.k = k;
            s.groups = 0;
            s.time = self.time;
            s.steps = self.steps;
            s.ledger = self.ledger;
            s.diag = self.diag;
            s.guard_last_energy = self.guard_last_energy;
            s.chunk_acc.clone_from(&self.chunk_acc);
            s.bodies.clear();
            s.bodies
                .extend(self.bodies.iter().map(|b| (b.state, b.wrench)));
            self.wave.saved_valid = true;
        }
        self.force_passes::<F>(true, count, save);
        let (nc, nb) = (self.chunk_acc.len(), self.bodies.len());
        let half_skin2 = 0.25 * self.skin * self.skin;
        let sound = (0..count).all(|f| {
            let accs = self.wave.front(f, nc, nb).0;
            !accs.iter().any(|a| a.nonfinite)
                && (f + 1 == count || accs.iter().all(|a| a.max_disp2 <= half_skin2))
        });
        if !sound {
            let from = self.restore_saved();
            self.wave.hold = true;
            self.wave.rolled_back += 1;
            return Ok(Some(from));
        }
        let dt = self.config.dt;
        let every = self.config.guard.every.max(1) as u64;
        for f in 0..count {
            let step = k + f + 1;
            let (s, t) = (step as f64 / n as f64, t0 + step as f64 * dt);
            let before = if f == 0 {
                &self.chunk_acc[..]
            } else {
                self.wave.front(f - 1, nc, nb).0
            };
            let wg: f64 = before.iter().map(|a| a.work_gravity).sum();
            for b in &mut self.bodies {
                b.update_state(s, t, dt);
            }
            self.finish_step::<F>(true, Some(f))
                .expect("finite forces were checked");
            self.ledger.work_gravity += wg;
            self.time = t;
            self.steps += 1;
            self.diag.steps = self.steps;
            if self.steps.is_multiple_of(every) {
                self.guard_check::<F>()?;
            }
        }
        let last = self.wave.front(count - 1, nc, nb).0;
        self.chunk_acc.copy_from_slice(last);
        self.wave.saved.groups += 1;
        self.wave.completed += 1;
        self.drifted = true;
        self.kick_pending = false;
        Ok(None)
    }

    /// Puts back the saved state (see [`wavefront`]), with NO_REACTION on
    /// every pair that was not active then (the `PairStore` invariant), and
    /// drops it; returns the `advance` step it was saved before.
    fn restore_saved(&mut self) -> usize {
        assert!(self.wave.saved_valid, "a group saves first");
        self.wave.saved_valid = false;
        let saved = &self.wave.saved;
        self.time = saved.time;
        self.steps = saved.steps;
        self.ledger = saved.ledger;
        self.diag = saved.diag;
        self.guard_last_energy = saved.guard_last_energy;
        self.chunk_acc.copy_from_slice(&saved.chunk_acc);
        for (b, (state, wrench)) in self.bodies.iter_mut().zip(&saved.bodies) {
            b.state = *state;
            b.wrench = *wrench;
        }
        self.drifted = true;
        self.kick_pending = false;
        let from = saved.k;
        let (w, ps, pr) = (&self.wave, &mut self.particles, &mut self.pairs);
        ps.pos.copy_from_slice(&w.pos);
        ps.vel.copy_from_slice(&w.vel);
        ps.omega.copy_from_slice(&w.omega);
        pr.xi.copy_from_slice(&w.xi);
        pr.on.copy_from_slice(&w.on);
        if !w.roll.is_empty() {
            pr.roll.copy_from_slice(&w.roll);
        }
        if !w.bonded.is_empty() {
            pr.bonded.copy_from_slice(&w.bonded);
        }
        for (slots, &near) in ps.body_slots.iter_mut().zip(&self.body_near) {
            if near & self.body_cullable != 0 {
                *slots = [BodySlot::default(); BODY_SLOTS];
            }
        }
        for (i, slots) in &w.slots {
            ps.body_slots[*i as usize] = *slots;
        }
        for (k, &on) in pr.on.iter().enumerate() {
            if on == 0 {
                pr.fj[k] = NO_REACTION;
                pr.tj[k] = NO_REACTION;
            }
        }
        from
    }
}
