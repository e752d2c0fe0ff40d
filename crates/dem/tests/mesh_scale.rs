//! Meshes the size of CAD parts: a fine tessellated sphere pressed onto a
//! layer of particles at rest pushes as the analytic sphere does, within
//! what the tessellation changes; and a 10⁶-triangle STL file loads in
//! bounded time and memory (ignored by default: run it with `--ignored`).

use cosim_dem::geometry::tessellate::cube_sphere;
use cosim_dem::geometry::{write_stl, SphereShape, Surface, TriMesh};
use cosim_dem::{
    Body, BodyMotion, BodyState, Material, PairProperties, ParticleInit, Pose, World, WorldConfig,
};
use nalgebra::Vector3;
use std::time::Instant;

/// Particle radius \[m\].
const R_P: f64 = 0.02;
/// Body radius \[m\].
const R_B: f64 = 0.2;
/// Overlap of the body with the particle under its lowest point \[m\].
const DELTA: f64 = 6e-3;

fn soil() -> Material {
    Material {
        density: 2203.0,
        shear_modulus: 1.538e6,
        poisson: 0.3,
    }
}

fn pair() -> PairProperties {
    PairProperties {
        restitution: 0.5,
        friction: 0.6,
        rolling_friction: 0.0,
        surface_energy: 0.0,
    }
}

/// A hexagonal layer of touching particles at rest in the plane z = 0.
fn layer() -> Vec<Vector3<f64>> {
    let d = 2.0 * R_P;
    let mut out = Vec::new();
    for j in -6i32..=6 {
        for i in -6i32..=6 {
            let x = d * (f64::from(i) + 0.5 * f64::from(j));
            let y = d * f64::from(j) * 3f64.sqrt() / 2.0;
            out.push(Vector3::new(x, y, 0.0));
        }
    }
    out
}

/// Vertical force \[N\] on a static body with `surface` whose centre is
/// R_B + R_P − DELTA above the particle at the origin, after one step.
fn force_on_layer(surface: Box<dyn Surface>) -> f64 {
    let cfg = WorldConfig {
        dt: 1e-7,
        gravity: [0.0; 3],
        ..Default::default()
    };
    let mut w = World::new(cfg, soil(), pair());
    for p in layer() {
        w.add_particle(ParticleInit::at_rest(p, R_P));
    }
    let centre = Vector3::new(0.0, 0.0, R_B + R_P - DELTA);
    let b = w.add_body(Body::new(
        surface,
        soil(),
        pair(),
        BodyState::at_rest(Pose::at(centre)),
        BodyMotion::Static,
    ));
    w.advance(1).unwrap();
    w.body_instant_wrench(b).0.z
}

/// Smallest overlap \[m\] of the analytic sphere with a particle it touches.
fn smallest_overlap() -> f64 {
    let centre = Vector3::new(0.0, 0.0, R_B + R_P - DELTA);
    layer()
        .iter()
        .map(|p| R_B + R_P - (centre - p).norm())
        .filter(|&d| d > 0.0)
        .fold(f64::INFINITY, f64::min)
}

/// How far inside the sphere the mesh's surface reaches at most \[m\]: the
/// sphere's radius less the smallest distance from its centre to a face's
/// plane (vertices lie on the sphere).
fn tessellation_depth(mesh: &TriMesh) -> f64 {
    let v = mesh.vertices();
    let nearest = mesh
        .faces()
        .iter()
        .zip(mesh.face_normals())
        .map(|(f, n)| v[f[0] as usize].dot(n))
        .fold(f64::INFINITY, f64::min);
    R_B - nearest
}

#[test]
fn fine_tessellated_sphere_pushes_like_the_analytic_one() {
    let mut soup = Vec::new();
    cube_sphere(R_B, 96, &mut soup);
    let mesh = TriMesh::from_triangles(&soup, 0.0).unwrap();
    assert_eq!(mesh.faces().len(), 110_592);
    let depth = tessellation_depth(&mesh);
    let analytic = force_on_layer(Box::new(SphereShape::new(R_B)));
    let meshed = force_on_layer(Box::new(mesh));
    // Mesh contacts count as flat (R* = r), the analytic sphere's as
    // curved (R* = r R / (r + R)); Hertz force goes as √R*.
    let expected = analytic * ((R_B + R_P) / R_B).sqrt();
    // Hertz force goes as δ^1.5, and the mesh lies up to `depth` inside
    // the sphere, so each contact's overlap is short by at most that.
    let tolerance = 1.5 * depth / smallest_overlap() + 1e-3;
    assert!(
        analytic > 0.0 && depth > 0.0 && tolerance < 0.02,
        "analytic {analytic} N, depth {depth} m, tolerance {tolerance}"
    );
    let error = (meshed - expected).abs() / expected;
    assert!(
        error <= tolerance,
        "mesh {meshed} N against {expected} N (analytic {analytic} N): {error} > {tolerance}"
    );
}

#[test]
#[ignore = "a 10^6-triangle load: seconds in release, far more in debug"]
fn million_triangle_stl_loads_in_bounded_time_and_memory() {
    let mut soup = Vec::new();
    cube_sphere(R_B, 289, &mut soup);
    assert!(soup.len() > 1_000_000);
    let dir = std::env::temp_dir().join(format!("cosim-dem-mesh-scale-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("million.stl");
    write_stl(&path, &soup).unwrap();
    let t0 = Instant::now();
    let mesh = TriMesh::from_stl(&path, 1.0);
    let seconds = t0.elapsed().as_secs_f64();
    std::fs::remove_dir_all(&dir).unwrap();
    let mesh = mesh.unwrap();
    let faces = mesh.faces().len();
    let bytes_per_face = mesh.memory_bytes() as f64 / faces as f64;
    println!("{faces} faces loaded in {seconds:.2} s, {bytes_per_face:.0} B per face");
    assert_eq!(faces, soup.len());
    assert!(seconds < 30.0, "{seconds} s");
    assert!(bytes_per_face < 400.0, "{bytes_per_face} B per face");
    // Particles resting on it (overlap 1 % of their radius) touch it once
    // each, as they do the analytic sphere; time both queries.
    const OVERLAP: f64 = 2e-4;
    let analytic = SphereShape::new(R_B);
    let centres: Vec<Vector3<f64>> = (0..10_000)
        .map(|i| {
            let (u, v) = (
                f64::from(i) * 0.618_034 % 1.0,
                f64::from(i) * 0.754_878 % 1.0,
            );
            let (z, phi) = (2.0 * u - 1.0, std::f64::consts::TAU * v);
            let s = (1.0 - z * z).sqrt();
            Vector3::new(s * phi.cos(), s * phi.sin(), z) * (R_B + R_P - OVERLAP)
        })
        .collect();
    let mut per_query = [0.0; 2];
    for (k, surface) in [&analytic as &dyn Surface, &mesh].into_iter().enumerate() {
        let t0 = Instant::now();
        for c in &centres {
            let mut found = Vec::with_capacity(4);
            surface.sphere_contacts(c, R_P, 0.0, &mut |k| found.push(k));
            assert_eq!(found.len(), 1, "at {c:?}: {found:?}");
            assert!((found[0].overlap - OVERLAP).abs() < 2e-5, "{:?}", found[0]);
        }
        per_query[k] = t0.elapsed().as_secs_f64() * 1e6 / centres.len() as f64;
    }
    println!(
        "one query: analytic {:.3} µs, mesh {:.3} µs",
        per_query[0], per_query[1]
    );
}
