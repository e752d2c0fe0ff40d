//! The solver swap: the same scene run with our Rust multibody server and with
//! the independent Python one (`solvers/python/multibody_solver.py`, written
//! from docs/PROTOCOL.md alone over the `iceoryx2` PyPI package) must give the
//! same results, and the Python solver must pass `cosim conformance`.
//!
//! The Python side needs a virtual environment at `<repo>/target/pyenv` with
//! `iceoryx2==0.10.0`; [`python_env`] creates it when it is missing (network
//! access to PyPI, or pip's own `PIP_FIND_LINKS`/`PIP_NO_INDEX` for a local
//! wheel), and fails the test with the reason when it cannot.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

mod common;
use common::{
    alive, describe, metric, no_run_files, out_dir, relative, repo, spawned_pid, summary, COSIM,
};

const ICEORYX2_PY: &str = "0.10.0";

fn run_checked(cmd: &mut Command, what: &str) -> Result<Output, String> {
    let out = cmd
        .output()
        .map_err(|e| format!("{what}: cannot start: {e}"))?;
    if out.status.success() {
        Ok(out)
    } else {
        Err(describe(what, &out))
    }
}

/// True when `python` imports iceoryx2 at exactly the pinned version.
fn has_iceoryx2(python: &Path) -> bool {
    Command::new(python)
        .args([
            "-c",
            &format!(
                "import importlib.metadata as m, iceoryx2; \
                 assert m.version('iceoryx2') == '{ICEORYX2_PY}'"
            ),
        ])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn create_env(venv: &Path) -> Result<PathBuf, String> {
    let python = venv.join("bin/python");
    if !python.exists() {
        run_checked(
            Command::new("python3").args(["-m", "venv"]).arg(venv),
            &format!("python3 -m venv {}", venv.display()),
        )?;
    }
    if !has_iceoryx2(&python) {
        run_checked(
            Command::new(venv.join("bin/pip")).args([
                "install",
                "--disable-pip-version-check",
                &format!("iceoryx2=={ICEORYX2_PY}"),
            ]),
            &format!("{}/bin/pip install iceoryx2=={ICEORYX2_PY}", venv.display()),
        )?;
        if !has_iceoryx2(&python) {
            return Err(format!(
                "{} still cannot import iceoryx2 {ICEORYX2_PY} after pip install",
                python.display()
            ));
        }
    }
    Ok(python)
}

/// The Python of `<repo>/target/pyenv`, created once per test process.
fn python_env() -> PathBuf {
    static ENV: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match ENV.get_or_init(|| create_env(&repo().join("target/pyenv"))) {
        Ok(p) => p.clone(),
        Err(e) => panic!(
            "the Python solver needs a venv at target/pyenv with iceoryx2=={ICEORYX2_PY} \
             (python3 -m venv target/pyenv && target/pyenv/bin/pip install \
             iceoryx2=={ICEORYX2_PY}), and creating it failed:\n{e}"
        ),
    }
}

fn cosim_run(scene: &str, dir: &Path) -> Output {
    Command::new(COSIM)
        .args(["run", scene, "-o"])
        .arg(dir)
        .current_dir(repo())
        .output()
        .expect("start cosim")
}

/// bodies.csv as column name → values.
fn columns(dir: &Path) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("bodies.csv")).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols: HashMap<String, Vec<f64>> =
        names.iter().map(|n| (n.clone(), Vec::new())).collect();
    for line in lines {
        for (name, x) in names.iter().zip(line.split(',')) {
            cols.get_mut(name).unwrap().push(x.parse().unwrap());
        }
    }
    cols
}

