//! A bed from a sieve curve generates and runs: `configs/sphere_drop_sieve.toml`
//! from a fresh bed cache writes `bed_grading.csv` (the realised mass passing
//! at each sieve against the target) and states the largest deviation and
//! the unmodelled fines on the console and in `summary.json`.

mod common;

use common::{csv_columns, out_dir, run_with_fresh_bed, summary};

#[test]
fn a_sieve_curve_bed_generates_runs_and_reports_its_grading() {
    let dir = out_dir("sieve-bed");
    let out = run_with_fresh_bed("configs/sphere_drop_sieve.toml", &dir);
    let console = String::from_utf8_lossy(&out.stderr);
    assert!(
        console.contains("grading against the sieve curve: largest deviation"),
        "{console}"
    );
    let summary = summary(&dir);
    assert_eq!(summary["status"], "completed");
    let g = csv_columns(
        &dir.join("bed_grading.csv"),
        &[
            "sieve_m",
            "target_passing_percent",
            "modelled_target_percent",
            "realised_passing_percent",
        ],
    );
    assert_eq!(g[0], [0.006, 0.008, 0.010, 0.012, 0.014]);
    assert_eq!(g[1], [0.0, 10.0, 40.0, 75.0, 100.0]);
    // Below the cutoff (8 mm) nothing is modelled; above it the target is
    // the curve less its 10 % of fines, renormalised.
    let expected = [0.0, 0.0, 100.0 / 3.0, 100.0 * 65.0 / 90.0, 100.0];
    for (k, e) in expected.iter().enumerate() {
        assert!((g[2][k] - e).abs() < 1e-9, "modelled target {:?}", g[2]);
    }
    // Some hundreds of spheres: each sieve within a few percentage points.
    for k in 0..5 {
        assert!(
            (g[3][k] - g[2][k]).abs() < 6.0,
            "realised {:?} against {:?}",
            g[3],
            g[2]
        );
    }
    // summary.json quotes the grading: the largest deviation over the
    // sieves, and the 10 % of the mass finer than the cutoff.
    let deviation = (0..5)
        .map(|k| (g[3][k] - g[2][k]).abs())
        .fold(0.0, f64::max);
    // serde_json reads floats back to within an ulp or so, not exactly.
    let quoted = summary["bed_grading_max_deviation_percent"]
        .as_f64()
        .unwrap_or(f64::NAN);
    assert!(
        (quoted - deviation).abs() <= 1e-12 * deviation,
        "{quoted} against {deviation} from bed_grading.csv: {summary}"
    );
    assert_eq!(
        summary["bed_unmodelled_mass_percent"].as_f64(),
        Some(10.0),
        "{summary}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(dir.with_extension("beds"));
}
