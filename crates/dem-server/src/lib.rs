//! The DEM server: a thin adapter from the protocol's DEM role to the
//! `cosim-dem` engine. It builds (or loads the cached) settled bed, adds the
//! scene's bodies, checks the time step, and each coupling interval moves the
//! coupled bodies to the pose the multibody side sent (serial) or to the pose
//! extrapolated from the last one (parallel), steps the particles, and returns
//! the interval-mean wrench. Its checkpoints hold the world's exact state
//! ([`WorldState`]), so a restored run continues bitwise.

#![forbid(unsafe_code)]

mod clump_bed;
mod impact_overlap;
mod mesh_mass;
#[cfg(feature = "mpi")]
pub mod ranks;
mod settling_energy;
mod settling_overlap;

use std::path::{Path, PathBuf};

use cosim_dem::bed::{
    generate_or_load_with, Bed, BedProgress, BedSpec, SieveCurve, Silent, SizeDistribution,
};
use cosim_dem::geometry::{Cylinder, HemisphericalShell, MeshError, SphereShape, Surface, TriMesh};
use cosim_dem::output::vtp::{write_bodies_vtp, write_pvd, write_vtp};
use cosim_dem::stability::{TimeStepLimits, TimeStepReport};
use cosim_dem::world::{BodyJacobian, WorldState};
use cosim_dem::{
    Body, BodyId, BodyMotion, BodyState, Material, NormalModel, PairProperties, Pose, RollingModel,
    World, WorldConfig,
};
use cosim_protocol::checkpoint::{decode_payload, encode_payload};
use cosim_protocol::scheme::{self, DemTarget};
use cosim_protocol::server::{load_scene, serve, ServerArgs, ServerSetup, Solver, SolverError};
use cosim_protocol::{BedReport, BodyPose, BodyWrench, Diagnostics, Role};
use cosim_scene::prescribed::PrescribedMotion;
use cosim_scene::{Motion, Scene, Scheme};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

fn material(scene: &Scene, name: &str) -> Result<Material, String> {
    let m = scene
        .material(name)
        .ok_or_else(|| format!("unknown material {name:?}"))?;
    Ok(Material {
        density: m.density,
        shear_modulus: m.shear_modulus,
        poisson: m.poisson,
    })
}

fn pair(scene: &Scene, a: &str, b: &str) -> Result<PairProperties, String> {
    let i = scene
        .interaction(a, b)
        .ok_or_else(|| format!("no interaction for [{a:?}, {b:?}]"))?;
    Ok(PairProperties {
        restitution: i.restitution,
        friction: i.friction,
        rolling_friction: i.rolling_friction,
        surface_energy: i.surface_energy,
    })
}

fn sizes(size: &cosim_scene::SizeDistribution) -> SizeDistribution {
    match size {
        cosim_scene::SizeDistribution::Mono { radius } => {
            SizeDistribution::Monodisperse { radius: *radius }
        }
        cosim_scene::SizeDistribution::Uniform { min, max } => SizeDistribution::Uniform {
            min: *min,
            max: *max,
        },
        cosim_scene::SizeDistribution::Discrete { radii, fractions } => {
            SizeDistribution::Discrete {
                radii: radii.clone(),
                weights: fractions.clone(),
            }
        }
        cosim_scene::SizeDistribution::Sieve {
            sizes,
            passing,
            cutoff,
            scale_fines,
        } => SizeDistribution::Sieve(SieveCurve {
            sizes: sizes.clone(),
            passing: passing.clone(),
            cutoff: *cutoff,
            scale_fines: *scale_fines,
        }),
    }
}

/// The diameters \[m\] of a bed's particles.
fn diameters(bed: &Bed) -> Vec<f64> {
    if !bed.snapshot.clumps.is_empty() {
        return bed.snapshot.clumps.iter().map(|c| 2.0 * c.radius).collect();
    }
    bed.snapshot
        .particles
        .iter()
        .map(|p| 2.0 * p.radius)
        .collect()
}

