//! `cargo run --release -p cosim-dem --example bench_mesh -- [sphere|wheel] [particles] [triangles] [threads] [steps] [crease angle, rad]`
//!
//! The bench bed with a sphere or wheel body, analytic and as a mesh of
//! about `triangles` triangles, stepped side by side
//! (`cosim_dem::mesh_bench`). The bed cache is `COSIM_BED_CACHE` (default: a
//! folder in the temporary directory).
use cosim_dem::mesh_bench::BenchBody;

fn main() {
    let body = match std::env::args().nth(1).as_deref() {
        Some("wheel") => BenchBody::Wheel,
        _ => BenchBody::Sphere,
    };
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let particles = a.first().copied().unwrap_or(10_000);
    let triangles = a.get(1).copied().unwrap_or(100_000);
    let threads = a.get(2).copied().unwrap_or(1);
    let steps = a.get(3).copied().unwrap_or(200);
    let crease_angle = std::env::args()
        .nth(6)
        .and_then(|s| s.parse().ok())
        .unwrap_or(cosim_dem::geometry::DEFAULT_CREASE_ANGLE);
    let cache = std::env::var_os("COSIM_BED_CACHE")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("cosim-dem-bench-cache"));
    let stl_dir = std::env::temp_dir().join(format!("cosim-bench-mesh-{}", std::process::id()));
    match cosim_dem::mesh_bench::run(
        body,
        particles,
        triangles,
        threads,
        steps,
        crease_angle,
        &cache,
        &stl_dir,
    ) {
        Ok(r) => println!("{r:#?}"),
        Err(e) => {
            eprintln!("bench_mesh: {e}");
            std::process::exit(1);
        }
    }
    let _ = std::fs::remove_dir(&stl_dir);
}
