//! Energy report: kinetic energy, elastic energy stored in the contacts,
//! and the ledger of dissipation and work.

use super::kernels::stored_after;
use super::{World, CHUNK, V3};
use crate::contact::{ContactGeometry, ContactHistory, Features, NormalLaw};
use crate::energy::{EnergyLedger, EnergyReport};
use rayon::prelude::*;

impl World {
    /// Total kinetic energy, stored elastic energy and the cumulative
    /// dissipation/work ledger. Reads only (never changes contact state).
    pub fn energy(&self) -> EnergyReport {
        dispatch!(self, energy_report_impl(false))
    }

    /// [`Self::energy`] with the stored elastic energy that the last
    /// step's force pass summed, bitwise the same, where the world has not
    /// been changed through its methods since (else computed as
    /// `energy` does): the report of every coupling interval then costs no
    /// pass over the contacts. Changes made to [`World::particles`]
    /// directly are not seen; call `energy` after those.
    pub fn step_energy(&self) -> EnergyReport {
        dispatch!(self, energy_report_impl(true))
    }

    /// Starts the energy balance from the current state (zeroes the ledger).
    pub fn reset_energy_ledger(&mut self) {
        self.ledger = EnergyLedger::default();
        self.energy_reference = None;
        self.guard_last_energy = None;
        let r = self.energy();
        self.energy_reference = Some(r.kinetic_total() + r.stored_elastic);
    }

    pub(super) fn energy_report_impl<F: Features>(&self, from_pass: bool) -> EnergyReport {
        let (kt, kr) = self.energy_kinetic();
        if let (true, Some(stored)) = (from_pass, self.pass_stored) {
            return EnergyReport::new(kt, kr, stored, self.ledger, self.energy_reference);
        }
        // Stored energy per chunk of particles (their rows' pairs, then
        // their body contacts), in parallel, summed in chunk order; the
        // chunks of the force passes (one without particles, so the sum is
        // +0 J as theirs, not the −0 of an empty sum).
        let n = self.particles.len();
        let stored = (0..n.div_ceil(CHUNK).max(1))
            .into_par_iter()
            .map(|c| self.stored_energy_of::<F>(c * CHUNK..((c + 1) * CHUNK).min(n)))
            .collect::<Vec<f64>>()
            .iter()
            .sum();
        EnergyReport::new(kt, kr, stored, self.ledger, self.energy_reference)
    }

    /// Elastic energy stored in the contacts of particles `rows` \[J\]: the
    /// pairs of their rows, then their body contacts.
    pub(super) fn stored_energy_of<F: Features>(&self, rows: std::ops::Range<usize>) -> f64 {
        let ps = &self.particles;
        let n = ps.len();
        let mut stored = 0.0;
        let pr = &self.pairs;
        if pr.list.row_ptr.len() == n + 1 {
            for i in rows.clone() {
                for k in pr.list.row_ptr[i] as usize..pr.list.row_ptr[i + 1] as usize {
                    let j = pr.list.partner[k] as usize;
                    let d = ps.pos[j] - ps.pos[i];
                    let (ri, rj) = (ps.radius[i], ps.radius[j]);
                    // Pairs apart store nothing (adding their 0 would not
                    // change the sum) unless a cohesive bond holds them.
                    if !F::Normal::COHESIVE && d.norm_squared() >= (ri + rj) * (ri + rj) {
                        continue;
                    }
                    let dist = d.norm();
                    let geom = ContactGeometry {
                        n: d / dist,
                        delta: ri + rj - dist,
                        r_eff: ri * rj / (ri + rj),
                        m_eff: 1.0 / (ps.inv_mass[i] + ps.inv_mass[j]),
                        v_rel: V3::zeros(),
                        w_rel: V3::zeros(),
                        rolling_inertia: 0.0,
                    };
                    let h = ContactHistory {
                        xi: pr.xi[k],
                        roll: pr.roll.get(k).copied().unwrap_or_default(),
                        bonded: F::Normal::COHESIVE && pr.bonded[k],
                    };
                    stored += stored_after::<F>(&self.pp_coeffs, &geom, &h);
                }
            }
        }
        for i in rows {
            for s in ps.body_slots[i].iter().filter(|s| s.key != u64::MAX) {
                let b = (s.key >> 32) as usize;
                let feature = (s.key & 0xffff_ffff) as u32;
                let body = &self.bodies[b];
                let st = &body.state;
                let local = st
                    .pose
                    .orientation
                    .inverse_transform_vector(&(ps.pos[i] - st.pose.position));
                let mut found = None;
                body.surface
                    .sphere_contacts(&local, ps.radius[i], 1.0 * ps.radius[i], &mut |sc| {
                        if sc.feature == feature {
                            found = Some((sc.overlap, sc.effective_radius(ps.radius[i])));
                        }
                    });
                if let Some((delta, r_eff)) = found {
                    let geom = ContactGeometry {
                        n: V3::z(),
                        delta,
                        r_eff,
                        m_eff: 1.0 / ps.inv_mass[i],
                        v_rel: V3::zeros(),
                        w_rel: V3::zeros(),
                        rolling_inertia: 0.0,
                    };
                    stored += stored_after::<F>(&self.body_coeffs[b], &geom, &s.hist);
                }
            }
        }
        stored
    }

    /// Kinetic energy (translational + rotational) \[J\].
    pub fn kinetic_energy(&self) -> f64 {
        let r = self.energy_kinetic();
        r.0 + r.1
    }

    fn energy_kinetic(&self) -> (f64, f64) {
        if let Some(c) = &self.clumps {
            return (0..c.len()).fold((0.0, 0.0), |(kt, kr), k| {
                let (t, r) = c.kinetic_energy_of(k);
                (kt + t, kr + r)
            });
        }
        let ps = &self.particles;
        let mut kt = 0.0;
        let mut kr = 0.0;
        for i in 0..ps.len() {
            kt += 0.5 * ps.vel[i].norm_squared() / ps.inv_mass[i];
            kr += 0.5 * ps.omega[i].norm_squared() / ps.inv_inertia[i];
        }
        (kt, kr)
    }
}
