//! `cosim calibrate` on synthetic truth: a target (peak deceleration and
//! impact duration) made from a run of the small sphere-drop scene at a
//! known drop speed is fitted from the middle of a range, and the known
//! value must come back within the reported uncertainty. Bad input is
//! refused by name before any run.
//!
//! The drop speed leaves the bed alone (the bed cache key holds only what
//! settling uses), so the bed is prepared once. A soil property that also
//! leaves the bed alone, the particle–particle restitution, moves this
//! 600-particle bed's response less than its chaotic scatter does, so it
//! cannot be recovered tightly here.

mod common;

use common::{assert_png, cosim, describe, out_dir, run_ok, summary};
use std::path::Path;

const SCENE: &str = "configs/sphere_drop_small.toml";
/// The fitted key: the sphere's vertical velocity at the start [m/s].
const KEY: &str = "bodies[0].velocity[2]";
/// The drop velocity the target is made with [m/s].
const TRUTH: f64 = -1.8;
/// The search range (its middle, −2.3 m/s, is where the search starts).
const LOW: f64 = -3.0;
const HIGH: f64 = -1.6;

fn write_target(dir: &Path, truth_run: &Path) -> std::path::PathBuf {
    let s = summary(truth_run);
    let peak = s["peak_deceleration_g"].as_f64().unwrap();
    let duration = s["impact_duration_s"].as_f64().unwrap();
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("target.toml");
    std::fs::write(
        &path,
        format!(
            "peak_deceleration_g = {{ value = {peak}, sigma = 0.5 }}\nimpact_duration_s = {{ value = {duration}, sigma = 1e-3 }}\n"
        ),
    )
    .unwrap();
    path
}

#[test]
fn synthetic_truth_is_recovered_within_the_reported_uncertainty() {
    let truth_run = out_dir("calib-truth");
    run_ok(&[
        "run",
        SCENE,
        "--single",
        "--set",
        &format!("{KEY}={TRUTH}"),
        "-o",
        truth_run.to_str().unwrap(),
    ]);
    let work = out_dir("calib-target");
    let target = write_target(&work, &truth_run);
    let dir = out_dir("calib");
    let out = cosim(&[
        "calibrate",
        SCENE,
        "--target",
        target.to_str().unwrap(),
        "--param",
        &format!("{KEY}={LOW}..{HIGH}"),
        "--evaluations",
        "12",
        "-o",
        dir.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    let said = describe("cosim calibrate", &out);
    assert!(out.status.success(), "{said}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&format!("[1] search: {KEY}=")), "{said}");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("calibration.json")).unwrap())
            .unwrap();
    let p = &report["parameters"][0];
    assert_eq!(p["key"], KEY, "{report:#}");
    let fitted = p["value"].as_f64().unwrap();
    let sigma = p["sigma"].as_f64().expect("an uncertainty");
    let start = p["start"].as_f64().unwrap();
    println!("{KEY} fitted {fitted} ± {sigma} (truth {TRUTH}, start {start})");
    assert!(
        sigma > 0.0 && sigma < 0.2 * (HIGH - LOW),
        "1σ {sigma} is not a useful uncertainty on a range of {}\n{report:#}",
        HIGH - LOW
    );
    // The start is not already an answer: an optimiser that did not move
    // (or climbed) would fail the recovery below.
    assert!(
        (start - TRUTH).abs() > 2.0 * sigma,
        "start {start} lies within 2σ of the truth"
    );
    assert!(
        (fitted - TRUTH).abs() <= 2.0 * sigma,
        "fitted {fitted} ± {sigma} misses the truth {TRUTH} (2σ)\n{report:#}\n{said}"
    );
    assert!(report["chi2"].as_f64().unwrap() < 4.0, "{report:#}");

    let csv = std::fs::read_to_string(dir.join("evaluations.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines[0].starts_with("evaluation,phase,bodies[0].velocity[2],"),
        "{csv}"
    );
    assert!(lines[0].contains("impact_duration_s") && lines[0].ends_with("chi2,status,error"));
    let evaluations = report["evaluations"].as_u64().unwrap() as usize;
    assert_eq!(lines.len(), evaluations + 1, "{csv}");
    assert!(report["search_evaluations"].as_u64().unwrap() <= 12);
    assert_eq!(lines.iter().filter(|l| l.contains(",jacobian,")).count(), 2);
    assert_png(&dir.join("calibration.png"));

    let calibrated = dir.join("calibrated.toml");
    let text = std::fs::read_to_string(&calibrated).unwrap();
    assert!(text.contains(&format!("{fitted}]")), "{text}");
    run_ok(&["validate", calibrated.to_str().unwrap()]);
}

/// Runs `cosim calibrate` with `param` and `target_text`; asserts it is
/// refused (exit 2) naming `expected`, and that no evaluation ran.
fn refused(param: &str, target_text: &str, expected: &str) {
    let work = out_dir("calib-refused");
    std::fs::create_dir_all(&work).unwrap();
    let target = work.join("target.toml");
    std::fs::write(&target, target_text).unwrap();
    let dir = work.join("out");
    let out = cosim(&[
        "calibrate",
        SCENE,
        "--target",
        target.to_str().unwrap(),
        "--param",
        param,
        "-o",
        dir.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    let said = describe(&format!("calibrate --param {param}"), &out);
    assert_eq!(out.status.code(), Some(2), "{said}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(expected),
        "{said}"
    );
    assert!(!dir.join("eval-1").exists(), "a run started: {said}");
}

#[test]
fn bad_input_is_refused_by_name_before_any_run() {
    let good = "rebound_velocity_m_s = { value = 0.5, sigma = 0.01 }\n";
    refused("interactions[0].stickiness=0..1", good, "stickiness");
    refused("restitution=0.9..0.3", good, "the range 0.9..0.3 is empty");
    refused("restitution=0.5..1.5", good, "restitution=1.5");
    refused(
        "restitution=0.5..0.9",
        "peak_g = { value = 10.0, sigma = 1.0 }\n",
        "unknown metric \"peak_g\"",
    );
    refused(
        "restitution=0.5..0.9",
        "rebound_velocity_m_s = { value = 0.5, sigma = -1.0 }\n",
        "rebound_velocity_m_s.sigma",
    );
}
