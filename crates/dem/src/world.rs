//! The particle system (flat SoA arrays) and the kinematic bodies, stepped
//! by velocity Verlet (see [`crate::integrate`]).
//!
//! One step (`dt` [s]):
//! 1. half kick + drift of every particle (parallel over fixed chunks); the
//!    previous step's second half kick is applied in the same pass (same
//!    operations in the same order as two passes, so bitwise equal);
//! 2. rebuild the neighbour list if any particle moved more than skin/2
//!    (buffers are reused; history of active pairs is carried by ids; each
//!    particle is marked with the static bodies within one skin);
//! 3. bodies move to their state at t + dt;
//! 4. pass 1 over pairs (by rows of i): each pair's force/torque on i is
//!    added to particle i (gravity first, then the row in order), its
//!    history updated, its reaction on j stored (−0 when it is not active)
//!    and its activity flag set; listed pairs that do not touch cost a
//!    distance test (history and reaction are reset once, when they
//!    separate);
//!    with AVX, Hertz–Mindlin and CDT rolling or none, the touching pairs
//!    are evaluated four per instruction (`pair_lanes`, same results);
//! 5. pass 2 over particles: each particle adds the reactions of its pairs
//!    in transposed-CSR order and evaluates its body contacts
//!    (history in per-particle slots keyed by (body, feature)); static bodies
//!    not marked near it at the rebuild are skipped;
//! 6. second half kick: deferred into the next step's pass 1 and, within
//!    one `advance`, applied with the next step's kick and drift (1) by
//!    each chunk of pass 2 once its forces are complete, while the chunk is
//!    in cache; the last step of an `advance` and steps the guard checks
//!    apply it on their own.
//!
//! Passes 1 and 2 run chunk by chunk in one parallel region: a chunk's
//! pass 2 follows as soon as the pass 1 of every chunk with a pair into it
//! is done (see [`schedule`]). On one thread, a state too large for the
//! cache runs several steps per sweep of the chunks, each step a chunk
//! behind the one before, with the same results (module `wavefront`).
//!
//! Reductions (body wrenches, energies, guard maxima) are made per fixed
//! chunk of [`CHUNK`] particles and summed sequentially in chunk order, so
//! results are bitwise identical whatever the number of rayon threads. The
//! caller chooses the threads: run `advance` inside `pool.install(..)`.

use crate::body::{Body, BodyId, BodyMotion, BodyState, IntervalWrench, Pose};
use crate::contact::{
    self, ConstantDirectionalTorque, ContactGeometry, ContactHistory, Epsd, Features, HertzMindlin,
    HertzMindlinJkr, LinearSpringDashpot, Model, NoRolling, NormalLaw, RollingLaw,
};
use crate::energy::{EnergyLedger, EnergyReport};
use crate::geometry::SurfaceContact;
use crate::integrate::{drift, half_kick};
use crate::material::{LinearParams, Material, PairCoeffs, PairProperties};
use crate::neighbour::{sort_by_cell, CellGrid, PairList};
use crate::stability::{GuardConfig, StabilityError};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

mod checkpoint;
#[cfg(target_arch = "x86_64")]
mod pair_lanes;
mod schedule;
mod wavefront;
pub use checkpoint::{BodyRecord, BodyStateRecord, SlotState, WorldState};
use schedule::Schedule;
use wavefront::Wavefront;

type V3 = Vector3<f64>;

/// Particles per chunk of parallel work and of every reduction. The
/// threads' segments are cut at chunk boundaries, so smaller chunks balance
/// them better (256 against 512: 0.0610, 0.0615 against 0.0650, 0.0631 µs
/// per particle-step on 2 threads at 1e4); the chunk size sets the order of
/// the sums, so a change moves results by rounding.
pub const CHUNK: usize = 256;
/// Body-contact history slots per particle; a particle touching more body
/// features at once evaluates the extra contacts with fresh history.
pub const BODY_SLOTS: usize = 4;
const MAX_EMIT: usize = 16;

/// Normal contact law of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NormalModel {
    /// Hertz–Mindlin (no slip).
    HertzMindlin,
    /// Hertz–Mindlin with JKR cohesion.
    HertzMindlinJkr,
    /// Linear spring–dashpot.
    Linear,
}

/// Rolling resistance law of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RollingModel {
    /// None.
    None,
    /// Constant directional torque.
    Cdt,
    /// Elastic–plastic spring–dashpot (Ai type C).
    Epsd,
}

/// Scene-wide settings of a world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    /// Time step Δt [s].
    pub dt: f64,
    /// Gravity [m/s²].
    pub gravity: [f64; 3],
    /// Normal law.
    pub normal: NormalModel,
    /// Rolling law.
    pub rolling: RollingModel,
    /// Verlet skin [m]; 0 picks 0.1 × the largest diameter.
    pub skin: f64,
    /// Linear-model and EPSD parameters.
    pub linear: LinearParams,
    /// Track dissipation and work for the energy balance (small cost).
    pub track_energy: bool,
    /// Run-time stability guard.
    pub guard: GuardConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            dt: 1e-5,
            gravity: [0.0, 0.0, -9.81],
            normal: NormalModel::HertzMindlin,
            rolling: RollingModel::None,
            skin: 0.0,
            linear: LinearParams::default(),
            track_energy: false,
            guard: GuardConfig::default(),
        }
    }
}

/// Initial state of one particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleInit {
    /// Centre [m].
    pub position: V3,
    /// Velocity [m/s].
    pub velocity: V3,
    /// Angular velocity [rad/s].
    pub angular_velocity: V3,
    /// Radius [m].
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
    /// Centres [m].
    pub pos: Vec<V3>,
    /// Velocities [m/s].
    pub vel: Vec<V3>,
    /// Angular velocities [rad/s].
    pub omega: Vec<V3>,
    /// Forces [N] from the last step.
    pub force: Vec<V3>,
    /// Torques [N·m] from the last step.
    pub torque: Vec<V3>,
    /// Radii [m].
    pub radius: Vec<f64>,
    /// 1/m [1/kg].
    pub inv_mass: Vec<f64>,
    /// 1/I, I = 2/5 m r² [1/(kg·m²)].
    pub inv_inertia: Vec<f64>,
    /// Stable ids.
    pub id: Vec<u32>,
    /// Body-contact history slots.
    pub body_slots: Vec<[BodySlot; BODY_SLOTS]>,
    pos_at_build: Vec<V3>,
    scratch_bits: Vec<u64>,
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
    /// Reorders every array by `order` (new[i] = old[order[i]]) in place,
    /// following the permutation's cycles (one bit of scratch per particle,
    /// kept between rebuilds), and trims capacities grown by `push`.
    fn permute(&mut self, order: &[u32]) {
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
struct PairStore {
    list: PairList,
    xi: Vec<V3>,
    roll: Vec<V3>,
    bonded: Vec<bool>,
    fj: Vec<V3>,
    tj: Vec<V3>,
    on: Vec<u8>,
}

/// The reaction stored for a pair that is not active: −0 in every
/// component, the identity of IEEE addition.
pub(crate) const NO_REACTION: V3 = V3::new(-0.0, -0.0, -0.0);

#[derive(Clone, Copy, Debug, Default)]
struct ChunkAcc {
    diss: [f64; 4],
    /// Elastic energy stored in the chunk's pairs, then in its particles'
    /// body contacts, after the step (with energy tracking) [J].
    stored: f64,
    work_gravity: f64,
    work_bodies: f64,
    max_overlap_ratio: f64,
    max_disp2: f64,
    nonfinite: bool,
    active: u32,
}

/// Pair history record keyed by particle ids (snapshots, restarts).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairRecord {
    /// Id of the particle the history is relative to.
    pub id_i: u32,
    /// Id of the partner.
    pub id_j: u32,
    /// History.
    pub hist: ContactHistory,
}

