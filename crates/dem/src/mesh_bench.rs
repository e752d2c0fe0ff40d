//! Mesh benchmark (`cargo run --release -p cosim-dem --example bench_mesh`):
//! the bench bed ([`crate::bench::bench_spec`]) with a body of radius
//! [`BODY_RADIUS`] half sunk into its surface and pressed down at
//! [`BODY_SPEED`], once analytic and once as a [`TriMesh`] of the same size
//! read from a binary STL file of a chosen triangle count. The body is a
//! sphere ([`SphereShape`] against [`cube_sphere`]: even triangles) or a
//! wheel ([`Cylinder`] with its axis horizontal against [`cylinder_in`]:
//! the slivers and fans of a CAD export). The two worlds are stepped in
//! alternating chunks, so both see the same machine load, and the figure
//! that matters is the ratio of their step times.

use crate::bed::{generate_or_load, BedError};
use crate::bench::bench_spec;
use crate::geometry::tessellate::{cube_sphere, cylinder_in};
use crate::geometry::{write_stl, Cylinder, MeshError, SphereShape, StlError, Surface, TriMesh};
use crate::world::World;
use crate::{Body, BodyId, BodyMotion, BodyState, Pose};
use nalgebra::{UnitQuaternion, Vector3};
use std::path::Path;
use std::time::Instant;

/// Radius of the body \[m\] (ten particle radii: a small wheel).
pub const BODY_RADIUS: f64 = 0.2;
/// Half the width of the wheel \[m\].
pub const WHEEL_HALF_WIDTH: f64 = 0.1;

/// The body's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchBody {
    /// A sphere; the mesh has even triangles.
    Sphere,
    /// A wheel: a cylinder with its axis horizontal; the mesh is
    /// triangulated as CAD programs export a cylinder.
    Wheel,
}

impl BenchBody {
    /// The analytic surface in the body frame.
    fn analytic(self) -> Box<dyn Surface> {
        match self {
            BenchBody::Sphere => Box::new(SphereShape::new(BODY_RADIUS)),
            BenchBody::Wheel => Box::new(Cylinder::new(BODY_RADIUS, WHEEL_HALF_WIDTH)),
        }
    }

    /// About `triangles` triangles of the mesh in the body frame.
    fn triangles(self, triangles: usize) -> Vec<[Vector3<f64>; 3]> {
        let mut soup = Vec::new();
        match self {
            BenchBody::Sphere => {
                let n = ((triangles as f64 / 12.0).sqrt().round() as usize).max(1);
                cube_sphere(BODY_RADIUS, n, &mut soup);
            }
            BenchBody::Wheel => {
                cylinder_in(
                    BODY_RADIUS,
                    WHEEL_HALF_WIDTH,
                    (triangles / 4).max(3),
                    &mut soup,
                );
            }
        }
        soup
    }

    /// Body-to-world rotation: a wheel's axis lies along the world y axis.
    fn orientation(self) -> UnitQuaternion<f64> {
        match self {
            BenchBody::Sphere => UnitQuaternion::identity(),
            BenchBody::Wheel => {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
            }
        }
    }
}

/// Downward speed of the body \[m/s\].
pub const BODY_SPEED: f64 = 0.05;
/// Steps taken before timing starts (contacts form against the body).
const WARM_UP_STEPS: usize = 20;
/// Steps per timed chunk; the two worlds alternate chunk by chunk.
const CHUNK_STEPS: usize = 10;

/// Why the mesh benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum MeshBenchError {
    /// The bench bed could not be made or stepped.
    #[error(transparent)]
    Bed(#[from] BedError),
    /// The STL file could not be written.
    #[error(transparent)]
    Stl(#[from] StlError),
    /// The STL file could not be loaded as a mesh.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The bed's box is too narrow for the body.
    #[error("bench bed of {particles} particles is {side} m wide, too narrow for a body of radius {BODY_RADIUS} m (use at least 10000 particles)")]
    TooNarrow {
        /// Particles asked for.
        particles: usize,
        /// Width of the bed's box \[m\].
        side: f64,
    },
}

/// Result of [`run`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshBenchResult {
    /// The body's shape.
    pub body: BenchBody,
    /// Particles left after carving the body's place out of the bed.
    pub particles: usize,
    /// Triangles of the mesh after welding.
    pub triangles: usize,
    /// Rayon threads.
    pub threads: usize,
    /// Steps timed in each world.
    pub steps: usize,
    /// Reading the STL file and building the mesh \[s\].
    pub load_seconds: f64,
    /// Memory held by the mesh \[B\].
    pub mesh_bytes: usize,
    /// Wall time per step with the analytic body \[µs\].
    pub analytic_us_per_step: f64,
    /// Wall time per step with the mesh \[µs\].
    pub mesh_us_per_step: f64,
    /// `mesh_us_per_step / analytic_us_per_step`.
    pub ratio: f64,
    /// Vertical force of the particles on the analytic body at the end \[N\].
    pub analytic_force_z: f64,
    /// Vertical force of the particles on the mesh at the end \[N\].
    pub mesh_force_z: f64,
}

