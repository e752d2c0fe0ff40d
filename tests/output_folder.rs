//! Output folders: a run locks its folder for its whole life, so a second
//! run or a `cosim resume` into it is refused at once, naming the folder and
//! the pid that holds it, and leaves the first run's files whole; a new run
//! refuses a non-empty folder unless `--overwrite` (which clears it first).

use std::path::Path;
use std::process::{Child, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{cosim, describe, out_dir, run_ok, summary};

const SCENE: &str = "configs/sphere_drop_small.toml";
/// Long enough (3000 coupling steps) to be alive while the others try.
const LONG: &str = "duration=0.3";
const LONG_STEPS: usize = 3000;
/// A quick run (100 coupling steps).
const SHORT: &str = "duration=0.01";
const SHORT_STEPS: usize = 100;

fn lines(path: &Path) -> usize {
    std::fs::read(path)
        .map(|b| b.iter().filter(|&&c| c == b'\n').count())
        .unwrap_or(0)
}

/// Every line of a CSV file has the header's number of fields, and the
/// file ends with a whole line.
fn assert_whole_csv(path: &Path, rows: usize) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.ends_with('\n'), "{} ends mid-line", path.display());
    let mut it = text.lines();
    let width = it.next().unwrap().split(',').count();
    for (i, l) in it.enumerate() {
        assert_eq!(
            l.split(',').count(),
            width,
            "{} line {}",
            path.display(),
            i + 2
        );
    }
    assert_eq!(
        lines(path),
        rows + 1,
        "{}: header + {rows} rows",
        path.display()
    );
}

