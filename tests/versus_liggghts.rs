//! `cosim bench dem --versus liggghts`: refused with the Debian package
//! named where LIGGGHTS is missing; where it is installed, both codes step
//! the same small bed and count the same contacts per particle (the
//! fairness of the comparison). Times are printed, never asserted.

mod common;

use common::{cosim, describe, out_dir};
use std::path::Path;

/// Whether `name` is an executable on PATH.
fn on_path(name: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|p| {
        std::env::split_paths(&p).any(|d| {
            use std::os::unix::fs::PermissionsExt;
            std::fs::metadata(d.join(name))
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
    })
}

/// The last line of a successful `--versus` run, parsed.
fn versus(particles: &str, threads: &str, steps: &str, cache: &Path) -> serde_json::Value {
    let args = [
        "bench",
        "dem",
        "--particles",
        particles,
        "--threads",
        threads,
        "--steps",
        steps,
        "--versus",
        "liggghts",
        "--cache",
        cache.to_str().unwrap(),
    ];
    let out = cosim(&args).output().unwrap();
    let what = describe(&format!("cosim {}", args.join(" ")), &out);
    assert!(out.status.success(), "{what}");
    println!("{}", String::from_utf8_lossy(&out.stdout));
    let stdout = String::from_utf8(out.stdout).unwrap();
    serde_json::from_str(stdout.lines().last().unwrap()).unwrap_or_else(|e| panic!("{e}: {what}"))
}

#[test]
fn a_missing_liggghts_is_refused_naming_the_debian_package_before_any_bed_is_made() {
    let dir = out_dir("versus-missing");
    let (empty_path, cache) = (dir.join("bin"), dir.join("beds"));
    std::fs::create_dir_all(&empty_path).unwrap();
    let out = cosim(&[
        "bench",
        "dem",
        "--particles",
        "500",
        "--steps",
        "5",
        "--versus",
        "liggghts",
        "--cache",
        cache.to_str().unwrap(),
    ])
    .env("PATH", &empty_path)
    .output()
    .unwrap();
    let what = describe("cosim bench dem --versus liggghts with an empty PATH", &out);
    assert!(!out.status.success(), "{what}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("LIGGGHTS is not installed"), "{what}");
    assert!(err.contains("apt-get install liggghts"), "{what}");
    assert!(!cache.exists(), "a bed was prepared first: {what}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Largest relative difference allowed between the two codes' contacts
/// per particle after the timed steps. Both start from the same positions,
/// so they count the same contacts at first; over 50 steps of a settled
/// bed they drift apart by far less (LIGGGHTS starts without our
/// tangential history, and the laws differ in details).
const CONTACTS_TOLERANCE: f64 = 0.02;

#[test]
fn both_codes_step_the_same_bed_and_count_the_same_contacts() {
    if !on_path("liggghts") && !on_path("lmp_auto") {
        println!(
            "skipped: LIGGGHTS is not installed (Debian: apt-get install liggghts); \
             .ci/run installs it where it runs as root"
        );
        return;
    }
    let dir = out_dir("versus-e2e");
    let cache = dir.join("beds");
    let mut threads = vec!["1"];
    if on_path("mpirun") {
        threads.push("2");
    } else {
        println!("two processes skipped: no mpirun on PATH (Debian: openmpi-bin)");
    }
    for t in threads {
        let r = versus("500", t, "50", &cache);
        let ours = &r["cosim"];
        let peer = &r["liggghts"];
        assert_eq!(r["particles"], 500, "{r}");
        assert_eq!(peer["steps"], 50, "{r}");
        assert_eq!(peer["processes"].as_u64(), Some(t.parse().unwrap()), "{r}");
        for us in [
            &ours["us_per_particle_step"],
            &peer["us_per_particle_step"],
            &r["ratio"],
        ] {
            let us = us.as_f64().unwrap_or(f64::NAN);
            assert!(us.is_finite() && us > 0.0, "{r}");
        }
        let z_ours = ours["coordination_number"].as_f64().unwrap();
        let z_peer = peer["coordination_number"].as_f64().unwrap();
        assert!(
            z_ours > 2.0,
            "a settled bed has several contacts per particle: {r}"
        );
        assert!(
            (z_peer - z_ours).abs() <= CONTACTS_TOLERANCE * z_ours,
            "contacts per particle differ by more than {CONTACTS_TOLERANCE}: {r}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