#[derive(Clone, Copy)]
struct Ptr<T>(*mut T);
unsafe impl<T> Send for Ptr<T> {}
unsafe impl<T> Sync for Ptr<T> {}
impl<T> Ptr<T> {
    /// # Safety
    /// Callers write disjoint indices from different threads.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    unsafe fn at(&self, i: usize) -> &mut T {
        &mut *self.0.add(i)
    }
    /// # Safety
    /// `i` is in bounds and no thread writes index `i` meanwhile.
    #[inline(always)]
    unsafe fn get(&self, i: usize) -> T
    where
        T: Copy,
    {
        *self.0.add(i)
    }
}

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

/// A DEM world: particles of one material, kinematic bodies, contact laws.
pub struct World {
    config: WorldConfig,
    particle_material: Material,
    particle_pair: PairProperties,
    pp_coeffs: PairCoeffs,
    body_coeffs: Vec<PairCoeffs>,
    /// Particle state.
    pub particles: Particles,
    bodies: Vec<Body>,
    pairs: PairStore,
    idx_of_id: Vec<u32>,
    next_id: u32,
    grid: CellGrid,
    order: Vec<u32>,
    cell_start: Vec<u32>,
    /// Each particle's cell while sorting (scratch reused at rebuilds).
    cell_of: Vec<u32>,
    needs_rebuild: bool,
    chunk_acc: Vec<ChunkAcc>,
    chunk_wrench: Vec<[V3; 2]>,
    time: f64,
    steps: u64,
    rebuilds: u64,
    rebuild_seconds: f64,
    skin: f64,
    reach: f64,
    ledger: EnergyLedger,
    energy_reference: Option<f64>,
    guard_last_energy: Option<f64>,
    diag: StepDiagnostics,
    forces_valid: bool,
    body_gaps: Vec<f64>,
    /// Bounding radius of each body's surface (at the last rebuild).
    body_bounds: Vec<f64>,
    /// Largest particle radius at the last rebuild [m].
    rmax: f64,
    /// Per particle: bit b set when static body b (< 64) may touch it before
    /// the next rebuild (found at the rebuild with a margin of one skin).
    body_near: Vec<u64>,
    /// Bit b set when body b (< 64) is static, so it is culled by `body_near`.
    body_cullable: u64,
    /// Second half kick of the last step not yet applied (it is fused into
    /// the next step's first pass inside one `advance`).
    kick_pending: bool,
    /// This step's kicks and drift were already applied by the previous
    /// step's pass 2 (within one `advance`).
    drifted: bool,
    scratch_ids: Vec<u32>,
    /// Order of the chunks' passes (see [`Schedule`]).
    schedule: Schedule,
    spare_pairs: PairStore,
    /// (radius, 1/m) when every particle has the same (set at rebuilds).
    uniform: Option<(f64, f64)>,
    /// Whether pass 1 may use the uniform-particle kernel.
    uniform_kernel: bool,
    /// Whether pass 1 may use its AVX copy where the CPU has AVX.
    simd_kernel: bool,
    /// Elastic energy stored in the contacts as the last step's force pass
    /// summed it, while the state is the one that pass saw (see
    /// [`World::step_energy`]) [J].
    pass_stored: Option<f64>,
    /// Steps in groups swept together, and what a group saves (see
    /// [`wavefront`]).
    wave: Wavefront,
    /// `steps` at the last rebuild.
    rebuild_step: u64,
}

/// Clears `v` and fills it with `n` copies of `x`, growing the allocation
/// (by an eighth more than needed) only when it is too small, and trimming
/// it when it is far too large, so capacity tracks the pair count.
pub(crate) fn fit<T: Clone>(v: &mut Vec<T>, n: usize, x: T) {
    v.clear();
    if v.capacity() < n {
        v.reserve_exact(n + n / 8);
    } else if v.capacity() > 2 * n + 1024 {
        v.shrink_to(n + n / 8);
    }
    v.resize(n, x);
}

/// Pair-independent values of a world whose particles all have the same
/// radius and mass (the same formulas as the per-pair ones, so the values
/// are identical).
#[derive(Clone, Copy)]
struct UniformPair {
    r: f64,
    inv_m: f64,
    cut2: f64,
    r_eff: f64,
    m_eff: f64,
    rolling_inertia: f64,
    weight: V3,
}

impl UniformPair {
    fn new<F: Features>(r: f64, inv_m: f64, g: V3) -> Self {
        let cut = r + r;
        UniformPair {
            r,
            inv_m,
            cut2: cut * cut,
            r_eff: r * r / (r + r),
            m_eff: 1.0 / (inv_m + inv_m),
            rolling_inertia: rolling_inertia::<F>(r, r, inv_m, inv_m),
            weight: g / inv_m,
        }
    }
}

/// Equivalent rolling inertia of a pair (1.4 r²/m of both, harmonic mean).
#[inline(always)]
fn rolling_inertia<F: Features>(ri: f64, rj: f64, mi: f64, mj: f64) -> f64 {
    if F::Rolling::HAS_STATE {
        let a1 = 1.4 * ri * ri / mi;
        let a2 = 1.4 * rj * rj / mj;
        a1 * a2 / (a1 + a2)
    } else if F::Rolling::ENABLED {
        // With one division.
        let (a1, a2) = (ri * ri * mj, rj * rj * mi);
        1.4 * ri * ri * rj * rj / (a1 + a2)
    } else {
        0.0
    }
}

/// Whether the CPU runs the AVX copy of pass 1 (checked once, cached).
#[inline]
fn avx_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`pair_rows`] compiled for AVX (three-operand SSE forms, fewer register
/// copies). FMA is not enabled, so every operation rounds as in the
/// portable copy and results are bitwise the same.
///
/// # Safety
/// As [`pair_rows`]; the CPU supports AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn pair_rows_avx<F: Features, const U: bool>(
    ctx: &PairCtx,
    ch: usize,
) -> ([f64; 4], f64, u32, f64) {
    pair_rows::<F, U>(ctx, ch)
}

/// Everything the kick–drift pass reads and writes.
#[derive(Clone, Copy)]
struct KickCtx {
    n: usize,
    dt: f64,
    g: V3,
    pos: Ptr<V3>,
    vel: Ptr<V3>,
    omega: Ptr<V3>,
    force: Ptr<V3>,
    torque: Ptr<V3>,
    inv_m: Ptr<f64>,
    inv_i: Ptr<f64>,
    pab: Ptr<V3>,
}

