//! One world stepped by several ranks (processes), each holding a slab of
//! the particles, with the results of the same world on one process,
//! bitwise.
//!
//! The particles keep the global order a single-process world would give
//! them (sorted by cell at each rebuild, the cells ordered with the longest
//! axis slowest, so a range of the order is a slab of the bed). Rank r owns
//! a contiguous range of that order cut at chunk boundaries ([`CHUNK`]
//! particles) and holds, besides, as ghosts every particle of the cells
//! next to its own (one interaction range, since a cell is at least
//! 2 r_max + skin + cohesive gap wide), widened down to a chunk boundary so
//! that its chunks are the single-process world's chunks. Its array is the
//! global order restricted to what it holds, so its pair list gives every
//! owned particle the same pairs, in the same order, as on one process,
//! and each owned chunk's passes are the same operations.
//!
//! A step: kick and drift of everything held; ghosts' kinematics from
//! their owners; the rebuild decision and the gravity work from every
//! owned chunk (gathered, in chunk order); the force passes; the chunks'
//! sums (contacts, dissipation, body wrenches) gathered from their owners
//! and summed in chunk order on every rank, so every rank's bodies carry
//! the wrench a single process computes. The second half kick is never
//! fused into the force pass (bitwise the same operations). A rebuild
//! ([`migrate`]) sorts all particles globally by (cell, previous order)
//! with a histogram of the cells, and sends every particle, with its body
//! contact slots and the history of the pairs of its row, to the ranks
//! that hold it next. Pair histories on ghost rows are updated by every
//! rank that holds both particles, from the same inputs, so they stay
//! equal; the owner of the row is the one a rebuild takes them from.
//!
//! Files: the ranges of the order each rank owns and holds (`ranges`), the
//! rebuild and migration (`migrate`), the sums across ranks (`reduce`).

mod migrate;
mod ranges;
mod reduce;

use super::{World, CHUNK, V3};
use crate::body::{BodyId, BodyMotion, Pose};
use crate::contact::Features;
use crate::domain::wire::{Reader, Writer};
use crate::domain::Comm;
use crate::energy::EnergyReport;
use crate::stability::StabilityError;
use crate::world::{PairRecord, Particles};
use ranges::Ranges;
use std::ops::Range;

/// The rank's side of a distributed world: its transport, the ranges, and
/// the global figures a rebuild finds.
struct Domain {
    comm: Box<dyn Comm>,
    ranges: Ranges,
    /// Pairs listed on owned rows, summed over the ranks.
    listed_pairs: usize,
}

impl Domain {
    fn me(&self) -> usize {
        self.comm.rank()
    }
    /// Owned particles, as indices of this rank's arrays.
    fn owned_local(&self) -> Range<usize> {
        let (o, l) = (&self.ranges.owned[self.me()], &self.ranges.local[self.me()]);
        o.start - l.start..o.end - l.start
    }
    /// Owned chunks, as indices of this rank's chunks.
    fn owned_chunks(&self) -> Range<usize> {
        let o = self.owned_local();
        if o.is_empty() {
            return 0..0;
        }
        o.start / CHUNK..o.end.div_ceil(CHUNK)
    }
}

/// A [`World`] stepped by the ranks of a [`Comm`] (see the module
/// documentation); every rank makes one from the same world and calls its
/// methods in the same order.
pub struct DistributedWorld {
    world: World,
    domain: Domain,
}

impl DistributedWorld {
    /// This rank's part of `world`, which every rank of `comm` passes the
    /// same (until the first step every rank holds all of it).
    pub fn new(mut world: World, comm: Box<dyn Comm>) -> Self {
        let ranges = Ranges::everything(world.particles.len(), comm.size());
        // Groups of steps need the whole state on one process.
        world.wave.steps = Some(1);
        DistributedWorld {
            world,
            domain: Domain {
                comm,
                ranges,
                listed_pairs: 0,
            },
        }
    }

    /// This rank.
    pub fn rank(&self) -> usize {
        self.domain.me()
    }

    /// Number of ranks.
    pub fn ranks(&self) -> usize {
        self.domain.comm.size()
    }

    /// The rank's world: bodies, their wrenches, time, steps and
    /// diagnostics are those of the whole world on every rank; its
    /// particles are those this rank holds (see
    /// [`Self::owned_particles`]).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Indices of this rank's particles that it owns (the others are
    /// ghosts).
    pub fn owned_particles(&self) -> Range<usize> {
        self.domain.owned_local()
    }

    /// [`World::set_body_target`], on every rank alike.
    pub fn set_body_target(&mut self, b: BodyId, end_pose: Pose, end_lin_vel: V3, end_ang_vel: V3) {
        self.world
            .set_body_target(b, end_pose, end_lin_vel, end_ang_vel);
    }

    /// [`World::advance`] over the ranks (collective).
    pub fn advance(&mut self, n: usize) -> Result<(), StabilityError> {
        let (world, d) = (&mut self.world, &mut self.domain);
        dispatch!(world, distributed_advance(d, n))
    }

    /// [`World::step_energy`] of the whole world (collective).
    pub fn step_energy(&self) -> EnergyReport {
        let (world, d) = (&self.world, &self.domain);
        dispatch!(world, distributed_energy(d))
    }

