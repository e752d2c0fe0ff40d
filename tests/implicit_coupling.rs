//! Scheme `implicit` on the small scene (`configs/sphere_drop_small.toml`):
//! an interval that converges on its first run is the serial scheme's bit
//! for bit; at the paper's interval of 1e-3 s the iterated runs come closer
//! to the finest run than the serial scheme does; IQN-ILS needs fewer runs
//! per interval than constant relaxation; an interval that runs out of runs
//! is reported.

mod common;

use std::path::{Path, PathBuf};

use common::{cosim_run_with, csv_columns, describe, metric, out_dir, relative, summary};

const SCENE: &str = "configs/sphere_drop_small.toml";

/// Runs the small scene with `sets`; returns its folder and summary.
fn run(tag: &str, sets: &[&str]) -> (PathBuf, serde_json::Value) {
    let dir = out_dir(tag);
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let out = cosim_run_with(SCENE, &dir, &sets);
    assert!(out.status.success(), "{}", describe(tag, &out));
    let s = summary(&dir);
    (dir, s)
}

fn implicit(acceleration: &str, extra: &str) -> String {
    format!("coupling.implicit={{ acceleration = \"{acceleration}\"{extra} }}")
}

fn remove(dirs: &[&Path]) {
    for d in dirs {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn an_interval_converged_on_its_first_run_is_the_serial_scheme_bitwise() {
    // A tolerance no residual reaches: every interval keeps its first run,
    // which is given the wrench of the interval before, as serial is.
    let (serial, _) = run("serial", &["coupling.interval=1e-3"]);
    let loose = implicit("iqn_ils", ", tolerance = 1e12");
    let (first, s) = run(
        "first-run",
        &["coupling.interval=1e-3", "coupling.scheme=implicit", &loose],
    );
    assert_eq!(metric(&s, "coupling_iterations_mean"), 1.0);
    assert_eq!(metric(&s, "coupling_unconverged_intervals"), 0.0);
    let a = std::fs::read(serial.join("bodies.csv")).unwrap();
    let b = std::fs::read(first.join("bodies.csv")).unwrap();
    assert!(a == b, "bodies.csv differs from the serial run's");
    let runs = csv_columns(&first.join("diagnostics.csv"), &["coupling_iterations"]);
    assert!(
        !runs.is_empty() && runs.iter().all(|r| r[0] == 1.0),
        "{runs:?}"
    );
    remove(&[&serial, &first]);
}

#[test]
fn iterated_intervals_come_closer_to_the_finest_run_and_iqn_ils_needs_fewer_runs() {
    // The finest run: one DEM step (2e-5 s) per interval, serial.
    let (fine, reference) = run("finest", &["coupling.interval=2e-5"]);
    let (serial, s) = run("serial-1e-3", &["coupling.interval=1e-3"]);
    let at = |acceleration: &str| {
        run(
            &format!("{acceleration}-1e-3"),
            &[
                "coupling.interval=1e-3",
                "coupling.scheme=implicit",
                &implicit(acceleration, ""),
            ],
        )
    };
    let (iqn_dir, iqn) = at("iqn_ils");
    let (constant_dir, constant) = at("constant");
    let err =
        |run: &serde_json::Value, key: &str| relative(metric(run, key), metric(&reference, key));
    for key in ["peak_deceleration_g", "rebound_velocity_m_s"] {
        eprintln!(
            "{key}: finest {}, serial {} ({:.4}), iqn_ils {} ({:.4}), constant {} ({:.4})",
            metric(&reference, key),
            metric(&s, key),
            err(&s, key),
            metric(&iqn, key),
            err(&iqn, key),
            metric(&constant, key),
            err(&constant, key),
        );
    }
    let (runs_iqn, runs_constant) = (
        metric(&iqn, "coupling_iterations_mean"),
        metric(&constant, "coupling_iterations_mean"),
    );
    eprintln!("runs per interval: iqn_ils {runs_iqn}, constant {runs_constant}");
    for r in [&iqn, &constant] {
        assert_eq!(metric(r, "coupling_unconverged_intervals"), 0.0, "{r}");
    }
    // Measured: serial is 5.1 % off the finest peak and 27 % off its
    // end-of-pulse velocity; IQN-ILS 2.0 % and 0.4 % in 2.0 runs per
    // interval, constant relaxation (ω = 0.5) the same in 4.4.
    for (r, what) in [(&iqn, "iqn_ils"), (&constant, "constant")] {
        let peak = err(r, "peak_deceleration_g");
        let rebound = err(r, "rebound_velocity_m_s");
        assert!(peak < 0.03, "{what}: peak error {peak}");
        assert!(
            rebound < 0.02,
            "{what}: end-of-pulse velocity error {rebound}"
        );
    }
    assert!(err(&s, "peak_deceleration_g") > 0.04);
    assert!(err(&s, "rebound_velocity_m_s") > 0.1);
    assert!(
        runs_iqn < 0.75 * runs_constant,
        "{runs_iqn} vs {runs_constant}"
    );
    remove(&[&fine, &serial, &iqn_dir, &constant_dir]);
}

#[test]
fn an_interval_that_runs_out_of_runs_is_reported() {
    let strict = implicit("constant", ", tolerance = 1e-12, max_iterations = 2");
    let dir = out_dir("out-of-runs");
    let sets: Vec<String> = [
        "coupling.interval=1e-3",
        "coupling.scheme=implicit",
        &strict,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let out = cosim_run_with(SCENE, &dir, &sets);
    assert!(out.status.success(), "{}", describe("out of runs", &out));
    let s = summary(&dir);
    assert!(metric(&s, "coupling_unconverged_intervals") > 0.0, "{s}");
    assert_eq!(metric(&s, "coupling_iterations_max"), 2.0);
    assert!(s["coupling_first_unconverged_step"].is_u64(), "{s}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("max_iterations"), "{err}");
    remove(&[&dir]);
}
