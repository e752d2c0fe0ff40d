//! The driven-wheel scenes (`configs/wheel_slip.toml`, two-way, and
//! `configs/wheel_slip_one_way.toml`) on their `ci` preset: they validate
//! and run, write `wheel.csv` and the steady means, and the means obey
//! what any rigid wheel in a dissipative soil must:
//! * two-way, the load is carried: at steady sinkage the mean vertical soil
//!   force is the dead load (hub and wheel weight, 4.905 N), and the
//!   drivers hold the set slip;
//! * the drawbar pull rises with slip (Wong–Reece: thrust grows with the
//!   shear displacement under the rim, i.e. with slip, towards μW), from
//!   negative at free rolling (s = 0, motion resistance only) to positive
//!   at s = 0.4, by more than 3 standard errors of the two means;
//! * the wheel feeds power into the soil: the motor's power T ω exceeds
//!   the useful power DP v (T ω − DP v is what the soil dissipates or
//!   carries away, > 0 in the mean at steady state);
//! * one-way, the prescribed wheel runs at the sinkage its plunge sets.

mod common;

use common::{cosim, describe, no_run_files, out_dir, run_ok, summary};
use std::path::Path;

const TWO_WAY: &str = "configs/wheel_slip.toml";
const ONE_WAY: &str = "configs/wheel_slip_one_way.toml";

/// Runs a wheel scene on its CI preset at slip `slip` into a new folder.
fn run_at(scene: &str, slip: &str, tag: &str) -> std::path::PathBuf {
    let dir = out_dir(tag);
    run_ok(&[
        "run",
        scene,
        "--preset",
        "ci",
        "-o",
        dir.to_str().unwrap(),
        "--set",
        &format!("wheel.slip={slip}"),
    ]);
    no_run_files(&dir);
    dir
}

fn figure(dir: &Path, key: &str) -> f64 {
    summary(dir)[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing from {}", dir.join("summary.json").display()))
}

/// (mean, its standard error) of a steady figure.
fn mean_se(dir: &Path, key: &str) -> (f64, f64) {
    (figure(dir, key), figure(dir, &format!("{key}_se")))
}

/// Mean motor power minus mean useful power, T ω − DP v \[W\].
fn power_into_soil(dir: &Path, slip: f64) -> f64 {
    let (omega, radius) = (4.0, 0.05);
    let v = omega * radius * (1.0 - slip);
    figure(dir, "wheel_driving_torque_n_m") * omega - figure(dir, "wheel_drawbar_pull_n") * v
}

#[test]
fn both_wheel_scenes_validate_and_bad_values_are_refused_by_key() {
    for scene in [TWO_WAY, ONE_WAY] {
        run_ok(&["validate", scene]);
        run_ok(&["validate", scene, "--preset", "ci"]);
    }
    for (set, key) in [
        ("wheel.slip=1.5", "wheel.slip: must be in [0, 1]"),
        ("wheel.slip=-0.2", "wheel.slip: must be in [0, 1]"),
        (
            "wheel.angular_velocity=0.0",
            "wheel.angular_velocity: must be > 0",
        ),
        ("wheel.radius=-0.05", "wheel.radius: must be > 0"),
    ] {
        let out = cosim(&["validate", TWO_WAY, "--set", set])
            .output()
            .unwrap();
        let text = describe(set, &out);
        assert_eq!(out.status.code(), Some(2), "{text}");
        assert!(text.contains(key), "{text}");
        let dir = out_dir("refused");
        let out = cosim(&["run", TWO_WAY, "-o", dir.to_str().unwrap(), "--set", set])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", describe(set, &out));
        assert!(
            !dir.join("bodies.csv").exists(),
            "a refused run wrote output"
        );
    }
}

/// The two-way wheel's steady figures at one slip: it carries its dead
/// load, the drivers hold the slip, it sinks in without reaching its axle,
/// and it feeds power into the soil.
fn check_loaded_wheel(dir: &Path, slip: f64) {
    let c = common::csv_columns(
        &dir.join("wheel.csv"),
        &["t", "drawbar_pull_n", "driving_torque_n_m", "sinkage_m"],
    );
    assert!(c[0].len() > 200, "wheel.csv has {} rows", c[0].len());
    let load = 0.5 * 9.81;
    let (fz, fz_se) = mean_se(dir, "wheel_vertical_force_n");
    assert!(
        (fz - load).abs() < 0.05 * load + 3.0 * fz_se,
        "s = {slip}: mean vertical soil force {fz} N (se {fz_se}) against the dead load {load} N"
    );
    let sinkage = figure(dir, "wheel_sinkage_m");
    assert!(
        sinkage > 0.0 && sinkage < 0.05,
        "s = {slip}: sinkage {sinkage} m"
    );
    let measured = figure(dir, "wheel_measured_slip");
    assert!(
        (measured - slip).abs() < 1e-3,
        "measured slip {measured} against {slip}"
    );
    let p = power_into_soil(dir, slip);
    assert!(p > 0.0, "s = {slip}: T ω − DP v = {p} W");
}

#[test]
fn the_loaded_wheel_pulls_harder_at_higher_slip() {
    let (low, high) = (0.0, 0.4);
    let a = run_at(TWO_WAY, &low.to_string(), "two-way-low");
    let b = run_at(TWO_WAY, &high.to_string(), "two-way-high");
    check_loaded_wheel(&a, low);
    check_loaded_wheel(&b, high);
    let (dp_a, se_a) = mean_se(&a, "wheel_drawbar_pull_n");
    let (dp_b, se_b) = mean_se(&b, "wheel_drawbar_pull_n");
    let scatter = (se_a * se_a + se_b * se_b).sqrt();
    assert!(
        dp_b - dp_a > (3.0 * scatter).max(0.5),
        "drawbar pull {dp_a} N (se {se_a}) at s = {low}, {dp_b} N (se {se_b}) at s = {high}"
    );
    // A free-rolling wheel (s = 0) is resisted (negative drawbar pull) and
    // needs only a small torque: the motion resistance's moment.
    assert!(dp_a < 0.0, "s = 0: drawbar pull {dp_a} N");
}

#[test]
fn the_prescribed_wheel_runs_at_its_set_sinkage() {
    let slip = 0.4;
    let dir = run_at(ONE_WAY, &slip.to_string(), "one-way");
    assert!(
        !dir.join("multibody.log").exists(),
        "the one-way scene started a multibody process"
    );
    // Plunged 17 mm from 0.117 m: the rim at 0.050 m, below the free surface.
    let surface = figure(&dir, "bed_surface_height");
    let sinkage = figure(&dir, "wheel_sinkage_m");
    let set = surface - (0.117 - 0.017 - 0.05);
    assert!(
        (sinkage - set).abs() < 1e-9,
        "sinkage {sinkage} m, set {set} m"
    );
    assert!(figure(&dir, "wheel_sinkage_m_se") < 1e-9);
    let torque = figure(&dir, "wheel_driving_torque_n_m");
    assert!(torque > 0.0, "driving torque {torque} N·m");
    let fz = figure(&dir, "wheel_vertical_force_n");
    assert!(fz > 0.0, "vertical soil force {fz} N");
    let p = power_into_soil(&dir, slip);
    assert!(p > 0.0, "T ω − DP v = {p} W");
}
