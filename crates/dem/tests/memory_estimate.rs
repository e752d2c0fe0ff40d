//! The memory estimate `cosim validate` and `cosim run` check against the
//! machine's available memory stays above what a settled bed's world holds,
//! and within a small factor of it.
mod common;
use common::*;
use cosim_dem::bed::{generate_or_load, BedSpec};
use cosim_dem::memory::{estimated_bytes, ESTIMATED_BYTES_PER_PARTICLE};

/// 400 spheres of 6 mm settled in a 12 cm box (cached after the first run).
fn bed_of_400() -> BedSpec {
    BedSpec {
        container_max: [0.12, 0.12, 0.24],
        fill_max: [0.12, 0.12, 0.2],
        count: 400,
        ..soil_bed()
    }
}

#[test]
fn the_estimate_covers_a_settled_beds_world_within_a_factor_of_four() {
    let cache = std::env::temp_dir().join(format!("cosim-memory-estimate-{}", std::process::id()));
    let bed = generate_or_load(&bed_of_400(), &cache).unwrap();
    let mut world = bed.world();
    // Large worlds step on one thread in wavefront groups, whose saved
    // copies count too.
    world.set_wavefront_steps(Some(8));
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    one_thread.install(|| world.advance(20)).unwrap();
    let n = world.particles.len();
    let held = world.memory_bytes() as u64;
    let _ = std::fs::remove_dir_all(&cache);
    println!(
        "{n} particles: {} B per particle held, {ESTIMATED_BYTES_PER_PARTICLE} estimated",
        held / n as u64
    );
    assert!(held <= estimated_bytes(n), "{held} B held > estimate");
    assert!(
        4 * held >= estimated_bytes(n),
        "estimate {} B is more than 4 × the {held} B held",
        estimated_bytes(n)
    );
}
