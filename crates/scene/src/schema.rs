//! The scene schema. Every quantity is SI: metres, kilograms, seconds, pascals,
//! newtons, joules per square metre. Defaults are filled in when loading, so the
//! resolved JSON copy states every value a run used.

use serde::{Deserialize, Serialize};

/// A whole scene: what to simulate, with which models, for how long.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name used for the output folder.
    pub name: String,
    /// Simulated time \[s\].
    pub duration: f64,
    /// Gravitational acceleration [m/s²], world frame.
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    pub coupling: Coupling,
    /// The DEM side; absent for a multibody-only scene.
    #[serde(default)]
    pub dem: Option<Dem>,
    /// The multibody side; absent or unused when no body is dynamic.
    #[serde(default)]
    pub multibody: Option<Multibody>,
    #[serde(default)]
    pub materials: Vec<Material>,
    /// Contact properties per material pair.
    #[serde(default)]
    pub interactions: Vec<Interaction>,
    #[serde(default)]
    pub particles: Option<Particles>,
    #[serde(default)]
    pub bed: Option<Bed>,
    #[serde(default)]
    pub bodies: Vec<Body>,
    #[serde(default)]
    pub output: Output,
    /// A driven-wheel test (see [`Wheel`]); none when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel: Option<Wheel>,
    /// Checkpoints for `cosim resume`; none when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<Checkpoint>,
    /// Bed realisations `cosim run` runs the scene on, one child run per
    /// seed (see [`Ensemble`]); one run with `bed.seed` when absent. Left out
    /// of the resolved copy: each of those runs is a single-seed scene.
    #[serde(default, skip_serializing)]
    pub ensemble: Option<Ensemble>,
    /// Named sets of overrides (`[presets.fast]`, `"dem.dt" = 4e-5`), applied
    /// by `--preset NAME` before the file is read (see [`crate::presets`]);
    /// left out of the resolved copy servers get.
    #[serde(default, skip_serializing)]
    pub presets: std::collections::BTreeMap<String, toml::Table>,
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// How the two servers exchange data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    #[serde(default)]
    pub scheme: Scheme,
    /// Coupling (data-exchange) interval \[s\]; an integer multiple of `dem.dt`.
    pub interval: f64,
    #[serde(default)]
    pub wait: WaitMode,
    /// Spin time before blocking in `wait = "spin"` mode \[µs\].
    #[serde(default = "default_spin_us")]
    pub spin_us: u64,
    /// Longest a server may take for one coupling step before it counts as hung \[s\].
    #[serde(default = "default_step_deadline")]
    pub step_deadline_s: f64,
    /// Longest a server may take to start, build its model and answer the handshake \[s\].
    #[serde(default = "default_startup_deadline")]
    pub startup_deadline_s: f64,
    /// The DEM side sends the interface Jacobian (contact stiffness and
    /// damping about each body's reference point) with every wrench, and the
    /// multibody side integrates each interval under the wrench linearised
    /// with it instead of a constant one (scheme `serial` only).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub interface_jacobian: bool,
    /// The coupling iterations of scheme `implicit` (`[coupling.implicit]`);
    /// [`ImplicitCoupling::default`] when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implicit: Option<ImplicitCoupling>,
}

impl Coupling {
    /// The settings of scheme `implicit`: the scene's, or the defaults.
    pub fn implicit_settings(&self) -> ImplicitCoupling {
        self.implicit.clone().unwrap_or_default()
    }
}

/// How scheme `implicit` iterates each coupling interval: the interval is
/// repeated from its start until the wrench and pose residuals are at most
/// `tolerance` or `max_iterations` runs were made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImplicitCoupling {
    /// How the next iteration's wrench is made from the last ones.
    #[serde(default)]
    pub acceleration: Acceleration,
    /// Relaxation factor ω in (0, 1]: every iteration of `constant`, the
    /// first of each interval with `aitken` and `iqn_ils`.
    #[serde(default = "default_relaxation")]
    pub relaxation: f64,
    /// Convergence threshold of the relative residuals (wrench and pose).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Most runs of one interval; an interval that reaches it without
    /// converging is counted and reported, and the run goes on.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u32,
    /// `iqn_ils`: the residual differences of this many earlier intervals
    /// join the current interval's (0: the current interval's only).
    #[serde(default = "default_reuse_intervals")]
    pub reuse_intervals: u32,
}

