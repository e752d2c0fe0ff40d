//! Damaged checkpoint files, end to end: `cosim resume` never continues
//! from a file with a flipped bit or a forged length. It falls back to the
//! checkpoint before with a warning naming the file and then writes the
//! uninterrupted run's outputs, or, when every checkpoint is damaged,
//! refuses naming each; no server aborts.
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

/// The newest checkpoint of [`resumable_run`], and the one before.
const NEWEST: u64 = 1000;
const PREVIOUS: u64 = 500;

fn newest(dir: &Path, file: &str) -> PathBuf {
    dir.join(format!("checkpoints/step-{NEWEST:012}"))
        .join(file)
}

fn previous(dir: &Path, file: &str) -> PathBuf {
    dir.join(format!("checkpoints/step-{PREVIOUS:012}"))
        .join(file)
}

fn completed(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("summary.json"))
        .is_ok_and(|s| s.contains("\"status\": \"completed\""))
}

/// The resume of a folder whose `damaged` file of the newest checkpoint
/// was damaged: it warns naming that file (console and run.log), continues
/// from the checkpoint before and completes with the uninterrupted outputs.
/// Returns stderr.
fn fallen_back(dir: &Path, damaged: &Path, uninterrupted: &[u8]) -> String {
    let out = resume(dir);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let ctx = describe("cosim resume", &out);
    assert!(out.status.success(), "{ctx}");
    let name = damaged.display().to_string();
    let warning = err
        .lines()
        .find(|l| l.contains("WARN") && l.contains("damaged checkpoint"))
        .unwrap_or_else(|| panic!("no warning: {ctx}"));
    assert!(warning.contains(&name), "{warning}");
    assert!(err.contains(&format!("at step {PREVIOUS} of")), "{ctx}");
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    assert!(
        log.lines()
            .any(|l| l.contains("WARN") && l.contains("damaged checkpoint") && l.contains(&name)),
        "run.log does not record the damaged checkpoint:\n{log}"
    );
    assert!(completed(dir), "{ctx}");
    assert_eq!(common::summary(dir)["resumed_from_step"], PREVIOUS);
    assert!(
        std::fs::read(dir.join("bodies.csv")).unwrap() == uninterrupted,
        "resumed past a damaged checkpoint with other results"
    );
    assert!(
        !err.contains("signal") && !err.contains("SIGABRT"),
        "a server died: {err}"
    );
    err
}

#[test]
fn a_flipped_bit_in_any_file_of_the_newest_checkpoint_falls_back_to_the_one_before() {
    for file in ["orchestrator.state", "dem.state", "multibody.state"] {
        let (dir, uninterrupted) = resumable_run(file);
        let path = newest(&dir, file);
        let mut bytes = std::fs::read(&path).unwrap();
        // A bit of a number in the middle of the payload.
        let at = bytes.len() / 2;
        bytes[at] ^= 0x08;
        std::fs::write(&path, &bytes).unwrap();
        let err = fallen_back(&dir, &path, &uninterrupted);
        assert!(err.contains("corrupt"), "{file}: {err}");
        // The resumed run wrote that checkpoint again, intact.
        assert_ne!(std::fs::read(&path).unwrap(), bytes, "{file}");
        cosim_protocol::checkpoint::verify_file(&path).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_run_whose_every_checkpoint_is_damaged_is_refused_naming_each() {
    let (dir, uninterrupted) = resumable_run("all-damaged");
    let damaged = [newest(&dir, "dem.state"), previous(&dir, "multibody.state")];
    let mut before = Vec::new();
    for path in &damaged {
        let mut bytes = std::fs::read(path).unwrap();
        let at = bytes.len() / 2;
        bytes[at] ^= 0x01;
        std::fs::write(path, &bytes).unwrap();
        before.push(bytes);
    }
    let out = resume(&dir);
    let ctx = describe("cosim resume", &out);
    assert_eq!(out.status.code(), Some(2), "{ctx}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("has no intact checkpoint"), "{ctx}");
    for path in &damaged {
        let folder = path.parent().unwrap().display().to_string();
        let line = err
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{folder}: ")))
            .unwrap_or_else(|| panic!("{folder} not named: {ctx}"));
        assert!(
            line.contains(&path.display().to_string()) && line.contains("corrupt"),
            "{line}"
        );
    }
    // Nothing was changed: the damaged files and the outputs are as they were.
    for (path, bytes) in damaged.iter().zip(&before) {
        assert_eq!(&std::fs::read(path).unwrap(), bytes);
    }
    assert!(std::fs::read(dir.join("bodies.csv")).unwrap() == uninterrupted);
    assert!(!completed(&dir));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_forged_length_in_a_server_checkpoint_falls_back_without_an_abort() {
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
        let err = fallen_back(&dir, &path, &uninterrupted);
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
