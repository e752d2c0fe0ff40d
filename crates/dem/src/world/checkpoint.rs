//! The exact state of a [`World`] between two `advance` calls, for restarts
//! that continue bitwise as if never stopped.
//!
//! A bed [`crate::bed::Snapshot`] keeps what a settled bed needs (particles by
//! id, contact history); a restart needs more, because the next steps must
//! sum the same forces in the same order: the particle order of the last
//! neighbour rebuild, the positions at that rebuild (the displacement
//! criterion of the next one), the pair list with its per-pair history and
//! activity flags, the body-culling masks, every body's interval state, the
//! energy ledger and guard, and the counters. [`World::save_state`] copies
//! all of it; [`World::restore_state`] puts it into a world built the same
//! way (same config, materials and bodies, in the same order) and replaces
//! whatever particles that world had.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::{BodySlot, PairStore, World, WorldConfig, BODY_SLOTS};
use crate::body::{BodyState, Pose, WrenchAccumulator};
use crate::contact::ContactHistory;
use crate::energy::EnergyLedger;
use crate::neighbour::PairList;

type V3 = Vector3<f64>;

fn arr(v: &V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn arrs(v: &[V3]) -> Vec<[f64; 3]> {
    v.iter().map(arr).collect()
}

fn vecs(v: &[[f64; 3]]) -> Vec<V3> {
    v.iter().map(|a| V3::from(*a)).collect()
}

/// One particle–body history slot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlotState {
    pub key: u64,
    pub xi: [f64; 3],
    pub roll: [f64; 3],
    pub bonded: bool,
}

/// A body's pose and velocities; the orientation (w, x, y, z) is stored
/// as it is, not renormalised, so it comes back bit for bit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyStateRecord {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub linear_velocity: [f64; 3],
    pub angular_velocity: [f64; 3],
}

impl From<&BodyState> for BodyStateRecord {
    fn from(s: &BodyState) -> Self {
        let q = s.pose.orientation.quaternion();
        BodyStateRecord {
            position: arr(&s.pose.position),
            orientation: [q.w, q.i, q.j, q.k],
            linear_velocity: arr(&s.linear_velocity),
            angular_velocity: arr(&s.angular_velocity),
        }
    }
}

impl From<&BodyStateRecord> for BodyState {
    fn from(r: &BodyStateRecord) -> Self {
        let [w, i, j, k] = r.orientation;
        BodyState {
            pose: Pose {
                position: V3::from(r.position),
                orientation: UnitQuaternion::new_unchecked(Quaternion::new(w, i, j, k)),
            },
            linear_velocity: V3::from(r.linear_velocity),
            angular_velocity: V3::from(r.angular_velocity),
        }
    }
}

/// A body's state, interval end points and wrench accumulator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyRecord {
    pub state: BodyStateRecord,
    pub interval_start: BodyStateRecord,
    pub interval_end: BodyStateRecord,
    pub impulse: [f64; 3],
    pub angular_impulse: [f64; 3],
    pub peak: f64,
    pub duration: f64,
    pub last_force: [f64; 3],
    pub last_torque: [f64; 3],
}

/// Everything [`World::advance`] reads that earlier steps wrote.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldState {
    /// The settings the state was computed with; a restore into a world
    /// with other settings is refused.
    pub config: WorldConfig,
    /// Particle arrays, in the index order of the last rebuild.
    pub pos: Vec<[f64; 3]>,
    pub vel: Vec<[f64; 3]>,
    pub omega: Vec<[f64; 3]>,
    pub force: Vec<[f64; 3]>,
    pub torque: Vec<[f64; 3]>,
    pub radius: Vec<f64>,
    pub inv_mass: Vec<f64>,
    pub inv_inertia: Vec<f64>,
    pub id: Vec<u32>,
    pub body_slots: Vec<[SlotState; BODY_SLOTS]>,
    pub pos_at_build: Vec<[f64; 3]>,
    pub next_id: u32,
    /// The pair list (CSR rows, partners, transpose) and per-pair state.
    pub row_ptr: Vec<u32>,
    pub partner: Vec<u32>,
    pub trans_ptr: Vec<u32>,
    pub trans_pair: Vec<u32>,
    pub pair_xi: Vec<[f64; 3]>,
    pub pair_roll: Vec<[f64; 3]>,
    pub pair_bonded: Vec<bool>,
    pub pair_on: Vec<u8>,
    pub bodies: Vec<BodyRecord>,
    pub body_near: Vec<u64>,
    pub body_cullable: u64,
    pub body_gaps: Vec<f64>,
    pub skin: f64,
    pub reach: f64,
    pub rmax: f64,
    pub time: f64,
    pub steps: u64,
    pub rebuilds: u64,
    pub rebuild_seconds: f64,
    /// Ledger: damping, friction, rolling, adhesion, gravity work, body work \[J\].
    pub ledger: [f64; 6],
    pub energy_reference: Option<f64>,
    pub guard_last_energy: Option<f64>,
    /// Last step's diagnostics: active contacts, listed pairs, max overlap ratio.
    pub active_contacts: u64,
    pub listed_pairs: u64,
    pub max_overlap_ratio: f64,
    pub needs_rebuild: bool,
    pub forces_valid: bool,
    pub kick_pending: bool,
}