impl Default for ImplicitCoupling {
    fn default() -> Self {
        Self {
            acceleration: Acceleration::default(),
            relaxation: default_relaxation(),
            tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
            reuse_intervals: default_reuse_intervals(),
        }
    }
}

fn default_relaxation() -> f64 {
    0.5
}
fn default_tolerance() -> f64 {
    1e-3
}
fn default_max_iterations() -> u32 {
    20
}
fn default_reuse_intervals() -> u32 {
    4
}

/// The acceleration of scheme `implicit`'s iterations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Acceleration {
    /// Constant under-relaxation by `relaxation`.
    Constant,
    /// Aitken's dynamic relaxation factor.
    Aitken,
    /// Interface quasi-Newton with an inverse least-squares Jacobian.
    #[default]
    IqnIls,
}

fn default_spin_us() -> u64 {
    50
}
fn default_step_deadline() -> f64 {
    30.0
}
fn default_startup_deadline() -> f64 {
    300.0
}

/// Coupling scheme.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Gauss–Seidel, multibody first: the DEM side sees the pose at the end of
    /// the interval it is stepping; the multibody side uses the previous wrench.
    #[default]
    Serial,
    /// Jacobi: both sides advance at once on the last data exchanged (one
    /// interval of lag on both sides).
    Parallel,
    /// Serial order, each interval repeated from its start with the wrench
    /// of the same interval until it converges (`[coupling.implicit]`).
    Implicit,
}

/// How a process waits for its peer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WaitMode {
    /// Block on the event service (no core burnt).
    #[default]
    Block,
    /// Spin for `spin_us`, then block.
    Spin,
}

/// DEM settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dem {
    /// DEM time step \[s\].
    pub dt: f64,
    #[serde(default)]
    pub contact_model: ContactModel,
    #[serde(default)]
    pub rolling: RollingModel,
    #[serde(default)]
    pub cohesion: CohesionModel,
    /// Worker threads for the DEM kernel.
    #[serde(default = "default_threads")]
    pub threads: usize,
    /// MPI ranks of the DEM server, each stepping a slab of the bed (1: one
    /// process, no MPI); results do not depend on their number.
    #[serde(default = "default_ranks")]
    pub ranks: usize,
    /// The command that starts the ranks when `ranks` > 1: `{ranks}` in an
    /// argument stands for their number; the server's command line follows.
    #[serde(default = "default_launcher")]
    pub launcher: Vec<String>,
    /// Verlet skin as a fraction of the largest particle radius.
    #[serde(default = "default_skin")]
    pub skin_fraction: f64,
    /// Interval between ParaView snapshots \[s\]; none when absent.
    #[serde(default)]
    pub snapshot_interval: Option<f64>,
    /// Stop the run when an overlap exceeds this fraction of the smaller radius.
    #[serde(default = "default_overlap_limit")]
    pub overlap_limit_fraction: f64,
    /// Fraction of the stable step (the smaller of 0.2 T_Rayleigh and T_contact/20)
    /// the DEM step may not exceed.
    #[serde(default = "default_stability_factor")]
    pub stability_factor: f64,
    /// Normal and tangential stiffness for the linear model [N/m].
    #[serde(default)]
    pub linear: Option<LinearStiffness>,
}

fn default_threads() -> usize {
    2
}
fn default_ranks() -> usize {
    1
}
fn default_launcher() -> Vec<String> {
    ["mpirun", "--oversubscribe", "-np", "{ranks}"]
        .map(String::from)
        .to_vec()
}
fn default_skin() -> f64 {
    0.2
}
fn default_overlap_limit() -> f64 {
    0.5
}
fn default_stability_factor() -> f64 {
    1.0
}

