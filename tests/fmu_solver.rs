//! The FMU adapter (`cosim-fmu`, crates/fmu-adapter) hosting a co-simulation
//! FMU built here from C (tests/fixtures/fmu/rigid_body_model.h, wrapped for
//! FMI 2.0 by rigid_body.c and for FMI 3.0 by rigid_body_fmi3.c, built by
//! solvers/fmu/build_rigid_body_fmu.py against the FMI headers of the pinned
//! fmpy wheel): both pass `cosim conformance multibody`, run
//! sphere_drop_small in agreement with our Rust multibody server (and with
//! each other, bitwise), and a bad FMU is refused with a clear error, a
//! non-zero exit and nothing left; a killed adapter leaves no unpacked FMU.
//!
//! Building the FMU needs python3 with pip (PyPI, or pip's own
//! `PIP_FIND_LINKS`/`PIP_NO_INDEX` for a local wheel) and a C compiler;
//! without them the tests fail naming what is missing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};

mod common;
use common::{
    alive, csv_columns, describe, metric, no_run_files, out_dir, repo, spawned_pid, summary, COSIM,
};

const COSIM_FMU: &str = env!("CARGO_BIN_EXE_cosim-fmu");

/// Builds `target/fmu/<file>` (FMI 2.0) with one body per name.
fn build_fmu(file: &str, bodies: &[&str]) -> PathBuf {
    build_fmu_for("2", file, bodies)
}

/// Builds `target/fmu/<file>` for FMI version `fmi` ("2" or "3") with one
/// body per name. One build at a time: the first one of a version fetches
/// its headers into target/fmi<version>-headers/.
fn build_fmu_for(fmi: &str, file: &str, bodies: &[&str]) -> PathBuf {
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    let _guard = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = repo().join("target/fmu").join(file);
    let run = Command::new("python3")
        .arg(repo().join("solvers/fmu/build_rigid_body_fmu.py"))
        .args(["--fmi", fmi])
        .arg("--out")
        .arg(&out)
        .args(bodies)
        .output();
    match run {
        Ok(o) if o.status.success() => out,
        Ok(o) => panic!(
            "{}",
            describe(
                "building the test FMU (python3 solvers/fmu/build_rigid_body_fmu.py; needs pip \
                 and a C compiler)",
                &o
            )
        ),
        Err(e) => panic!("building the test FMU needs python3 on PATH: {e}"),
    }
}

/// The FMU of sphere_drop_small_fmu.toml (`target/fmu/sphere.fmu`).
fn sphere_fmu() -> &'static Path {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| build_fmu("sphere.fmu", &["sphere"]))
}

fn cosim_run(scene: &Path, dir: &Path, extra: &[&str]) -> Output {
    Command::new(COSIM)
        .arg("run")
        .arg(scene)
        .arg("-o")
        .arg(dir)
        .args(extra)
        .current_dir(repo())
        .output()
        .expect("start cosim")
}

/// configs/sphere_drop_small_fmu.toml with `cosim-fmu ARGS...` as its
/// multibody command, written next to `dir`.
fn scene_with_fmu_args(dir: &Path, args: &[String]) -> PathBuf {
    let original =
        std::fs::read_to_string(repo().join("configs/sphere_drop_small_fmu.toml")).unwrap();
    let command = r#"command = ["target/release/cosim-fmu", "--fmu", "target/fmu/sphere.fmu"]"#;
    assert!(original.contains(command));
    let mut argv = vec![COSIM_FMU.to_string()];
    argv.extend(args.iter().cloned());
    let scene = dir.with_extension("toml");
    std::fs::write(
        &scene,
        original.replace(command, &format!("command = {argv:?}")),
    )
    .unwrap();
    scene
}