fn slot_state(s: &BodySlot) -> SlotState {
    SlotState {
        key: s.key,
        xi: arr(&s.hist.xi),
        roll: arr(&s.hist.roll),
        bonded: s.hist.bonded,
    }
}

fn body_slot(s: &SlotState) -> BodySlot {
    BodySlot {
        key: s.key,
        hist: ContactHistory {
            xi: V3::from(s.xi),
            roll: V3::from(s.roll),
            bonded: s.bonded,
        },
    }
}

impl World {
    /// The world's exact state (reads only). Call it between `advance` calls.
    pub fn save_state(&self) -> WorldState {
        let ps = &self.particles;
        let pr = &self.pairs;
        let l = &self.ledger;
        WorldState {
            config: self.config,
            pos: arrs(&ps.pos),
            vel: arrs(&ps.vel),
            omega: arrs(&ps.omega),
            force: arrs(&ps.force),
            torque: arrs(&ps.torque),
            radius: ps.radius.clone(),
            inv_mass: ps.inv_mass.clone(),
            inv_inertia: ps.inv_inertia.clone(),
            id: ps.id.clone(),
            body_slots: ps
                .body_slots
                .iter()
                .map(|s| s.map(|x| slot_state(&x)))
                .collect(),
            pos_at_build: arrs(&ps.pos_at_build),
            next_id: self.next_id,
            row_ptr: pr.list.row_ptr.clone(),
            partner: pr.list.partner.clone(),
            trans_ptr: pr.list.trans_ptr.clone(),
            trans_pair: pr.list.trans_pair.clone(),
            pair_xi: arrs(&pr.xi),
            pair_roll: arrs(&pr.roll),
            pair_bonded: pr.bonded.clone(),
            pair_on: pr.on.clone(),
            bodies: self
                .bodies
                .iter()
                .map(|b| BodyRecord {
                    state: (&b.state).into(),
                    interval_start: (&b.interval_start).into(),
                    interval_end: (&b.interval_end).into(),
                    impulse: arr(&b.wrench.impulse),
                    angular_impulse: arr(&b.wrench.angular_impulse),
                    peak: b.wrench.peak,
                    duration: b.wrench.duration,
                    last_force: arr(&b.wrench.last_force),
                    last_torque: arr(&b.wrench.last_torque),
                })
                .collect(),
            body_near: self.body_near.clone(),
            body_cullable: self.body_cullable,
            body_gaps: self.body_gaps.clone(),
            skin: self.skin,
            reach: self.reach,
            rmax: self.rmax,
            time: self.time,
            steps: self.steps,
            rebuilds: self.rebuilds,
            rebuild_seconds: self.rebuild_seconds,
            ledger: [
                l.dissipated_damping,
                l.dissipated_friction,
                l.dissipated_rolling,
                l.dissipated_adhesion,
                l.work_gravity,
                l.work_bodies,
            ],
            energy_reference: self.energy_reference,
            guard_last_energy: self.guard_last_energy,
            active_contacts: self.diag.active_contacts as u64,
            listed_pairs: self.diag.listed_pairs as u64,
            max_overlap_ratio: self.diag.max_overlap_ratio,
            needs_rebuild: self.needs_rebuild,
            forces_valid: self.forces_valid,
            kick_pending: self.kick_pending,
        }
    }