/// Stiffness of the linear spring–dashpot model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearStiffness {
    /// Normal stiffness [N/m].
    pub kn: f64,
    /// Tangential stiffness [N/m].
    pub kt: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactModel {
    /// Hertz–Mindlin (no slip), the paper's eq. 1.
    #[default]
    HertzMindlin,
    /// Linear spring–dashpot.
    Linear,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollingModel {
    #[default]
    None,
    /// Constant directional torque (EDEM "standard", LIGGGHTS cdt).
    ConstantTorque,
    /// Elastic–plastic spring–dashpot (Ai et al. 2011, type C).
    Epsd,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CohesionModel {
    #[default]
    None,
    /// JKR; `surface_energy` in EDEM's convention γ (pull-off 3πγR*).
    Jkr,
}

/// Multibody settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Multibody {
    /// The solver process to start (argument vector, no shell). Default: ours.
    #[serde(default)]
    pub command: Option<Vec<String>>,
    /// The directory `command` runs in, which its relative paths are taken
    /// from. Default: the directory `cosim run` was started in (written
    /// into the resolved scene, so `cosim resume` from elsewhere starts it
    /// in the same place); relative: from the scene file's directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub working_dir: Option<String>,
    #[serde(default)]
    pub integrator: Integrator,
    /// Multibody substeps per coupling interval.
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    #[serde(default)]
    pub joints: Vec<Joint>,
    #[serde(default)]
    pub springs: Vec<Spring>,
    #[serde(default)]
    pub rotational_springs: Vec<RotationalSpring>,
    #[serde(default)]
    pub bushings: Vec<Bushing>,
    /// Prescribed joint coordinates.
    #[serde(default)]
    pub drivers: Vec<JointDriver>,
    /// Accept joints that over-constrain a body: redundant constraint
    /// equations, whose reactions are split between the joints arbitrarily
    /// (e.g. a door on two coaxial hinges). Refused when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub allow_redundant_constraints: bool,
    /// Wall time \[s\] the built-in multibody server waits in every
    /// interval it advances, emulating an expensive multibody model (an
    /// FMU, a remote or large model) so a study can measure what a coupling
    /// scheme saves per multibody call; no effect on any result.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub emulated_call_cost_s: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Torsional spring–damper about an axis: T = −K (θ − θ0) − C θ̇.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotationalSpring {
    pub name: String,
    pub body_a: String,
    pub body_b: String,
    /// Axis, world frame at t = 0 (fixed in body_a afterwards).
    pub axis: [f64; 3],
    /// Stiffness K [N·m/rad].
    pub stiffness: f64,
    /// Damping C [N·m·s/rad].
    #[serde(default)]
    pub damping: f64,
    /// Free angle θ0 relative to the configuration at t = 0 \[rad\].
    #[serde(default)]
    pub free_angle: f64,
}

/// Six-component linear bushing at a point, axes = world axes at t = 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bushing {
    pub name: String,
    pub body_a: String,
    pub body_b: String,
    /// Location \[m\], world frame at t = 0.
    pub point: [f64; 3],
    /// Translational stiffness along x, y, z [N/m].
    pub stiffness: [f64; 3],
    /// Translational damping [N·s/m].
    #[serde(default)]
    pub damping: [f64; 3],
    /// Rotational stiffness about x, y, z [N·m/rad].
    pub rotational_stiffness: [f64; 3],
    /// Rotational damping [N·m·s/rad].
    #[serde(default)]
    pub rotational_damping: [f64; 3],
}

/// A joint coordinate that follows f(t) = offset + amplitude sin(ω t + phase)
/// + Σ coefficients\[k\] t^k (angle \[rad\] or slide \[m\]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointDriver {
    pub name: String,
    /// Index into `multibody.joints`.
    pub joint: usize,
    pub coordinate: DrivenCoordinate,
    /// Polynomial coefficients, increasing powers [rad/sᵏ or m/sᵏ].
    #[serde(default)]
    pub coefficients: Vec<f64>,
    #[serde(default)]
    pub amplitude: f64,
    /// Angular frequency ω [rad/s].
    #[serde(default)]
    pub omega: f64,
    #[serde(default)]
    pub phase: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DrivenCoordinate {
    Angle,
    Slide,
}

fn default_substeps() -> u32 {
    1
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Explicit second-order (symplectic Euler–Verlet type); cheapest.
    Explicit,
    /// Classical fourth-order Runge–Kutta.
    #[default]
    Rk4,
    /// Implicit generalized-α with Newton iterations, for stiff models and joints.
    GeneralizedAlpha,
}

