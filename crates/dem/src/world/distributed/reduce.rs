//! Sums across ranks in the order of one process: every owned chunk's
//! results go to every rank, which sums them in chunk order (the chunks of
//! rank r precede those of rank r + 1), and the kinetic energy, a sum over
//! the particles in order, is carried from rank to rank.

use super::{Domain, World, CHUNK};
use crate::contact::Features;
use crate::domain::wire::{Reader, Writer};
use crate::energy::EnergyReport;
use crate::stability::StabilityError;
use crate::world::state::ChunkAcc;
use crate::world::V3;

impl World {
    /// After the kick–drift pass: whether a position is not finite, the
    /// largest squared displacement since the last rebuild \[m²\] and the
    /// gravity work of the pass \[J\], over every rank's owned chunks.
    pub(super) fn drift_sums(&self, d: &Domain) -> (bool, f64, f64) {
        let mut w = Writer::default();
        for a in &self.chunk_acc[d.owned_chunks()] {
            w.f64(a.max_disp2);
            w.f64(a.work_gravity);
        }
        let mut disp = Vec::new();
        let mut work = Vec::new();
        for b in d.comm.all_gather(&w.buf) {
            let mut r = Reader::new(&b);
            while !r.is_done() {
                disp.push(r.f64());
                work.push(r.f64());
            }
        }
        let nonfinite = disp.iter().any(|x| x.is_nan());
        let max_disp2 = disp.iter().fold(0.0f64, |m, &x| m.max(x));
        let wg: f64 = work.iter().sum();
        (nonfinite, max_disp2, wg)
    }

    /// [`World::finish_step`] over every rank's owned chunks: their
    /// accumulators and body wrenches, gathered in chunk order, stand in
    /// for this rank's while it sums them.
    pub(super) fn distributed_finish<F: Features>(
        &mut self,
        d: &Domain,
    ) -> Result<(), StabilityError> {
        let nb = self.bodies.len().max(1);
        let mut w = Writer::default();
        for c in d.owned_chunks() {
            let a = &self.chunk_acc[c];
            for x in a.diss {
                w.f64(x);
            }
            for x in [
                a.stored,
                a.work_gravity,
                a.work_bodies,
                a.max_overlap_ratio,
                a.max_disp2,
            ] {
                w.f64(x);
            }
            w.u8(a.nonfinite as u8);
            w.u32(a.active);
            for [f, t] in &self.chunk_wrench[c * nb..(c + 1) * nb] {
                w.v3(f);
                w.v3(t);
            }
        }
        let mut accs = Vec::new();
        let mut wrench = Vec::new();
        for b in d.comm.all_gather(&w.buf) {
            let mut r = Reader::new(&b);
            while !r.is_done() {
                let mut a = ChunkAcc::default();
                for x in a.diss.iter_mut() {
                    *x = r.f64();
                }
                a.stored = r.f64();
                a.work_gravity = r.f64();
                a.work_bodies = r.f64();
                a.max_overlap_ratio = r.f64();
                a.max_disp2 = r.f64();
                a.nonfinite = r.u8() != 0;
                a.active = r.u32();
                accs.push(a);
                for _ in 0..nb {
                    wrench.push([r.v3(), r.v3()]);
                }
            }
        }
        if accs.is_empty() {
            accs.push(ChunkAcc::default());
            wrench.resize(nb, [V3::zeros(); 2]);
        }
        std::mem::swap(&mut self.chunk_acc, &mut accs);
        std::mem::swap(&mut self.chunk_wrench, &mut wrench);
        let r = self.finish_step::<F>(false, None);
        std::mem::swap(&mut self.chunk_acc, &mut accs);
        std::mem::swap(&mut self.chunk_wrench, &mut wrench);
        self.diag.listed_pairs = d.listed_pairs;
        r
    }

    /// Kinetic energy, translational and rotational \[J\], summed over the
    /// particles in their global order: each rank adds its owned ones to
    /// the sums of the ranks before it.
    fn distributed_kinetic(&self, d: &Domain) -> (f64, f64) {
        let me = d.me();
        let (mut kt, mut kr) = (0.0, 0.0);
        if me > 0 {
            let b = d.comm.recv(me - 1);
            let mut r = Reader::new(&b);
            (kt, kr) = (r.f64(), r.f64());
        }
        let ps = &self.particles;
        for i in d.owned_local() {
            kt += 0.5 * ps.vel[i].norm_squared() / ps.inv_mass[i];
            kr += 0.5 * ps.omega[i].norm_squared() / ps.inv_inertia[i];
        }
        let mut w = Writer::default();
        w.f64(kt);
        w.f64(kr);
        if me + 1 < d.comm.size() {
            d.comm.send(me + 1, &w.buf);
        }
        let all = d.comm.all_gather(&w.buf);
        let mut r = Reader::new(all.last().expect("at least one rank"));
        (r.f64(), r.f64())
    }

    /// [`World::step_energy`] over the ranks.
    pub(super) fn distributed_energy<F: Features>(&self, d: &Domain) -> EnergyReport {
        let (kt, kr) = self.distributed_kinetic(d);
        let stored = match self.pass_stored {
            Some(s) => s,
            None => {
                let n = self.particles.len();
                let mut w = Writer::default();
                for c in d.owned_chunks() {
                    w.f64(self.stored_energy_of::<F>(c * CHUNK..((c + 1) * CHUNK).min(n)));
                }
                let mut per_chunk = Vec::new();
                for b in d.comm.all_gather(&w.buf) {
                    let mut r = Reader::new(&b);
                    while !r.is_done() {
                        per_chunk.push(r.f64());
                    }
                }
                if per_chunk.is_empty() {
                    per_chunk.push(0.0);
                }
                per_chunk.iter().sum()
            }
        };
        EnergyReport::new(kt, kr, stored, self.ledger, self.energy_reference)
    }

    /// [`World::guard_check`] over the ranks.
    pub(super) fn distributed_guard<F: Features>(
        &mut self,
        d: &Domain,
    ) -> Result<(), StabilityError> {
        self.guard_check_with::<F>(|w| w.distributed_energy::<F>(d))
    }
}