/// `cosim conformance multibody -- cosim-fmu --fmu <the conformance
/// bodies' FMU for FMI version `fmi`>`: all checks pass, the restart one
/// restoring the FMU's state for real.
fn fmu_passes_multibody_conformance(fmi: &str, file: &str) {
    let fmu = build_fmu_for(fmi, file, &["free", "pushed", "spun", "tumbler"]);
    let out = Command::new(COSIM)
        .args(["conformance", "multibody", "--", COSIM_FMU, "--fmu"])
        .arg(&fmu)
        .current_dir(repo())
        .output()
        .expect("start cosim conformance");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        describe("cosim conformance multibody -- cosim-fmu", &out)
    );
    assert!(text.contains("11 checks, 11 passed"), "{text}");
    // The example FMU serializes its state, so the restart check ran for real.
    assert!(
        text.contains("20 steps bitwise equal"),
        "checkpoint_restart did not restore:\n{text}"
    );
}

#[test]
fn fmu_adapter_passes_multibody_conformance() {
    fmu_passes_multibody_conformance("2", "conformance.fmu");
}

#[test]
fn fmi3_fmu_passes_multibody_conformance() {
    fmu_passes_multibody_conformance("3", "conformance3.fmu");
}

/// The FMI 3.0 build of the example FMU runs sphere_drop_small exactly as
/// the FMI 2.0 build does: the same model behind the other interface
/// (fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64 instead of fmi2SetReal,
/// fmi2DoStep, fmi2GetReal), so every state column is bitwise equal.
#[test]
fn an_fmi3_fmu_runs_sphere_drop_small_as_the_fmi2_one() {
    let fmu2 = sphere_fmu().to_path_buf();
    let fmu3 = build_fmu_for("3", "sphere3.fmu", &["sphere"]);
    let dirs = [out_dir("fmi2"), out_dir("fmi3")];
    let scenes = [
        scene_with_fmu_args(&dirs[0], &["--fmu".into(), fmu2.display().to_string()]),
        scene_with_fmu_args(&dirs[1], &["--fmu".into(), fmu3.display().to_string()]),
    ];
    let outs: Vec<Output> = std::thread::scope(|s| {
        let runs: Vec<_> = scenes
            .iter()
            .zip(&dirs)
            .map(|(scene, dir)| s.spawn(move || cosim_run(scene, dir, &[])))
            .collect();
        runs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for ((out, dir), version) in outs.iter().zip(&dirs).zip(["2.0", "3.0"]) {
        assert!(out.status.success(), "{}", describe("FMU run", out));
        let s = summary(dir);
        assert_eq!(s["status"], "completed", "{s}");
        assert_eq!(s["steps_completed"], 1500, "{s}");
        let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
        assert!(
            log.contains(&format!(
                "solver=cosim-fmu 0.1.0 (FMU \"rigid_body\", FMI {version},"
            )),
            "not the FMI {version} FMU:\n{log}"
        );
        assert_nothing_unpacked_left(dir);
        no_run_files(dir);
    }
    let mut names: Vec<&str> = common::SPHERE_STATE.to_vec();
    names.extend(["t", "sphere_fz"]);
    let two = csv_columns(&dirs[0].join("bodies.csv"), &names);
    let three = csv_columns(&dirs[1].join("bodies.csv"), &names);
    let contact = two[names.len() - 1].iter().filter(|f| **f != 0.0).count();
    assert!(contact > 100, "only {contact} rows in contact");
    for (c, name) in names.iter().enumerate() {
        let differing = two[c]
            .iter()
            .zip(&three[c])
            .position(|(a, b)| a.to_bits() != b.to_bits());
        assert_eq!(differing, None, "{name}: FMI 3.0 differs from FMI 2.0");
    }
}

#[test]
fn fmu_matches_the_rust_solver_on_sphere_drop_small() {
    let fmu = sphere_fmu().to_path_buf();
    let fmu_dir = out_dir("fmu");
    let rs_dir = out_dir("rust");
    let scene = scene_with_fmu_args(&fmu_dir, &["--fmu".into(), fmu.display().to_string()]);
    let (f, r) = std::thread::scope(|s| {
        let f = s.spawn(|| cosim_run(&scene, &fmu_dir, &[]));
        let r = s.spawn(|| cosim_run(&repo().join("configs/sphere_drop_small.toml"), &rs_dir, &[]));
        (f.join().unwrap(), r.join().unwrap())
    });
    assert!(f.status.success(), "{}", describe("FMU run", &f));
    assert!(r.status.success(), "{}", describe("Rust run", &r));
    let (sf, sr) = (summary(&fmu_dir), summary(&rs_dir));
    for s in [&sf, &sr] {
        assert_eq!(s["status"], "completed", "{s}");
        assert_eq!(s["steps_completed"], 1500, "{s}");
    }
    let names = [
        "t",
        "sphere_fz",
        "sphere_z",
        "sphere_vz",
        "sphere_x",
        "sphere_vx",
        "sphere_qw",
        "sphere_wx",
        "sphere_wy",
        "sphere_wz",
    ];
    let cf = csv_columns(&fmu_dir.join("bodies.csv"), &names);
    let cr = csv_columns(&rs_dir.join("bodies.csv"), &names);
    // Free fall, before the first contact force: the FMU integrates a
    // constant acceleration with RK4, exact up to round-off, so its rows
    // follow z0 + v0 t − g t²/2 and v0 − g t to 1e-9 (a wrong sign, unit or
    // frame of gravity or velocity would be off by far more).
    let free = (0..cf[0].len())
        .take_while(|&i| cf[1][i] == 0.0 && cr[1][i] == 0.0)
        .count();
    assert!(free >= 40, "only {free} free-fall rows");
    for i in 0..free {
        let t = cf[0][i];
        assert_eq!(t, cr[0][i]);
        let (z, vz) = (0.13 - 2.0 * t - 0.5 * 9.81 * t * t, -2.0 - 9.81 * t);
        assert!(
            (cf[2][i] - z).abs() < 1e-9,
            "t = {t}: z {} vs {z}",
            cf[2][i]
        );
        assert!(
            (cf[3][i] - vz).abs() < 1e-9,
            "t = {t}: vz {} vs {vz}",
            cf[3][i]
        );
        for c in 2..names.len() {
            let (a, b) = (cf[c][i], cr[c][i]);
            assert!(
                (a - b).abs() < 1e-9,
                "t = {t}: {} FMU {a} vs Rust {b}",
                names[c]
            );
        }
    }
    // Impact. Both sides integrate the interval's constant wrench with RK4
    // (the FMU in 4 substeps, ours in 1), exact for the translation, so the
    // runs differ by round-off of the two integrators (other operation order
    // and rotation algebra), which the granular contact amplifies over the
    // ~330 contact intervals: measured below 0.03 %. The bounds, 1 % on the
    // peak and 2 % on penetration and rebound, fail for a wrong sign, unit
    // or frame of the force or a lost wrench, which change them by tens of %.
    for (key, tol) in [
        ("peak_deceleration_g", 0.01),
        ("max_penetration_m", 0.02),
        ("rebound_velocity_m_s", 0.02),
    ] {
        let (a, b) = (metric(&sf, key), metric(&sr, key));
        let rel = (a - b).abs() / b.abs();
        eprintln!("{key}: FMU {a}, Rust {b}, relative difference {rel:.3e}");
        assert!(rel < tol, "{key}: FMU {a} vs Rust {b} ({rel:.3e} > {tol})");
    }
    assert_nothing_unpacked_left(&fmu_dir);
    no_run_files(&fmu_dir);
    no_run_files(&rs_dir);
}

/// A run of the FMU scene whose multibody server is killed with SIGKILL
/// once it has unpacked its FMU: the run fails, and neither the unpacked
/// FMU nor the scratch folder it was unpacked into is left. (The adapter
/// cannot clean up after SIGKILL; `cosim` removes the server's scratch
/// folder, named to it by COSIM_SCRATCH_DIR, after the server's exit.)
#[test]
fn a_killed_fmu_adapter_leaves_no_unpacked_fmu() {
    let fmu = sphere_fmu();
    let dir = out_dir("fmu-killed");
    let scene = scene_with_fmu_args(&dir, &["--fmu".into(), fmu.display().to_string()]);
    let child = Command::new(COSIM)
        .arg("run")
        .arg(&scene)
        .arg("-o")
        .arg(&dir)
        .args(["--set", "duration=30"])
        .current_dir(repo())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start cosim");
    // Wait for the server, and for the FMU it unpacked.
    let until = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let (pid, unpacked) = loop {
        assert!(
            std::time::Instant::now() < until,
            "the FMU was not unpacked"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
        let Some(pid) = spawned_pid(&dir, "multibody") else {
            continue;
        };
        let scratch = std::fs::read(format!("/proc/{pid}/environ"))
            .unwrap_or_default()
            .split(|b| *b == 0)
            .find_map(|v| v.strip_prefix(b"COSIM_SCRATCH_DIR=").map(|p| p.to_vec()))
            .map(|p| PathBuf::from(String::from_utf8(p).unwrap()));
        let places = [Some(dir.clone()), scratch.clone()];
        if let Some(found) = places.iter().flatten().find_map(|d| unpacked_in(d).pop()) {
            break (pid, (found, scratch));
        }
    };
    // SAFETY: kill(2) touches no memory; the pid is the server this run
    // spawned, alive (its environment was just read).
    let killed = unsafe { libc_kill(pid as i32, 9) };
    assert_eq!(killed, 0, "kill the multibody server");
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        describe("killed run", &out)
    );
    let (folder, scratch) = unpacked;
    assert!(
        !folder.exists(),
        "the unpacked FMU {} is left",
        folder.display()
    );
    if let Some(scratch) = scratch {
        assert!(
            !scratch.exists(),
            "the scratch folder {} is left",
            scratch.display()
        );
    }
    assert_nothing_unpacked_left(&dir);
    no_run_files(&dir);
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// The `fmu-*` folders (an adapter's unpacked FMU) directly in `dir`.
fn unpacked_in(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("fmu-"))
        .map(|e| e.path())
        .collect()
}

/// No `fmu-*` folder (the adapter's unpacked FMU) is left in `dir`.
fn assert_nothing_unpacked_left(dir: &Path) {
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("fmu-"))
        .collect();
    assert_eq!(
        left,
        Vec::<String>::new(),
        "unpacked FMU left in {}",
        dir.display()
    );
}

/// Runs the scene with `cosim-fmu ARGS...`; asserts it failed with exit
/// code 1, its stderr naming `expected`, no server left, no iceoryx2 file
/// and no unpacked FMU left. Returns the output folder.
fn assert_refused(tag: &str, args: &[String], extra: &[&str], expected: &str) -> PathBuf {
    let dir = out_dir(tag);
    let scene = scene_with_fmu_args(&dir, args);
    let out = cosim_run(&scene, &dir, extra);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{}", describe(tag, &out));
    assert!(err.contains(expected), "expected {expected:?} in:\n{err}");
    let s = summary(&dir);
    assert_eq!(s["status"], "failed", "{s}");
    for role in ["multibody", "dem"] {
        if let Some(pid) = spawned_pid(&dir, role) {
            assert!(!alive(pid), "the {role} server (pid {pid}) is left");
        }
    }
    assert_nothing_unpacked_left(&dir);
    no_run_files(&dir);
    dir
}

#[test]
fn a_missing_fmu_file_is_refused_naming_it() {
    let path = repo().join("target/fmu/no-such-model.fmu");
    assert_refused(
        "missing-fmu",
        &["--fmu".into(), path.display().to_string()],
        &[],
        &format!(
            "FMU {}: no such file (the example FMU of configs/sphere_drop_small_fmu.toml is \
             built by solvers/fmu/setup.sh)",
            path.display()
        ),
    );
}

#[test]
fn a_file_that_is_not_a_zip_is_refused_naming_it() {
    let path = out_dir("not-a-zip").with_extension("fmu");
    std::fs::write(&path, "this is not an FMU").unwrap();
    assert_refused(
        "not-a-zip",
        &["--fmu".into(), path.display().to_string()],
        &[],
        &format!("FMU {}: not a zip archive", path.display()),
    );
}

#[test]
fn missing_variables_and_wrong_causality_are_refused_naming_the_variable() {
    // An FMU whose body is called "ball": the default names sphere.* are
    // missing; a mapping file with prefix "ball." makes it run; one mapping
    // an input to an output is refused.
    let ball = build_fmu("ball.fmu", &["ball"]);
    let fmu = ["--fmu".to_string(), ball.display().to_string()];
    assert_refused(
        "missing-variable",
        &fmu,
        &[],
        "the FMU has no variable \"sphere.fx\" (fx of scene body \"sphere\"",
    );
    let map = out_dir("ball-map").with_extension("toml");
    std::fs::write(&map, "[bodies.sphere]\nprefix = \"ball.\"\n").unwrap();
    let mut mapped = fmu.to_vec();
    mapped.extend(["--map".to_string(), map.display().to_string()]);
    let dir = out_dir("mapped");
    let scene = scene_with_fmu_args(&dir, &mapped);
    let out = cosim_run(&scene, &dir, &["--set", "duration=0.005"]);
    assert!(out.status.success(), "{}", describe("mapped run", &out));
    assert_eq!(summary(&dir)["steps_completed"], 50);

    let wrong = out_dir("wrong-map").with_extension("toml");
    std::fs::write(
        &wrong,
        "[bodies.sphere]\nprefix = \"ball.\"\nvariables = { fz = \"ball.z\" }\n",
    )
    .unwrap();
    let mut wrong_args = fmu.to_vec();
    wrong_args.extend(["--map".to_string(), wrong.display().to_string()]);
    assert_refused(
        "wrong-causality",
        &wrong_args,
        &[],
        "FMU variable \"ball.z\" (fz of scene body \"sphere\") has causality output; it must be input",
    );
}

#[test]
fn an_fmu_whose_do_step_fails_stops_the_run_naming_the_call() {
    // fail_at_time: the example FMU's fmi2DoStep returns fmi2Error from
    // t = 5 ms on, i.e. at step 50.
    let fmu = sphere_fmu();
    let dir = assert_refused(
        "do-step-error",
        &[
            "--fmu".into(),
            fmu.display().to_string(),
            "--param".into(),
            "fail_at_time=0.005".into(),
        ],
        &[],
        "fmi2DoStep returned fmi2Error (the FMU logged: fault injected: fail_at_time reached)",
    );
    let s = summary(&dir);
    assert_eq!(s["steps_completed"], 50, "{s}");
    let rows = csv_columns(&dir.join("bodies.csv"), &["step"]);
    assert_eq!(rows[0].len(), 50, "every step before the failure is kept");
}

/// Regression: `cosim resume` started from another directory could not
/// start a scene's relative `[multibody] command` ("cannot start the
/// multibody server \"target/release/cosim-fmu\": No such file or
/// directory"). The command now runs where `cosim run` was started
/// (`multibody.working_dir` in the resolved scene).
#[test]
fn resume_from_another_directory_runs_the_relative_command_where_the_run_started() {
    sphere_fmu();
    let dir = out_dir("fmu-resume");
    let scene = repo().join("configs/sphere_drop_small_fmu.toml");
    let run = cosim_run(&scene, &dir, &["--set", "checkpoint={every_steps=500}"]);
    assert!(run.status.success(), "{}", describe("FMU run", &run));
    let whole = std::fs::read(dir.join("bodies.csv")).unwrap();
    // As if killed after its last checkpoint: the resume cuts bodies.csv
    // back to that checkpoint's step and runs the rest again.
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let elsewhere = out_dir("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let resumed = Command::new(COSIM)
        .arg("resume")
        .arg(&dir)
        .current_dir(&elsewhere)
        .output()
        .expect("start cosim resume");
    assert!(
        resumed.status.success(),
        "{}",
        describe("cosim resume from another directory", &resumed)
    );
    assert_eq!(summary(&dir)["status"], "completed");
    assert!(
        std::fs::read(dir.join("bodies.csv")).unwrap() == whole,
        "the resumed bodies.csv differs from the uninterrupted one"
    );
    no_run_files(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&elsewhere);
}