/// A joint between two bodies (or a body and `"ground"`), defined at t = 0 by a
/// world-frame point and axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    pub kind: JointKind,
    /// Body name or `"ground"`.
    pub body_a: String,
    pub body_b: String,
    /// Joint location \[m\], world frame at t = 0.
    pub point: [f64; 3],
    /// Joint axis (unit after normalising), world frame at t = 0.
    #[serde(default = "default_axis")]
    pub axis: [f64; 3],
    /// Lower and upper limit of the joint coordinate [m or rad].
    #[serde(default)]
    pub limits: Option<[f64; 2]>,
}

fn default_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Fixed,
    Revolute,
    Prismatic,
    Spherical,
    Cylindrical,
    Universal,
}

/// Translational spring–damper–actuator between two points:
/// F = −K (l − l0) − C l̇ + F_act along the line of action.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spring {
    pub name: String,
    pub body_a: String,
    pub body_b: String,
    /// Attachment points \[m\], world frame at t = 0.
    pub point_a: [f64; 3],
    pub point_b: [f64; 3],
    /// Stiffness K [N/m].
    pub stiffness: f64,
    /// Damping C [N·s/m].
    #[serde(default)]
    pub damping: f64,
    /// Free length l0 \[m\]; default: the length at t = 0.
    #[serde(default)]
    pub free_length: Option<f64>,
    /// Constant actuator force \[N\], positive pushing the points apart.
    #[serde(default)]
    pub actuator_force: f64,
}

/// An elastic material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    pub name: String,
    /// Density [kg/m³].
    pub density: f64,
    /// Shear modulus G \[Pa\].
    pub shear_modulus: f64,
    /// Poisson's ratio ν.
    pub poisson: f64,
}

/// Contact properties of one material pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interaction {
    /// The two material names (order does not matter).
    pub materials: [String; 2],
    /// Coefficient of restitution e, 0 < e ≤ 1.
    pub restitution: f64,
    /// Static (Coulomb) friction μs.
    pub friction: f64,
    /// Rolling friction μr.
    #[serde(default)]
    pub rolling_friction: f64,
    /// JKR surface energy γ [J/m²], EDEM convention (pull-off 3πγR*).
    #[serde(default)]
    pub surface_energy: f64,
}

/// The particles of the bed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Particles {
    pub material: String,
    /// Sizes; for clumps, of the sphere of the same volume.
    pub size: SizeDistribution,
    /// Clump (multi-sphere) templates, `[[particles.templates]]` (empty:
    /// spheres). Each particle draws its template by the number fractions,
    /// its volume-equivalent size from `size` and a random orientation.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub templates: Vec<ParticleTemplate>,
}

/// One clump template: a rigid set of (overlapping) spheres, given inline or
/// in a file, scaled so that its volume is that of a sphere of the drawn
/// size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleTemplate {
    /// Spheres `[x, y, z, r]` in the template's frame (any unit).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub spheres: Vec<[f64; 4]>,
    /// Or a file of spheres, one `x, y, z, r` per line (commas or blanks;
    /// `#` starts a comment), relative to the scene file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Number fraction of the particles (templates share the size
    /// distribution, so it is also the expected mass fraction); the
    /// fractions sum to 1; default 1 for a single template.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fraction: Option<f64>,
}

/// Particle radius distribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SizeDistribution {
    /// One radius \[m\].
    Mono { radius: f64 },
    /// Radii uniform in [min, max] \[m\].
    Uniform { min: f64, max: f64 },
    /// Radii from a list \[m\] with number fractions summing to 1.
    Discrete {
        radii: Vec<f64>,
        fractions: Vec<f64>,
    },
    /// Diameters from a grading curve, sampled by mass
    /// (`cosim_dem::bed::SieveCurve` says how).
    Sieve {
        /// Sieve openings = sphere diameters \[m\], increasing.
        sizes: Vec<f64>,
        /// Mass percent passing each sieve, non-decreasing, the last 100.
        passing: Vec<f64>,
        /// Material finer than this diameter \[m\] is not modelled.
        cutoff: f64,
        /// Diameter \[m\] to which the fines between `cutoff` and it are
        /// scaled up (same mass, fewer spheres); absent: none are.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        scale_fines: Option<f64>,
    },
}

