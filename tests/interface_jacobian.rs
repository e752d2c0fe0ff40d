//! `coupling.interface_jacobian` on the small scene: the DEM side's
//! Jacobian reaches the multibody side and changes the run, and a scheme
//! that cannot use it is refused naming the key. (How close either run is
//! to the finest one is `cosim study`'s `interface_jacobian` rows.)

mod common;

use common::{cosim_run_with, describe, metric, out_dir, relative, summary};

const SCENE: &str = "configs/sphere_drop_small.toml";

fn run(tag: &str, sets: &[&str]) -> serde_json::Value {
    let dir = out_dir(tag);
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let out = cosim_run_with(SCENE, &dir, &sets);
    assert!(out.status.success(), "{}", describe(tag, &out));
    let s = summary(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    s
}

#[test]
fn the_jacobian_reaches_the_multibody_side_and_changes_the_run() {
    // Serial at 2e-4 s with and without the Jacobian: both complete, and
    // the linearised wrench changes the impact (an ignored Jacobian would
    // leave it bitwise the same).
    let plain = run("plain", &["coupling.interval=2e-4"]);
    let jacobian = run(
        "jacobian",
        &["coupling.interval=2e-4", "coupling.interface_jacobian=true"],
    );
    for key in ["peak_deceleration_g", "rebound_velocity_m_s"] {
        let (p, j) = (metric(&plain, key), metric(&jacobian, key));
        eprintln!("{key}: serial {p}, serial+Jacobian {j}");
        assert!(j.is_finite() && relative(j, p) > 1e-3, "{key}: {j} vs {p}");
    }
}

#[test]
fn the_parallel_scheme_refuses_the_jacobian_naming_the_key() {
    let dir = out_dir("refused");
    let sets = [
        "coupling.scheme=parallel".to_string(),
        "coupling.interface_jacobian=true".to_string(),
    ];
    let out = cosim_run_with(SCENE, &dir, &sets);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{}", describe("refused", &out));
    assert!(
        err.contains("coupling.interface_jacobian") && err.contains("serial"),
        "{err}"
    );
}
