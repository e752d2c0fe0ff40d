//! One-way coupling reproduces two-way coupling: the flagship shell driven at
//! the velocity history of a two-way run feels the same contact force.

mod common;

use common::{csv_columns, no_run_files, out_dir, run_ok, summary};
use std::path::Path;

/// `(t, upward contact force)` of the impacting body from impact.csv.
fn force_history(dir: &Path) -> Vec<(f64, f64)> {
    let c = csv_columns(&dir.join("impact.csv"), &["t_s", "contact_force_n"]);
    c[0].iter().copied().zip(c[1].iter().copied()).collect()
}

/// Writes `t, vx, vy, vz` of body 0 from a run's bodies.csv, starting with
/// the initial velocity at t = 0.
fn write_velocity_csv(run: &Path, v0: [f64; 3], path: &Path) {
    let text = std::fs::read_to_string(run.join("bodies.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, vx, vy, vz) = (col("t"), col("shell_vx"), col("shell_vy"), col("shell_vz"));
    let mut out = format!("t,vx,vy,vz\n0,{},{},{}\n", v0[0], v0[1], v0[2]);
    for l in lines {
        let v: Vec<&str> = l.split(',').collect();
        out.push_str(&format!("{},{},{},{}\n", v[t], v[vx], v[vy], v[vz]));
    }
    std::fs::write(path, out).unwrap();
}

#[test]
fn the_prescribed_shell_feels_the_two_way_force_history() {
    let duration = "duration=0.014";
    let two_way = out_dir("two-way");
    run_ok(&[
        "run",
        "configs/hemisphere_drop.toml",
        "-o",
        two_way.to_str().unwrap(),
        "--set",
        duration,
    ]);
    let csv = two_way.join("velocity.csv");
    write_velocity_csv(&two_way, [0.0, 0.0, -34.97], &csv);
    let one_way = out_dir("one-way");
    run_ok(&[
        "run",
        "configs/hemisphere_prescribed.toml",
        "-o",
        one_way.to_str().unwrap(),
        "--set",
        duration,
        "--set",
        &format!("bodies[0].motion.velocity_csv={:?}", csv.to_str().unwrap()),
    ]);
    assert!(
        !one_way.join("multibody.log").exists(),
        "the one-way scene started a multibody process"
    );
    let (a, b) = (force_history(&two_way), force_history(&one_way));
    assert_eq!(a.len(), b.len());
    let peak = a.iter().map(|s| s.1).fold(0.0, f64::max);
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| {
            assert_eq!(x.0, y.0);
            (x.1 - y.1).abs()
        })
        .fold(0.0, f64::max);
    let (sa, sb) = (summary(&two_way), summary(&one_way));
    let (pa, pb) = (
        sa["peak_deceleration_g"].as_f64().unwrap(),
        sb["peak_deceleration_g"].as_f64().unwrap(),
    );
    eprintln!(
        "one-way vs two-way: peak {pb:.2} g vs {pa:.2} g, worst force difference {:.3} % of the peak",
        100.0 * worst / peak
    );
    // Same body path to within the trapezoidal integration of the sampled
    // velocity (~1e-5 m against overlaps of centimetres).
    assert!((pb - pa).abs() / pa < 0.01, "peak {pb} g vs {pa} g");
    assert!(
        worst / peak < 0.03,
        "worst force difference {worst} N of {peak} N"
    );
    let frames = std::fs::read_to_string(one_way.join("bodies.pvd")).unwrap();
    assert!(
        frames.matches("<DataSet").count() >= 2
            && one_way.join("bodies/bodies_000000.vtp").exists(),
        "the shell's ParaView frames are missing"
    );
    no_run_files(&two_way);
    no_run_files(&one_way);
    for d in [two_way, one_way] {
        let _ = std::fs::remove_dir_all(d);
    }
}
