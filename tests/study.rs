//! `cosim study`: the speed–accuracy table on the small scene (`--quick`),
//! its reuse of completed settings, and the presets' rows.

mod common;

use common::{out_dir, repo, run_ok};
use std::path::{Path, PathBuf};

fn rows(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("study.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&text)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

fn scene_copy() -> PathBuf {
    let dir = out_dir("study-scene");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scene.toml");
    std::fs::copy(repo().join("configs/sphere_drop_small.toml"), &path).unwrap();
    path
}

#[test]
fn a_quick_study_tabulates_every_knob_reuses_what_it_ran_and_adds_presets() {
    let dir = out_dir("study");
    let d = dir.to_str().unwrap();
    let plain = scene_copy();
    run_ok(&["study", plain.to_str().unwrap(), "--quick", "-o", d]);
    assert!(std::fs::metadata(dir.join("study.png")).unwrap().len() > 1000);
    let first = rows(&dir);
    let knobs: Vec<&str> = first.iter().map(|r| r["knob"].as_str().unwrap()).collect();
    for k in [
        "reference",
        "baseline",
        "dem_step",
        "coupling_interval",
        "particle_radius",
        "packing",
        "domain",
        "contact_model",
        "rolling",
        "cohesion",
        "interface_jacobian",
        "implicit",
        "scheme",
    ] {
        assert!(knobs.contains(&k), "no {k} row: {knobs:?}");
    }
    // The implicit row reports its runs per interval; the others none.
    for r in &first {
        let runs = r["coupling_iterations_mean"].as_f64();
        if r["knob"] == "implicit" && r["status"] == "completed" {
            assert!(runs.is_some_and(|n| n >= 1.0), "{r}");
        } else if r["knob"] != "implicit" {
            assert!(runs.is_none(), "{r}");
        }
    }
    assert_eq!(first[0]["knob"], "reference");
    assert_eq!(first[0]["max_error"].as_f64(), Some(0.0));
    for r in &first {
        if r["status"] == "completed" {
            assert!(r["max_error"].as_f64().is_some_and(f64::is_finite), "{r}");
            assert!(r["wall_time_s"].as_f64().unwrap() > 0.0, "{r}");
        }
    }
    // The scene's own steps against the finer reference: the peak agrees to
    // a few per cent (it would not with a broken integrator or coupling).
    let baseline = first.iter().find(|r| r["knob"] == "baseline").unwrap();
    let e = baseline["err_peak_deceleration"].as_f64().unwrap();
    assert!(e < 0.05, "baseline peak {e} from the reference");

    // Again into the same folder, now with a preset: every setting is
    // reused, only the preset runs.
    let text = std::fs::read_to_string(&plain).unwrap();
    std::fs::write(
        &plain,
        format!("{text}\n[presets.coarse]\n\"coupling.interval\" = 4e-4\n"),
    )
    .unwrap();
    let out = run_ok(&["study", plain.to_str().unwrap(), "--quick", "-o", d]);
    let err = String::from_utf8_lossy(&out.stderr);
    let completed = first.iter().filter(|r| r["status"] == "completed").count();
    assert_eq!(err.matches("reused").count(), completed, "{err}");
    let second = rows(&dir);
    assert_eq!(second.len(), first.len() + 1);
    // Completed rows come back unchanged; failed ones ran again.
    for (a, b) in first.iter().zip(&second) {
        if a["status"] == "completed" {
            assert_eq!(a, b);
        }
    }
    let preset = second.last().unwrap();
    assert_eq!(preset["knob"], "preset");
    assert_eq!(preset["setting"], "preset=coarse");
    assert_eq!(preset["status"], "completed", "{preset}");
    // Only the reference and the presets, both reused.
    let out = run_ok(&[
        "study",
        plain.to_str().unwrap(),
        "--quick",
        "--presets-only",
        "-o",
        d,
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("reused").count(), 2, "{err}");
    let third = rows(&dir);
    assert_eq!(third.len(), 2);
    assert_eq!(third[0], second[0]);
    assert_eq!(&third[1], preset);
    // `cosim collect` builds the same table from the folders the study ran.
    let table = std::fs::read(dir.join("study.csv")).unwrap();
    run_ok(&["collect", d]);
    assert_eq!(
        String::from_utf8_lossy(&std::fs::read(dir.join("study.csv")).unwrap()),
        String::from_utf8_lossy(&table)
    );
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(plain.parent().unwrap());
}

/// `--emit-slurm` writes one array task per setting and runs none.
#[test]
fn a_study_emits_one_slurm_task_per_setting_and_runs_nothing() {
    let dir = out_dir("study-slurm");
    let d = dir.to_str().unwrap();
    let scene = repo().join("configs/sphere_drop_small.toml");
    run_ok(&[
        "study",
        scene.to_str().unwrap(),
        "--quick",
        "--emit-slurm",
        d,
        "--cpus-per-task",
        "3",
    ]);
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plan.json")).unwrap()).unwrap();
    let jobs = plan["jobs"].as_array().unwrap();
    assert_eq!(jobs[0]["group"], "reference");
    let script = std::fs::read_to_string(dir.join("job.slurm")).unwrap();
    assert!(
        script.contains(&format!("#SBATCH --array=0-{}\n", jobs.len() - 1)),
        "{script}"
    );
    assert!(script.contains("#SBATCH --cpus-per-task=3\n"), "{script}");
    for j in jobs {
        let folder = j["folder"].as_str().unwrap();
        assert!(dir.join("scenes").join(format!("{folder}.toml")).is_file());
        assert!(!dir.join(folder).exists(), "{folder} was run");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// `--seeds`: the reference and each setting are ensembles; a row gives the
/// means with their intervals, the errors of the means, and the metrics
/// resolved from the reference; `cosim collect` rebuilds the same table.
#[test]
fn a_study_over_seeds_gives_means_with_intervals() {
    let plain = scene_copy();
    let text = std::fs::read_to_string(&plain)
        .unwrap()
        .replace("duration = 0.15", "duration = 0.06");
    std::fs::write(
        &plain,
        format!("{text}\n[presets.coarse]\n\"coupling.interval\" = 4e-4\n"),
    )
    .unwrap();
    let dir = out_dir("study-seeds");
    let d = dir.to_str().unwrap();
    run_ok(&[
        "study",
        plain.to_str().unwrap(),
        "--quick",
        "--presets-only",
        "--seeds",
        "1,2",
        "--jobs",
        "2",
        "-o",
        d,
    ]);
    let rows = rows(&dir);
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert_eq!(r["status"], "completed", "{r}");
        assert_eq!(r["seeds_completed"], 2, "{r}");
        let s = &r["statistics"]["peak_deceleration_g"];
        assert_eq!(s["mean"], r["peak_deceleration_g"], "{r}");
        assert!(s["ci95_low"].as_f64() < s["ci95_high"].as_f64(), "{r}");
    }
    assert_eq!(rows[0]["max_error"].as_f64(), Some(0.0));
    assert_eq!(rows[0]["resolved_from_reference"], "");
    assert!(rows[1]["max_error"].as_f64().is_some_and(f64::is_finite));
    let csv = std::fs::read_to_string(dir.join("study.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "peak_deceleration_g_sd",
        "impact_duration_s_ci95_high",
        "seeds_completed",
        "resolved_from_reference",
    ] {
        assert!(header.split(',').any(|h| h == col), "no {col}: {header}");
    }
    run_ok(&["collect", d]);
    assert_eq!(std::fs::read_to_string(dir.join("study.csv")).unwrap(), csv);
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(plain.parent().unwrap());
}
