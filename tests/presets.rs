//! Presets: `[presets.NAME]` tables of overrides in a scene file, applied by
//! `cosim run --preset NAME` before `--set`, and checked by `cosim validate`.

mod common;

use common::{cosim, describe, out_dir, repo, run_ok, summary};
use std::path::PathBuf;

/// The small scene with presets appended, written to a fresh folder.
fn scene_with(presets: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/sphere_drop_small.toml")).unwrap();
    let dir = out_dir("preset-scene");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scene.toml");
    std::fs::write(&path, format!("{text}\n{presets}")).unwrap();
    path
}

const QUICK: &str = "[presets.quick]\n\"coupling.interval\" = 4e-4\nduration = 0.05\n";

#[test]
fn a_preset_sets_its_keys_and_an_explicit_set_wins() {
    let scene = scene_with(QUICK);
    let s = scene.to_str().unwrap();
    let out = run_ok(&["validate", s]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("preset quick: valid"), "{text}");

    let dir = out_dir("preset-run");
    let d = dir.to_str().unwrap();
    run_ok(&["run", s, "--preset", "quick", "-o", d]);
    let sm = summary(&dir);
    assert_eq!(sm["coupling_interval_s"].as_f64(), Some(4e-4), "{sm}");
    assert_eq!(sm["steps_total"].as_u64(), Some(125), "{sm}");

    let dir2 = out_dir("preset-set");
    let d2 = dir2.to_str().unwrap();
    run_ok(&[
        "run",
        s,
        "--preset",
        "quick",
        "--set",
        "coupling.interval=2e-4",
        "-o",
        d2,
    ]);
    let sm = summary(&dir2);
    assert_eq!(sm["coupling_interval_s"].as_f64(), Some(2e-4), "{sm}");
    assert_eq!(sm["steps_total"].as_u64(), Some(250), "{sm}");
    for x in [dir, dir2, scene.parent().unwrap().to_path_buf()] {
        let _ = std::fs::remove_dir_all(x);
    }
}

#[test]
fn an_unknown_preset_or_a_preset_with_a_bad_key_is_refused_naming_it() {
    let scene = scene_with(&format!("{QUICK}\n[presets.broken]\n\"dem.dtt\" = 1e-5\n"));
    let s = scene.to_str().unwrap();
    let out = cosim(&["run", s, "--preset", "nope"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", describe("run", &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no preset \"nope\"") && err.contains("broken, quick"),
        "{err}"
    );
    let out = cosim(&["run", s, "--preset", "broken"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", describe("run", &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("dtt"), "{err}");
    let out = cosim(&["validate", s]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", describe("validate", &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("preset \"broken\"") && err.contains("dtt"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(scene.parent().unwrap());
}
