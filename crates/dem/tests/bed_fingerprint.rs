//! The bed fingerprint is bumped whenever a bed's bits move.
//!
//! A small bed is generated (insertion, settling under gravity, kinetic
//! damping: the whole procedure and every kernel it runs) and the SHA-256 of
//! its state bytes is compared with the value recorded for this build's
//! fingerprint. A change that moves a bit of the bed fails here until
//! `DEM_NUMERICS_VERSION` (kernels, summation order, integration) or
//! `BED_GENERATOR_VERSION` (insertion, settling) in
//! crates/dem/src/bed/fingerprint.rs is bumped in the same commit and a line
//! for the new fingerprint is appended to [`RECORDED`]: then the new key
//! keeps every bed cached by older code from being reused.
mod common;
use common::*;
use cosim_dem::bed::{settle, BedFingerprint, BedSpec, SizeDistribution};
use sha2::{Digest, Sha256};

/// (generator version, DEM numerics version, SHA-256 of the small bed's
/// state bytes), oldest first; append, never edit, a line.
const RECORDED: &[(u32, u32, &str)] = &[(
    3,
    1,
    "96d7d2e0e68403c8269ed607e1a06a349484a3d80efb2bde7ede23bd22786126",
)];

/// 300 spheres of radii 7.5–9.5 mm in a 0.12 m box: settles in a second.
fn small_bed() -> BedSpec {
    BedSpec {
        container_max: [0.12, 0.12, 0.3],
        fill_max: [0.12, 0.12, 0.25],
        count: 300,
        sizes: SizeDistribution::Uniform {
            min: 0.0075,
            max: 0.0095,
        },
        seed: 11,
        ..soil_bed()
    }
}

fn hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[test]
fn bed_bytes_match_the_fingerprint() {
    let (snapshot, steps, _) = settle(&small_bed()).unwrap();
    let hash = hex(&snapshot.state_bytes());
    let current = BedFingerprint::CURRENT;
    let &(generator, numerics, recorded) = RECORDED.last().expect("a recorded bed");
    assert_eq!(
        (generator, numerics),
        (current.generator, current.numerics),
        "this build's fingerprint ({current}) has no line in RECORDED: append \
         ({}, {}, \"{hash}\")",
        current.generator,
        current.numerics
    );
    assert_eq!(
        hash, recorded,
        "the small bed's bits changed ({steps} settling steps), but the fingerprint \
         ({current}) did not: bump DEM_NUMERICS_VERSION (a kernel, summation order or \
         integrator change) or BED_GENERATOR_VERSION (an insertion or settling change) \
         in crates/dem/src/bed/fingerprint.rs in the same commit, and append its line \
         to RECORDED with this hash: {hash}"
    );
}

#[test]
fn recorded_fingerprints_only_ever_grow() {
    // A bump that leaves the small bed alone (a change this bed does not
    // exercise) may repeat a hash; a fingerprint may not come back.
    for pair in RECORDED.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        assert!(
            b.0 >= a.0 && b.1 >= a.1 && (b.0, b.1) != (a.0, a.1),
            "RECORDED goes back from {a:?} to {b:?}: versions are only bumped"
        );
    }
}
