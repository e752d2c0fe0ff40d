//! A cached bed is used only when its file is sound and was made by this
//! code: a flipped bit, a forged count or another build's fingerprint gets
//! the bed generated again, with the reason, never a silent reuse.
mod common;
use common::*;
use cosim_dem::bed::{
    generate_or_load, BedError, BedFingerprint, BedSpec, Snapshot, SnapshotFileError,
};
use std::path::{Path, PathBuf};

/// 40 spheres in a 6 cm box: a bed in a fraction of a second.
fn tiny_bed() -> BedSpec {
    soil_bed()
}

fn cache(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cosim-bed-cache-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Replaces the file's checksum by the one its bytes give: a change no bit
/// flip explains (a forged or buggy file).
fn reseal(bytes: &mut Vec<u8>) {
    bytes.truncate(bytes.len() - 4);
    cosim_framing::seal(bytes);
}

/// Damages the cached file of `spec` with `damage`, loads the bed again and
/// returns why it was regenerated; checks the bed is the same as before
/// and its file is sound again.
fn regenerated_after(tag: &str, damage: impl Fn(&mut Vec<u8>)) -> String {
    let dir = cache(tag);
    let spec = tiny_bed();
    let first = generate_or_load(&spec, &dir).unwrap();
    assert!(!first.stats.from_cache && first.regenerated_because.is_none());
    let mut bytes = std::fs::read(&first.path).unwrap();
    damage(&mut bytes);
    std::fs::write(&first.path, &bytes).unwrap();
    let again = generate_or_load(&spec, &dir).unwrap();
    assert!(!again.stats.from_cache, "a damaged bed was loaded");
    assert_eq!(again.snapshot, first.snapshot);
    let why = again.regenerated_because.expect("the reason");
    assert!(why.contains(&first.path.display().to_string()), "{why}");
    let third = generate_or_load(&spec, &dir).unwrap();
    assert!(third.stats.from_cache && third.regenerated_because.is_none());
    let _ = std::fs::remove_dir_all(&dir);
    why
}

/// A place in a file: what is there, and its offset given the file's length.
type Position = (&'static str, fn(usize) -> usize);

#[test]
fn a_flipped_bit_in_a_cached_bed_regenerates_it_saying_why() {
    let positions: [Position; 4] = [
        ("the format version", |_| 9),
        ("the first particle's radius", |_| 50),
        ("the fingerprint", |len| len - 6),
        ("the checksum", |len| len - 1),
    ];
    for (k, (what, at)) in positions.into_iter().enumerate() {
        let why = regenerated_after(&format!("flip{k}"), |b| {
            let i = at(b.len());
            b[i] ^= 0x04;
        });
        let expected = if k == 0 { "format version" } else { "corrupt" };
        assert!(why.contains(expected), "a bit of {what}: {why}");
    }
}

#[test]
fn a_bed_of_another_fingerprint_is_regenerated_saying_which() {
    let why = regenerated_after("fingerprint", |b| {
        let at = b.len() - 4 - BedFingerprint::BYTES + 4;
        let numerics = BedFingerprint::CURRENT.numerics + 1;
        b[at..at + 4].copy_from_slice(&numerics.to_le_bytes());
        reseal(b);
    });
    let ours = BedFingerprint::CURRENT;
    assert!(
        why.contains(&format!("DEM numerics version {}", ours.numerics + 1))
            && why.contains(&format!("this build has {ours}")),
        "{why}"
    );
}

#[test]
fn huge_counts_are_refused_without_allocating() {
    let path = std::env::temp_dir().join(format!("cosim-bed-counts-{}.bin", std::process::id()));
    let spec = tiny_bed();
    let dir = cache("counts");
    let bed = generate_or_load(&spec, &dir).unwrap();
    let good = bed.snapshot.file_bytes();
    for count_at in [20, 28, 36] {
        for n in [u64::MAX, 1 << 62, 1 << 40, 41] {
            let mut bytes = good.clone();
            bytes[count_at..count_at + 8].copy_from_slice(&n.to_le_bytes());
            reseal(&mut bytes);
            std::fs::write(&path, &bytes).unwrap();
            let err = Snapshot::read(&path).unwrap_err();
            assert!(
                matches!(
                    &err,
                    BedError::File {
                        source: SnapshotFileError::Layout(_),
                        ..
                    }
                ) && err.to_string().contains(&path.display().to_string()),
                "count {n} at {count_at}: {err}"
            );
        }
    }
    let regenerated = regenerated_after("counts-load", |b| {
        b[20..28].copy_from_slice(&u64::MAX.to_le_bytes());
        reseal(b);
    });
    assert!(regenerated.contains("need"), "{regenerated}");
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_single_bit_flip_in_a_snapshot_file_is_refused() {
    let dir = cache("every-bit");
    let bed = generate_or_load(&tiny_bed(), &dir).unwrap();
    let good = bed.snapshot.file_bytes();
    assert_eq!(Snapshot::from_file_bytes(&good).unwrap(), bed.snapshot);
    for bit in 0..good.len() * 8 {
        let mut bad = good.clone();
        bad[bit / 8] ^= 1 << (bit % 8);
        assert!(
            Snapshot::from_file_bytes(&bad).is_err(),
            "bit {bit} of {} accepted",
            good.len() * 8
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_written_snapshot_reads_back_bit_for_bit() {
    let dir = cache("round-trip");
    let bed = generate_or_load(&tiny_bed(), &dir).unwrap();
    let path: &Path = &bed.path;
    assert_eq!(Snapshot::read(path).unwrap(), bed.snapshot);
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(bytes, bed.snapshot.file_bytes());
    let f = |at: usize| f64::from_le_bytes(bytes[at..at + 8].try_into().unwrap());
    let p = &bed.snapshot.particles[0];
    assert_eq!(f(48).to_bits(), p.radius.to_bits());
    assert_eq!(
        [f(56), f(64), f(72)].map(f64::to_bits),
        [p.position.x, p.position.y, p.position.z].map(f64::to_bits)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
