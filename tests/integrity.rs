//! Damaged checkpoint files, end to end: `cosim resume` never continues
//! from a file with a flipped bit or a forged length. It refuses, naming the
//! file, or falls back to an older checkpoint with a warning naming it and
//! then writes the uninterrupted run's outputs; no server aborts.
//!
//! A completed run with checkpoints stands in for a killed one: without its
//! summary.json it is resumable from its checkpoints.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{cosim, describe, out_dir, run_ok};

const SCENE: &str = "configs/sphere_drop_small.toml";

fn resume(dir: &Path) -> Output {
    cosim(&["resume", dir.to_str().unwrap()]).output().unwrap()
}

/// A run of the small scene with checkpoints every 500 of its 1500 steps,
/// resumable (summary.json removed); returns its folder and its bodies.csv.
fn resumable_run(tag: &str) -> (PathBuf, Vec<u8>) {
    let dir = out_dir(tag);
    run_ok(&[
        "run",
        SCENE,
        "-o",
        dir.to_str().unwrap(),
        "--set",
        "checkpoint={every_steps=500}",
    ]);
    let bodies = std::fs::read(dir.join("bodies.csv")).unwrap();
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    (dir, bodies)
}

fn newest(dir: &Path, file: &str) -> PathBuf {
    dir.join("checkpoints/step-000000001000").join(file)
}

fn completed(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("summary.json"))
        .is_ok_and(|s| s.contains("\"status\": \"completed\""))
}

/// The resume of a folder whose `damaged` file was damaged: refused naming
/// it, or fallen back naming it and completed with the uninterrupted
/// outputs. Returns stderr.
fn refused_or_fallen_back(dir: &Path, damaged: &Path, uninterrupted: &[u8]) -> String {
    let out = resume(dir);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let name = damaged.display().to_string();
    assert!(err.contains(&name), "{}", describe("cosim resume", &out));
    if out.status.success() {
        assert!(completed(dir), "{}", describe("cosim resume", &out));
        assert!(
            std::fs::read(dir.join("bodies.csv")).unwrap() == uninterrupted,
            "resumed past a damaged checkpoint with other results"
        );
    } else {
        assert!(
            !completed(dir),
            "a refused resume reported completion: {err}"
        );
    }
    assert!(
        !err.contains("signal") && !err.contains("SIGABRT"),
        "a server died: {err}"
    );
    err
}

#[test]
fn a_flipped_bit_in_any_file_of_the_newest_checkpoint_is_never_resumed_silently() {
    for file in ["orchestrator.state", "dem.state", "multibody.state"] {
        let (dir, uninterrupted) = resumable_run(file);
        let path = newest(&dir, file);
        let good = std::fs::read(&path).unwrap();
        // A bit of a number in the middle of the payload.
        let mut bad = good.clone();
        let at = bad.len() / 2;
        bad[at] ^= 0x08;
        std::fs::write(&path, &bad).unwrap();
        let err = refused_or_fallen_back(&dir, &path, &uninterrupted);
        assert!(err.contains("corrupt"), "{file}: {err}");
        // The refusal changed nothing that matters: with the file repaired
        // the run resumes into the uninterrupted outputs.
        std::fs::write(&path, &good).unwrap();
        let out = resume(&dir);
        assert!(out.status.success(), "{}", describe("cosim resume", &out));
        assert!(
            std::fs::read(dir.join("bodies.csv")).unwrap() == uninterrupted,
            "{file}: the repaired resume differs from the uninterrupted run"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_forged_length_in_a_server_checkpoint_is_refused_without_an_abort() {
    for file in ["multibody.state", "dem.state"] {
        let (dir, uninterrupted) = resumable_run(&format!("forged-{file}"));
        let path = newest(&dir, file);
        let mut bytes = std::fs::read(&path).unwrap();
        // The header's owner string length (offset 16), made huge, and the
        // checksum made to match: a length no bit flip explains.
        assert_eq!(
            u64::from_le_bytes(bytes[16..24].try_into().unwrap()),
            file.trim_end_matches(".state").len() as u64
        );
        bytes.truncate(bytes.len() - 4);
        bytes[16..24].copy_from_slice(&(1u64 << 62).to_le_bytes());
        let crc = crc32(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let err = refused_or_fallen_back(&dir, &path, &uninterrupted);
        assert!(err.contains("malformed"), "{file}: {err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// CRC-32 (IEEE, reflected, polynomial 0xEDB88320) of `bytes`, bit by bit:
/// the checksum of the files' frame, computed independently.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = u32::MAX;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}