/// How the bed is made: poured into a box container and settled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bed {
    /// Container corners \[m\]; the container is open at the top.
    pub container_min: [f64; 3],
    pub container_max: [f64; 3],
    /// Number of particles.
    pub count: usize,
    /// Seed of the random insertion.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Settling ends when the kinetic energy per particle falls below this \[J\].
    #[serde(default = "default_settle_ke")]
    pub settle_ke_per_particle: f64,
    /// Particle–particle restitution used while settling (lower settles
    /// sooner); the run itself uses the scene's.
    #[serde(default = "default_settle_restitution")]
    pub settle_restitution: f64,
    /// Friction coefficient of particle–particle and particle–wall contacts
    /// while settling (default: the scene's). The knob for the bed's packing
    /// fraction: a lower preparation friction gives a denser bed (≈0.64 at
    /// 0 for spheres), as in sample preparation by pluviation; the run
    /// itself uses the scene's friction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_friction: Option<f64>,
    /// Interior packing fraction to prepare (solid volume fraction of the
    /// bed away from its walls and rough top). The generator finds the
    /// settle friction that gives it on a calibration column of the bed's
    /// depth, then settles the bed with that friction; the bed statistics
    /// report the packing reached. The friction is found once for every
    /// seed, on seed 1's column and bed, so each further seed settles one
    /// bed. Excludes `settle_friction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_packing_fraction: Option<f64>,
    /// Friction coefficient of particle–container contacts, while settling
    /// and in the run (default: the particle–particle friction). 0 makes
    /// the side walls symmetry planes of a wider bed: they carry none of its
    /// weight (no Janssen arching) and exert no shear on the soil the body
    /// pushes aside. While settling, the walls take the lower of this and
    /// `settle_friction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_friction: Option<f64>,
    /// Footprint the run keeps, `[[x_min, y_min], [x_max, y_max]]` \[m\]
    /// (default: the whole container). The bed is prepared (and cached) in
    /// the whole container; the run keeps only the particles lying wholly
    /// inside this footprint and moves the container's side walls to its
    /// edges. Soil far from the body does not change the answer within a
    /// short impact, so this cuts the cost without changing the bed the
    /// body meets (the flagship: a 1.2 m square cut from the 2.4 m bed
    /// moves the peak by 1e-7).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_footprint: Option<[[f64; 2]; 2]>,
    /// Folder holding cached settled beds, relative to the working directory.
    #[serde(default = "default_cache_dir")]
    pub cache_dir: String,
}

fn default_seed() -> u64 {
    1
}

/// The largest `bed.seed` a scene file can hold: TOML integers are signed
/// 64-bit, so a seed is a whole number from 0 to `i64::MAX`.
pub const MAX_BED_SEED: u64 = i64::MAX as u64;

/// An ensemble over bed realisations (`[ensemble] seeds = [1, 2, 3]`): a
/// granular impact is chaotic, so one run's peak is one draw from the
/// scatter over beds; `cosim run` runs the scene once per seed and reports
/// each metric's mean with its confidence interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ensemble {
    /// Values of `bed.seed`, one run each: at least one, all distinct.
    pub seeds: Vec<u64>,
}

/// The first seed listed twice, as (its first index, the repeat's index).
pub fn repeated_seed(seeds: &[u64]) -> Option<(usize, usize)> {
    seeds
        .iter()
        .enumerate()
        .find_map(|(j, s)| seeds[..j].iter().position(|x| x == s).map(|i| (i, j)))
}
fn default_settle_ke() -> f64 {
    1e-7
}
fn default_settle_restitution() -> f64 {
    0.3
}
fn default_cache_dir() -> String {
    ".beds".to_string()
}

/// A rigid body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    pub name: String,
    /// Mass \[kg\].
    pub mass: f64,
    /// Principal moments of inertia about the centre of mass, body frame [kg·m²].
    pub inertia: [f64; 3],
    /// Products of inertia (Ixy, Ixz, Iyz) about the centre of mass [kg·m²].
    #[serde(default)]
    pub inertia_products: [f64; 3],
    /// The inertia is that of a lumped model carrying mass beyond the
    /// contact shape and the points the body is attached at (e.g. a footpad
    /// carrying its strut), so it is not bounded by them
    /// ([`crate::validate::mass_properties::MAX_INERTIA_RATIO`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub lumped_inertia: bool,
    /// Centre of mass relative to the reference point, body frame \[m\].
    #[serde(default)]
    pub com_offset: [f64; 3],
    /// Reference point at t = 0, world frame \[m\].
    pub position: [f64; 3],
    /// Orientation at t = 0, unit quaternion (w, x, y, z).
    #[serde(default = "default_orientation")]
    pub orientation: [f64; 4],
    /// Velocity of the reference point at t = 0 [m/s].
    #[serde(default)]
    pub velocity: [f64; 3],
    /// Angular velocity at t = 0, world frame [rad/s].
    #[serde(default)]
    pub angular_velocity: [f64; 3],
    /// Material name; needed when the body has a contact shape.
    #[serde(default)]
    pub material: Option<String>,
    /// Contact shape seen by the DEM side; none for a body that never touches soil.
    #[serde(default)]
    pub shape: Option<Shape>,
    #[serde(default)]
    pub motion: Motion,
}

