//! A bed of clumps generates and runs end to end:
//! `configs/sphere_drop_clumps.toml` (dimers and tetrahedra) from a fresh
//! bed cache completes, and the console reports the bed's clumps.

mod common;

use common::{out_dir, run_with_fresh_bed, summary};

#[test]
fn a_clump_bed_generates_and_runs() {
    let dir = out_dir("clump-scene");
    let out = run_with_fresh_bed("configs/sphere_drop_clumps.toml", &dir);
    let console = String::from_utf8_lossy(&out.stderr);
    assert!(console.contains("bed: 400 particles"), "{console}");
    let summary = summary(&dir);
    assert_eq!(summary["status"], "completed", "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(dir.with_extension("beds"));
}