fn models(scene: &Scene) -> (NormalModel, RollingModel) {
    let dem = scene.dem.as_ref().expect("DEM scene");
    let normal = match (dem.contact_model, dem.cohesion) {
        (cosim_scene::ContactModel::Linear, _) => NormalModel::Linear,
        (_, cosim_scene::CohesionModel::Jkr) => NormalModel::HertzMindlinJkr,
        _ => NormalModel::HertzMindlin,
    };
    let rolling = match dem.rolling {
        cosim_scene::RollingModel::None => RollingModel::None,
        cosim_scene::RollingModel::ConstantTorque => RollingModel::Cdt,
        cosim_scene::RollingModel::Epsd => RollingModel::Epsd,
    };
    (normal, rolling)
}

/// The bed specification of a scene: everything that determines the settled
/// bed, hashed into the cache key.
pub fn bed_spec(scene: &Scene) -> Result<BedSpec, String> {
    let p = scene.particles.as_ref().ok_or("no [particles]")?;
    let bed = scene.bed.as_ref().ok_or("no [bed]")?;
    let mat = material(scene, &p.material)?;
    let pp = pair(scene, &p.material, &p.material)?;
    let sizes = sizes(&p.size);
    let (normal, rolling) = models(scene);
    let r_min = cosim_scene::validate::min_radius(&p.size).ok_or("bad particle size")?
        * clump_bed::smallest_sphere_scale(scene);
    let settle_dt = 0.02 * cosim_dem::stability::rayleigh_time(r_min, &mat);
    clump_bed::check_fits(scene, sizes.max_radius())?;
    let g = (scene.gravity.iter().map(|x| x * x).sum::<f64>()).sqrt();
    Ok(BedSpec {
        container_min: bed.container_min,
        container_max: bed.container_max,
        fill_min: bed.container_min,
        fill_max: bed.container_max,
        count: bed.count,
        sizes,
        material: mat,
        pair: pp,
        wall_material: mat,
        wall_pair: PairProperties {
            friction: bed.wall_friction.unwrap_or(pp.friction),
            ..pp
        },
        normal,
        rolling,
        gravity: g,
        dt: settle_dt,
        seed: bed.seed,
        settle_restitution: bed.settle_restitution,
        settle_friction: bed.settle_friction,
        settle_wall_friction: None,
        target_packing_fraction: bed.target_packing_fraction,
        ke_per_particle_threshold: bed.settle_ke_per_particle,
        max_settle_steps: 400_000,
        clumps: clump_bed::clump_shapes(scene)?,
    })
}

fn impact_speed(scene: &Scene) -> f64 {
    let g = (scene.gravity.iter().map(|x| x * x).sum::<f64>()).sqrt();
    let floor = scene
        .bed
        .as_ref()
        .map(|b| b.container_min[2])
        .unwrap_or(0.0);
    scene
        .bodies
        .iter()
        .filter(|b| b.shape.is_some())
        .map(|b| {
            let v = b.velocity.iter().map(|x| x * x).sum::<f64>();
            (v + 2.0 * g * (b.position[2] - floor).max(0.0)).sqrt()
        })
        .fold(0.0, f64::max)
}

/// Refuses `dem.ranks` > 1 in a build without MPI (feature `mpi`).
pub fn check_ranks(scene: &Scene) -> Result<(), String> {
    match scene.dem.as_ref().map_or(1, |d| d.ranks) {
        ranks if ranks > 1 && !cfg!(feature = "mpi") => Err(format!(
            "dem.ranks = {ranks} needs a cosim built with MPI: cargo build --release --features mpi \
             (with libopenmpi-dev and libclang-dev installed)"
        )),
        _ => Ok(()),
    }
}

/// Refuses particle–particle and particle–body contacts so soft that a
/// free collision at the scene's impact speed overlaps past
/// `dem.overlap_limit_fraction` (the `impact_overlap` module derives the
/// depth of a free head-on collision).
pub fn check_impact_overlap(scene: &Scene) -> Result<(), String> {
    impact_overlap::check_impact_overlap(scene, impact_speed(scene))
}

/// Refuses a bed that overlaps past the DEM's limits under the scene's
/// gravity, falling while it settles or resting (the `settling_overlap`
/// module derives both depths).
pub fn check_settling_overlap(scene: &Scene) -> Result<(), String> {
    settling_overlap::check_settling_overlap(scene)
}

/// Refuses a `bed.settle_ke_per_particle` below the kinetic energy the bed
/// keeps while settling under the scene's gravity (the `settling_energy`
/// module derives the estimate).
pub fn check_settling_energy(scene: &Scene) -> Result<(), String> {
    settling_energy::check_settling_energy(scene)
}

