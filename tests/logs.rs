//! Server logs are capped: a solver that floods its output leaves a log of
//! its first and last MiB with a line saying how much was dropped between,
//! and is never held up writing it.

mod common;

use std::time::Instant;

use common::{alive, cosim, describe, out_dir, spawned_pid};

/// Bytes of a session kept from the start and from the end of a log: the
/// documented defaults (`capped_log::HEAD_BYTES`, `TAIL_BYTES`).
const HEAD: usize = 1 << 20;
const TAIL: usize = 1 << 20;
/// Room for the line between them.
const MARKER_MAX: usize = 200;

const FIRST: &str = "first-line-of-the-flood";
const LAST: &str = "last-line-before-death";
/// Bytes the solver floods its stdout with between those lines.
const FLOOD: usize = 50_000_000;

/// The pid of the log pump of the server of `role`, from run.log.
fn log_pump_pid(dir: &std::path::Path, role: &str) -> u32 {
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    let line = log
        .lines()
        .find(|l| l.contains("spawned server") && l.contains(&format!("role={role}")))
        .unwrap_or_else(|| panic!("no spawned {role} server in run.log:\n{log}"));
    line.split("log_pump=")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no log_pump pid in {line:?}"))
}

#[test]
fn a_flooding_solver_leaves_a_log_of_its_head_a_marker_and_its_tail() {
    let dir = out_dir("flood");
    // Floods stdout and stderr, then dies before attaching to the run.
    let script =
        format!("echo {FIRST}; yes flood | head -c {FLOOD}; echo; echo {LAST} >&2; exit 3");
    let command = format!(r#"multibody.command=["sh","-c","{script}"]"#);
    let clock = Instant::now();
    let out = cosim(&[
        "run",
        "configs/pendulum.toml",
        "-o",
        dir.to_str().unwrap(),
        "--set",
        &command,
        "--set",
        "coupling.startup_deadline_s=60.0",
    ])
    .output()
    .unwrap();
    let elapsed = clock.elapsed();
    // The run fails as for any solver that dies: by its exit code, not a
    // timeout (a pump that stopped reading would have held the solver up).
    assert_eq!(out.status.code(), Some(1), "{}", describe("run", &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("ended with exit code 3 during start-up"),
        "{}",
        describe("run", &out)
    );

    let log = std::fs::read(dir.join("multibody.log")).unwrap();
    let text = String::from_utf8_lossy(&log);
    assert!(
        log.len() <= HEAD + TAIL + MARKER_MAX,
        "multibody.log holds {} bytes",
        log.len()
    );
    assert!(
        text.starts_with(&format!("{FIRST}\nflood\n")),
        "{}",
        &text[..100]
    );
    assert!(
        text.ends_with(&format!("\n{LAST}\n")),
        "the tail is lost: {}",
        &text[text.len() - 100..]
    );
    let total = FIRST.len() + 1 + FLOOD + 1 + LAST.len() + 1;
    let marker = format!(
        "[cosim log-pump: {} bytes of output dropped here; this log keeps the first {HEAD} and the last {TAIL} bytes of each session]\n",
        total - HEAD - TAIL
    );
    let at = text
        .find(&marker)
        .unwrap_or_else(|| panic!("no marker {marker:?}"));
    assert!(
        (HEAD..=HEAD + 1).contains(&at),
        "the marker is at byte {at}, not after the head"
    );
    assert_eq!(log.len(), HEAD + TAIL + marker.len() + (at - HEAD));

    // Nothing of the run is left: the solver, and its log's pump.
    let solver = spawned_pid(&dir, "multibody").unwrap();
    let pump = log_pump_pid(&dir, "multibody");
    assert!(
        !alive(solver) && !alive(pump),
        "solver {solver} or pump {pump} is left"
    );
    eprintln!(
        "flooded {total} bytes in {elapsed:?}; multibody.log holds {} bytes",
        log.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
