//! Bed generation: random non-overlapping insertion close to the floor,
//! settling under gravity, a versioned binary snapshot, and a cache keyed by
//! a hash of the bed-relevant parameters ([`BedSpec::key`]).
//!
//! Preparation (a user-visible knob: the settled packing fraction follows
//! from it and from the contact laws):
//! 1. **Insertion** ([`insert_particles`]): random sequential insertion of
//!    non-overlapping spheres (seeded, so reproducible) into the *lowest*
//!    slab of the fill region that holds them at a solid fraction of
//!    [`INSERT_PACKING`] (0.35, just below the ≈0.38 jamming limit of random
//!    sequential addition); if the fill region is too short, its whole
//!    height is used. The fall to the final bed (solid fraction ≈0.55–0.6)
//!    is then short — a fraction of the bed height — instead of the whole
//!    container height.
//! 2. **Settling** ([`settle`]): the scene's contact laws with a lowered
//!    restitution ([`BedSpec::settle_restitution`], i.e. more viscous
//!    damping) for particle–particle and particle–wall contacts, a settling
//!    step of min(2 [`BedSpec::dt`], 0.2 Rayleigh time of the smallest
//!    sphere) (never below `dt`; the run is repeated at `dt` should the
//!    larger step trip the stability guard), and *kinetic damping*: every
//!    [`KE_PEAK_RAYLEIGH`] Rayleigh times the kinetic energy is evaluated
//!    and, when it has fallen since the last check (the bed passed a
//!    kinetic-energy peak), all particle velocities are set to zero. The bed
//!    is settled when the kinetic energy it gains in [`KE_WINDOW_RAYLEIGH`]
//!    Rayleigh times starting
//!    from rest is below [`BedSpec::ke_per_particle_threshold`] per
//!    particle (so unbalanced forces are small), checked as soon as it
//!    happens (no fixed minimum).
//! 3. **Packing**: the friction used while settling
//!    ([`BedSpec::settle_friction`]) sets the packing fraction (less
//!    friction packs denser); a target packing fraction
//!    ([`BedSpec::target_packing_fraction`]) is met by calibrating that
//!    friction on a column of the bed's depth ([`calibrate`]), once per
//!    spec whatever its seed.
//!
//! The saved state is at rest (kinetic energy per particle below
//! [`BedSpec::ke_per_particle_threshold`]), so the damping used to get there
//! does not enter the impact. A loaded world gets the scene's restitution
//! and time step. The procedure and the DEM numerics are part of the cache
//! key ([`fingerprint`]).
//!
//! The snapshot file ([`file`](mod@file)) is checksummed and records the fingerprint
//! of the build that made it; a cached bed that fails either check is
//! regenerated, and the console says why.

use crate::body::{Body, BodyMotion, BodyState, Pose};
use crate::geometry::BoxContainer;
use crate::material::{Material, PairProperties};
use crate::rng::Rng;
use crate::stability::StabilityError;
use crate::world::{
    BodySlot, ClumpInit, NormalModel, PairRecord, ParticleInit, RollingModel, World, WorldConfig,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub mod calibrate;
pub mod clumps;
pub mod file;
pub mod fingerprint;
pub mod progress;
pub mod sieve;
pub use calibrate::{calibrate_settle_friction, calibration_column, Calibration};
pub use clumps::{ClumpRecord, ClumpShapes};
pub use file::SnapshotFileError;
pub use fingerprint::{BedFingerprint, BED_GENERATOR_VERSION, DEM_NUMERICS_VERSION};
pub use progress::{BedProgress, Preparing, Settling, Silent};
pub use sieve::SieveCurve;

type V3 = Vector3<f64>;

/// Snapshot format version; bump when the layout changes. Version 3 added
/// the fingerprint and the CRC-32 trailer.
pub const SNAPSHOT_VERSION: u32 = 3;
/// Solid fraction of the insertion slab (see the module documentation).
pub const INSERT_PACKING: f64 = 0.35;
/// Time from rest over which the settled criterion is judged, in Rayleigh
/// times of the smallest sphere (so the criterion means the same unbalanced
/// force whatever the settling step).
pub const KE_WINDOW_RAYLEIGH: f64 = 2.0;
/// Time between kinetic-energy evaluations for the kinetic damping, in
/// Rayleigh times: a small fraction of the bed's oscillation period, so a
/// peak is caught near the equilibrium the motion passes through.
pub const KE_PEAK_RAYLEIGH: f64 = 0.2;
/// First bytes of a snapshot file.
const MAGIC: &[u8; 8] = b"CSDEMBED";

/// Particle size distribution (radii in m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum SizeDistribution {
    /// All particles of one radius.
    Monodisperse {
        /// Radius \[m\].
        radius: f64,
    },
    /// Radius uniform in [min, max].
    Uniform {
        /// Smallest radius \[m\].
        min: f64,
        /// Largest radius \[m\].
        max: f64,
    },
    /// Radii from a list, drawn with the given (number) weights.
    Discrete {
        /// Radii \[m\].
        radii: Vec<f64>,
        /// Relative number weights.
        weights: Vec<f64>,
    },
    /// Diameters from a grading curve, sampled by mass ([`SieveCurve`]).
    Sieve(SieveCurve),
}