/// The time-step report of a scene, and the refusal of a step past the limit.
pub fn time_step_report(scene: &Scene) -> Result<(TimeStepReport, Result<(), String>), String> {
    let dem = scene.dem.as_ref().ok_or("no [dem]")?;
    let p = scene.particles.as_ref().ok_or("no [particles]")?;
    let mat = material(scene, &p.material)?;
    let r_min = cosim_scene::validate::min_radius(&p.size).ok_or("bad particle size")?
        * clump_bed::smallest_sphere_scale(scene);
    let bodies: Vec<Material> = scene
        .bodies
        .iter()
        .filter(|b| b.shape.is_some())
        .filter_map(|b| material(scene, b.material.as_deref()?).ok())
        .collect();
    let report = TimeStepReport::new(&mat, r_min, &bodies, impact_speed(scene), dem.dt);
    let f = dem.stability_factor;
    let base = TimeStepLimits::default();
    let limits = TimeStepLimits {
        rayleigh_fraction: base.rayleigh_fraction * f,
        min_steps_per_contact: base.min_steps_per_contact / f,
        max_travel_fraction: base.max_travel_fraction * f,
    };
    let check = report
        .check_time_step(&limits)
        .map_err(|e| format!("dem.dt: {e}"));
    Ok((report, check))
}

/// Generates (or loads from the cache) the settled bed of a scene and
/// describes it. The orchestrator calls this before starting the servers, so
/// a long first settling does not count against the start-up deadline.
pub fn prepare_bed(scene: &Scene, progress: &mut dyn BedProgress) -> Result<(Bed, String), String> {
    let spec = bed_spec(scene)?;
    let cache = PathBuf::from(&scene.bed.as_ref().ok_or("no [bed]")?.cache_dir);
    let bed = generate_or_load_with(&spec, &cache, progress).map_err(|e| format!("bed: {e}"))?;
    let s = bed.stats;
    let mut text = format!(
        "bed: {} particles, height {:.4} m (free surface {:.4} m), packing fraction {:.4} (interior {:.4}), residual KE {:.3e} J/particle, {} ({})",
        s.particles,
        s.bed_height,
        s.surface_height,
        s.packing_fraction,
        s.interior_packing_fraction,
        s.ke_per_particle,
        if s.from_cache { "loaded from cache" } else { "generated" },
        bed.path.display()
    );
    if let Some(c) = &bed.calibration {
        let beds: Vec<String> = c
            .beds
            .iter()
            .map(|(mu, phi)| format!("{phi:.4} at {mu:.4}"))
            .collect();
        text.push_str(&format!(
            "\nbed: target interior packing fraction {}: settle friction {:.4}, calibrated for every seed on seed {} (calibration column {:.4} after {} columns, aimed at the target less a column-to-bed offset of {:+.4}; seed {}'s beds settled: {})",
            c.target,
            c.settle_friction,
            c.seed,
            c.column_packing_fraction,
            c.trials.len(),
            c.column_offset,
            c.seed,
            beds.join(", ")
        ));
    }
    if let SizeDistribution::Sieve(curve) = &spec.sizes {
        text.push_str(&format!(
            "\nbed: grading against the sieve curve: largest deviation {:.2} percentage points of mass passing over {} sieves \
             (bed_grading.csv); {:.2} % of the mass, finer than the cutoff {} m, is not modelled",
            curve.max_deviation(&diameters(&bed)),
            curve.sizes.len(),
            curve.unmodelled_percent(),
            curve.cutoff
        ));
    }
    Ok((bed, text))
}

/// Human-readable lines of the time-step report.
pub fn describe_report(r: &TimeStepReport) -> String {
    format!(
        "DEM time step {:.3e} s: Rayleigh step {:.3e} s (dt = {:.3} T_R), Hertz contact time {:.3e} s at {:.2} m/s \
         ({:.1} steps per contact), travel per step {:.3} of the smallest radius {:.4} m",
        r.dt,
        r.rayleigh_dt,
        r.dt / r.rayleigh_dt,
        r.hertz_contact_time,
        r.v_impact,
        r.steps_per_contact,
        r.travel_per_step,
        r.r_min
    )
}