    /// Every particle in the order of the same world on one process, and
    /// the pair histories [`World::pair_records`] gives there (collective;
    /// every rank gets them).
    pub fn gather(&self) -> (Particles, Vec<PairRecord>) {
        let d = &self.domain;
        let (ps, pr) = (&self.world.particles, &self.world.pairs);
        let mut w = Writer::default();
        for i in d.owned_local() {
            w.u32(ps.id[i]);
            for v in [&ps.pos, &ps.vel, &ps.omega, &ps.force, &ps.torque] {
                w.v3(&v[i]);
            }
            for x in [ps.radius[i], ps.inv_mass[i], ps.inv_inertia[i]] {
                w.f64(x);
            }
            for s in &ps.body_slots[i] {
                migrate::put_slot(&mut w, s);
            }
        }
        let mut records = Writer::default();
        for i in d.owned_local() {
            for k in pr.list.row_ptr[i] as usize..pr.list.row_ptr[i + 1] as usize {
                let hist = migrate::history(pr, k);
                if hist != Default::default() {
                    records.u32(ps.id[i]);
                    records.u32(ps.id[pr.list.partner[k] as usize]);
                    migrate::put_history(&mut records, &hist);
                }
            }
        }
        let mut all = Particles::default();
        for b in d.comm.all_gather(&w.buf) {
            let mut r = Reader::new(&b);
            while !r.is_done() {
                all.id.push(r.u32());
                for v in [
                    &mut all.pos,
                    &mut all.vel,
                    &mut all.omega,
                    &mut all.force,
                    &mut all.torque,
                ] {
                    v.push(r.v3());
                }
                all.radius.push(r.f64());
                all.inv_mass.push(r.f64());
                all.inv_inertia.push(r.f64());
                all.body_slots
                    .push(std::array::from_fn(|_| migrate::take_slot(&mut r)));
            }
        }
        let mut pairs = Vec::new();
        for b in d.comm.all_gather(&records.buf) {
            let mut r = Reader::new(&b);
            while !r.is_done() {
                let (id_i, id_j) = (r.u32(), r.u32());
                pairs.push(PairRecord {
                    id_i,
                    id_j,
                    hist: migrate::take_history(&mut r),
                });
            }
        }
        (all, pairs)
    }
}

impl World {
    /// [`World::advance`] over the ranks of `d`.
    fn distributed_advance<F: Features>(
        &mut self,
        d: &mut Domain,
        n: usize,
    ) -> Result<(), StabilityError> {
        if !self.forces_valid {
            self.distributed_rebuild::<F>(d);
            self.force_passes::<F>(false, 1, false);
            self.distributed_finish::<F>(d)?;
            self.forces_valid = true;
        }
        for b in &mut self.bodies {
            b.wrench = Default::default();
        }
        let t0 = self.time;
        let dt = self.config.dt;
        for k in 0..n {
            let s = (k + 1) as f64 / n as f64;
            let t = t0 + (k + 1) as f64 * dt;
            let r = self.distributed_step::<F>(d, s, t, k + 1 == n);
            if r.is_err() && self.kick_pending {
                self.finish_kick();
            }
            r?;
        }
        for b in &mut self.bodies {
            if let BodyMotion::Coupled = b.motion {
                b.state = b.interval_end;
                b.interval_start = b.interval_end;
            }
        }
        Ok(())
    }

    /// One step of [`Self::distributed_advance`]: the step of a single
    /// process with its second half kick never fused into the force pass.
    fn distributed_step<F: Features>(
        &mut self,
        d: &mut Domain,
        s: f64,
        t: f64,
        last: bool,
    ) -> Result<(), StabilityError> {
        let dt = self.config.dt;
        self.ensure_chunks();
        let half_skin2 = 0.25 * self.skin * self.skin;
        self.kick_drift_pass::<F>();
        self.exchange_ghosts(d);
        let (nonfinite, max_disp2, wg) = self.drift_sums(d);
        if nonfinite {
            return Err(StabilityError::NonFinite {
                step: self.steps + 1,
            });
        }
        if max_disp2 > half_skin2 || self.needs_rebuild {
            self.distributed_rebuild::<F>(d);
            self.ensure_chunks();
        }
        for b in &mut self.bodies {
            b.update_state(s, t, dt);
        }
        self.kick_pending = false;
        self.drifted = false;
        let every = self.config.guard.every.max(1) as u64;
        let guard_due = (self.steps + 1).is_multiple_of(every);
        let full_step = guard_due && F::ENERGY && self.config.guard.check_energy_growth;
        self.force_passes::<F>(false, 1, false);
        self.distributed_finish::<F>(d)?;
        self.ledger.work_gravity += wg;
        self.time = t;
        self.steps += 1;
        self.diag.steps = self.steps;
        self.kick_pending = true;
        if last || full_step {
            self.finish_kick();
        }
        if guard_due {
            self.distributed_guard::<F>(d)?;
        }
        Ok(())
    }

    /// Overwrites the ghosts' positions and velocities with their owners'.
    fn exchange_ghosts(&mut self, d: &Domain) {
        let me = d.me();
        let (rs, ps) = (&d.ranges, &mut self.particles);
        let (own, here) = (&rs.owned[me], &rs.local[me]);
        let to = (0..d.comm.size())
            .map(|r| {
                let mut w = Writer::default();
                if r != me {
                    for g in rs.local[r].start.max(own.start)..rs.local[r].end.min(own.end) {
                        let i = g - here.start;
                        w.v3(&ps.pos[i]);
                        w.v3(&ps.vel[i]);
                        w.v3(&ps.omega[i]);
                    }
                }
                w.buf
            })
            .collect();
        for (s, b) in d.comm.all_to_all(to).iter().enumerate() {
            if s == me {
                continue;
            }
            let mut r = Reader::new(b);
            for g in here.start.max(rs.owned[s].start)..here.end.min(rs.owned[s].end) {
                let i = g - here.start;
                ps.pos[i] = r.v3();
                ps.vel[i] = r.v3();
                ps.omega[i] = r.v3();
            }
        }
    }
}