impl KickCtx {
    /// The arrays of `ps` the kick–drift reads and writes, lengths checked;
    /// valid while `ps` is not resized.
    fn of(ps: &mut Particles, dt: f64, g: V3) -> Self {
        let n = ps.len();
        assert!(
            ps.vel.len() == n
                && ps.omega.len() == n
                && ps.force.len() == n
                && ps.torque.len() == n
                && ps.inv_mass.len() == n
                && ps.inv_inertia.len() == n
                && ps.pos_at_build.len() == n
        );
        KickCtx {
            n,
            dt,
            g,
            pos: Ptr(ps.pos.as_mut_ptr()),
            vel: Ptr(ps.vel.as_mut_ptr()),
            omega: Ptr(ps.omega.as_mut_ptr()),
            force: Ptr(ps.force.as_mut_ptr()),
            torque: Ptr(ps.torque.as_mut_ptr()),
            inv_m: Ptr(ps.inv_mass.as_mut_ptr()),
            inv_i: Ptr(ps.inv_inertia.as_mut_ptr()),
            pab: Ptr(ps.pos_at_build.as_mut_ptr()),
        }
    }
}

/// First half kick (after the previous step's deferred second one when
/// `PENDING`) and drift of the particles of chunk `c`; returns (work of
/// gravity, largest squared displacement since the last rebuild, NaN where
/// a position is not finite).
///
/// # Safety
/// Lengths as asserted in `step_impl`; concurrent chunks are disjoint.
#[inline(always)]
unsafe fn kick_drift_chunk<F: Features, const PENDING: bool>(k: &KickCtx, c: usize) -> (f64, f64) {
    let KickCtx {
        n,
        dt,
        g,
        pos,
        vel,
        omega,
        force,
        torque,
        inv_m,
        inv_i,
        pab,
    } = *k;
    let mut wg = 0.0;
    let mut md = 0.0f64;
    // The sum of the squared displacements is finite unless one is not
    // (`max` drops NaN).
    let mut sum = 0.0f64;
    // Every load of a particle comes before its stores: where the arrays
    // lie a multiple of 4 KiB apart, a load after a store to another array
    // at the same offset waits for it (1e4 bench: 0.109 against 0.098 µs
    // per particle-step with one such layout).
    for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
        let (mut x, mut v, mut w) = (*pos.at(i), *vel.at(i), *omega.at(i));
        let (f, t) = (*force.at(i), *torque.at(i));
        let (im, ii) = (*inv_m.at(i), *inv_i.at(i));
        let built = *pab.at(i);
        if PENDING {
            half_kick(&mut v, &f, im, dt);
            half_kick(&mut w, &t, ii, dt);
        }
        half_kick(&mut v, &f, im, dt);
        half_kick(&mut w, &t, ii, dt);
        let dx = drift(&mut x, &v, dt);
        *vel.at(i) = v;
        *omega.at(i) = w;
        *pos.at(i) = x;
        if F::ENERGY {
            wg += g.dot(&dx) / im;
        }
        let d2 = (x - built).norm_squared();
        md = md.max(d2);
        sum += d2;
    }
    // x − x is +0 for finite x and NaN otherwise; md + 0 is md.
    #[allow(clippy::eq_op)]
    (wg, md + (sum - sum))
}

/// [`kick_drift_chunk`] compiled for AVX (see [`pair_rows_avx`]).
///
/// # Safety
/// As [`kick_drift_chunk`]; the CPU supports AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn kick_drift_chunk_avx<F: Features, const PENDING: bool>(
    k: &KickCtx,
    c: usize,
) -> (f64, f64) {
    kick_drift_chunk::<F, PENDING>(k, c)
}

/// Transposed entries pass 2 adds per particle without a loop test (a
/// particle has 3.1 on average in a settled bed; more take a loop). 4 was
/// faster than 3 or 6 in `cosim bench dem --particles 10000`.
const UNROLLED_REACTIONS: usize = 4;

/// Everything pass 2 reads and writes.
struct GatherCtx<'a> {
    n: usize,
    dt: f64,
    nb: usize,
    acc: Ptr<ChunkAcc>,
    cw: Ptr<[V3; 2]>,
    near: &'a [u64],
    always: u64,
    cullable: u64,
    force: Ptr<V3>,
    torque: Ptr<V3>,
    slots: Ptr<[BodySlot; BODY_SLOTS]>,
    trans_ptr: &'a [u32],
    trans_pair: &'a [u32],
    /// Reactions, two slots past the pairs holding NO_REACTION (`spare` is
    /// the first).
    fj: Ptr<V3>,
    tj: Ptr<V3>,
    spare: usize,
    pos: Ptr<V3>,
    vel: Ptr<V3>,
    omega: Ptr<V3>,
    radius: &'a [f64],
    inv_m: &'a [f64],
    bodies: &'a [Body],
    body_gap: &'a [f64],
    body_bound: &'a [f64],
    bcoef: &'a [PairCoeffs],
    /// The next step's kick–drift, fused (see [`World::compute_forces`]).
    kick: Option<KickCtx>,
}

/// [`gather_chunk`] compiled for AVX (see [`pair_rows_avx`]).
///
/// # Safety
/// As [`gather_chunk`]; the CPU supports AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn gather_chunk_avx<F: Features>(ctx: &GatherCtx, ch: usize) {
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
/// Array lengths as asserted in [`World::compute_forces`]; chunks run
/// concurrently write disjoint particles and their own accumulators.
#[inline(always)]
unsafe fn gather_chunk<F: Features, const AVX: bool>(ctx: &GatherCtx, ch: usize) {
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

/// Everything pass 1 reads and writes.
struct PairCtx<'a> {
    n: usize,
    row_ptr: &'a [u32],
    partner: &'a [u32],
    pair_row: &'a [u32],
    /// Kinematics, read only (raw: pass 2 of other chunks updates theirs
    /// meanwhile, see [`World::compute_forces`]).
    pos: Ptr<V3>,
    vel: Ptr<V3>,
    omega: Ptr<V3>,
    radius: &'a [f64],
    inv_m: &'a [f64],
    xi: Ptr<V3>,
    roll: Ptr<V3>,
    bonded: Ptr<bool>,
    fj: Ptr<V3>,
    tj: Ptr<V3>,
    on: Ptr<u8>,
    force: Ptr<V3>,
    torque: Ptr<V3>,
    c: PairCoeffs,
    gap: f64,
    g: V3,
    dt: f64,
    u: UniformPair,
}

