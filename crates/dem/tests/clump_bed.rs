//! Beds of clumps: generated, cached and loaded like beds of spheres, and
//! denser than spheres when settled without friction, as random packings
//! of dimers are.
mod common;
use common::*;
use cosim_dem::bed::{generate_or_load, BedSpec, ClumpShapes, Snapshot};

/// A column of 300 particles of volume-equivalent radius 9–11 mm, walls
/// without friction, settled without friction.
fn column(clumps: Option<ClumpShapes>) -> BedSpec {
    BedSpec {
        settle_friction: Some(0.0),
        clumps,
        ..column_spec()
    }
}

/// Dimers of aspect ratio 1.5 (two equal spheres one radius apart).
fn dimers() -> ClumpShapes {
    ClumpShapes {
        templates: vec![vec![[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]]],
        fractions: vec![1.0],
    }
}

/// Frictionless random packings of dimers are denser than those of spheres
/// (≈0.64): the packing fraction rises with the aspect ratio to a peak of
/// ≈0.70 near 1.5 (Schreck, O'Hern and Silbert, Phys. Rev. E 81, 061305,
/// 2010; 70.7 % in the mean-field theory of Baule et al., Nat. Commun. 4,
/// 2194, 2013). A small poured column has wall and surface layers, so the
/// test asks for the direction and a band about the published value.
#[test]
fn a_frictionless_dimer_bed_packs_denser_than_spheres_and_is_cached() {
    let dir = std::env::temp_dir().join(format!("cosim-dem-test-clumpbed-{}", std::process::id()));
    let spheres = generate_or_load(&column(None), &dir).expect("sphere bed");
    let spec = column(Some(dimers()));
    let bed = generate_or_load(&spec, &dir).expect("dimer bed");
    let (a, b) = (
        spheres.stats.interior_packing_fraction,
        bed.stats.interior_packing_fraction,
    );
    eprintln!(
        "frictionless interior packing: spheres {a:.4}, dimers (aspect 1.5) {b:.4}; {} settle steps",
        bed.stats.settle_steps
    );
    assert!(b > a + 0.01, "spheres {a}, dimers {b}");
    assert!((0.64..0.74).contains(&b), "dimers {b}");
    assert_eq!(bed.snapshot.clumps.len(), 300);
    assert_eq!(bed.snapshot.particles.len(), 600);
    assert_eq!(bed.stats.particles, 300);
    // The cache gives the same bed back, bitwise, and its world holds it.
    let again = generate_or_load(&spec, &dir).expect("cached");
    assert!(again.stats.from_cache);
    assert_eq!(again.snapshot.state_bytes(), bed.snapshot.state_bytes());
    let w = again.world();
    let back = Snapshot::from_world(&w);
    assert_eq!(back.clumps, bed.snapshot.clumps);
    assert_eq!(back.particles, bed.snapshot.particles);
    assert_ne!(spec.key(), column(None).key());
    let _ = std::fs::remove_dir_all(dir);
}