/// Times the bench bed of `particles` with the analytic `body` and with its
/// mesh of about `triangles` triangles (a sphere: 12 n², n rounded; a
/// wheel: a multiple of 4), `steps` steps each on `threads` rayon threads.
/// The STL file is written to `stl_dir` and removed afterwards; the bed
/// comes from `cache_dir`.
#[allow(clippy::too_many_arguments)]
pub fn run(
    body: BenchBody,
    particles: usize,
    triangles: usize,
    threads: usize,
    steps: usize,
    crease_angle: f64,
    cache_dir: &Path,
    stl_dir: &Path,
) -> Result<MeshBenchResult, MeshBenchError> {
    let spec = bench_spec(particles);
    let side = spec.container_max[0];
    if side < 4.0 * BODY_RADIUS {
        return Err(MeshBenchError::TooNarrow { particles, side });
    }
    let bed = generate_or_load(&spec, cache_dir)?;

    let soup = body.triangles(triangles);
    std::fs::create_dir_all(stl_dir).map_err(|source| StlError::Write {
        path: stl_dir.to_path_buf(),
        source,
    })?;
    let stl = stl_dir.join(format!("{body:?}_{}.stl", soup.len()));
    write_stl(&stl, &soup)?;
    drop(soup);
    let t0 = Instant::now();
    let mesh = TriMesh::from_stl(&stl, 1.0).and_then(|m| m.with_crease_angle(crease_angle));
    let load_seconds = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&stl);
    let mesh = mesh?;
    let (mesh_triangles, mesh_bytes) = (mesh.faces().len(), mesh.memory_bytes());

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| BedError::Format(e.to_string()))?;
    let mut worlds = Vec::new();
    for surface in [body.analytic(), Box::new(mesh) as Box<dyn Surface>] {
        let mut w = bed.world();
        let (b, kept) = press_body(&mut w, body, surface, side);
        pool.install(|| w.advance(WARM_UP_STEPS))
            .map_err(BedError::from)?;
        worlds.push((w, b, kept, 0.0f64));
    }
    let chunks = steps.div_ceil(CHUNK_STEPS).max(1);
    for _ in 0..chunks {
        for (w, _, _, secs) in &mut worlds {
            let t = Instant::now();
            pool.install(|| w.advance(CHUNK_STEPS))
                .map_err(BedError::from)?;
            *secs += t.elapsed().as_secs_f64();
        }
    }
    let timed = chunks * CHUNK_STEPS;
    let per_step = |secs: f64| secs * 1e6 / timed as f64;
    let force_z = |w: &World, b: BodyId| w.body_instant_wrench(b).0.z;
    let (analytic, mesh) = (&worlds[0], &worlds[1]);
    Ok(MeshBenchResult {
        body,
        particles: analytic.2,
        triangles: mesh_triangles,
        threads: threads.max(1),
        steps: timed,
        load_seconds,
        mesh_bytes,
        analytic_us_per_step: per_step(analytic.3),
        mesh_us_per_step: per_step(mesh.3),
        ratio: mesh.3 / analytic.3,
        analytic_force_z: force_z(&analytic.0, analytic.1),
        mesh_force_z: force_z(&mesh.0, mesh.1),
    })
}

/// Puts `body` with `surface` at the middle of the bed, its centre at the
/// height of the highest particle, removes the particles its analytic
/// shape overlaps (the same for the mesh) and sets it moving down at
/// [`BODY_SPEED`]; returns its id and the particles left.
fn press_body(
    w: &mut World,
    body: BenchBody,
    surface: Box<dyn Surface>,
    side: f64,
) -> (BodyId, usize) {
    let top = w.particles.pos.iter().map(|p| p.z).fold(f64::MIN, f64::max);
    let pose = Pose {
        position: Vector3::new(0.5 * side, 0.5 * side, top),
        orientation: body.orientation(),
    };
    let analytic = body.analytic();
    w.retain_particles(|x, r| {
        let local = pose
            .orientation
            .inverse_transform_vector(&(x - pose.position));
        let mut touches = false;
        analytic.sphere_contacts(&local, r, 0.0, &mut |_| touches = true);
        !touches
    });
    let mut state = BodyState::at_rest(pose);
    state.linear_velocity = Vector3::new(0.0, 0.0, -BODY_SPEED);
    let (material, pair) = (*w.particle_material(), *w.particle_pair());
    let b = w.add_body(Body::new(
        surface,
        material,
        pair,
        state,
        BodyMotion::ConstantVelocity,
    ));
    (b, w.particles.len())
}