/// Pass 1 over the rows of chunk `ch`: returns (dissipation, largest
/// δ/r_min, active pairs). With `U` every particle has radius `ctx.u.r` and
/// inverse mass `ctx.u.inv_m` (same results as `U = false`, with the
/// pair-independent values taken from `ctx.u`).
///
/// # Safety
/// Array lengths as asserted in [`World::pair_pass`]; partners < n; chunks
/// run concurrently write disjoint rows.
#[inline(always)]
unsafe fn pair_rows<F: Features, const U: bool>(
    ctx: &PairCtx,
    ch: usize,
) -> ([f64; 4], f64, u32, f64) {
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
        roll,
        bonded,
        fj,
        tj,
        on,
        force,
        torque,
        gap,
        g,
        dt,
        u,
        ..
    } = *ctx;
    let c = &ctx.c;
    let mut d = [0.0; 4];
    let mut stored = 0.0;
    let (mut mo_num, mut mo_den) = (0.0f64, 1.0f64);
    let mut active = 0u32;
    for i in ch * CHUNK..((ch + 1) * CHUNK).min(n) {
        // SAFETY: i < n; row_ptr has n + 1 entries; partners < n.
        let xi_i = pos.get(i);
        let (ri, mi) = if U {
            (u.r, u.inv_m)
        } else {
            (*radius.get_unchecked(i), *inv_m.get_unchecked(i))
        };
        let (vi, wi) = (vel.get(i), omega.get(i));
        let mut f_i = if U { u.weight } else { g / mi };
        let mut t_i = V3::zeros();
        let (k0, k1) = (
            *row_ptr.get_unchecked(i) as usize,
            *row_ptr.get_unchecked(i + 1) as usize,
        );
        for k in k0..k1 {
            let j = *partner.get_unchecked(k) as usize;
            let pj = pos.get(j);
            let rj = if U { ri } else { *radius.get_unchecked(j) };
            let dvec = pj - xi_i;
            let dist2 = dvec.norm_squared();
            let was_bonded = F::Normal::COHESIVE && *bonded.at(k);
            let cut2 = if U && !was_bonded {
                u.cut2
            } else {
                let cut = ri + rj + if was_bonded { gap } else { 0.0 };
                cut * cut
            };
            let on_k = on.at(k);
            if dist2 >= cut2 {
                if *on_k != 0 {
                    *on_k = 0;
                    *fj.at(k) = NO_REACTION;
                    *tj.at(k) = NO_REACTION;
                    *xi.at(k) = V3::zeros();
                    if F::Rolling::HAS_STATE {
                        *roll.at(k) = V3::zeros();
                    }
                    if F::Normal::COHESIVE {
                        *bonded.at(k) = false;
                    }
                }
                continue;
            }
            let (vj, wj) = (vel.get(j), omega.get(j));
            let mj = if U { mi } else { *inv_m.get_unchecked(j) };
            let dist = dist2.sqrt();
            let nrm = dvec * (1.0 / dist);
            let delta = ri + rj - dist;
            let (rci, rcj) = (ri - 0.5 * delta, rj - 0.5 * delta);
            let v_rel = vi - vj + (wi * rci + wj * rcj).cross(&nrm);
            let geom = ContactGeometry {
                n: nrm,
                delta,
                r_eff: if U { u.r_eff } else { ri * rj / (ri + rj) },
                m_eff: if U { u.m_eff } else { 1.0 / (mi + mj) },
                v_rel,
                w_rel: wi - wj,
                rolling_inertia: if U {
                    u.rolling_inertia
                } else {
                    rolling_inertia::<F>(ri, rj, mi, mj)
                },
            };
            let mut h = if *on_k != 0 {
                ContactHistory {
                    xi: *xi.at(k),
                    roll: if F::Rolling::HAS_STATE {
                        *roll.at(k)
                    } else {
                        V3::zeros()
                    },
                    bonded: was_bonded,
                }
            } else {
                ContactHistory::default()
            };
            let out = contact::resolve::<F>(c, &geom, &mut h, dt);
            *xi.at(k) = h.xi;
            if F::Rolling::HAS_STATE {
                *roll.at(k) = h.roll;
            }
            if F::Normal::COHESIVE {
                *bonded.at(k) = h.bonded;
            }
            if F::ENERGY {
                d[0] += out.dissipated_damping;
                d[1] += out.dissipated_friction;
                d[2] += out.dissipated_rolling;
                d[3] += out.dissipated_adhesion;
                stored += stored_after::<F>(c, &geom, &h);
            }
            if !out.active {
                *on_k = 0;
                *fj.at(k) = NO_REACTION;
                *tj.at(k) = NO_REACTION;
                continue;
            }
            *on_k = 1;
            let arm = nrm.cross(&out.tangential);
            f_i += out.force;
            t_i += arm * rci + out.rolling_torque;
            *fj.at(k) = -out.force;
            *tj.at(k) = arm * rcj - out.rolling_torque;
            active += 1;
            if U {
                // δ/r is largest where δ is.
                mo_num = mo_num.max(delta);
            } else {
                // Largest δ/r_min as a fraction, without a division.
                let rm = ri.min(rj);
                if delta * mo_den > mo_num * rm {
                    (mo_num, mo_den) = (delta, rm);
                }
            }
        }
        *force.at(i) = f_i;
        *torque.at(i) = t_i;
    }
    if U {
        mo_den = u.r;
    }
    (d, mo_num / mo_den, active, stored)
}

/// Elastic energy a contact stores after its step, with history `h` as
/// stored; for a law without cohesion the bond is δ > 0 (the force pass
/// and [`World::energy`] both sum it this way) [J].
#[inline(always)]
fn stored_after<F: Features>(c: &PairCoeffs, geom: &ContactGeometry, h: &ContactHistory) -> f64 {
    let h = ContactHistory {
        bonded: if F::Normal::COHESIVE {
            h.bonded
        } else {
            geom.delta > 0.0
        },
        ..*h
    };
    contact::stored_energy::<F>(c, geom, &h)
}

macro_rules! dispatch {
    ($self:ident, $method:ident ( $($arg:expr),* )) => {{
        use NormalModel as N;
        use RollingModel as R;
        match ($self.config.normal, $self.config.rolling, $self.config.track_energy) {
            (N::HertzMindlin, R::None, false) => $self.$method::<Model<HertzMindlin, NoRolling, false>>($($arg),*),
            (N::HertzMindlin, R::None, true) => $self.$method::<Model<HertzMindlin, NoRolling, true>>($($arg),*),
            (N::HertzMindlin, R::Cdt, false) => $self.$method::<Model<HertzMindlin, ConstantDirectionalTorque, false>>($($arg),*),
            (N::HertzMindlin, R::Cdt, true) => $self.$method::<Model<HertzMindlin, ConstantDirectionalTorque, true>>($($arg),*),
            (N::HertzMindlin, R::Epsd, false) => $self.$method::<Model<HertzMindlin, Epsd, false>>($($arg),*),
            (N::HertzMindlin, R::Epsd, true) => $self.$method::<Model<HertzMindlin, Epsd, true>>($($arg),*),
            (N::HertzMindlinJkr, R::None, false) => $self.$method::<Model<HertzMindlinJkr, NoRolling, false>>($($arg),*),
            (N::HertzMindlinJkr, R::None, true) => $self.$method::<Model<HertzMindlinJkr, NoRolling, true>>($($arg),*),
            (N::HertzMindlinJkr, R::Cdt, false) => $self.$method::<Model<HertzMindlinJkr, ConstantDirectionalTorque, false>>($($arg),*),
            (N::HertzMindlinJkr, R::Cdt, true) => $self.$method::<Model<HertzMindlinJkr, ConstantDirectionalTorque, true>>($($arg),*),
            (N::HertzMindlinJkr, R::Epsd, false) => $self.$method::<Model<HertzMindlinJkr, Epsd, false>>($($arg),*),
            (N::HertzMindlinJkr, R::Epsd, true) => $self.$method::<Model<HertzMindlinJkr, Epsd, true>>($($arg),*),
            (N::Linear, R::None, false) => $self.$method::<Model<LinearSpringDashpot, NoRolling, false>>($($arg),*),
            (N::Linear, R::None, true) => $self.$method::<Model<LinearSpringDashpot, NoRolling, true>>($($arg),*),
            (N::Linear, R::Cdt, false) => $self.$method::<Model<LinearSpringDashpot, ConstantDirectionalTorque, false>>($($arg),*),
            (N::Linear, R::Cdt, true) => $self.$method::<Model<LinearSpringDashpot, ConstantDirectionalTorque, true>>($($arg),*),
            (N::Linear, R::Epsd, false) => $self.$method::<Model<LinearSpringDashpot, Epsd, false>>($($arg),*),
            (N::Linear, R::Epsd, true) => $self.$method::<Model<LinearSpringDashpot, Epsd, true>>($($arg),*),
        }
    }};
}

