//! Checkpoint and restart, end to end: a run killed with SIGKILL after a
//! checkpoint and continued with `cosim resume` writes byte for byte the
//! outputs of an uninterrupted run, for the small scene and the flagship;
//! checkpoints of another version, a folder without checkpoints and a
//! completed run are refused.

use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{cosim, describe, no_run_files, out_dir, summary};

/// The CSV files compared byte for byte; `diagnostics.csv` is compared
/// without its wall-time column (`dem_step_wall_s`), which no two runs share.
const EXACT_CSV: [&str; 3] = ["bodies.csv", "dem_values.csv", "multibody_values.csv"];
const WALL_TIME_COLUMN: &str = "dem_step_wall_s";

fn run(scene: &str, dir: &Path, set: &[&str]) -> Output {
    let mut args = vec!["run", scene, "-o", dir.to_str().unwrap()];
    for s in set {
        args.extend(["--set", s]);
    }
    cosim(&args).output().unwrap()
}

fn resume(dir: &Path) -> Output {
    cosim(&["resume", dir.to_str().unwrap()]).output().unwrap()
}

/// Steps of the complete checkpoints in `dir`, newest first.
fn checkpoints(dir: &Path) -> Vec<u64> {
    let mut steps: Vec<u64> = std::fs::read_dir(dir.join("checkpoints"))
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .filter(|e| e.path().join("orchestrator.state").is_file())
                .filter_map(|e| e.file_name().to_str()?.strip_prefix("step-")?.parse().ok())
                .collect()
        })
        .unwrap_or_default();
    steps.sort_unstable_by(|a, b| b.cmp(a));
    steps
}

fn lines(path: &Path) -> usize {
    std::fs::read(path)
        .map(|b| b.iter().filter(|&&c| c == b'\n').count())
        .unwrap_or(0)
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "))
}

fn server_pids(dir: &Path) -> Vec<u32> {
    std::fs::read_to_string(dir.join("run.log"))
        .unwrap_or_default()
        .lines()
        .filter(|l| l.contains("spawned server"))
        .filter_map(|l| {
            l.split("pid=")
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse()
                .ok()
        })
        .collect()
}

/// What the killed run had written.
struct Killed {
    /// Newest complete checkpoint when it was killed.
    checkpoint: u64,
    /// Lines of bodies.csv (header included) when it was killed.
    body_lines: usize,
}