#[test]
fn python_solver_matches_the_rust_solver_on_sphere_drop_small() {
    python_env();
    let py_dir = out_dir("python");
    let rs_dir = out_dir("rust");
    let (py, rs) = std::thread::scope(|s| {
        let py = s.spawn(|| cosim_run("configs/sphere_drop_small_python.toml", &py_dir));
        let rs = s.spawn(|| cosim_run("configs/sphere_drop_small.toml", &rs_dir));
        (py.join().unwrap(), rs.join().unwrap())
    });
    assert!(py.status.success(), "{}", describe("Python run", &py));
    assert!(rs.status.success(), "{}", describe("Rust run", &rs));
    let mb_log = std::fs::read_to_string(py_dir.join("multibody.log")).unwrap();
    assert!(
        mb_log.contains("ready: cosim-python-multibody"),
        "the Python solver did not run:\n{mb_log}"
    );
    let (sp, sr) = (summary(&py_dir), summary(&rs_dir));
    for s in [&sp, &sr] {
        assert_eq!(s["status"], "completed", "{s}");
        assert_eq!(s["steps_completed"], 1500, "{s}");
    }

    // Free fall (no contact force yet on either side): both integrate a
    // constant acceleration with RK4, which is exact up to round-off, so the
    // rows agree with each other and with z0 + v0 t − g t²/2 to 1e-9 m
    // (1e-9 m/s for velocities).
    let (cp, cr) = (columns(&py_dir), columns(&rs_dir));
    assert_eq!(cp["t"].len(), cr["t"].len());
    let free = (0..cp["t"].len())
        .take_while(|&i| cp["sphere_fz"][i] == 0.0 && cr["sphere_fz"][i] == 0.0)
        .count();
    assert!(free >= 40, "only {free} free-fall rows");
    for i in 0..free {
        let t = cr["t"][i];
        assert_eq!(cp["t"][i], t);
        let z = 0.13 - 2.0 * t - 0.5 * 9.81 * t * t;
        assert!(
            (cp["sphere_z"][i] - z).abs() < 1e-9,
            "t = {t}: z {} vs {z}",
            cp["sphere_z"][i]
        );
        for c in [
            "sphere_x",
            "sphere_y",
            "sphere_z",
            "sphere_vx",
            "sphere_vy",
            "sphere_vz",
            "sphere_qw",
            "sphere_qx",
            "sphere_qy",
            "sphere_qz",
            "sphere_wx",
            "sphere_wy",
            "sphere_wz",
        ] {
            let (a, b) = (cp[c][i], cr[c][i]);
            assert!((a - b).abs() < 1e-9, "t = {t}: {c} Python {a} vs Rust {b}");
        }
    }

    // Impact metrics. The DEM side is deterministic (one thread), so the two
    // runs differ only by the multibody integrators' round-off (same RK4
    // scheme, different operation order and rotation algebra), which the
    // granular contact then amplifies over the ~330 contact intervals. The
    // measured gap is below 0.01 % for all three; the bounds (1 % on the
    // peak, 2 % on rebound and penetration, the quantities most sensitive to
    // the bed's response) catch any real physics difference — a wrong lag,
    // a missed wrench, a wrong mass or gravity shifts them by far more.
    let pairs = [
        ("peak_deceleration_g", 0.01),
        ("rebound_velocity_m_s", 0.02),
        ("max_penetration_m", 0.02),
    ];
    for (key, tol) in pairs {
        let (a, b) = (metric(&sp, key), metric(&sr, key));
        let rel = relative(a, b);
        eprintln!("{key}: Python {a}, Rust {b}, relative difference {rel:.3e}");
        assert!(
            rel < tol,
            "{key}: Python {a} vs Rust {b} ({rel:.3e} > {tol})"
        );
    }
    no_run_files(&py_dir);
    no_run_files(&rs_dir);
}

#[test]
fn python_solver_passes_multibody_conformance() {
    let python = python_env();
    let solver = repo().join("solvers/python/multibody_solver.py");
    let out = Command::new(COSIM)
        .args(["conformance", "multibody", "--"])
        .arg(&python)
        .arg(&solver)
        .current_dir(repo())
        .output()
        .expect("start cosim conformance");
    assert!(
        out.status.success(),
        "{}",
        describe("cosim conformance multibody -- <Python solver>", &out)
    );
}

