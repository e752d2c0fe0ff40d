//! The state a world steps: particles (flat structure of arrays, reordered
//! by cell at each rebuild), per-pair history and reactions, and the
//! per-chunk results of a step's passes.

use super::{World, V3};
use crate::contact::ContactHistory;
use crate::neighbour::PairList;

/// Body-contact history slots per particle; a particle touching more body
/// features at once evaluates the extra contacts with fresh history.
pub const BODY_SLOTS: usize = 4;

/// Initial state of one particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleInit {
    /// Centre \[m\].
    pub position: V3,
    /// Velocity [m/s].
    pub velocity: V3,
    /// Angular velocity [rad/s].
    pub angular_velocity: V3,
    /// Radius \[m\].
    pub radius: f64,
}

impl ParticleInit {
    /// A particle at rest.
    pub fn at_rest(position: V3, radius: f64) -> Self {
        ParticleInit {
            position,
            velocity: V3::zeros(),
            angular_velocity: V3::zeros(),
            radius,
        }
    }
}

/// History of one particle–body contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodySlot {
    /// (body index << 32) | feature, or `u64::MAX` when free.
    pub key: u64,
    /// Contact history.
    pub hist: ContactHistory,
}

impl Default for BodySlot {
    fn default() -> Self {
        BodySlot {
            key: u64::MAX,
            hist: ContactHistory::default(),
        }
    }
}

/// Flat structure-of-arrays particle state. Index order changes at each
/// neighbour rebuild (sorted by cell); `id` is stable.
#[derive(Clone, Debug, Default)]
pub struct Particles {
    /// Centres \[m\].
    pub pos: Vec<V3>,
    /// Velocities [m/s].
    pub vel: Vec<V3>,
    /// Angular velocities [rad/s].
    pub omega: Vec<V3>,
    /// Forces \[N\] from the last step.
    pub force: Vec<V3>,
    /// Torques [N·m] from the last step.
    pub torque: Vec<V3>,
    /// Radii \[m\].
    pub radius: Vec<f64>,
    /// 1/m [1/kg].
    pub inv_mass: Vec<f64>,
    /// 1/I, I = 2/5 m r² [1/(kg·m²)].
    pub inv_inertia: Vec<f64>,
    /// Stable ids.
    pub id: Vec<u32>,
    /// Body-contact history slots.
    pub body_slots: Vec<[BodySlot; BODY_SLOTS]>,
    pub(super) pos_at_build: Vec<V3>,
    pub(super) scratch_bits: Vec<u64>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    /// Reorders every array by `order` (new\[i\] = old[order\[i\]]) in place,
    /// following the permutation's cycles (one bit of scratch per particle,
    /// kept between rebuilds), and trims capacities grown by `push`.
    pub(super) fn permute(&mut self, order: &[u32]) {
        fn p<T: Copy>(v: &mut Vec<T>, order: &[u32], seen: &mut [u64]) {
            seen.iter_mut().for_each(|w| *w = 0);
            for start in 0..order.len() {
                if (seen[start >> 6] >> (start & 63)) & 1 != 0 {
                    continue;
                }
                let tmp = v[start];
                let mut j = start;
                loop {
                    seen[j >> 6] |= 1u64 << (j & 63);
                    let k = order[j] as usize;
                    if k == start {
                        v[j] = tmp;
                        break;
                    }
                    v[j] = v[k];
                    j = k;
                }
            }
            if v.capacity() > v.len() + v.len() / 4 + 64 {
                v.shrink_to_fit();
            }
        }
        let n = order.len();
        if self.pos.len() != n {
            // A subset (retain): gather into new arrays.
            fn g<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
                let nv: Vec<T> = order.iter().map(|&o| v[o as usize]).collect();
                *v = nv;
            }
            g(&mut self.pos, order);
            g(&mut self.vel, order);
            g(&mut self.omega, order);
            g(&mut self.force, order);
            g(&mut self.torque, order);
            g(&mut self.radius, order);
            g(&mut self.inv_mass, order);
            g(&mut self.inv_inertia, order);
            g(&mut self.id, order);
            g(&mut self.body_slots, order);
            g(&mut self.pos_at_build, order);
            return;
        }
        let mut seen = std::mem::take(&mut self.scratch_bits);
        seen.resize(n.div_ceil(64), 0);
        p(&mut self.pos, order, &mut seen);
        p(&mut self.vel, order, &mut seen);
        p(&mut self.omega, order, &mut seen);
        p(&mut self.force, order, &mut seen);
        p(&mut self.torque, order, &mut seen);
        p(&mut self.radius, order, &mut seen);
        p(&mut self.inv_mass, order, &mut seen);
        p(&mut self.inv_inertia, order, &mut seen);
        p(&mut self.id, order, &mut seen);
        p(&mut self.body_slots, order, &mut seen);
        if self.pos_at_build.capacity() > n + n / 4 + 64 {
            self.pos_at_build.shrink_to_fit();
        }
        self.scratch_bits = seen;
    }
}