impl SizeDistribution {
    /// Draws one radius \[m\].
    pub fn sample(&self, rng: &mut Rng) -> f64 {
        match self {
            SizeDistribution::Monodisperse { radius } => *radius,
            SizeDistribution::Uniform { min, max } => rng.range(*min, *max),
            SizeDistribution::Discrete { radii, weights } => {
                let total: f64 = weights.iter().sum();
                let mut u = rng.uniform() * total;
                for (r, w) in radii.iter().zip(weights) {
                    if u < *w {
                        return *r;
                    }
                    u -= w;
                }
                *radii.last().expect("empty discrete size list")
            }
            SizeDistribution::Sieve(curve) => 0.5 * curve.sample_diameter(rng),
        }
    }

    /// Largest radius \[m\].
    pub fn max_radius(&self) -> f64 {
        match self {
            SizeDistribution::Monodisperse { radius } => *radius,
            SizeDistribution::Uniform { max, .. } => *max,
            SizeDistribution::Discrete { radii, .. } => radii.iter().cloned().fold(0.0, f64::max),
            SizeDistribution::Sieve(curve) => 0.5 * curve.max_diameter(),
        }
    }
}

/// Everything that determines a settled bed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BedSpec {
    /// Container lower corner \[m\].
    pub container_min: [f64; 3],
    /// Container upper corner \[m\].
    pub container_max: [f64; 3],
    /// Insertion region lower corner \[m\].
    pub fill_min: [f64; 3],
    /// Insertion region upper corner \[m\].
    pub fill_max: [f64; 3],
    /// Number of particles.
    pub count: usize,
    /// Sizes.
    pub sizes: SizeDistribution,
    /// Particle material.
    pub material: Material,
    /// Particle–particle properties.
    pub pair: PairProperties,
    /// Wall material.
    pub wall_material: Material,
    /// Particle–wall properties.
    pub wall_pair: PairProperties,
    /// Normal law.
    pub normal: NormalModel,
    /// Rolling law.
    pub rolling: RollingModel,
    /// Gravity magnitude along −z [m/s²].
    pub gravity: f64,
    /// Settling time step \[s\].
    pub dt: f64,
    /// RNG seed.
    pub seed: u64,
    /// Restitution used while settling (lower = more damping).
    pub settle_restitution: f64,
    /// Friction used while settling (None: the pair's own); lower gives a
    /// denser bed. Absent from the cache key when None.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_friction: Option<f64>,
    /// Friction of particle–wall contacts while settling (None: the lower
    /// of `settle_friction` and the wall's own, see
    /// [`BedSpec::settling_wall_friction`]). The calibration column sets 0,
    /// so its side walls carry none of the bed's weight. Absent from the
    /// cache key when None.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_wall_friction: Option<f64>,
    /// Interior packing fraction to prepare (None: settle with
    /// `settle_friction`). [`generate_or_load`] then finds the settle
    /// friction that gives it on a calibration column
    /// ([`calibrate::calibrate_settle_friction`]) and settles the bed with
    /// that friction. Absent from the cache key when None.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_packing_fraction: Option<f64>,
    /// Settled when kinetic energy per particle is below this \[J\].
    pub ke_per_particle_threshold: f64,
    /// Give up after this many settling steps.
    pub max_settle_steps: usize,
    /// Clump shapes (None: spheres); `count` and `sizes` then count and
    /// size the clumps (volume-equivalent radii). Absent from the cache key
    /// when None.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clumps: Option<ClumpShapes>,
}

