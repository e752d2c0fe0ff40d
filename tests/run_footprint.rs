//! A run footprint keeps the soil that matters: the flagship shell hitting a
//! 1.2 m square cut from its 2.4 m bed feels the same force up to the peak as
//! on the whole bed, because within the pulse no disturbance from the new
//! side walls reaches the soil the shell touches.

mod common;

use common::{csv_columns, out_dir, run_ok, summary};

#[test]
fn a_bed_cut_to_the_run_footprint_gives_the_whole_beds_peak() {
    let run = |tag: &str, extra: &[&str]| {
        let dir = out_dir(tag);
        let mut args = vec![
            "run",
            "configs/hemisphere_drop.toml",
            "-o",
            dir.to_str().unwrap(),
            "--set",
            "duration=0.0095",
            "--set",
            "dem.snapshot_interval=1.0",
        ];
        args.extend_from_slice(extra);
        run_ok(&args);
        dir
    };
    let whole = run("footprint-whole", &[]);
    let cut = run(
        "footprint-cut",
        &["--set", "bed.run_footprint=[[-0.6,-0.6],[0.6,0.6]]"],
    );
    let (sw, sc) = (summary(&whole), summary(&cut));
    let particles = |s: &serde_json::Value| s["particles"].as_f64().unwrap();
    // The 0.36 m² of 5.76 m² keeps a quarter of the particles (fewer at the
    // new walls), all lying wholly inside.
    let kept = particles(&sc) / particles(&sw);
    assert!(kept > 0.2 && kept < 0.25, "kept {kept} of the particles");
    let peak = |s: &serde_json::Value| s["peak_deceleration_g"].as_f64().unwrap();
    let (pw, pc) = (peak(&sw), peak(&sc));
    eprintln!("peak: whole bed {pw} g, cut bed {pc} g; kept {kept:.3} of the particles");
    // Bitwise-different runs (the cut changes the contact order at the new
    // walls), the same peak to rounding: a cut that moved or lost soil near
    // the shell, or walls overlapping the kept particles, would move it by
    // per cents.
    assert!((pc - pw).abs() / pw < 1e-5, "peak {pc} g against {pw} g");
    let force = |d: &std::path::Path| csv_columns(&d.join("impact.csv"), &["contact_force_n"]);
    let (fw, fc) = (force(&whole), force(&cut));
    let worst = fw[0]
        .iter()
        .zip(&fc[0])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let top = fw[0].iter().copied().fold(0.0, f64::max);
    assert!(worst / top < 1e-4, "force differs by {worst} N of {top} N");
}