fn surface(shape: &cosim_scene::Shape, base: &Path) -> Result<Box<dyn Surface>, String> {
    Ok(match shape {
        cosim_scene::Shape::Sphere { radius } => Box::new(SphereShape::new(*radius)),
        cosim_scene::Shape::HemisphericalShell { radius } => {
            Box::new(HemisphericalShell::new(*radius))
        }
        cosim_scene::Shape::Cylinder {
            radius,
            half_height,
        } => Box::new(Cylinder::new(*radius, *half_height)),
        cosim_scene::Shape::Mesh {
            path,
            scale,
            crease_angle,
        } => {
            Box::new(load_mesh(&base.join(path), *scale, *crease_angle).map_err(|e| e.to_string())?)
        }
    })
}

/// Loads every contact mesh of a scene with the loader the DEM side builds
/// its bodies with, so `cosim validate` refuses a mesh the run would fail
/// on, and checks the body's mass against the mesh's size (a unit mistake,
/// see the `mesh_mass` module); the error names the key path and the file. `base` is the folder
/// relative paths are resolved against.
pub fn check_meshes(scene: &Scene, base: &Path) -> Result<(), String> {
    for (i, b) in scene.bodies.iter().enumerate() {
        if let Some(cosim_scene::Shape::Mesh {
            path,
            scale,
            crease_angle,
        }) = &b.shape
        {
            let mesh = load_mesh(&base.join(path), *scale, *crease_angle)
                .map_err(|e| format!("bodies[{i}].shape.path: mesh {path:?}: {e}"))?;
            mesh_mass::check_mesh_mass(scene, i, b, &mesh)?;
        }
    }
    Ok(())
}

/// A body's contact mesh as the scene asks for it: the STL file scaled, with
/// the scene's crease angle or the DEM default.
fn load_mesh(path: &Path, scale: f64, crease_angle: Option<f64>) -> Result<TriMesh, MeshError> {
    let mesh = TriMesh::from_stl(path, scale)?;
    match crease_angle {
        Some(angle) => mesh.with_crease_angle(angle),
        None => Ok(mesh),
    }
}