impl BedSpec {
    /// Hex SHA-256 of the snapshot format version, the code's fingerprint
    /// (generator and DEM numerics versions, [`BedFingerprint`]) and the
    /// spec as settling sees it ([`BedSpec::settling_view`], as JSON):
    /// properties settling does not use leave the key alone, so a sweep over
    /// restitution reuses one bed.
    pub fn key(&self) -> String {
        let mut h = Sha256::new();
        h.update(SNAPSHOT_VERSION.to_le_bytes());
        h.update(BedFingerprint::CURRENT.to_bytes());
        h.update(serde_json::to_vec(&self.settling_view()).expect("spec serialises"));
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The spec with every property settling does not use set to what it
    /// uses instead: restitutions to [`BedSpec::settle_restitution`],
    /// frictions to the settle frictions when those are given, surface
    /// energies to 0 unless the normal law is JKR.
    pub fn settling_view(&self) -> BedSpec {
        let mut v = self.clone();
        let jkr = self.normal == NormalModel::HertzMindlinJkr;
        for (pair, friction) in [
            (&mut v.pair, self.settling_particle_friction()),
            (&mut v.wall_pair, self.settling_wall_friction()),
        ] {
            pair.restitution = self.settle_restitution;
            pair.friction = friction;
            if !jkr {
                pair.surface_energy = 0.0;
            }
        }
        v
    }

    /// Particle–particle friction while settling: `settle_friction`, else
    /// the pair's own.
    pub fn settling_particle_friction(&self) -> f64 {
        self.settle_friction.unwrap_or(self.pair.friction)
    }

    /// Particle–wall friction while settling: `settle_wall_friction` when
    /// given, else the lower of `settle_friction` and the wall's own
    /// friction (a lower preparation friction lowers the walls' too, but
    /// never roughens a smooth wall).
    pub fn settling_wall_friction(&self) -> f64 {
        self.settle_wall_friction.unwrap_or_else(|| {
            self.settle_friction.map_or(self.wall_pair.friction, |mu| {
                mu.min(self.wall_pair.friction)
            })
        })
    }

    /// Largest radius \[m\] of a particle's bounding sphere: the largest
    /// radius of the sizes, times the largest bounding radius of a
    /// template for clumps.
    pub fn max_particle_radius(&self) -> f64 {
        let r = self.sizes.max_radius();
        match &self.clumps {
            None => r,
            Some(c) => {
                let templates = c.reduced().expect("templates were checked");
                r * templates
                    .iter()
                    .map(|t| t.bounding_radius())
                    .fold(0.0, f64::max)
            }
        }
    }

    /// World settings for this bed (scene restitution).
    pub fn world_config(&self) -> WorldConfig {
        WorldConfig {
            dt: self.dt,
            gravity: [0.0, 0.0, -self.gravity],
            normal: self.normal,
            rolling: self.rolling,
            ..Default::default()
        }
    }

    /// The container as a static body.
    pub fn container_body(&self, pair: PairProperties) -> Body {
        Body::new(
            Box::new(BoxContainer::closed(
                V3::from(self.container_min),
                V3::from(self.container_max),
            )),
            self.wall_material,
            pair,
            BodyState::at_rest(Pose::at(V3::zeros())),
            BodyMotion::Static,
        )
    }
}

/// Bed generation or loading failed.
#[derive(Debug, Error)]
pub enum BedError {
    /// Not every particle could be inserted.
    #[error("could insert only {inserted} of {requested} particles in the fill region")]
    Insertion {
        /// Inserted.
        inserted: usize,
        /// Requested.
        requested: usize,
    },
    /// Settling did not reach the threshold.
    #[error(
        "bed not settled after {steps} steps (kinetic energy per particle {ke_per_particle:e} J)"
    )]
    NotSettled {
        /// Steps taken.
        steps: usize,
        /// Last kinetic energy per particle \[J\].
        ke_per_particle: f64,
    },
    /// The simulation became unstable.
    #[error(transparent)]
    Stability(#[from] StabilityError),
    /// File error.
    #[error("snapshot i/o: {0}")]
    Io(#[from] std::io::Error),
    /// A snapshot file cannot be used.
    #[error("bed snapshot {path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        source: SnapshotFileError,
    },
    /// Bad snapshot file.
    #[error("snapshot format: {0}")]
    Format(String),
    /// No settle friction in the calibration range gives the target packing.
    #[error(
        "target packing fraction {target} is out of reach: settling with friction {max_friction} \
         to 0 gives {loosest:.4} to {densest:.4} (from the calibration column, shifted to the bed)"
    )]
    TargetPacking {
        /// Requested interior packing fraction.
        target: f64,
        /// Bed packing (estimated from the column) at the highest friction tried.
        loosest: f64,
        /// Bed packing (estimated from the column) without friction.
        densest: f64,
        /// Highest settle friction tried.
        max_friction: f64,
    },
}

/// One particle of a snapshot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleRecord {
    /// Id.
    pub id: u32,
    /// Radius \[m\].
    pub radius: f64,
    /// Centre \[m\].
    pub position: V3,
    /// Velocity [m/s].
    pub velocity: V3,
    /// Angular velocity [rad/s].
    pub angular_velocity: V3,
    /// Force of the last step \[N\].
    pub force: V3,
    /// Torque of the last step [N·m].
    pub torque: V3,
}

/// Full restartable particle state with contact history.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Snapshot {
    /// Simulation time \[s\].
    pub time: f64,
    /// Particles, ordered by id.
    pub particles: Vec<ParticleRecord>,
    /// Particle–particle histories.
    pub pairs: Vec<PairRecord>,
    /// Particle–body histories (particle id, slot).
    pub body_slots: Vec<(u32, BodySlot)>,
    /// Clumps (empty for spheres), whose components are `particles`.
    pub clumps: Vec<ClumpRecord>,
}

impl Snapshot {
    /// Captures a world (reads only).
    pub fn from_world(w: &World) -> Self {
        let ps = &w.particles;
        let mut particles: Vec<ParticleRecord> = (0..ps.len())
            .map(|i| ParticleRecord {
                id: ps.id[i],
                radius: ps.radius[i],
                position: ps.pos[i],
                velocity: ps.vel[i],
                angular_velocity: ps.omega[i],
                force: ps.force[i],
                torque: ps.torque[i],
            })
            .collect();
        particles.sort_by_key(|p| p.id);
        let mut body_slots: Vec<(u32, BodySlot)> = (0..ps.len())
            .flat_map(|i| {
                ps.body_slots[i]
                    .iter()
                    .filter(|s| s.key != u64::MAX)
                    .map(move |s| (ps.id[i], *s))
            })
            .collect();
        body_slots.sort_by_key(|s| (s.0, s.1.key));
        let mut pairs = w.pair_records();
        pairs.sort_by_key(|p| (p.id_i, p.id_j));
        Snapshot {
            time: w.time(),
            particles,
            pairs,
            body_slots,
            clumps: clumps::records_of(w),
        }
    }