/// Per-pair state. Pass 1 adds a pair's force and torque on *i* straight
/// into particle *i* (rows are owned by one chunk) and stores the *j*-side
/// reaction (`fj`, `tj`) of each pair, flagged active in `on`; pass 2
/// gathers the reactions without a test. Invariants: `on[k] == 0` implies
/// zero history for pair k, so inactive pairs are skipped without touching
/// their history, and a reaction of [`NO_REACTION`], which pass 2 adds
/// without changing a bit (x + (−0) = x for every x, ±0 included).
#[derive(Clone, Debug, Default)]
pub(super) struct PairStore {
    pub(super) list: PairList,
    pub(super) xi: Vec<V3>,
    pub(super) roll: Vec<V3>,
    pub(super) bonded: Vec<bool>,
    pub(super) fj: Vec<V3>,
    pub(super) tj: Vec<V3>,
    pub(super) on: Vec<u8>,
}

/// The reaction stored for a pair that is not active: −0 in every
/// component, the identity of IEEE addition.
pub(crate) const NO_REACTION: V3 = V3::new(-0.0, -0.0, -0.0);

#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ChunkAcc {
    pub(super) diss: [f64; 4],
    /// Elastic energy stored in the chunk's pairs, then in its particles'
    /// body contacts, after the step (with energy tracking) \[J\].
    pub(super) stored: f64,
    pub(super) work_gravity: f64,
    pub(super) work_bodies: f64,
    pub(super) max_overlap_ratio: f64,
    pub(super) max_disp2: f64,
    pub(super) nonfinite: bool,
    pub(super) active: u32,
}

impl World {
    /// Bytes held by the particle, pair (current and spare list) and
    /// neighbour arrays (capacities, i.e. what is actually allocated).
    pub fn memory_bytes(&self) -> usize {
        let ps = &self.particles;
        let v = std::mem::size_of::<V3>();
        let slot = std::mem::size_of::<[BodySlot; BODY_SLOTS]>();
        let particles = (ps.pos.capacity()
            + ps.vel.capacity()
            + ps.omega.capacity()
            + ps.force.capacity()
            + ps.torque.capacity()
            + ps.pos_at_build.capacity())
            * v
            + (ps.radius.capacity() + ps.inv_mass.capacity() + ps.inv_inertia.capacity()) * 8
            + ps.id.capacity() * 4
            + ps.scratch_bits.capacity() * 8
            + ps.body_slots.capacity() * slot;
        let store = |pr: &PairStore| {
            (pr.list.partner.capacity()
                + pr.list.pair_row.capacity()
                + pr.list.trans_pair.capacity()
                + pr.list.row_ptr.capacity()
                + pr.list.trans_ptr.capacity()
                + pr.list.scratch.iter().map(Vec::capacity).sum::<usize>())
                * 4
                + (pr.xi.capacity() + pr.roll.capacity() + pr.fj.capacity() + pr.tj.capacity()) * v
                + pr.bonded.capacity()
                + pr.on.capacity()
        };
        particles
            + store(&self.pairs)
            + store(&self.spare_pairs)
            + self.body_near.capacity() * 8
            + self.wave.memory_bytes()
            + (self.idx_of_id.capacity()
                + self.cell_start.capacity()
                + self.cell_of.capacity()
                + self.order.capacity()
                + self.scratch_ids.capacity())
                * 4
    }
}