#[test]
fn a_solver_sending_a_nan_pose_stops_the_run_naming_it() {
    const FAULT_STEP: u64 = 30;
    let python = python_env();
    let fixture = repo().join("tests/fixtures/faulty_multibody_solver.py");
    let original =
        std::fs::read_to_string(repo().join("configs/sphere_drop_small_python.toml")).unwrap();
    let command = r#"command = ["target/pyenv/bin/python", "solvers/python/multibody_solver.py"]"#;
    assert!(original.contains(command));
    let faulty =
        format!("command = [{python:?}, {fixture:?}, \"--nan-pose-at-step\", \"{FAULT_STEP}\"]");
    let dir = out_dir("nan-pose");
    let scene = dir.with_extension("toml");
    std::fs::write(&scene, original.replace(command, &faulty)).unwrap();
    let out = cosim_run(scene.to_str().unwrap(), &dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        describe("faulty run", &out)
    );
    let mb_log = std::fs::read_to_string(dir.join("multibody.log")).unwrap();
    assert!(
        mb_log.contains(&format!(
            "fault injected: NaN z position of body 0 at step {FAULT_STEP}"
        )),
        "the fixture did not inject its fault:\n{mb_log}"
    );
    // The orchestrator checks the pose before the DEM server is asked to use
    // it, so the error names the sender, not the DEM server.
    let mb = spawned_pid(&dir, "multibody").unwrap();
    let dem = spawned_pid(&dir, "dem").unwrap();
    let expected = format!(
        "the multibody server {:?} (pid {mb}) sent data that is refused at step {FAULT_STEP}: \
         pose sample for step {FAULT_STEP}: non-finite position of body 0: [",
        python.display().to_string()
    );
    assert!(err.contains(&expected), "expected {expected:?} in:\n{err}");
    assert!(err.contains("NaN]"), "{err}");
    assert!(!err.contains("the dem server"), "{err}");
    let s = summary(&dir);
    assert_eq!(s["status"], "failed");
    assert_eq!(s["steps_completed"], FAULT_STEP);
    assert!(s["error"].as_str().unwrap().contains("non-finite position"));
    // Every step before the fault is recorded, finite; the bad pose is not.
    let text = std::fs::read_to_string(dir.join("bodies.csv")).unwrap();
    assert!(
        !text.to_lowercase().contains("nan"),
        "a NaN reached bodies.csv"
    );
    let cols = columns(&dir);
    assert_eq!(cols["step"].len() as u64, FAULT_STEP);
    assert!(cols.values().flatten().all(|x| x.is_finite()));
    assert!(!alive(mb) && !alive(dem), "a server of the run is left");
    no_run_files(&dir);
}

#[test]
fn python_solver_answers_checkpoint_unsupported_and_the_run_goes_on_without() {
    python_env();
    let dir = out_dir("python-checkpoint");
    let out = Command::new(COSIM)
        .args(["run", "configs/sphere_drop_small_python.toml", "-o"])
        .arg(&dir)
        .args(["--set", "checkpoint={every_steps=300}"])
        .current_dir(repo())
        .output()
        .expect("start cosim");
    assert!(out.status.success(), "{}", describe("Python run", &out));
    let s = summary(&dir);
    assert_eq!(s["status"], "completed", "{s}");
    assert_eq!(s["steps_completed"], 1500, "{s}");
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    assert_eq!(
        log.matches("the server cannot checkpoint").count(),
        1,
        "asked once, then never again:\n{log}"
    );
    assert!(log.contains("role=multibody"), "{log}");
    let left: Vec<_> = std::fs::read_dir(dir.join("checkpoints"))
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    assert_eq!(left, Vec::<PathBuf>::new(), "checkpoint files were kept");
    let resume = Command::new(COSIM)
        .args(["resume"])
        .arg(&dir)
        .current_dir(repo())
        .output()
        .expect("start cosim");
    assert_eq!(resume.status.code(), Some(2));
    no_run_files(&dir);
}