    /// Adds the particles to `w` (which holds no particles yet, and the same
    /// bodies in the same order; for clumps, the templates in the bed's
    /// order) and restores the contact history. Ids are renumbered densely
    /// in id order.
    pub fn restore_into(&self, w: &mut World) {
        let mut map = std::collections::HashMap::new();
        for (old, new, count) in clumps::restore_clumps(w, &self.clumps) {
            for k in 0..count {
                map.insert(old + k, new + k);
            }
        }
        for p in self.particles.iter().filter(|_| self.clumps.is_empty()) {
            let id = w.add_particle(ParticleInit {
                position: p.position,
                velocity: p.velocity,
                angular_velocity: p.angular_velocity,
                radius: p.radius,
            });
            map.insert(p.id, id);
        }
        let pairs: Vec<PairRecord> = self
            .pairs
            .iter()
            .filter_map(|r| {
                Some(PairRecord {
                    id_i: *map.get(&r.id_i)?,
                    id_j: *map.get(&r.id_j)?,
                    hist: r.hist,
                })
            })
            .collect();
        w.restore_pair_records(&pairs);
        let mut k = 0;
        while k < self.body_slots.len() {
            let id = self.body_slots[k].0;
            let mut slots = [BodySlot::default(); crate::world::BODY_SLOTS];
            let mut used = 0;
            while k < self.body_slots.len() && self.body_slots[k].0 == id {
                if used < slots.len() {
                    slots[used] = self.body_slots[k].1;
                    used += 1;
                }
                k += 1;
            }
            if let Some(new_id) = map.get(&id) {
                if let Some(i) = w.index_of(*new_id) {
                    w.particles.body_slots[i] = slots;
                }
            }
        }
        for p in &self.particles {
            if let Some(i) = map.get(&p.id).and_then(|&id| w.index_of(id)) {
                w.set_last_force(i, p.force, p.torque);
            }
        }
        w.mark_forces_valid();
        w.set_time(self.time);
    }
}

/// Bulk statistics of a bed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BedStats {
    /// Particles.
    pub particles: usize,
    /// Bed height above the container floor: max(z + r) − floor \[m\].
    pub bed_height: f64,
    /// Height of the bed's free surface above the floor \[m\]: the median,
    /// over floor cells of [`SURFACE_CELL_DIAMETERS`] largest diameters,
    /// of the top of the highest particle in the cell. Unlike
    /// `bed_height` it does not grow with the bed's area (the highest of
    /// more surface particles stands higher).
    pub surface_height: f64,
    /// Σ particle volume ÷ (container floor area × bed height): counts the
    /// rough top and the looser layers at the walls.
    pub packing_fraction: f64,
    /// Solid fraction of the bed's interior ([`Bed::interior`]): the
    /// figure to compare with packings quoted for soils.
    pub interior_packing_fraction: f64,
    /// Settling steps (0 when loaded from the cache).
    pub settle_steps: usize,
    /// Kinetic energy per particle at the end \[J\].
    pub ke_per_particle: f64,
    /// Loaded from the cache.
    pub from_cache: bool,
}

/// A settled bed.
#[derive(Clone, Debug)]
pub struct Bed {
    /// The spec it was made from.
    pub spec: BedSpec,
    /// Its state.
    pub snapshot: Snapshot,
    /// Statistics.
    pub stats: BedStats,
    /// The cache file.
    pub path: PathBuf,
    /// How the settle friction was found for a target packing (None: the
    /// spec gave no target).
    pub calibration: Option<Calibration>,
    /// Why the cached file of this bed was not used and the bed was
    /// generated again (None: loaded, or no file was cached).
    pub regenerated_because: Option<String>,
}

impl Bed {
    /// A world holding the bed with the scene's properties; the container
    /// is body 0. Add further bodies after it.
    pub fn world(&self) -> World {
        let mut w = World::new(self.spec.world_config(), self.spec.material, self.spec.pair);
        w.add_body(self.spec.container_body(self.spec.wall_pair));
        add_templates(&self.spec, &mut w);
        self.snapshot.restore_into(&mut w);
        w.set_time(0.0);
        w
    }

    /// Packing fraction within the box [lo, hi] (sampled on a 48³ grid).
    pub fn packing_fraction_in(&self, lo: [f64; 3], hi: [f64; 3]) -> f64 {
        packing_fraction_in(&self.snapshot, lo, hi, 48)
    }

    /// The bed's interior \[m\]: the container shrunk by one largest particle
    /// diameter at the side walls and the floor, up to one diameter below
    /// the free surface ([`BedStats::surface_height`]), so wall layers and
    /// the rough surface are left out.
    pub fn interior(&self) -> ([f64; 3], [f64; 3]) {
        interior(&self.spec, &self.snapshot)
    }

    /// Packing fraction of the column of the interior under a body whose axis
    /// is at `axis_xy` \[m\]: |x − x₀|, |y − y₀| ≤ `half_width` \[m\].
    pub fn packing_fraction_under(&self, axis_xy: [f64; 2], half_width: f64) -> f64 {
        let (mut lo, mut hi) = self.interior();
        for k in 0..2 {
            lo[k] = lo[k].max(axis_xy[k] - half_width);
            hi[k] = hi[k].min(axis_xy[k] + half_width);
            if hi[k] <= lo[k] {
                return 0.0;
            }
        }
        self.packing_fraction_in(lo, hi)
    }

    /// Writes the statistics as a two-line CSV file.
    pub fn write_stats_csv(&self, path: &Path) -> std::io::Result<()> {
        let s = &self.stats;
        let text = format!(
            "key,particles,bed_height_m,packing_fraction,interior_packing_fraction,settle_steps,ke_per_particle_j,from_cache\n{},{},{},{},{},{},{},{}\n",
            self.spec.key(),
            s.particles,
            s.bed_height,
            s.packing_fraction,
            s.interior_packing_fraction,
            s.settle_steps,
            s.ke_per_particle,
            s.from_cache
        );
        std::fs::write(path, text)
    }
}

