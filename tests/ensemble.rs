//! `cosim run --seeds` end to end on the small sphere-drop scene: one child
//! run per bed seed, the table, the statistics and the plot; a seed that
//! cannot run is recorded while the others go on; bad seed lists are
//! refused before anything runs.

mod common;

use common::{assert_png, cosim, describe, no_run_files, out_dir, repo, summary};

/// The sphere meets the bed at about 17 ms and its pulse peaks at 34–41 ms
/// and ends before 60 ms on seeds 1–3 (the scene runs 150 ms).
const SHORT: &str = "duration=0.06";

fn small_scene() -> String {
    repo()
        .join("configs/sphere_drop_small.toml")
        .display()
        .to_string()
}

/// Three seeds: three folders, each its own run with its own bed; the
/// ensemble's mean is the mean of their peaks, and the peaks differ.
#[test]
fn three_seeds_give_three_runs_and_their_statistics() {
    let dir = out_dir("ensemble");
    let out = cosim(&[
        "run",
        &small_scene(),
        "--seeds",
        "1..3",
        "--set",
        SHORT,
        "-o",
        dir.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    let text = describe("cosim run --seeds 1..3", &out);
    assert!(out.status.success(), "{text}");
    let mut peaks = Vec::new();
    for seed in 1..=3u64 {
        let sdir = dir.join(format!("seed-{seed}"));
        let s = summary(&sdir);
        assert_eq!(s["status"], "completed", "seed {seed}: {s}");
        peaks.push(s["peak_deceleration_g"].as_f64().unwrap());
        let resolved: serde_json::Value =
            serde_json::from_slice(&std::fs::read(sdir.join("scene.resolved.json")).unwrap())
                .unwrap();
        assert_eq!(resolved["bed"]["seed"], seed, "seed {seed}'s scene");
        no_run_files(&sdir);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr
                .lines()
                .any(|l| l.contains(&format!("seed {seed}: peak")) && l.contains(" s")),
            "no line for seed {seed}: {text}"
        );
    }
    assert!(
        peaks[0] != peaks[1] && peaks[1] != peaks[2] && peaks[0] != peaks[2],
        "three beds, three peaks: {peaks:?}"
    );

    let csv = std::fs::read_to_string(dir.join("ensemble.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4, "header and 3 rows:\n{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    for col in [
        "seed",
        "status",
        "peak_deceleration_g",
        "time_of_peak_s",
        "rebound_velocity_m_s",
        "impact_duration_s",
        "max_penetration_m",
        "impulse_n_s",
        "velocity_change_m_s",
        "velocity_change_from_force_m_s",
        "pulse_complete",
        "bed_interior_packing_fraction",
        "wall_time_s",
        "error",
    ] {
        assert!(header.contains(&col), "no column {col}: {}", lines[0]);
    }
    let peak_col = header
        .iter()
        .position(|h| *h == "peak_deceleration_g")
        .unwrap();
    for (row, (seed, peak)) in lines[1..].iter().zip((1..=3).zip(&peaks)) {
        let cells: Vec<&str> = row.split(',').collect();
        assert_eq!(cells[0], seed.to_string(), "{row}");
        assert_eq!(cells[1], "completed", "{row}");
        assert_eq!(cells[peak_col].parse::<f64>().unwrap(), *peak, "{row}");
    }

    let s = summary(&dir);
    assert_eq!(s["status"], "completed", "{s}");
    assert_eq!(s["seeds"], serde_json::json!([1, 2, 3]));
    let peak = &s["metrics"]["peak_deceleration_g"];
    assert_eq!(peak["n"], 3, "{peak}");
    let mean = peaks.iter().sum::<f64>() / 3.0;
    let got = peak["mean"].as_f64().unwrap();
    assert!((got - mean).abs() <= 1e-12 * mean, "{got} vs {mean}");
    let sd = (peaks.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert!(
        (peak["sd"].as_f64().unwrap() - sd).abs() <= 1e-9 * sd,
        "{peak}"
    );
    let half = 4.302_652_73 * sd / 3f64.sqrt();
    let got_half = peak["ci95_half_width"].as_f64().unwrap();
    assert!((got_half - half).abs() <= 1e-8 * half, "{peak}");
    assert!((peak["ci95_low"].as_f64().unwrap() - (mean - got_half)).abs() < 1e-9 * mean);
    for m in [
        "time_of_peak_s",
        "impact_duration_s",
        "max_penetration_m",
        "impulse_n_s",
    ] {
        assert_eq!(s["metrics"][m]["n"], 3, "{m}: {s}");
    }
    assert_png(&dir.join("ensemble_deceleration.png"));

    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = format!(
        "peak deceleration {:.1} g ± {:.1} % (95 %, n = 3)",
        mean,
        100.0 * got_half / mean
    );
    assert!(stdout.contains(&line), "no line {line:?}: {text}");
}

/// A seed whose folder cannot be made is recorded with its error; the
/// other seed still runs, the table has both rows and the ensemble exits 1.
#[test]
fn a_seed_that_cannot_run_is_recorded_and_the_others_go_on() {
    let dir = out_dir("ensemble-fail");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("seed-9"), "a file where the seed's folder goes").unwrap();
    let out = cosim(&[
        "run",
        &small_scene(),
        "--seeds",
        "9,1",
        "--set",
        SHORT,
        "-o",
        dir.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    let text = describe("cosim run --seeds 9,1", &out);
    assert_eq!(out.status.code(), Some(1), "{text}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("1 of 2 seeds did not complete") && stderr.contains("seed 9 refused"),
        "{text}"
    );
    assert_eq!(summary(&dir.join("seed-1"))["status"], "completed");
    let csv = std::fs::read_to_string(dir.join("ensemble.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{csv}");
    assert!(
        rows[0].starts_with("9,refused,") && rows[0].contains("cannot create"),
        "{csv}"
    );
    assert!(rows[1].starts_with("1,completed,"), "{csv}");
    let s = summary(&dir);
    assert_eq!(s["status"], "failed", "{s}");
    assert_eq!(s["seeds_completed"], serde_json::json!([1]));
    let peak = &s["metrics"]["peak_deceleration_g"];
    assert_eq!(peak["n"], 1, "{peak}");
    assert!(peak["ci95_half_width"].is_null(), "{peak}");
    assert!(peak["note"]
        .as_str()
        .unwrap()
        .contains("no standard deviation"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("n = 1: no interval"), "{text}");
}

/// Bad seed lists and conflicting keys are refused by name, exit 2, before
/// any run (no output folder).
#[test]
fn bad_seed_lists_are_refused_before_anything_runs() {
    let pendulum = repo().join("configs/pendulum.toml").display().to_string();
    for (args, wanted) in [
        (vec!["--seeds", "3..1"], "runs backwards"),
        (vec!["--seeds", "1,x"], "\"x\" is not a bed seed"),
        (vec!["--seeds", "-2"], "is not a bed seed"),
        (vec!["--seeds", "1,2,1"], "seed 1 is listed twice"),
        (
            vec!["--seeds", "1..2", "--set", "bed.seed=4"],
            "--set bed.seed=4",
        ),
        (vec!["--seeds", "1", "--single"], "cannot be used with"),
    ] {
        let dir = out_dir("ensemble-refused");
        let mut all = vec!["run".to_string(), small_scene()];
        all.extend(args.iter().map(|a| a.to_string()));
        all.push("-o".into());
        all.push(dir.display().to_string());
        let refs: Vec<&str> = all.iter().map(String::as_str).collect();
        let out = cosim(&refs).output().unwrap();
        let text = describe(&format!("cosim {refs:?}"), &out);
        assert_eq!(out.status.code(), Some(2), "{text}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(wanted),
            "wanted {wanted:?}: {text}"
        );
        assert!(!dir.exists(), "{} was created: {text}", dir.display());
    }
    let dir = out_dir("ensemble-no-bed");
    let out = cosim(&[
        "run",
        &pendulum,
        "--seeds",
        "1..2",
        "-o",
        dir.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    let text = describe("cosim run pendulum --seeds 1..2", &out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("needs a scene with a [bed] section"),
        "{text}"
    );
    assert!(!dir.exists());
}