impl World {
    /// An empty world of particles of `material` interacting with `pair`
    /// properties.
    pub fn new(config: WorldConfig, material: Material, pair: PairProperties) -> Self {
        let pp_coeffs = PairCoeffs::new(&material, &material, &pair, &config.linear);
        World {
            config,
            particle_material: material,
            particle_pair: pair,
            pp_coeffs,
            body_coeffs: Vec::new(),
            particles: Particles::default(),
            bodies: Vec::new(),
            pairs: PairStore::default(),
            idx_of_id: Vec::new(),
            next_id: 0,
            grid: CellGrid::default(),
            order: Vec::new(),
            cell_start: Vec::new(),
            cell_of: Vec::new(),
            needs_rebuild: true,
            chunk_acc: Vec::new(),
            chunk_wrench: Vec::new(),
            time: 0.0,
            steps: 0,
            rebuilds: 0,
            rebuild_seconds: 0.0,
            skin: config.skin,
            reach: 0.0,
            ledger: EnergyLedger::default(),
            energy_reference: None,
            guard_last_energy: None,
            diag: StepDiagnostics::default(),
            forces_valid: false,
            body_gaps: Vec::new(),
            body_bounds: Vec::new(),
            rmax: 0.0,
            body_near: Vec::new(),
            body_cullable: 0,
            kick_pending: false,
            drifted: false,
            scratch_ids: Vec::new(),
            schedule: Schedule::default(),
            pass_stored: None,
            wave: Wavefront::default(),
            rebuild_step: 0,
            spare_pairs: PairStore::default(),
            uniform: None,
            uniform_kernel: true,
            simd_kernel: true,
        }
    }