/// Fraction of the box [lo, hi] inside any particle, sampled at `res`³
/// cell centres.
pub fn packing_fraction_in(s: &Snapshot, lo: [f64; 3], hi: [f64; 3], res: usize) -> f64 {
    let lo = V3::from(lo);
    let hi = V3::from(hi);
    let rmax = s.particles.iter().map(|p| p.radius).fold(0.0, f64::max);
    let h = 2.0 * rmax;
    let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / h).ceil() as usize).max(1) + 2);
    let idx = |p: &V3| {
        let c = [0, 1, 2].map(|k| {
            (((p[k] - lo[k]) / h).floor() + 1.0).clamp(0.0, (dims[k] - 1) as f64) as usize
        });
        (c[2] * dims[1] + c[1]) * dims[0] + c[0]
    };
    let mut cells: Vec<Vec<usize>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
    for (i, p) in s.particles.iter().enumerate() {
        cells[idx(&p.position)].push(i);
    }
    let mut inside = 0usize;
    for a in 0..res {
        for b in 0..res {
            for c in 0..res {
                let q = lo
                    + (hi - lo).component_mul(&V3::new(
                        (a as f64 + 0.5) / res as f64,
                        (b as f64 + 0.5) / res as f64,
                        (c as f64 + 0.5) / res as f64,
                    ));
                let cq = [0, 1, 2].map(|k| (((q[k] - lo[k]) / h).floor() + 1.0) as isize);
                let mut hit = false;
                'outer: for dz in -1..=1 {
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let (x, y, z) = (cq[0] + dx, cq[1] + dy, cq[2] + dz);
                            if x < 0
                                || y < 0
                                || z < 0
                                || x >= dims[0] as isize
                                || y >= dims[1] as isize
                                || z >= dims[2] as isize
                            {
                                continue;
                            }
                            let cell = (z as usize * dims[1] + y as usize) * dims[0] + x as usize;
                            for &i in &cells[cell] {
                                let p = &s.particles[i];
                                if (q - p.position).norm_squared() < p.radius * p.radius {
                                    hit = true;
                                    break 'outer;
                                }
                            }
                        }
                    }
                }
                inside += hit as usize;
            }
        }
    }
    inside as f64 / (res * res * res) as f64
}

/// Random non-overlapping insertion of `spec.count` spheres in the lowest
/// slab of the fill region that holds them at a solid fraction of
/// [`INSERT_PACKING`] (deterministic for a seed).
///
/// All radii are drawn first (in seed order) and inserted largest first;
/// each sphere gets 1000 random tries in the slab. When a sphere does not
/// fit, the slab is raised by 10 % of its height (at most to the top of the
/// fill region) and the sphere tries again, within a total of 2000 tries
/// per sphere. The fraction refers to the volume the centres can reach
/// (the region shrunk by r_max at the side walls and the floor/top).
pub fn insert_particles(spec: &BedSpec) -> Result<Vec<(V3, f64)>, BedError> {
    let mut rng = Rng::new(spec.seed);
    let mut radii: Vec<f64> = (0..spec.count)
        .map(|_| spec.sizes.sample(&mut rng))
        .collect();
    radii.sort_by(|a, b| b.total_cmp(a));
    place_spheres_apart(spec, &mut rng, &radii, spec.sizes.max_radius())
}

/// Random insertion of clumps: each draws its template, volume-equivalent
/// radius and orientation (in seed order, see [`clumps`]), then their
/// bounding spheres are inserted as [`insert_particles`] inserts spheres,
/// largest first.
pub fn insert_clumps(spec: &BedSpec, shapes: &ClumpShapes) -> Result<Vec<ClumpInit>, BedError> {
    let templates = shapes.reduced().expect("templates were checked");
    let mut rng = Rng::new(spec.seed);
    let mut drawn: Vec<(u32, f64, nalgebra::UnitQuaternion<f64>, f64)> = (0..spec.count)
        .map(|_| {
            let t = shapes.draw_template(&mut rng);
            let r = spec.sizes.sample(&mut rng);
            let q = clumps::random_orientation(&mut rng);
            (t, r, q, r * templates[t as usize].bounding_radius())
        })
        .collect();
    drawn.sort_by(|a, b| b.3.total_cmp(&a.3));
    let bounds: Vec<f64> = drawn.iter().map(|d| d.3).collect();
    let placed = place_spheres_apart(spec, &mut rng, &bounds, spec.max_particle_radius())?;
    Ok(drawn
        .iter()
        .zip(placed)
        .map(
            |(&(template, radius, orientation, _), (position, _))| ClumpInit {
                template,
                radius,
                position,
                orientation,
                velocity: V3::zeros(),
                angular_velocity: V3::zeros(),
            },
        )
        .collect())
}

/// Registers the bed's clump templates in `w` (none for spheres).
pub fn add_templates(spec: &BedSpec, w: &mut World) {
    if let Some(shapes) = &spec.clumps {
        for t in shapes.reduced().expect("templates were checked") {
            w.add_clump_template(t);
        }
    }
}