    /// Replaces this world's particles and dynamic state by `s`. The world
    /// must have been built like the saved one: the same settings, and the
    /// same bodies in the same order (their motion modes and surfaces come
    /// from the world, their states from `s`).
    pub fn restore_state(&mut self, s: &WorldState) -> Result<(), String> {
        self.pass_stored = None;
        if s.config != self.config {
            return Err(format!(
                "saved DEM settings {:?} differ from this world's {:?}",
                s.config, self.config
            ));
        }
        if s.bodies.len() != self.bodies.len() {
            return Err(format!(
                "saved state has {} bodies, this world {}",
                s.bodies.len(),
                self.bodies.len()
            ));
        }
        let n = s.pos.len();
        let per_particle = [
            s.vel.len(),
            s.omega.len(),
            s.force.len(),
            s.torque.len(),
            s.radius.len(),
            s.inv_mass.len(),
            s.inv_inertia.len(),
            s.id.len(),
            s.body_slots.len(),
            s.pos_at_build.len(),
            s.body_near.len(),
        ];
        let np = s.partner.len();
        let lists_fit = s.row_ptr.len() == n + 1
            && s.trans_ptr.len() == n + 1
            && s.row_ptr.last().is_some_and(|&k| k as usize == np)
            && s.trans_pair.len() == np
            && s.pair_xi.len() == np
            && s.pair_on.len() == np
            && (s.pair_roll.is_empty() || s.pair_roll.len() == np)
            && (s.pair_bonded.is_empty() || s.pair_bonded.len() == np)
            && s.partner.iter().all(|&j| (j as usize) < n)
            && s.trans_pair.iter().all(|&k| (k as usize) < np)
            && s.id.iter().all(|&id| id < s.next_id)
            && s.body_gaps.len() == s.bodies.len();
        if per_particle.iter().any(|&len| len != n) || !lists_fit {
            return Err(format!(
                "inconsistent saved state ({n} particles, {np} pairs)"
            ));
        }
        // The id → index table gets `next_id` entries: bound it by what a
        // world built the same way or the saved ids need, before allocating.
        let ids_need = s.id.iter().max().map_or(0, |&id| id + 1);
        if s.next_id > self.next_id.max(ids_need) {
            return Err(format!(
                "saved next particle id {} is above this world's ({}) and above what the \
                 saved ids need ({ids_need})",
                s.next_id, self.next_id
            ));
        }
        let ps = &mut self.particles;
        ps.pos = vecs(&s.pos);
        ps.vel = vecs(&s.vel);
        ps.omega = vecs(&s.omega);
        ps.force = vecs(&s.force);
        ps.torque = vecs(&s.torque);
        ps.radius = s.radius.clone();
        ps.inv_mass = s.inv_mass.clone();
        ps.inv_inertia = s.inv_inertia.clone();
        ps.id = s.id.clone();
        ps.body_slots = s
            .body_slots
            .iter()
            .map(|b| b.map(|x| body_slot(&x)))
            .collect();
        ps.pos_at_build = vecs(&s.pos_at_build);
        self.next_id = s.next_id;
        self.idx_of_id.clear();
        self.idx_of_id.resize(s.next_id as usize, u32::MAX);
        for (i, &id) in s.id.iter().enumerate() {
            self.idx_of_id[id as usize] = i as u32;
        }
        let mut list = PairList {
            row_ptr: s.row_ptr.clone(),
            partner: s.partner.clone(),
            pair_row: Vec::new(),
            trans_ptr: s.trans_ptr.clone(),
            trans_pair: s.trans_pair.clone(),
            ..Default::default()
        };
        list.fill_rows();
        self.pairs = PairStore {
            list,
            xi: vecs(&s.pair_xi),
            roll: vecs(&s.pair_roll),
            bonded: s.pair_bonded.clone(),
            // Pass 1 writes the reactions of touching pairs before pass 2
            // reads them; the others hold NO_REACTION.
            fj: vec![super::NO_REACTION; np + 2],
            tj: vec![super::NO_REACTION; np + 2],
            on: s.pair_on.clone(),
        };
        self.spare_pairs = PairStore::default();
        for (b, r) in self.bodies.iter_mut().zip(&s.bodies) {
            b.state = (&r.state).into();
            b.interval_start = (&r.interval_start).into();
            b.interval_end = (&r.interval_end).into();
            b.wrench = WrenchAccumulator {
                impulse: V3::from(r.impulse),
                angular_impulse: V3::from(r.angular_impulse),
                peak: r.peak,
                duration: r.duration,
                last_force: V3::from(r.last_force),
                last_torque: V3::from(r.last_torque),
            };
        }
        self.body_near = s.body_near.clone();
        self.body_cullable = s.body_cullable;
        self.body_gaps = s.body_gaps.clone();
        self.skin = s.skin;
        self.reach = s.reach;
        self.rmax = s.rmax;
        self.refresh_derived();
        self.time = s.time;
        self.steps = s.steps;
        self.rebuilds = s.rebuilds;
        self.rebuild_seconds = s.rebuild_seconds;
        let [d, f, r, a, g, w] = s.ledger;
        self.ledger = EnergyLedger {
            dissipated_damping: d,
            dissipated_friction: f,
            dissipated_rolling: r,
            dissipated_adhesion: a,
            work_gravity: g,
            work_bodies: w,
        };
        self.energy_reference = s.energy_reference;
        self.guard_last_energy = s.guard_last_energy;
        self.diag.active_contacts = s.active_contacts as usize;
        self.diag.listed_pairs = s.listed_pairs as usize;
        self.diag.max_overlap_ratio = s.max_overlap_ratio;
        self.diag.rebuilds = s.rebuilds;
        self.diag.steps = s.steps;
        self.needs_rebuild = s.needs_rebuild;
        self.forces_valid = s.forces_valid;
        self.kick_pending = s.kick_pending;
        Ok(())
    }
}