fn default_orientation() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// Contact shape of a body, in its body frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// Solid sphere of `radius` \[m\] centred at the reference point.
    Sphere { radius: f64 },
    /// Hemispherical shell of outer `radius` \[m\], centred at the reference
    /// point, convex side towards body −z.
    HemisphericalShell { radius: f64 },
    /// Solid cylinder along body z, centred at the reference point.
    Cylinder { radius: f64, half_height: f64 },
    /// Triangle mesh from an STL file (binary or ASCII), scaled by `scale`.
    Mesh {
        path: String,
        #[serde(default = "default_scale")]
        scale: f64,
        /// Crease angle \[rad\]: of two contacts of one particle whose
        /// normals lie within it, only the deeper counts (nearly flat
        /// concave creases, as rounding makes them in CAD exports); 0 keeps
        /// every contact. Unset: the DEM default
        /// (`cosim_dem::geometry::DEFAULT_CREASE_ANGLE`, 0.02 rad).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        crease_angle: Option<f64>,
    },
}

fn default_scale() -> f64 {
    1.0
}

/// How a body moves.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Motion {
    /// Solved by the multibody process (two-way coupling).
    #[default]
    Dynamic,
    /// Prescribed (one-way coupling): constant velocity and angular velocity
    /// (the body's `velocity` and `angular_velocity`), or their history from
    /// a CSV file with columns `t, vx, vy, vz` [s, m/s] or
    /// `t, vx, vy, vz, wx, wy, wz` (angular velocity in the world frame
    /// \[rad/s\]; without it the body does not turn).
    Prescribed {
        #[serde(default)]
        velocity_csv: Option<String>,
        /// The same history inline, one row `[t, vx, vy, vz, wx, wy, wz]`
        /// per sample (instead of a CSV); a `[wheel]` section's `plunge`
        /// writes it.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        history: Vec<[f64; 7]>,
    },
}

/// A driven-wheel test: a wheel body with its axle along world +y,
/// travelling along world +x at speed v while spinning at ω about +y, with
/// slip s = 1 − v/(ωR). The section sets the motion (see
/// [`crate::wheel::resolve`]): a prescribed wheel (one-way) gets velocity
/// (v, 0, 0) and angular velocity (0, ω, 0); a dynamic one (two-way) is
/// driven by the joint drivers `travel_driver` (slide v·t) and
/// `spin_driver` (angle ω·t), and every dynamic body starts at (v, 0, 0).
/// The run writes `wheel.csv` and the steady-state means in `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wheel {
    /// Name of the wheel body.
    pub body: String,
    /// Rolling radius R in the slip ratio and the sinkage \[m\].
    pub radius: f64,
    /// Spin ω about the axle (world +y), positive rolling towards +x \[rad/s\].
    pub angular_velocity: f64,
    /// Slip ratio s = 1 − v/(ωR), from 0 (free rolling) to 1 (spinning in place).
    pub slip: f64,
    /// Time window `[start, end]` \[s\] of the steady-state means.
    pub steady_window: [f64; 2],
    /// One-way: `[depth, duration]` [m, s]: the prescribed wheel's centre
    /// descends `depth` into the soil over the first `duration` (speed
    /// ramped up and down linearly over a tenth of it at each end) while
    /// it travels and spins, then runs level; absent: it runs level from
    /// its initial height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plunge: Option<[f64; 2]>,
    /// Two-way: name of the slide driver that moves the carriage along +x.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub travel_driver: Option<String>,
    /// Two-way: name of the angle driver that spins the wheel about its axle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spin_driver: Option<String>,
}

