//! The particle system (flat SoA arrays) and the kinematic bodies, stepped
//! by velocity Verlet (see [`crate::integrate`]).
//!
//! One step (`dt` \[s\]):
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
//! is done (module `schedule`). On one thread, a state too large for the
//! cache runs several steps per sweep of the chunks, each step a chunk
//! behind the one before, with the same results (module `wavefront`).
//!
//! Reductions (body wrenches, energies, guard maxima) are made per fixed
//! chunk of [`CHUNK`] particles and summed sequentially in chunk order, so
//! results are bitwise identical whatever the number of rayon threads. The
//! caller chooses the threads: run `advance` inside `pool.install(..)`.
//!
//! Files: the state (`state`: particles, pairs, per-chunk results) and the
//! settings (`config`); building and changing a world (`setup`); one step
//! (`step`), groups of steps (`step_group`), the force passes
//! (`force_passes`) and their kernels (`kernels`); the neighbour rebuild
//! (`rebuild`) and static-body culling (`body_culling`); energies
//! (`energy`); pair histories by ids (`pair_records`) and whole-state
//! checkpoints (`checkpoint`); the chunk size and raw shared pointers
//! (`raw`); the same world stepped by several ranks (`distributed`).

use crate::body::Body;
use crate::contact::PairCoeffs;
use crate::energy::EnergyLedger;
use crate::material::{Material, PairProperties};
use crate::neighbour::CellGrid;
use nalgebra::Vector3;

/// Calls `$self.$method::<F>(args)` with the feature set `F` of the
/// world's normal law, rolling law and energy tracking (one monomorphised
/// kernel per combination).
///
/// A normal law is registered here by one arm of the first `match`: its
/// [`NormalModel`] variant and its type. The rolling laws and the energy
/// flag are expanded for every normal law by the `@rolling` and `@energy`
/// rules.
macro_rules! dispatch {
    ($self:ident, $method:ident ( $($arg:expr),* )) => {{
        use $crate::contact::{HertzMindlin, HertzMindlinJkr, LinearSpringDashpot};
        use $crate::world::NormalModel as N;
        match $self.config.normal {
            N::HertzMindlin => dispatch!(@rolling $self, HertzMindlin, $method($($arg),*)),
            N::HertzMindlinJkr => dispatch!(@rolling $self, HertzMindlinJkr, $method($($arg),*)),
            N::Linear => dispatch!(@rolling $self, LinearSpringDashpot, $method($($arg),*)),
        }
    }};
    (@rolling $self:ident, $normal:ty, $method:ident ( $($arg:expr),* )) => {{
        use $crate::contact::{ConstantDirectionalTorque, Epsd, NoRolling};
        use $crate::world::RollingModel as R;
        match $self.config.rolling {
            R::None => dispatch!(@energy $self, $normal, NoRolling, $method($($arg),*)),
            R::Cdt => dispatch!(@energy $self, $normal, ConstantDirectionalTorque, $method($($arg),*)),
            R::Epsd => dispatch!(@energy $self, $normal, Epsd, $method($($arg),*)),
        }
    }};
    (@energy $self:ident, $normal:ty, $rolling:ty, $method:ident ( $($arg:expr),* )) => {{
        use $crate::contact::Model;
        if $self.config.track_energy {
            $self.$method::<Model<$normal, $rolling, true>>($($arg),*)
        } else {
            $self.$method::<Model<$normal, $rolling, false>>($($arg),*)
        }
    }};
}

mod body_culling;
mod body_jacobian;
mod checkpoint;
mod clump_pairs;
mod clump_state;
mod clump_step;
mod config;
mod distributed;
mod energy;
mod force_passes;
mod kernels;
mod pair_records;
mod raw;
mod rebuild;
mod schedule;
mod setup;
mod state;
mod step;
mod step_group;
mod wavefront;

pub use body_jacobian::BodyJacobian;
pub use checkpoint::{BodyRecord, BodyStateRecord, SlotState, WorldState};
pub use clump_state::{ClumpInit, Clumps};
pub use config::{NormalModel, RollingModel, WorldConfig};
pub use distributed::DistributedWorld;
pub use pair_records::PairRecord;
pub(crate) use raw::fit;
pub use raw::CHUNK;
pub(crate) use state::NO_REACTION;
pub use state::{BodySlot, ParticleInit, Particles, BODY_SLOTS};
pub use step::StepDiagnostics;

use schedule::Schedule;
use state::{ChunkAcc, PairStore};
use wavefront::Wavefront;

type V3 = Vector3<f64>;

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
    /// Largest particle radius at the last rebuild \[m\].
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
    /// [`World::step_energy`]) \[J\].
    pass_stored: Option<f64>,
    /// Steps in groups swept together, and what a group saves (see
    /// [`wavefront`]).
    wave: Wavefront,
    /// `steps` at the last rebuild.
    rebuild_step: u64,
    /// The clumps, where the particles are their components (None: a
    /// world of spheres; see `clump_state`).
    clumps: Option<Box<Clumps>>,
}