fn start(dir: &Path, set: &[&str]) -> Child {
    let mut args = vec!["run", SCENE, "-o", dir.to_str().unwrap()];
    for s in set {
        args.extend(["--set", s]);
    }
    cosim(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until the run into `dir` holds its lock and has started stepping
/// (bodies.csv holds a row), and is still running.
fn wait_until_stepping(child: &mut Child, dir: &Path) {
    let until = Instant::now() + Duration::from_secs(300);
    while lines(&dir.join("bodies.csv")) < 2 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it started stepping"
        );
        assert!(Instant::now() < until, "the run did not start within 300 s");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Names and lengths of the files directly in `dir`.
fn listing(dir: &Path) -> Vec<(String, u64)> {
    let mut v: Vec<(String, u64)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                e.metadata().unwrap().len(),
            )
        })
        .collect();
    v.sort();
    v
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_second_run_into_a_live_runs_folder_is_refused_and_the_first_stays_whole() {
    let dir = out_dir("two-runs");
    let mut first = start(&dir, &[LONG]);
    wait_until_stepping(&mut first, &dir);
    let lock = std::fs::read_to_string(dir.join(".cosim.lock")).unwrap();
    assert_eq!(lock.trim(), first.id().to_string());
    let clock = Instant::now();
    let second = cosim(&["run", SCENE, "-o", dir.to_str().unwrap(), "--set", LONG])
        .output()
        .unwrap();
    let took = clock.elapsed();
    let err = stderr(&second);
    assert_eq!(
        second.status.code(),
        Some(2),
        "{}",
        describe("second run", &second)
    );
    assert!(
        err.contains(dir.to_str().unwrap())
            && err.contains(&format!("in use by cosim process {}", first.id())),
        "{err}"
    );
    // Refused before it prepared a bed or spawned a server.
    assert!(took < Duration::from_secs(5), "refused after {took:?}");
    // Even --overwrite does not take a folder whose run is alive.
    let third = cosim(&[
        "run",
        SCENE,
        "-o",
        dir.to_str().unwrap(),
        "--overwrite",
        "--set",
        LONG,
    ])
    .output()
    .unwrap();
    assert_eq!(
        third.status.code(),
        Some(2),
        "{}",
        describe("third run", &third)
    );
    assert!(
        stderr(&third).contains("in use by cosim process"),
        "{}",
        stderr(&third)
    );
    let out = first.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", describe("first run", &out));
    assert_eq!(summary(&dir)["status"], "completed");
    assert_whole_csv(&dir.join("bodies.csv"), LONG_STEPS);
    assert_whole_csv(&dir.join("diagnostics.csv"), LONG_STEPS);
    // The lock is released with the process: the folder can be taken again.
    run_ok(&[
        "run",
        SCENE,
        "-o",
        dir.to_str().unwrap(),
        "--overwrite",
        "--set",
        SHORT,
    ]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_non_empty_folder_is_refused_unless_overwrite_which_clears_it_first() {
    let dir = out_dir("reuse");
    let d = dir.to_str().unwrap();
    run_ok(&["run", SCENE, "-o", d, "--set", SHORT]);
    std::fs::write(dir.join("stray_frame.vtp"), "from an older run").unwrap();
    let before = listing(&dir);
    let bodies = std::fs::read(dir.join("bodies.csv")).unwrap();

    let out = cosim(&["run", SCENE, "-o", d, "--set", "duration=0.02"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{}", describe("reuse", &out));
    assert!(
        err.contains(&format!("output folder {d} is not empty")) && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(listing(&dir), before, "the refused run changed the folder");
    assert_eq!(std::fs::read(dir.join("bodies.csv")).unwrap(), bodies);

    run_ok(&[
        "run",
        SCENE,
        "-o",
        d,
        "--overwrite",
        "--set",
        "duration=0.02",
    ]);
    assert!(
        !dir.join("stray_frame.vtp").exists(),
        "--overwrite kept a stray file"
    );
    assert_eq!(summary(&dir)["status"], "completed");
    assert_whole_csv(&dir.join("bodies.csv"), 2 * SHORT_STEPS);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn overwrite_refuses_a_folder_that_no_run_wrote() {
    let dir = out_dir("foreign");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("thesis.tex"), "keep me").unwrap();
    let out = cosim(&[
        "run",
        SCENE,
        "-o",
        dir.to_str().unwrap(),
        "--overwrite",
        "--set",
        SHORT,
    ])
    .output()
    .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        describe("overwrite", &out)
    );
    assert!(
        stderr(&out).contains("not a cosim output folder"),
        "{}",
        stderr(&out)
    );
    assert_eq!(listing(&dir), vec![("thesis.tex".to_string(), 7)]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_whose_console_goes_into_its_folder_takes_it() {
    // `cosim run ... -o out 2> out/console.log`, as a sweep runs its variants.
    let dir = out_dir("console");
    std::fs::create_dir_all(&dir).unwrap();
    let log = std::fs::File::create(dir.join("console.log")).unwrap();
    let out = cosim(&["run", SCENE, "-o", dir.to_str().unwrap(), "--set", SHORT])
        .stderr(log)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe("run", &out));
    let console = std::fs::read_to_string(dir.join("console.log")).unwrap();
    assert!(console.contains("particle bed"), "{console}");
    assert_eq!(summary(&dir)["status"], "completed");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_of_a_run_that_is_still_alive_is_refused_touching_nothing() {
    let dir = out_dir("resume-live");
    let mut run = start(&dir, &[LONG, "checkpoint={every_steps=200}"]);
    let until = Instant::now() + Duration::from_secs(300);
    while !dir.join("checkpoints").is_dir()
        || std::fs::read_dir(dir.join("checkpoints"))
            .unwrap()
            .filter_map(|e| e.ok())
            .all(|e| !e.path().join("orchestrator.state").is_file())
    {
        assert!(
            run.try_wait().unwrap().is_none(),
            "the run ended before a checkpoint"
        );
        assert!(Instant::now() < until, "no checkpoint within 300 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = cosim(&["resume", dir.to_str().unwrap()]).output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{}", describe("resume", &out));
    assert!(
        err.contains(&format!("cannot resume {}", dir.display()))
            && err.contains(&format!("in use by cosim process {}", run.id())),
        "{err}"
    );
    let done = run.wait_with_output().unwrap();
    assert!(done.status.success(), "{}", describe("run", &done));
    assert_whole_csv(&dir.join("bodies.csv"), LONG_STEPS);
    assert_whole_csv(&dir.join("diagnostics.csv"), LONG_STEPS);
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    assert!(
        !log.contains("resuming"),
        "the refused resume wrote into run.log"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