/// The insertion of [`insert_particles`] for spheres of `radii` (sorted,
/// largest first; at most `rmax`).
fn place_spheres_apart(
    spec: &BedSpec,
    rng: &mut Rng,
    radii: &[f64],
    rmax: f64,
) -> Result<Vec<(V3, f64)>, BedError> {
    let lo = V3::from(spec.fill_min);
    let hi = V3::from(spec.fill_max);
    let volume: f64 = radii
        .iter()
        .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
        .sum();
    // Centres keep r from the walls: the fraction refers to the region the
    // centres can reach (otherwise thin regions would be overfilled).
    let area = (hi.x - lo.x - 2.0 * rmax).max(rmax) * (hi.y - lo.y - 2.0 * rmax).max(rmax);
    let full = hi.z - lo.z;
    let mut top = (volume / (area * INSERT_PACKING) + 2.0 * rmax).min(full);
    let mut budget = 2000 * spec.count.max(1);
    let h = 2.0 * rmax;
    let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / h).ceil() as usize).max(1));
    let cell_of = |p: &V3| {
        [0, 1, 2].map(|k| (((p[k] - lo[k]) / h).floor().max(0.0) as usize).min(dims[k] - 1))
    };
    let mut cells: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
    let mut out: Vec<(V3, f64)> = Vec::with_capacity(spec.count);
    for &r in radii {
        let mut placed = false;
        loop {
            for _ in 0..1000 {
                if budget == 0 {
                    break;
                }
                budget -= 1;
                let p = V3::new(
                    rng.range(lo.x + r, hi.x - r),
                    rng.range(lo.y + r, hi.y - r),
                    rng.range(lo.z + r, (lo.z + top - r).max(lo.z + r)),
                );
                let c = cell_of(&p);
                let mut ok = true;
                'scan: for z in c[2].saturating_sub(1)..=(c[2] + 1).min(dims[2] - 1) {
                    for y in c[1].saturating_sub(1)..=(c[1] + 1).min(dims[1] - 1) {
                        for x in c[0].saturating_sub(1)..=(c[0] + 1).min(dims[0] - 1) {
                            for &j in &cells[(z * dims[1] + y) * dims[0] + x] {
                                let (q, rq) = out[j as usize];
                                if (q - p).norm_squared() < (r + rq) * (r + rq) {
                                    ok = false;
                                    break 'scan;
                                }
                            }
                        }
                    }
                }
                if ok {
                    cells[(c[2] * dims[1] + c[1]) * dims[0] + c[0]].push(out.len() as u32);
                    out.push((p, r));
                    placed = true;
                    break;
                }
            }
            if placed || budget == 0 {
                break;
            }
            top = (top * 1.1).min(full);
        }
        if !placed {
            return Err(BedError::Insertion {
                inserted: out.len(),
                requested: spec.count,
            });
        }
    }
    Ok(out)
}

fn bed_top(spec: &BedSpec, s: &Snapshot) -> f64 {
    s.particles
        .iter()
        .map(|p| p.position.z + p.radius)
        .fold(spec.container_min[2], f64::max)
}

/// Side of the floor cells over which [`BedStats::surface_height`] takes
/// the median of the local tops, in largest particle diameters.
pub const SURFACE_CELL_DIAMETERS: f64 = 2.0;