fn quat(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

fn state_of(position: [f64; 3], orientation: [f64; 4], v: [f64; 3], w: [f64; 3]) -> BodyState {
    BodyState {
        pose: Pose {
            position: Vector3::from(position),
            orientation: quat(orientation),
        },
        linear_velocity: Vector3::from(v),
        angular_velocity: Vector3::from(w),
    }
}

/// The engine a DEM server steps: one world, or this rank's part of one
/// stepped by several MPI ranks.
enum Engine {
    One(Box<World>),
    #[cfg(feature = "mpi")]
    Ranks(Box<ranks::Ranks>),
}

impl Engine {
    /// The world (with ranks: bodies, time and diagnostics of the whole
    /// world, this rank's particles).
    fn world(&self) -> &World {
        match self {
            Engine::One(w) => w,
            #[cfg(feature = "mpi")]
            Engine::Ranks(r) => r.world().world(),
        }
    }

    /// The world of a single process, `None` with ranks.
    fn one_mut(&mut self) -> Option<&mut World> {
        match self {
            Engine::One(w) => Some(w),
            #[cfg(feature = "mpi")]
            Engine::Ranks(_) => None,
        }
    }
}

/// The DEM role over the engine.
pub struct DemSolver {
    engine: Engine,
    /// `dem.threads` workers; results do not depend on their number.
    pool: rayon::ThreadPool,
    /// Engine body of each scene body (None: no shape).
    bodies: Vec<Option<BodyId>>,
    coupled: Vec<bool>,
    steps_per_interval: usize,
    scheme: Scheme,
    multibody_present: bool,
    /// Whether each wrench carries the interface Jacobian
    /// (`coupling.interface_jacobian`).
    interface_jacobian: bool,
    snapshot_every: Option<u64>,
    snapshots: Vec<(f64, String)>,
    out: PathBuf,
    particles: usize,
    /// The bed this model was built on, announced in `Ready`.
    bed: BedReport,
}

/// Half-width [m] of the impact zone under a body: the column
/// |x − x₀|, |y − y₀| ≤ R/2 under its axis, where its contact pressure is
/// highest (R: the body's radius; none for meshes).
fn impact_zone_half_width(shape: &cosim_scene::schema::Shape) -> Option<f64> {
    use cosim_scene::schema::Shape;
    match shape {
        Shape::Sphere { radius }
        | Shape::HemisphericalShell { radius }
        | Shape::Cylinder { radius, .. } => Some(0.5 * radius),
        Shape::Mesh { .. } => None,
    }
}

impl DemSolver {
    pub fn new(scene: &Scene, scene_dir: &Path, out: &Path) -> Result<Self, String> {
        Self::build(scene, scene_dir, out, true)
    }

    /// [`Self::new`]; a DEM rank other than 0 builds the same without
    /// `speaking` (no messages, no files).
    fn build(scene: &Scene, scene_dir: &Path, out: &Path, speak: bool) -> Result<Self, String> {
        let dem = scene.dem.as_ref().ok_or("no [dem]")?;
        let (report, check) = time_step_report(scene)?;
        if speak {
            println!("{}", describe_report(&report));
        }
        check?;
        let (bed, text) = prepare_bed(scene, &mut Silent)?;
        if speak {
            println!("{text}");
        }
        let spec = bed.spec.clone();
        let s = bed.stats;
        if speak {
            let _ = bed.write_stats_csv(&out.join("bed_stats.csv"));
        }
        if let (true, SizeDistribution::Sieve(curve)) = (speak, &spec.sizes) {
            std::fs::write(
                out.join("bed_grading.csv"),
                curve.grading_csv(&diameters(&bed)),
            )
            .map_err(|e| format!("{}: {e}", out.join("bed_grading.csv").display()))?;
        }
        let bed_zone_packing = scene
            .bodies
            .iter()
            .find_map(|b| {
                let w = impact_zone_half_width(b.shape.as_ref()?)?;
                Some(bed.packing_fraction_under([b.position[0], b.position[1]], w))
            })
            .unwrap_or(f64::NAN);
        let (normal, rolling) = models(scene);
        let max_r = spec.sizes.max_radius();
        let config = WorldConfig {
            dt: dem.dt,
            gravity: scene.gravity,
            normal,
            rolling,
            skin: dem.skin_fraction * max_r,
            linear: cosim_dem::material::LinearParams {
                kn: dem.linear.as_ref().map(|l| l.kn).unwrap_or(0.0),
                kt_over_kn: dem.linear.as_ref().map(|l| l.kt / l.kn).unwrap_or(0.0),
                ..Default::default()
            },
            track_energy: true,
            guard: cosim_dem::stability::GuardConfig {
                max_overlap_ratio: dem.overlap_limit_fraction,
                ..Default::default()
            },
        };
        let mut world = World::new(config, spec.material, spec.pair);
        let footprint = scene.bed.as_ref().and_then(|b| b.run_footprint);
        let mut walls = spec.clone();
        if let Some([lo, hi]) = footprint {
            walls.container_min[..2].copy_from_slice(&lo);
            walls.container_max[..2].copy_from_slice(&hi);
        }
        world.add_body(walls.container_body(spec.wall_pair));
        cosim_dem::bed::add_templates(&spec, &mut world);
        bed.snapshot.restore_into(&mut world);
        if let Some([lo, hi]) = footprint {
            let inside =
                |p: &Vector3<f64>, r: f64| (0..2).all(|k| p[k] - r >= lo[k] && p[k] + r <= hi[k]);
            let bed_particles = world.clumps().map_or(world.particles.len(), |c| c.len());
            if world.clumps().is_some() {
                world.retain_clumps(inside);
            } else {
                world.retain_particles(inside);
            }
            if world.particles.is_empty() {
                return Err(format!(
                    "bed.run_footprint = [[{}, {}], [{}, {}]] keeps 0 of the bed's {bed_particles} particles \
                     (a particle is kept when it lies wholly inside): widen it, or remove it to run on the whole bed",
                    lo[0], lo[1], hi[0], hi[1]
                ));
            }
            if speak {
                println!(
                "bed: the run keeps the {} particles wholly inside x [{}, {}] m, y [{}, {}] m (side walls moved there)",
                world.clumps().map_or(world.particles.len(), |c| c.len()),
                lo[0],
                hi[0],
                lo[1],
                hi[1]
            );
            }
        }
        world.set_time(0.0);
        let run_particles = world.clumps().map_or(world.particles.len(), |c| c.len());
        let pmat = &scene.particles.as_ref().expect("validated").material;
        let mut bodies = Vec::new();
        let mut coupled = Vec::new();
        for b in &scene.bodies {
            coupled.push(b.motion == Motion::Dynamic);
            let Some(shape) = &b.shape else {
                bodies.push(None);
                continue;
            };
            let bmat_name = b.material.as_deref().ok_or("body without material")?;
            let state = state_of(b.position, b.orientation, b.velocity, b.angular_velocity);
            let motion = match &b.motion {
                Motion::Dynamic => BodyMotion::Coupled,
                Motion::Prescribed { .. } => {
                    let m = PrescribedMotion::from_body(b, scene_dir)?;
                    BodyMotion::Prescribed(Box::new(move |t| {
                        let s = m.at(t);
                        state_of(s.position, s.orientation, s.velocity, s.angular_velocity)
                    }))
                }
            };
            let body = Body::new(
                surface(shape, scene_dir)?,
                material(scene, bmat_name)?,
                pair(scene, pmat, bmat_name)?,
                state,
                motion,
            );
            bodies.push(Some(world.add_body(body)));
        }
        world.reset_energy_ledger();
        let steps_per_interval = scene
            .dem_steps_per_interval()
            .ok_or("interval is not a multiple of dt")? as usize;
        let snapshot_every = dem
            .snapshot_interval
            .map(|s| ((s / scene.coupling.interval).round() as u64).max(1));
        if snapshot_every.is_some() && speak {
            for d in ["particles", "bodies"] {
                std::fs::create_dir_all(out.join(d)).map_err(|e| e.to_string())?;
            }
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(dem.threads)
            .build()
            .map_err(|e| format!("dem.threads = {}: {e}", dem.threads))?;
        Ok(Self {
            engine: Engine::One(Box::new(world)),
            pool,
            bodies,
            coupled,
            steps_per_interval,
            scheme: scene.coupling.scheme,
            multibody_present: scene.needs_multibody(),
            interface_jacobian: scene.coupling.interface_jacobian,
            snapshot_every,
            snapshots: Vec::new(),
            out: out.to_owned(),
            particles: run_particles,
            bed: BedReport {
                particles: run_particles as u64,
                height: s.bed_height,
                surface_height: s.surface_height,
                packing_fraction: s.packing_fraction,
                interior_packing_fraction: s.interior_packing_fraction,
                impact_zone_packing_fraction: bed_zone_packing,
                residual_ke_per_particle_j: s.ke_per_particle,
                settle_friction: spec.settle_friction.unwrap_or(spec.pair.friction),
            },
        })
    }

    /// Writes `particles/particles_<index>.vtp` and `bodies/bodies_<index>.vtp`
    /// and rewrites their indexes `particles.pvd` and `bodies.pvd`.
    fn snapshot(&mut self, index: u64) -> Result<(), SolverError> {
        let output = |what: &str| {
            let what = what.to_string();
            move |source| SolverError::Output { what, source }
        };
        let name = format!("particles/particles_{index:06}.vtp");
        match &self.engine {
            Engine::One(world) => write_vtp(world, &self.out.join(&name)),
            #[cfg(feature = "mpi")]
            Engine::Ranks(r) => {
                cosim_dem::output::vtp::write_particles_vtp(&r.gather(), &self.out.join(&name))
            }
        }
        .map_err(output("snapshot"))?;
        let bodies = format!("bodies/bodies_{index:06}.vtp");
        write_bodies_vtp(self.engine.world(), &self.out.join(&bodies))
            .map_err(output("body snapshot"))?;
        self.snapshots.push((self.engine.world().time(), name));
        write_pvd(&self.out.join("particles.pvd"), &self.snapshots)
            .map_err(output("snapshot index"))?;
        let body_entries: Vec<(f64, String)> = self
            .snapshots
            .iter()
            .map(|(t, n)| (*t, n.replace("particles", "bodies")))
            .collect();
        write_pvd(&self.out.join("bodies.pvd"), &body_entries)
            .map_err(output("body snapshot index"))
    }
}

impl Solver for DemSolver {
    type Input = BodyPose;
    type Output = BodyWrench;

    fn n_bodies(&self) -> usize {
        self.bodies.len()
    }

    fn name(&self) -> String {
        format!(
            "cosim-dem {} ({} particles)",
            env!("CARGO_PKG_VERSION"),
            self.particles
        )
    }

    fn bed_report(&self) -> Option<BedReport> {
        Some(self.bed)
    }

    fn input_step(&self, step: u64) -> Option<u64> {
        scheme::input_step(self.scheme, Role::Dem, self.multibody_present, step)
    }

    fn advance(
        &mut self,
        step: u64,
        _t: f64,
        dt: f64,
        input: &[BodyPose],
        output: &mut Vec<BodyWrench>,
    ) -> Result<Diagnostics, SolverError> {
        if step == 0 {
            if let Some(_every) = self.snapshot_every {
                self.snapshot(0)?;
            }
        }
        let mut targets = Vec::new();
        for (i, id) in self.bodies.iter().enumerate() {
            let (Some(id), true) = (id, self.coupled[i]) else {
                continue;
            };
            let received = input
                .get(i)
                .map(|p| state_of(p.position, p.orientation, p.velocity, p.angular_velocity));
            let target = match (scheme::dem_target(self.scheme), received) {
                (DemTarget::Received, Some(s)) => s,
                (DemTarget::Received, None) => {
                    return Err(SolverError::Step(
                        format!("no pose for body {i} at step {step}").into(),
                    ))
                }
                (DemTarget::Extrapolated, known) => {
                    let s = known.unwrap_or(self.engine.world().body(*id).state);
                    let (position, orientation) = scheme::extrapolate(
                        s.pose.position,
                        s.pose.orientation,
                        s.linear_velocity,
                        s.angular_velocity,
                        dt,
                    );
                    BodyState {
                        pose: Pose {
                            position,
                            orientation,
                        },
                        ..s
                    }
                }
            };
            targets.push((id.0, target));
        }
        let (n, pool) = (self.steps_per_interval, &self.pool);
        let stepped = match &mut self.engine {
            Engine::One(world) => {
                for (b, s) in &targets {
                    world.set_body_target(
                        BodyId(*b),
                        s.pose,
                        s.linear_velocity,
                        s.angular_velocity,
                    );
                }
                pool.install(|| world.advance(n))
                    .map(|()| world.step_energy())
            }
            #[cfg(feature = "mpi")]
            Engine::Ranks(r) => {
                r.broadcast(Some(&ranks::Order::Advance {
                    targets: targets.clone(),
                    steps: n,
                }));
                r.advance(&targets, n)
            }
        };
        let world = self.engine.world();
        let e = stepped.map_err(|e| {
            SolverError::Step(format!("DEM run stopped at t = {:.6} s: {e}", world.time()).into())
        })?;
        for (i, id) in self.bodies.iter().enumerate() {
            let w = id.map(|id| world.body_wrench(id)).unwrap_or_default();
            let jacobian = match id {
                Some(id) if self.interface_jacobian => world.body_jacobian(*id),
                _ => BodyJacobian::default(),
            };
            output.push(BodyWrench {
                body_id: i as u32,
                reserved: 0,
                force: w.force,
                torque: w.torque,
                peak_force: w.peak_force,
                stiffness: jacobian.stiffness,
                damping: jacobian.damping,
            });
        }
        if let Some(every) = self.snapshot_every {
            if (step + 1).is_multiple_of(every) {
                self.snapshot(step + 1)?;
            }
        }
        let d = self.engine.world().diagnostics();
        Ok(Diagnostics {
            kinetic_energy: e.kinetic_translational + e.kinetic_rotational,
            dissipated_energy: e.dissipated_damping
                + e.dissipated_friction
                + e.dissipated_rolling
                + e.dissipated_adhesion,
            contacts: d.active_contacts as u64,
            max_overlap_ratio: d.max_overlap_ratio,
            constraint_violation: 0.0,
            step_wall_s: 0.0,
            values: vec![
                ("particles".into(), self.particles as f64),
                ("stored_elastic_energy".into(), e.stored_elastic),
                ("work_bodies".into(), e.work_bodies),
                ("rebuilds".into(), d.rebuilds as f64),
            ],
        })
    }

    fn finish(&mut self) -> Result<(), SolverError> {
        Ok(())
    }

    fn supports_checkpoints(&self) -> bool {
        // Ranks and worlds of clumps have no saved state yet.
        matches!(self.engine, Engine::One(_)) && self.engine.world().clumps().is_none()
    }

    fn save_state(&self) -> Result<Vec<u8>, SolverError> {
        Ok(encode_payload(&DemServerState {
            world: self.engine.world().save_state(),
            snapshots: self.snapshots.clone(),
            particles: self.particles as u64,
        }))
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), SolverError> {
        let state_error = |e: String| SolverError::State(format!("DEM state: {e}").into());
        let s: DemServerState = decode_payload(state).map_err(state_error)?;
        let world = self.engine.one_mut().ok_or_else(|| {
            state_error("checkpoints of several DEM ranks are not supported".into())
        })?;
        world.restore_state(&s.world).map_err(state_error)?;
        self.snapshots = s.snapshots;
        self.particles = s.particles as usize;
        Ok(())
    }
}

/// A DEM server's checkpoint: the world's exact state, the snapshot index
/// written so far, and the particle count reported every step. (The bed
/// report of the run is kept by the orchestrator's checkpoint.)
#[derive(Serialize, Deserialize)]
struct DemServerState {
    world: WorldState,
    snapshots: Vec<(f64, String)>,
    particles: u64,
}

/// Entry point of `cosim dem-server`.
pub fn main(args: ServerArgs) -> Result<(), String> {
    let (scene, digest, names) = load_scene(&args)?;
    let scene_dir = args
        .scene
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let setup = ServerSetup::for_scene(Role::Dem, names, &scene, digest);
    let ranks = scene.dem.as_ref().map_or(1, |d| d.ranks);
    if ranks > 1 {
        return main_ranks(setup, &scene, &scene_dir, &args.out, ranks);
    }
    serve(setup, || {
        DemSolver::new(&scene, &scene_dir, &args.out).map_err(|e| SolverError::Build(e.into()))
    })
    .map_err(|e| e.to_string())
}

/// [`main`] for `dem.ranks` > 1, in each process the launcher started:
/// rank 0 serves the protocol, the others follow its orders.
#[cfg(feature = "mpi")]
fn main_ranks(
    setup: ServerSetup,
    scene: &Scene,
    scene_dir: &Path,
    out: &Path,
    ranks: usize,
) -> Result<(), String> {
    let universe = mpi::initialize().ok_or("MPI was initialised twice")?;
    let comm = universe.world();
    let (rank, size) = (
        mpi::traits::Communicator::rank(&comm),
        mpi::traits::Communicator::size(&comm),
    );
    ranks::watch_launcher(rank);
    if size as usize != ranks {
        return Err(format!(
            "dem.ranks = {ranks}, but the launcher started {size} process(es) (rank {rank}): \
             check dem.launcher"
        ));
    }
    // MPI is called from this thread only; the passes run on rayon's
    // global pool.
    let threads = scene.dem.as_ref().map_or(1, |d| d.threads);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|e| format!("dem.threads = {threads}: {e}"))?;
    let build = |speak: bool| -> Result<DemSolver, String> {
        let solver = DemSolver::build(scene, scene_dir, out, speak)?;
        let Engine::One(world) = solver.engine else {
            unreachable!("built on one process")
        };
        Ok(DemSolver {
            engine: Engine::Ranks(Box::new(ranks::Ranks::new(*world, &comm))),
            ..solver
        })
    };
    if rank == 0 {
        let setup = ServerSetup {
            launched: true,
            ..setup
        };
        serve(setup, || {
            build(true).map_err(|e| SolverError::Build(e.into()))
        })
        .map_err(|e| e.to_string())
    } else {
        let mut solver = build(false).map_err(|e| format!("DEM rank {rank}: {e}"))?;
        let Engine::Ranks(r) = &mut solver.engine else {
            unreachable!("built for ranks")
        };
        r.follow();
        Ok(())
    }
}

/// [`main`] for `dem.ranks` > 1 in a build without MPI: refused.
#[cfg(not(feature = "mpi"))]
fn main_ranks(
    _setup: ServerSetup,
    _scene: &Scene,
    _scene_dir: &Path,
    _out: &Path,
    ranks: usize,
) -> Result<(), String> {
    Err(format!(
        "dem.ranks = {ranks} needs a cosim built with MPI (cargo build --release --features mpi)"
    ))
}
