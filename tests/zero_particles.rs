//! Zero particles where they mean nothing are refused with a message that
//! names the setting: a run footprint that keeps no particle of the bed (it
//! killed the DEM server with SIGSEGV), a benchmark of no particles or no
//! steps (it exited 139).

mod common;

use common::{alive, cosim, describe, no_run_files, out_dir, spawned_pid, summary};

/// Regression: a footprint that keeps no particle of the bed killed the DEM
/// server with SIGSEGV in its lane kernel. The run now stops at start-up
/// with an error naming the key and what it keeps, exits non-zero, and
/// leaves no process and no shared memory behind.
#[test]
fn a_footprint_that_keeps_no_particle_is_refused_naming_the_key() {
    let dir = out_dir("footprint-empty");
    let out = cosim(&[
        "run",
        "configs/sphere_drop_small.toml",
        "-o",
        dir.to_str().unwrap(),
        "--set",
        "bed.run_footprint=[[0.0,0.0],[0.001,0.001]]",
    ])
    .output()
    .unwrap();
    let what = describe("cosim run with an empty footprint", &out);
    assert!(!out.status.success(), "{what}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "bed.run_footprint = [[0, 0], [0.001, 0.001]] keeps 0 of the bed's 600 particles"
        ),
        "{what}"
    );
    assert!(!err.contains("signal"), "{what}");
    for role in ["dem", "multibody"] {
        let pid = spawned_pid(&dir, role).unwrap_or_else(|| panic!("no {role} server: {what}"));
        assert!(!alive(pid), "the {role} server (pid {pid}) is left: {what}");
    }
    assert_eq!(summary(&dir)["status"], "failed", "{what}");
    no_run_files(&dir);
}

/// Refused by the argument parser (exit 2), before any bed is touched (the
/// cache folder does not exist).
#[test]
fn a_benchmark_of_no_particles_or_no_steps_is_refused_naming_the_flag() {
    for (flag, value) in [("--particles", "0"), ("--steps", "0")] {
        let out = cosim(&[
            "bench",
            "dem",
            flag,
            value,
            "--cache",
            "/nonexistent-bed-cache",
        ])
        .output()
        .unwrap();
        let what = describe(&format!("cosim bench dem {flag} {value}"), &out);
        assert_eq!(out.status.code(), Some(2), "{what}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("invalid value '0' for '{flag}"))
                && err.contains("must be at least 1"),
            "{what}"
        );
    }
}