/// The free surface's height (z, not above the floor) \[m\]; see
/// [`BedStats::surface_height`].
fn surface_top(spec: &BedSpec, s: &Snapshot) -> f64 {
    let side = SURFACE_CELL_DIAMETERS * 2.0 * spec.max_particle_radius();
    let (x0, y0) = (spec.container_min[0], spec.container_min[1]);
    let cells = |k: usize| {
        (((spec.container_max[k] - spec.container_min[k]) / side).ceil() as usize).max(1)
    };
    let (nx, ny) = (cells(0), cells(1));
    let mut tops = vec![f64::NEG_INFINITY; nx * ny];
    for p in &s.particles {
        let cx = (((p.position.x - x0) / side).floor().max(0.0) as usize).min(nx - 1);
        let cy = (((p.position.y - y0) / side).floor().max(0.0) as usize).min(ny - 1);
        let t = &mut tops[cy * nx + cx];
        *t = t.max(p.position.z + p.radius);
    }
    tops.retain(|t| t.is_finite());
    if tops.is_empty() {
        return spec.container_min[2];
    }
    let mid = tops.len() / 2;
    *tops.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// The interior: the container less one largest diameter at the side
/// walls and the floor, up to one diameter below the free surface
/// ([`BedStats::surface_height`]).
fn interior(spec: &BedSpec, s: &Snapshot) -> ([f64; 3], [f64; 3]) {
    let d = 2.0 * spec.max_particle_radius();
    let lo = [
        spec.container_min[0] + d,
        spec.container_min[1] + d,
        spec.container_min[2] + d,
    ];
    let top = (surface_top(spec, s) - d).max(lo[2]);
    (
        lo,
        [spec.container_max[0] - d, spec.container_max[1] - d, top],
    )
}

/// Kinetic energy per particle of the saved velocities, translational and
/// rotational (solid spheres) \[J\]: the same figure for a bed just settled
/// and for one loaded from the cache.
fn residual_ke_per_particle(spec: &BedSpec, s: &Snapshot) -> f64 {
    let mass = |r: f64| spec.material.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    if !s.clumps.is_empty() {
        let ke: f64 = s
            .clumps
            .iter()
            .map(|c| {
                let m = mass(c.radius);
                0.5 * m * c.velocity.norm_squared()
                    + 0.5 * c.angular_velocity.dot(&c.angular_momentum)
            })
            .sum();
        return ke / s.clumps.len() as f64;
    }
    let ke: f64 = s
        .particles
        .iter()
        .map(|p| {
            let m = mass(p.radius);
            0.5 * m * p.velocity.norm_squared()
                + 0.2 * m * p.radius * p.radius * p.angular_velocity.norm_squared()
        })
        .sum();
    ke / s.particles.len().max(1) as f64
}

impl BedStats {
    /// The statistics of snapshot `s` as a bed of `spec` (settle steps 0,
    /// not from the cache).
    pub fn measure(spec: &BedSpec, s: &Snapshot) -> BedStats {
        stats(spec, s, 0, false)
    }
}

fn stats(spec: &BedSpec, s: &Snapshot, settle_steps: usize, from_cache: bool) -> BedStats {
    let floor = spec.container_min[2];
    let height = bed_top(spec, s) - floor;
    let (lo, hi) = interior(spec, s);
    let interior_packing_fraction = if (0..3).all(|k| hi[k] > lo[k]) {
        packing_fraction_in(s, lo, hi, 48)
    } else {
        0.0
    };
    let area = (spec.container_max[0] - spec.container_min[0])
        * (spec.container_max[1] - spec.container_min[1]);
    let vol: f64 = if s.clumps.is_empty() {
        s.particles
            .iter()
            .map(|p| 4.0 / 3.0 * std::f64::consts::PI * p.radius.powi(3))
            .sum()
    } else {
        s.clumps
            .iter()
            .map(|c| 4.0 / 3.0 * std::f64::consts::PI * c.radius.powi(3))
            .sum()
    };
    BedStats {
        particles: if s.clumps.is_empty() {
            s.particles.len()
        } else {
            s.clumps.len()
        },
        bed_height: height,
        surface_height: surface_top(spec, s) - floor,
        packing_fraction: if height > 0.0 {
            vol / (area * height)
        } else {
            0.0
        },
        interior_packing_fraction,
        settle_steps,
        ke_per_particle: residual_ke_per_particle(spec, s),
        from_cache,
    }
}

/// Loads the bed for `spec` from `cache_dir` if present, otherwise generates,
/// settles and saves it (file `bed-<key>.bin`). With a target packing
/// fraction, the settle friction is calibrated once for the spec whatever
/// its seed ([`calibrate::CALIBRATION_SEED`]'s columns and bed, see the
/// [`calibrate`] module, all cached the same way) and the bed of the spec's
/// own seed is settled once with it; the returned bed's spec carries that
/// friction in place of the target.
pub fn generate_or_load(spec: &BedSpec, cache_dir: &Path) -> Result<Bed, BedError> {
    generate_or_load_with(spec, cache_dir, &mut Silent)
}

/// [`generate_or_load`], reporting to `progress` as it goes.
pub fn generate_or_load_with(
    spec: &BedSpec,
    cache_dir: &Path,
    progress: &mut dyn BedProgress,
) -> Result<Bed, BedError> {
    let Some(target) = spec.target_packing_fraction else {
        let what = Preparing::Bed {
            settle_friction: spec.settling_particle_friction(),
        };
        return load_or_settle(spec, cache_dir, what, progress);
    };
    let seed = calibrate::CALIBRATION_SEED;
    let own = spec.seed == seed;
    let calibrating = BedSpec {
        seed,
        ..spec.clone()
    };
    let (calibration, calibration_bed) =
        calibrated_bed(&calibrating, target, cache_dir, own, progress)?;
    let mut bed = if own {
        calibration_bed
    } else {
        let what = Preparing::Bed {
            settle_friction: calibration.settle_friction,
        };
        settled_with(spec, calibration.settle_friction, cache_dir, what, progress)?
    };
    bed.calibration = Some(calibration);
    Ok(bed)
}

/// The bed of `spec` settled with friction `mu` in place of its target
/// (the scene's own friction leaves `settle_friction` unset, so such a bed
/// shares its key with a scene that states no target).
fn settled_with(
    spec: &BedSpec,
    mu: f64,
    cache_dir: &Path,
    what: Preparing,
    progress: &mut dyn BedProgress,
) -> Result<Bed, BedError> {
    let s = BedSpec {
        settle_friction: (mu != spec.pair.friction).then_some(mu),
        target_packing_fraction: None,
        ..spec.clone()
    };
    load_or_settle(&s, cache_dir, what, progress)
}

/// The calibration of `spec` (at its own seed) to `target` and the bed it
/// settled last: columns aimed at the target, the bed settled with the
/// friction found, and a second search and bed with the measured
/// column-to-bed offset if that bed missed by more than
/// [`calibrate::BED_TOLERANCE`]. `own`: the bed is the one asked for (else
/// it is reported as the calibration bed).
fn calibrated_bed(
    spec: &BedSpec,
    target: f64,
    cache_dir: &Path,
    own: bool,
    progress: &mut dyn BedProgress,
) -> Result<(Calibration, Bed), BedError> {
    let settle = |mu: f64, progress: &mut dyn BedProgress| {
        let what = if own {
            Preparing::Bed {
                settle_friction: mu,
            }
        } else {
            Preparing::CalibrationBed {
                seed: spec.seed,
                settle_friction: mu,
            }
        };
        settled_with(spec, mu, cache_dir, what, progress)
    };
    let mut columns = 0;
    let mut calibration =
        calibrate_settle_friction(spec, target, 0.0, cache_dir, &mut columns, progress)?;
    let mut bed = settle(calibration.settle_friction, progress)?;
    let mut beds = vec![(
        calibration.settle_friction,
        bed.stats.interior_packing_fraction,
    )];
    let first = bed.stats.interior_packing_fraction;
    if (first - target).abs() > calibrate::BED_TOLERANCE {
        let offset = first - calibration.column_packing_fraction;
        let corrected =
            calibrate_settle_friction(spec, target, offset, cache_dir, &mut columns, progress)?;
        if corrected.settle_friction != calibration.settle_friction {
            bed = settle(corrected.settle_friction, progress)?;
            beds.push((
                corrected.settle_friction,
                bed.stats.interior_packing_fraction,
            ));
        }
        calibration = corrected;
    }
    calibration.beds = beds;
    Ok((calibration, bed))
}

fn load_or_settle(
    spec: &BedSpec,
    cache_dir: &Path,
    what: Preparing,
    progress: &mut dyn BedProgress,
) -> Result<Bed, BedError> {
    std::fs::create_dir_all(cache_dir)?;
    let path = cache_dir.join(format!("bed-{}.bin", spec.key()));
    let mut regenerated_because = None;
    if path.exists() {
        match Snapshot::read(&path) {
            Ok(snapshot) => {
                progress.begin(what, snapshot.particles.len(), true);
                let st = stats(spec, &snapshot, 0, true);
                return Ok(Bed {
                    spec: spec.clone(),
                    snapshot,
                    stats: st,
                    path,
                    calibration: None,
                    regenerated_because: None,
                });
            }
            Err(e) => {
                eprintln!("bed: not reusing the cached file: {e}; generating the bed again");
                regenerated_because = Some(e.to_string());
            }
        }
    }
    progress.begin(what, spec.count, false);
    let (snapshot, steps, _) = settle_observed(spec, progress)?;
    snapshot.write(&path)?;
    let st = stats(spec, &snapshot, steps, false);
    Ok(Bed {
        spec: spec.clone(),
        snapshot,
        stats: st,
        path,
        calibration: None,
        regenerated_because,
    })
}

/// Inserts and settles a bed (see the module documentation); returns its
/// snapshot, the steps taken and the final kinetic energy per particle \[J\].
/// Runs on the caller's rayon pool; the result does not depend on the number
/// of threads.
pub fn settle(spec: &BedSpec) -> Result<(Snapshot, usize, f64), BedError> {
    settle_observed(spec, &mut Silent)
}

fn settle_observed(
    spec: &BedSpec,
    progress: &mut dyn BedProgress,
) -> Result<(Snapshot, usize, f64), BedError> {
    let placed = match &spec.clumps {
        None => Placed::Spheres(insert_particles(spec)?),
        Some(shapes) => Placed::Clumps(insert_clumps(spec, shapes)?),
    };
    progress.inserted(spec.count);
    let r_min = placed.smallest_sphere(spec);
    let rayleigh = crate::stability::rayleigh_time(r_min, &spec.material);
    let fast_dt = (2.0 * spec.dt).min(0.2 * rayleigh).max(spec.dt);
    match settle_with(spec, &placed, fast_dt, progress) {
        Err(BedError::Stability(_)) if fast_dt > spec.dt => {
            settle_with(spec, &placed, spec.dt, progress)
        }
        r => r,
    }
}

/// What insertion placed.
enum Placed {
    Spheres(Vec<(V3, f64)>),
    Clumps(Vec<ClumpInit>),
}

impl Placed {
    /// Radius of the smallest sphere (a clump's smallest component) \[m\].
    fn smallest_sphere(&self, spec: &BedSpec) -> f64 {
        match self {
            Placed::Spheres(p) => p.iter().map(|p| p.1).fold(f64::INFINITY, f64::min),
            Placed::Clumps(c) => {
                let shapes = spec.clumps.as_ref().expect("a clump bed");
                let templates = shapes.reduced().expect("templates were checked");
                c.iter()
                    .map(|c| c.radius * templates[c.template as usize].smallest_radius())
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }
}

fn settle_with(
    spec: &BedSpec,
    placed: &Placed,
    dt: f64,
    progress: &mut dyn BedProgress,
) -> Result<(Snapshot, usize, f64), BedError> {
    let settle_pair = PairProperties {
        restitution: spec.settle_restitution,
        friction: spec.settling_particle_friction(),
        ..spec.pair
    };
    let settle_wall = PairProperties {
        restitution: spec.settle_restitution,
        friction: spec.settling_wall_friction(),
        ..spec.wall_pair
    };
    let mut cfg = spec.world_config();
    cfg.dt = dt;
    let mut w = World::new(cfg, spec.material, settle_pair);
    w.add_body(spec.container_body(settle_wall));
    match placed {
        Placed::Spheres(spheres) => {
            for &(p, r) in spheres {
                w.add_particle(ParticleInit::at_rest(p, r));
            }
        }
        Placed::Clumps(clumps) => {
            add_templates(spec, &mut w);
            for c in clumps {
                w.add_clump(*c);
            }
        }
    }
    let n = spec.count.max(1) as f64;
    let mut steps = 0;
    let mut ke = f64::INFINITY;
    let mut prev = 0.0;
    let mut since_rest = 0;
    let r_min = placed.smallest_sphere(spec);
    let rayleigh = crate::stability::rayleigh_time(r_min, &spec.material);
    let peak_every = ((KE_PEAK_RAYLEIGH * rayleigh / dt).round() as usize).max(1);
    let window = ((KE_WINDOW_RAYLEIGH * rayleigh / dt).round() as usize).max(peak_every);
    while steps < spec.max_settle_steps {
        w.advance(peak_every)?;
        steps += peak_every;
        since_rest += peak_every;
        let total = w.kinetic_energy();
        ke = total / n;
        progress.settling(&Settling {
            particles: spec.count,
            steps,
            max_steps: spec.max_settle_steps,
            ke_per_particle: ke,
            threshold: spec.ke_per_particle_threshold,
        });
        if since_rest >= window && ke < spec.ke_per_particle_threshold {
            // Started from rest a window ago and gained almost nothing: the
            // unbalanced forces are small.
            let mut s = Snapshot::from_world(&w);
            s.time = 0.0;
            return Ok((s, steps, ke));
        }
        if total < prev {
            // Just past a kinetic-energy peak, i.e. near the equilibrium of
            // the motion: kinetic damping.
            w.stop_particles();
            prev = 0.0;
            since_rest = 0;
        } else {
            prev = total;
        }
    }
    Err(BedError::NotSettled {
        steps,
        ke_per_particle: ke,
    })
}