    /// Settings.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }
    /// Particle material.
    pub fn particle_material(&self) -> &Material {
        &self.particle_material
    }
    /// Particle–particle pair properties.
    pub fn particle_pair(&self) -> &PairProperties {
        &self.particle_pair
    }
    /// Simulation time [s].
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Sets the simulation time [s] (e.g. after loading a bed).
    pub fn set_time(&mut self, t: f64) {
        self.time = t;
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Time step [s].
    pub fn dt(&self) -> f64 {
        self.config.dt
    }
    /// Changes the time step [s] (check it with [`crate::stability`]).
    pub fn set_dt(&mut self, dt: f64) {
        self.config.dt = dt;
    }
    /// Diagnostics of the last step.
    pub fn diagnostics(&self) -> StepDiagnostics {
        self.diag
    }
    /// Lets pass 1 use (`true`, the default) or not the kernel specialised
    /// for particles of one radius and mass; results are the same either
    /// way (for tests).
    #[doc(hidden)]
    pub fn set_uniform_kernel(&mut self, on: bool) {
        self.uniform_kernel = on;
    }
    /// Steps per group swept together on one thread (see the `wavefront`
    /// module; results are bitwise those of single steps): `None` (the
    /// default) groups 8 where the state is 32 MiB or more, `Some(1)`
    /// never groups.
    pub fn set_wavefront_steps(&mut self, steps: Option<usize>) {
        self.wave.steps = steps;
    }

    /// Whether a group is tried only where the displacement since the last
    /// rebuild, extrapolated, stays under half the skin (`true`, the
    /// default); `false` tries every eligible group, so groups that need a
    /// rebuild are rolled back (for tests).
    #[doc(hidden)]
    pub fn set_wavefront_prediction(&mut self, on: bool) {
        self.wave.try_all = !on;
    }

    /// Groups of steps completed and rolled back (and then run step by
    /// step) so far.
    pub fn wavefront_groups(&self) -> (u64, u64) {
        (self.wave.completed, self.wave.rolled_back)
    }

    /// Lets pass 1 use (`true`, the default) or not its AVX copy on CPUs
    /// that have AVX; results are the same either way (for tests).
    #[doc(hidden)]
    pub fn set_simd_kernel(&mut self, on: bool) {
        self.simd_kernel = on;
    }
    /// Seconds spent rebuilding neighbour lists so far.
    pub fn rebuild_seconds(&self) -> f64 {
        self.rebuild_seconds
    }

    /// Replaces the particle–particle properties (e.g. after settling with
    /// boosted damping); contact history is kept.
    pub fn set_particle_pair(&mut self, pair: PairProperties) {
        self.pass_stored = None;
        self.particle_pair = pair;
        self.pp_coeffs = PairCoeffs::new(
            &self.particle_material,
            &self.particle_material,
            &pair,
            &self.config.linear,
        );
        self.needs_rebuild = true;
    }

    /// Adds a particle of the world's material; returns its id.
    pub fn add_particle(&mut self, p: ParticleInit) -> u32 {
        self.pass_stored = None;
        let m =
            self.particle_material.density * 4.0 / 3.0 * std::f64::consts::PI * p.radius.powi(3);
        let id = self.next_id;
        self.next_id += 1;
        let ps = &mut self.particles;
        ps.pos.push(p.position);
        ps.vel.push(p.velocity);
        ps.omega.push(p.angular_velocity);
        ps.force.push(V3::zeros());
        ps.torque.push(V3::zeros());
        ps.radius.push(p.radius);
        ps.inv_mass.push(1.0 / m);
        ps.inv_inertia.push(1.0 / (0.4 * m * p.radius * p.radius));
        ps.id.push(id);
        ps.body_slots.push([BodySlot::default(); BODY_SLOTS]);
        ps.pos_at_build.push(p.position);
        self.needs_rebuild = true;
        self.forces_valid = false;
        id
    }

    /// Removes every particle for which `keep` returns false (ids of the
    /// others are kept).
    pub fn retain_particles(&mut self, keep: impl Fn(&V3, f64) -> bool) {
        self.pass_stored = None;
        let order: Vec<u32> = (0..self.particles.len())
            .filter(|&i| keep(&self.particles.pos[i], self.particles.radius[i]))
            .map(|i| i as u32)
            .collect();
        self.rebuild_with_order(Some(&order));
    }

    /// Sets the force [N] and torque [N·m] of the particle at index `i` as
    /// if computed by the last step (restarts), so the next step does not
    /// re-evaluate (and re-increment) contact history.
    pub fn set_last_force(&mut self, i: usize, force: V3, torque: V3) {
        self.pass_stored = None;
        self.particles.force[i] = force;
        self.particles.torque[i] = torque;
    }

    /// Marks the stored forces as valid for the current state (after
    /// [`World::set_last_force`] for every particle).
    pub fn mark_forces_valid(&mut self) {
        if self.needs_rebuild {
            self.rebuild();
        }
        self.forces_valid = true;
    }

    /// Current index of the particle with `id`.
    pub fn index_of(&mut self, id: u32) -> Option<usize> {
        if self.needs_rebuild {
            self.rebuild();
        }
        self.idx_of_id
            .get(id as usize)
            .copied()
            .filter(|&i| i != u32::MAX)
            .map(|i| i as usize)
    }

    /// Adds a body; returns its id.
    pub fn add_body(&mut self, body: Body) -> BodyId {
        self.pass_stored = None;
        self.body_coeffs.push(PairCoeffs::new(
            &self.particle_material,
            &body.material,
            &body.pair,
            &self.config.linear,
        ));
        self.bodies.push(body);
        self.needs_rebuild = true;
        self.forces_valid = false;
        BodyId(self.bodies.len() - 1)
    }

    /// The body `b`.
    pub fn body(&self, b: BodyId) -> &Body {
        &self.bodies[b.0]
    }
    /// The body `b`, mutably (to change its motion mode or state).
    pub fn body_mut(&mut self, b: BodyId) -> &mut Body {
        self.pass_stored = None;
        self.forces_valid = false;
        // The body may be moved or change motion mode: refresh the culling.
        self.needs_rebuild = true;
        &mut self.bodies[b.0]
    }
    /// Number of bodies.
    pub fn body_count(&self) -> usize {
        self.bodies.len()
    }

    /// Sets the state a coupled body reaches at the end of the next
    /// [`World::advance`] (pose, linear velocity [m/s], angular velocity
    /// [rad/s]). The interval starts from the body's current state.
    pub fn set_body_target(&mut self, b: BodyId, end_pose: Pose, end_lin_vel: V3, end_ang_vel: V3) {
        let body = &mut self.bodies[b.0];
        body.interval_start = body.state;
        body.interval_end = BodyState {
            pose: end_pose,
            linear_velocity: end_lin_vel,
            angular_velocity: end_ang_vel,
        };
    }

    /// Mean/peak load of the particles on body `b` over the last `advance`.
    pub fn body_wrench(&self, b: BodyId) -> IntervalWrench {
        self.bodies[b.0].wrench.wrench()
    }

    /// Instantaneous force [N] and torque [N·m] on body `b` at the last step.
    pub fn body_instant_wrench(&self, b: BodyId) -> (V3, V3) {
        let w = &self.bodies[b.0].wrench;
        (w.last_force, w.last_torque)
    }

    /// Takes `n` steps. Coupled bodies move from their interval start state
    /// to their target over the `n` steps; each body's [`IntervalWrench`]
    /// covers exactly these steps.
    pub fn advance(&mut self, n: usize) -> Result<(), StabilityError> {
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

    /// Steps of `advance(n)` from its step `k` on to run as one group (see
    /// [`wavefront`]); 0 for none. A group runs on one thread, among
    /// static bodies only, after a fused step that needs no rebuild; it
    /// holds only fused steps (neither the advance's last nor one whose
    /// guard checks energy) and runs only where the displacement since the
    /// last rebuild, extrapolated linearly over the group, stays under half
    /// the skin.
    fn group_len(&mut self, k: usize, n: usize) -> usize {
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
    fn step_group<F: Features>(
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

    fn ensure_chunks(&mut self) {
        let n = self.particles.len();
        let nc = n.div_ceil(CHUNK).max(1);
        self.chunk_acc.resize(nc, ChunkAcc::default());
        self.chunk_wrench
            .resize(nc * self.bodies.len().max(1), [V3::zeros(); 2]);
    }

    /// Applies a pending second half kick (velocities at the full step).
    fn finish_kick(&mut self) {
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
        let g = V3::from(self.config.gravity);
        self.ensure_chunks();
        let half_skin2 = 0.25 * self.skin * self.skin;
        if !self.drifted {
            let acc = Ptr(self.chunk_acc.as_mut_ptr());
            let pending = self.kick_pending;
            let k = KickCtx::of(&mut self.particles, dt, g);
            let avx = self.simd_kernel && avx_available();
            (0..self.chunk_acc.len()).into_par_iter().for_each(|c| {
                // SAFETY: each chunk writes its own particles and accumulator;
                // lengths asserted above.
                let a = unsafe { acc.at(c) };
                *a = ChunkAcc::default();
                let (wg, md) = unsafe {
                    match (pending, avx) {
                        #[cfg(target_arch = "x86_64")]
                        (true, true) => kick_drift_chunk_avx::<F, true>(&k, c),
                        #[cfg(target_arch = "x86_64")]
                        (false, true) => kick_drift_chunk_avx::<F, false>(&k, c),
                        (true, _) => kick_drift_chunk::<F, true>(&k, c),
                        (false, _) => kick_drift_chunk::<F, false>(&k, c),
                    }
                };
                a.work_gravity = wg;
                a.max_disp2 = md;
            });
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

    fn guard_check<F: Features>(&mut self) -> Result<(), StabilityError> {
        let gc = self.config.guard;
        if self.diag.max_overlap_ratio > gc.max_overlap_ratio {
            return Err(StabilityError::ExcessiveOverlap {
                step: self.steps,
                overlap_ratio: self.diag.max_overlap_ratio,
                limit: gc.max_overlap_ratio,
            });
        }
        if F::ENERGY && gc.check_energy_growth {
            let r = self.energy_report_impl::<F>(true);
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

    /// Passes 1 and 2 at the current positions/velocities, chunk by chunk
    /// in the order of [`Schedule`]. Pass 1 ([`pair_rows`]) takes the pairs
    /// by rows of i: the force/torque on i goes straight into particle i
    /// (gravity first, then the row in order), the reaction on j into the
    /// pair's slot. Pass 2 ([`gather_chunk`]) adds the reactions and the
    /// body contacts; with `fuse` it also gives each particle, once its
    /// force is complete, this step's second half kick and the next step's
    /// first half kick and drift (the next step's kick–drift pass, done
    /// while the chunk is in cache: bitwise the same operations).
    fn compute_forces<F: Features>(&mut self, fuse: bool) -> Result<(), StabilityError> {
        self.force_passes::<F>(fuse, 1, false);
        self.finish_step::<F>(fuse, None)
    }

    /// Passes 1 and 2 of [`Self::compute_forces`] for `fronts` steps: one
    /// in the order of [`Schedule`], results in `chunk_acc` and
    /// `chunk_wrench`; more as a group on one thread (see [`wavefront`]),
    /// each step fused, results per front in `wave`, which first saves the
    /// state where `save`.
    fn force_passes<F: Features>(&mut self, fuse: bool, fronts: usize, save: bool) {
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
        let avx = self.simd_kernel && avx_available();
        // Four contacts per instruction where `F` has a lane kernel.
        #[cfg(target_arch = "x86_64")]
        let lanes = avx && pair_lanes::has_lane_kernel::<F>();
        #[cfg(not(target_arch = "x86_64"))]
        let lanes = false;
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
            // kernels run only where the CPU has AVX.
            let a = unsafe { acc.at(ch) };
            let (d, mo, active, stored) = unsafe {
                #[cfg(target_arch = "x86_64")]
                use pair_lanes::pair_rows_lanes as lanes4;
                match (lanes, is_uniform, avx) {
                    #[cfg(target_arch = "x86_64")]
                    (true, true, _) => lanes4::<F, true>(&pctx, ch),
                    #[cfg(target_arch = "x86_64")]
                    (true, false, _) => lanes4::<F, false>(&pctx, ch),
                    #[cfg(target_arch = "x86_64")]
                    (false, true, true) => pair_rows_avx::<F, true>(&pctx, ch),
                    #[cfg(target_arch = "x86_64")]
                    (false, false, true) => pair_rows_avx::<F, false>(&pctx, ch),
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
                if avx {
                    gather_chunk_avx::<F>(gctx, ch);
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
    fn finish_step<F: Features>(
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

    fn max_gap(&self) -> f64 {
        let rmax = self.particles.radius.iter().cloned().fold(0.0, f64::max);
        let g = |c: &PairCoeffs, r: f64| match self.config.normal {
            NormalModel::HertzMindlinJkr => crate::contact::jkr::separation_gap(c, r),
            _ => 0.0,
        };
        let mut m = g(&self.pp_coeffs, 0.5 * rmax);
        for c in &self.body_coeffs {
            m = m.max(g(c, rmax));
        }
        m
    }

    /// Rebuilds the neighbour list now (reorders particles by cell).
    pub fn rebuild(&mut self) {
        self.pass_stored = None;
        self.rebuild_with_order(None);
    }

    fn rebuild_with_order(&mut self, subset: Option<&[u32]>) {
        let t0 = std::time::Instant::now();
        let rmax = self.particles.radius.iter().cloned().fold(0.0, f64::max);
        self.rmax = rmax;
        if self.config.skin <= 0.0 {
            self.skin = 0.2 * rmax;
        } else {
            self.skin = self.config.skin;
        }
        self.reach = self.skin + self.max_gap();
        self.body_gaps.clear();
        for c in &self.body_coeffs {
            self.body_gaps.push(match self.config.normal {
                NormalModel::HertzMindlinJkr => crate::contact::jkr::separation_gap(c, rmax),
                _ => 0.0,
            });
        }
        // Old pair data (double buffered, so no allocation in steady state),
        // keyed by ids through the old index → id map.
        std::mem::swap(&mut self.pairs, &mut self.spare_pairs);
        {
            // Only rows, partners and history of the old list are needed;
            // the buffers for the transpose, pair rows, list building and
            // reactions stay single.
            let (cur, old) = (&mut self.pairs, &mut self.spare_pairs);
            std::mem::swap(&mut cur.fj, &mut old.fj);
            std::mem::swap(&mut cur.tj, &mut old.tj);
            std::mem::swap(&mut cur.list.trans_ptr, &mut old.list.trans_ptr);
            std::mem::swap(&mut cur.list.trans_pair, &mut old.list.trans_pair);
            std::mem::swap(&mut cur.list.pair_row, &mut old.list.pair_row);
            std::mem::swap(&mut cur.list.scratch, &mut old.list.scratch);
        }
        let n_old = self.particles.len();
        let old_valid = self.spare_pairs.list.row_ptr.len() == n_old + 1
            && self.spare_pairs.on.len() == self.spare_pairs.list.len();
        self.scratch_ids.clear();
        self.scratch_ids.extend_from_slice(&self.particles.id);
        if let Some(sub) = subset {
            self.particles.permute(sub);
        }
        self.grid = CellGrid::covering(&self.particles.pos, 2.0 * rmax + self.reach);
        sort_by_cell(
            &self.grid,
            &self.particles.pos,
            &mut self.order,
            &mut self.cell_start,
            &mut self.cell_of,
        );
        let order = std::mem::take(&mut self.order);
        self.particles.permute(&order);
        self.order = order;
        {
            let ps = &mut self.particles;
            ps.pos_at_build.clear();
            ps.pos_at_build.extend_from_slice(&ps.pos);
        }
        self.idx_of_id.clear();
        self.idx_of_id.resize(self.next_id as usize, u32::MAX);
        for (i, &id) in self.particles.id.iter().enumerate() {
            self.idx_of_id[id as usize] = i as u32;
        }
        let pr = &mut self.pairs;
        pr.list.build(
            &self.grid,
            &self.cell_start,
            &self.particles.pos,
            &self.particles.radius,
            self.reach,
        );
        let np = pr.list.len();
        let has_roll = self.config.rolling == RollingModel::Epsd;
        let cohesive = self.config.normal == NormalModel::HertzMindlinJkr;
        fit(&mut pr.xi, np, V3::zeros());
        fit(&mut pr.roll, if has_roll { np } else { 0 }, V3::zeros());
        fit(&mut pr.bonded, if cohesive { np } else { 0 }, false);
        // Pass 1 writes the reaction of every pair that touches; the others
        // must hold NO_REACTION.
        fit(&mut pr.fj, np + 2, NO_REACTION);
        fit(&mut pr.tj, np + 2, NO_REACTION);
        fit(&mut pr.on, np, 0);
        if old_valid && !self.spare_pairs.list.is_empty() {
            // Carry the history of every pair that was active: by ids to the
            // new indices, then a scan of the (short) new row. Each new pair
            // matches at most one old pair, so the writes are disjoint.
            let old = &self.spare_pairs;
            let old_ids = &self.scratch_ids;
            let idx = &self.idx_of_id;
            let list = &pr.list;
            let xi_p = Ptr(pr.xi.as_mut_ptr());
            let roll_p = Ptr(pr.roll.as_mut_ptr());
            let bond_p = Ptr(pr.bonded.as_mut_ptr());
            let on_p = Ptr(pr.on.as_mut_ptr());
            let old_roll = has_roll && old.roll.len() == old.list.len();
            let old_bond = cohesive && old.bonded.len() == old.list.len();
            (0..n_old).into_par_iter().with_min_len(256).for_each(|oi| {
                for k in old.list.row_ptr[oi] as usize..old.list.row_ptr[oi + 1] as usize {
                    if old.on[k] == 0 {
                        continue;
                    }
                    let a = old_ids[oi];
                    let b = old_ids[old.list.partner[k] as usize];
                    let (ni, nj) = (idx[a as usize], idx[b as usize]);
                    if ni == u32::MAX || nj == u32::MAX {
                        continue;
                    }
                    let (row, col, sign) = if ni < nj {
                        (ni as usize, nj, 1.0)
                    } else {
                        (nj as usize, ni, -1.0)
                    };
                    let (s, e) = (list.row_ptr[row] as usize, list.row_ptr[row + 1] as usize);
                    if let Some(q) = list.partner[s..e].iter().position(|&p| p == col) {
                        let kn = s + q;
                        unsafe {
                            *xi_p.at(kn) = old.xi[k] * sign;
                            if old_roll {
                                *roll_p.at(kn) = old.roll[k] * sign;
                            }
                            if old_bond {
                                *bond_p.at(kn) = old.bonded[k];
                            }
                            *on_p.at(kn) = 1;
                        }
                    }
                }
            });
        }
        self.refresh_derived();
        self.update_body_culling();
        self.needs_rebuild = false;
        self.rebuilds += 1;
        self.rebuild_step = self.steps;
        self.wave.hold = false;
        self.wave.saved_valid = false;
        self.rebuild_seconds += t0.elapsed().as_secs_f64();
    }

    /// Values derived from the particles and bodies alone (not saved in
    /// checkpoints): the bodies' bounding radii and whether all particles
    /// have one radius and mass.
    fn refresh_derived(&mut self) {
        self.body_bounds.clear();
        self.body_bounds
            .extend(self.bodies.iter().map(|b| b.surface.bounding_radius()));
        self.uniform = {
            let ps = &self.particles;
            match (ps.radius.first(), ps.inv_mass.first()) {
                (Some(&r), Some(&m))
                    if ps.radius.iter().all(|&x| x == r) && ps.inv_mass.iter().all(|&x| x == m) =>
                {
                    Some((r, m))
                }
                _ => None,
            }
        };
    }

    /// Marks, per particle, the static bodies it may touch before the next
    /// rebuild: those within one skin (plus the cohesive gap) now, or with
    /// which it holds contact history. Other static bodies are skipped in
    /// pass 2 (a particle moves less than skin/2 between rebuilds).
    fn update_body_culling(&mut self) {
        let n = self.particles.len();
        let mut cullable = 0u64;
        for (b, body) in self.bodies.iter().enumerate().take(64) {
            if matches!(body.motion, BodyMotion::Static) {
                cullable |= 1u64 << b;
            }
        }
        self.body_cullable = cullable;
        self.body_near.clear();
        self.body_near.resize(n, 0);
        if cullable == 0 {
            return;
        }
        let ps = &self.particles;
        let bodies = &self.bodies;
        let gaps = &self.body_gaps;
        let skin = self.skin;
        self.body_near
            .par_iter_mut()
            .with_min_len(256)
            .enumerate()
            .for_each(|(i, m)| {
                let (x, r) = (ps.pos[i], ps.radius[i]);
                let mut mask = 0u64;
                for s in ps.body_slots[i].iter().filter(|s| s.key != u64::MAX) {
                    let b = (s.key >> 32) as usize;
                    if b < 64 {
                        mask |= 1u64 << b;
                    }
                }
                for (b, body) in bodies.iter().enumerate().take(64) {
                    if (cullable >> b) & 1 == 0 || (mask >> b) & 1 != 0 {
                        continue;
                    }
                    let st = &body.state;
                    let rel = x - st.pose.position;
                    let margin = gaps[b] + skin;
                    if rel.norm() > body.surface.bounding_radius() + r + margin {
                        continue;
                    }
                    let local = st.pose.orientation.inverse_transform_vector(&rel);
                    let mut hit = false;
                    body.surface
                        .sphere_contacts(&local, r, margin, &mut |_| hit = true);
                    if hit {
                        mask |= 1u64 << b;
                    }
                }
                *m = mask;
            });
    }

    /// Pair histories keyed by ids (non-zero ones only). Reads only.
    pub fn pair_records(&self) -> Vec<PairRecord> {
        let pr = &self.pairs;
        let mut out = Vec::new();
        for i in 0..self
            .particles
            .len()
            .min(pr.list.row_ptr.len().saturating_sub(1))
        {
            for k in pr.list.row_ptr[i] as usize..pr.list.row_ptr[i + 1] as usize {
                let hist = ContactHistory {
                    xi: pr.xi[k],
                    roll: pr.roll.get(k).copied().unwrap_or_default(),
                    bonded: pr.bonded.get(k).copied().unwrap_or(false),
                };
                if hist != ContactHistory::default() {
                    out.push(PairRecord {
                        id_i: self.particles.id[i],
                        id_j: self.particles.id[pr.list.partner[k] as usize],
                        hist,
                    });
                }
            }
        }
        out
    }

    /// Restores pair histories from records (after the particles were added).
    pub fn restore_pair_records(&mut self, records: &[PairRecord]) {
        self.pass_stored = None;
        self.rebuild();
        let mut sorted: Vec<(u64, ContactHistory)> = records
            .iter()
            .flat_map(|r| {
                let neg = ContactHistory {
                    xi: -r.hist.xi,
                    roll: -r.hist.roll,
                    bonded: r.hist.bonded,
                };
                [
                    (((r.id_i as u64) << 32) | r.id_j as u64, r.hist),
                    (((r.id_j as u64) << 32) | r.id_i as u64, neg),
                ]
            })
            .collect();
        sorted.sort_by_key(|e| e.0);
        let pr = &mut self.pairs;
        for i in 0..self.particles.len() {
            for k in pr.list.row_ptr[i] as usize..pr.list.row_ptr[i + 1] as usize {
                let key = ((self.particles.id[i] as u64) << 32)
                    | self.particles.id[pr.list.partner[k] as usize] as u64;
                if let Ok(p) = sorted.binary_search_by_key(&key, |e| e.0) {
                    let h = sorted[p].1;
                    pr.on[k] = 1;
                    pr.xi[k] = h.xi;
                    if !pr.roll.is_empty() {
                        pr.roll[k] = h.roll;
                    }
                    if !pr.bonded.is_empty() {
                        pr.bonded[k] = h.bonded;
                    }
                }
            }
        }
        self.forces_valid = false;
    }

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

    fn energy_report_impl<F: Features>(&self, from_pass: bool) -> EnergyReport {
        let (kt, kr) = self.energy_kinetic();
        if let (true, Some(stored)) = (from_pass, self.pass_stored) {
            return EnergyReport::new(kt, kr, stored, self.ledger, self.energy_reference);
        }
        // Stored energy per chunk of particles (their rows' pairs, then
        // their body contacts), in parallel, summed in chunk order.
        let n = self.particles.len();
        let stored = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| self.stored_energy_of::<F>(c * CHUNK..((c + 1) * CHUNK).min(n)))
            .collect::<Vec<f64>>()
            .iter()
            .sum();
        EnergyReport::new(kt, kr, stored, self.ledger, self.energy_reference)
    }

    /// Elastic energy stored in the contacts of particles `rows` [J]: the
    /// pairs of their rows, then their body contacts.
    fn stored_energy_of<F: Features>(&self, rows: std::ops::Range<usize>) -> f64 {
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

    /// Kinetic energy (translational + rotational) [J].
    pub fn kinetic_energy(&self) -> f64 {
        let r = self.energy_kinetic();
        r.0 + r.1
    }

    fn energy_kinetic(&self) -> (f64, f64) {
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