impl Wheel {
    /// Travel speed v = ωR(1 − s) [m/s].
    pub fn travel_speed(&self) -> f64 {
        self.angular_velocity * self.radius * (1.0 - self.slip)
    }
}

/// When a run writes a checkpoint (the last two are kept). A checkpoint is
/// written after a step when either condition holds, never after the last.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// After every this many coupling steps (counted from step 0).
    #[serde(default)]
    pub every_steps: Option<u64>,
    /// After this much wall-clock time \[s\] since the last checkpoint (or
    /// since the run, or its resumption, started).
    #[serde(default)]
    pub every_seconds: Option<f64>,
}

/// What a run writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Write one time-history row every this many coupling steps.
    #[serde(default = "default_every")]
    pub every: u64,
    /// Measured peak deceleration to mark on the plot \[g\].
    #[serde(default)]
    pub reference_peak_g: Option<f64>,
}

fn default_every() -> u64 {
    1
}

impl Default for Output {
    fn default() -> Self {
        Self {
            every: default_every(),
            reference_peak_g: None,
        }
    }
}

impl Scene {
    /// True when any body is solved by a multibody process.
    pub fn needs_multibody(&self) -> bool {
        self.bodies.iter().any(|b| b.motion == Motion::Dynamic)
    }

    /// True when the scene has a DEM side.
    pub fn needs_dem(&self) -> bool {
        self.dem.is_some()
    }

    /// DEM steps per coupling interval, when the interval is a whole multiple.
    pub fn dem_steps_per_interval(&self) -> Option<u64> {
        let dem = self.dem.as_ref()?;
        let ratio = self.coupling.interval / dem.dt;
        let n = ratio.round();
        ((ratio - n).abs() <= 1e-9 * n.max(1.0) && n >= 1.0).then_some(n as u64)
    }

    /// Number of coupling steps in the run (duration rounded up to whole intervals).
    pub fn coupling_steps(&self) -> u64 {
        (self.duration / self.coupling.interval - 1e-9)
            .ceil()
            .max(0.0) as u64
    }

    /// Contact properties of a material pair, in either order.
    pub fn interaction(&self, a: &str, b: &str) -> Option<&Interaction> {
        self.interactions.iter().find(|i| {
            (i.materials[0] == a && i.materials[1] == b)
                || (i.materials[0] == b && i.materials[1] == a)
        })
    }

    pub fn material(&self, name: &str) -> Option<&Material> {
        self.materials.iter().find(|m| m.name == name)
    }

    /// Makes every file path in the scene absolute, resolving relative ones
    /// against `base` (the scene file's folder), so the resolved copy works
    /// from any working directory.
    pub fn absolutize_paths(&mut self, base: &std::path::Path) {
        let abs = |p: &mut String| {
            let path = std::path::Path::new(p.as_str());
            if path.is_relative() {
                let joined = base.join(path);
                *p = std::fs::canonicalize(&joined)
                    .unwrap_or(joined)
                    .display()
                    .to_string();
            }
        };
        for b in &mut self.bodies {
            if let Some(Shape::Mesh { path, .. }) = &mut b.shape {
                abs(path);
            }
            if let Motion::Prescribed {
                velocity_csv: Some(p),
                ..
            } = &mut b.motion
            {
                abs(p);
            }
        }
        if let Some(p) = &mut self.particles {
            for t in &mut p.templates {
                if let Some(f) = &mut t.file {
                    abs(f);
                }
            }
        }
        if let Some(mb) = &mut self.multibody {
            if mb.command.is_some() {
                match &mut mb.working_dir {
                    Some(dir) => abs(dir),
                    None => {
                        let cwd = std::env::current_dir().unwrap_or_default();
                        mb.working_dir = Some(cwd.display().to_string());
                    }
                }
            }
        }
        if let Some(bed) = &mut self.bed {
            let cwd = std::env::current_dir().unwrap_or_default();
            let p = std::path::Path::new(&bed.cache_dir);
            if p.is_relative() {
                bed.cache_dir = cwd.join(p).display().to_string();
            }
        }
    }

    /// The resolved scene as canonical JSON; its digest identifies the run.
    pub fn to_resolved_json(&self) -> Vec<u8> {
        serde_json::to_vec_pretty(self).expect("a scene always serialises")
    }
}