/// Starts `scene` with checkpoints every `every` steps and kills the
/// orchestrator with SIGKILL once bodies.csv holds rows past the newest
/// complete checkpoint of at least `min_checkpoint` steps (so the resumed
/// run must cut them off), then waits until its servers have exited.
fn run_and_kill(scene: &str, dir: &Path, set: &[&str], every: u64, min_checkpoint: u64) -> Killed {
    let checkpoint = format!("checkpoint={{every_steps={every}}}");
    let mut args = vec![
        "run",
        scene,
        "-o",
        dir.to_str().unwrap(),
        "--set",
        &checkpoint,
    ];
    for s in set {
        args.extend(["--set", s]);
    }
    let mut child: Child = cosim(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(600);
    let killed = loop {
        let newest = checkpoints(dir).first().copied();
        let body_lines = lines(&dir.join("bodies.csv"));
        if let Some(c) = newest.filter(|&c| c >= min_checkpoint) {
            // Header plus one row per step (output.every = 1).
            if body_lines > c as usize + 1 {
                child.kill().unwrap();
                break Killed {
                    checkpoint: c,
                    body_lines,
                };
            }
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed after a checkpoint"
        );
        assert!(Instant::now() < until, "no checkpoint within 600 s");
        std::thread::sleep(Duration::from_millis(1));
    };
    child.wait().unwrap();
    assert_eq!(
        checkpoints(dir).first(),
        Some(&killed.checkpoint),
        "a checkpoint completed while the run was being killed"
    );
    assert!(
        !dir.join("summary.json").exists(),
        "the killed run wrote a summary"
    );
    let servers = server_pids(dir);
    assert!(!servers.is_empty());
    let until = Instant::now() + Duration::from_secs(5);
    while servers.iter().any(|&p| alive(p)) {
        assert!(Instant::now() < until, "servers outlived the orchestrator");
        std::thread::sleep(Duration::from_millis(10));
    }
    killed
}

fn without_column(text: &str, column: &str) -> String {
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let skip = header.iter().position(|c| *c == column).unwrap();
    text.lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != skip)
                .map(|(_, x)| x)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Asserts the CSV files of `b` equal those of `a` byte for byte (the
/// diagnostics without their wall-time column); returns the bytes compared.
fn assert_same_outputs(a: &Path, b: &Path) -> usize {
    let mut compared = 0;
    for name in EXACT_CSV {
        let (x, y) = (
            std::fs::read(a.join(name)).unwrap(),
            std::fs::read(b.join(name)).unwrap(),
        );
        if let Some(i) = x.iter().zip(&y).position(|(p, q)| p != q) {
            let line = x[..i].iter().filter(|&&c| c == b'\n').count() + 1;
            panic!("{name} differs from the uninterrupted run first at byte {i} (line {line})");
        }
        assert_eq!(x.len(), y.len(), "{name}: lengths differ");
        compared += x.len();
    }
    let read = |d: &Path| std::fs::read_to_string(d.join("diagnostics.csv")).unwrap();
    let (x, y) = (
        without_column(&read(a), WALL_TIME_COLUMN),
        without_column(&read(b), WALL_TIME_COLUMN),
    );
    assert!(x == y, "diagnostics.csv differs from the uninterrupted run");
    compared + x.len()
}

/// Summary keys that describe the session rather than the physics.
const SESSION_KEYS: [&str; 3] = ["wall_time_s", "run_id", "resumed_from_step"];

fn assert_same_summary(a: &Path, b: &Path, resumed_from: u64) {
    let (mut x, mut y) = (summary(a), summary(b));
    assert_eq!(y["status"], "completed");
    assert_eq!(y["resumed_from_step"], resumed_from);
    assert!(y["wall_time_s"].as_f64().unwrap() > 0.0);
    for key in SESSION_KEYS {
        x.as_object_mut().unwrap().remove(key);
        y.as_object_mut().unwrap().remove(key);
    }
    assert_eq!(x, y, "summary.json differs from the uninterrupted run");
}

/// The whole cycle for one scene: uninterrupted run, killed run, resume,
/// byte-for-byte comparison.
fn killed_and_resumed_matches_uninterrupted(
    tag: &str,
    scene: &str,
    set: &[&str],
    every: u64,
    min_checkpoint: u64,
) -> (PathBuf, Killed) {
    let whole = out_dir(&format!("{tag}-whole"));
    let out = run(scene, &whole, set);
    assert!(
        out.status.success(),
        "{}",
        describe("uninterrupted run", &out)
    );

    let dir = out_dir(&format!("{tag}-killed"));
    let killed = run_and_kill(scene, &dir, set, every, min_checkpoint);
    assert_eq!(killed.checkpoint % every, 0);
    let out = resume(&dir);
    assert!(out.status.success(), "{}", describe("cosim resume", &out));
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(
        text.contains(&format!("at step {}", killed.checkpoint)),
        "{text}"
    );

    let bytes = assert_same_outputs(&whole, &dir);
    assert_same_summary(&whole, &dir, killed.checkpoint);
    let total = lines(&whole.join("bodies.csv"));
    eprintln!(
        "{tag}: killed with {} of {total} bodies.csv lines written, resumed from step {}: \
         {bytes} bytes identical",
        killed.body_lines, killed.checkpoint
    );
    assert!(killed.body_lines < total);
    no_run_files(&dir);
    (dir, killed)
}

#[test]
fn small_scene_killed_and_resumed_writes_the_uninterrupted_outputs() {
    let (dir, _) = killed_and_resumed_matches_uninterrupted(
        "small",
        "configs/sphere_drop_small.toml",
        &[],
        200,
        200,
    );
    // The resumed run checkpoints on and keeps the last two.
    assert_eq!(checkpoints(&dir), vec![1400, 1200]);
}

#[test]
fn parallel_scheme_killed_and_resumed_writes_the_uninterrupted_outputs() {
    // Both servers then need peer data of step k−1 that was in flight at
    // the checkpoint: the DEM server the pose, the multibody server the
    // wrench.
    killed_and_resumed_matches_uninterrupted(
        "parallel",
        "configs/sphere_drop_small.toml",
        &["coupling.scheme=parallel"],
        300,
        300,
    );
}

#[test]
fn flagship_killed_during_impact_and_resumed_writes_the_uninterrupted_outputs() {
    // 150 steps: the shell reaches the bed after ~30; checkpoints at 60 and
    // 120 fall inside the impact pulse, with thousands of contacts.
    killed_and_resumed_matches_uninterrupted(
        "flagship",
        "configs/hemisphere_drop.toml",
        &["duration=0.015"],
        60,
        60,
    );
}

/// A killed run's folder, copied so each refusal gets its own.
fn killed_small_run(tag: &str) -> PathBuf {
    let dir = out_dir(tag);
    run_and_kill("configs/sphere_drop_small.toml", &dir, &[], 100, 100);
    dir
}

fn refused(dir: &Path) -> String {
    let out = resume(dir);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        describe("cosim resume", &out)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn checkpoints_of_another_format_or_protocol_version_are_refused_naming_both() {
    let dir = killed_small_run("versions");
    let newest = checkpoints(&dir)[0];
    let file = dir
        .join("checkpoints")
        .join(format!("step-{newest:012}"))
        .join("orchestrator.state");
    let good = std::fs::read(&file).unwrap();
    let ours = |at: usize| u32::from_le_bytes(good[at..at + 4].try_into().unwrap());
    assert_eq!(ours(12), cosim_protocol::PROTOCOL_VERSION);
    assert_eq!(
        ours(8),
        cosim_protocol::checkpoint::CHECKPOINT_FORMAT_VERSION
    );
    for (at, what) in [(8, "format"), (12, "protocol")] {
        let mut bytes = good.clone();
        bytes[at..at + 4].copy_from_slice(&(ours(at) + 40).to_le_bytes());
        std::fs::write(&file, &bytes).unwrap();
        let err = refused(&dir);
        assert!(
            err.contains(&format!("{what} version {}", ours(at) + 40))
                && err.contains(&format!("{what} version {} only", ours(at))),
            "{err}"
        );
    }
    // Nothing was started or changed: restoring the file makes it resumable.
    std::fs::write(&file, &good).unwrap();
    let out = resume(&dir);
    assert!(out.status.success(), "{}", describe("cosim resume", &out));
}

#[test]
fn a_folder_without_checkpoints_and_a_completed_run_are_refused() {
    let dir = out_dir("no-checkpoint");
    let out = run("configs/sphere_drop_small.toml", &dir, &[]);
    assert!(out.status.success(), "{}", describe("run", &out));
    let err = refused(&dir);
    assert!(err.contains("already completed"), "{err}");
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let err = refused(&dir);
    assert!(err.contains("no complete checkpoint"), "{err}");
    let err = refused(&out_dir("empty"));
    assert!(err.contains("not a cosim run folder"), "{err}");
}
