//! MuJoCo as the multibody process (`solvers/mujoco/mujoco_solver.py`): it
//! passes `cosim conformance`, and on the small scene it agrees with our Rust
//! multibody server on the same bed, for a plain sphere and for a body whose
//! reference point is not its centre of mass and which spins (the frame
//! conversions: torque to the centre of mass, reference-point velocity,
//! world angular velocity, quaternion order).
//!
//! The adapter needs `<repo>/target/venv-mujoco` (pinned `mujoco`,
//! `iceoryx2`, `numpy`); [`mujoco_env`] runs `solvers/mujoco/setup.sh`, which
//! creates it when missing (network access to PyPI, or pip's own
//! `PIP_FIND_LINKS`/`PIP_NO_INDEX`), and fails the test with the reason when
//! it cannot.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

mod common;
use common::{
    adapter_env, cosim_run_with, csv_columns, describe, lander_struts_agree, metric, no_run_files,
    out_dir, relative, repo, run_lander_pair, summary, StrutBounds, COSIM, SPHERE_STATE,
};

const SETUP: &str = "solvers/mujoco/setup.sh";
const SCENE: &str = "configs/sphere_drop_small_mujoco.toml";
const ADAPTER: &str = "solvers/mujoco/mujoco_solver.py";

/// The Python of `<repo>/target/venv-mujoco`, set up once per test process.
fn mujoco_env() -> PathBuf {
    static ENV: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match ENV.get_or_init(|| adapter_env("mujoco")) {
        Ok(p) => p.clone(),
        Err(e) => panic!(
            "the MuJoCo adapter needs target/venv-mujoco ({SETUP}), and creating it failed:\n{e}"
        ),
    }
}

fn cosim_run(scene: &str, dir: &Path, sets: &[String]) -> Output {
    cosim_run_with(scene, dir, sets)
}

/// `--set multibody.command=[...]`: the adapter with this Python, model
/// and leading Python arguments.
fn adapter_command(python: &str, python_args: &[&str], model: &str) -> String {
    common::adapter_command(python, python_args, ADAPTER, model)
}

const STATE: [&str; 13] = SPHERE_STATE;

/// Runs `sets` on the MuJoCo scene and on our scene side by side; asserts
/// both complete and returns their folders.
fn mujoco_and_rust(
    tag: &str,
    mujoco_sets: &[String],
    common_sets: &[String],
) -> (PathBuf, PathBuf) {
    mujoco_env();
    let mj_dir = out_dir(&format!("{tag}-mujoco"));
    let rs_dir = out_dir(&format!("{tag}-rust"));
    let mj_sets: Vec<String> = common_sets.iter().chain(mujoco_sets).cloned().collect();
    let (mj, rs) = std::thread::scope(|s| {
        let mj = s.spawn(|| cosim_run(SCENE, &mj_dir, &mj_sets));
        let rs = s.spawn(|| cosim_run("configs/sphere_drop_small.toml", &rs_dir, common_sets));
        (mj.join().unwrap(), rs.join().unwrap())
    });
    assert!(mj.status.success(), "{}", describe("MuJoCo run", &mj));
    assert!(rs.status.success(), "{}", describe("Rust run", &rs));
    let log = std::fs::read_to_string(mj_dir.join("multibody.log")).unwrap();
    assert!(
        log.contains("ready: cosim-mujoco") && log.contains("MuJoCo 4.2.0, RK4"),
        "MuJoCo did not run:\n{log}"
    );
    for dir in [&mj_dir, &rs_dir] {
        let s = summary(dir);
        assert_eq!(s["status"], "completed", "{s}");
        assert_eq!(s["steps_completed"], 1500, "{s}");
        no_run_files(dir);
    }
    (mj_dir, rs_dir)
}

/// The rows before the first contact force on either side, after checking
/// that MuJoCo's pose and velocity columns equal ours there within `tol`.
fn free_flight_agrees(mj_dir: &Path, rs_dir: &Path, tol: f64) -> usize {
    let mut names: Vec<&str> = STATE.to_vec();
    names.extend(["t", "sphere_fz"]);
    let mj = csv_columns(&mj_dir.join("bodies.csv"), &names);
    let rs = csv_columns(&rs_dir.join("bodies.csv"), &names);
    let (t, fz) = (STATE.len(), STATE.len() + 1);
    assert_eq!(mj[t], rs[t]);
    let free = (0..mj[t].len())
        .take_while(|&i| mj[fz][i] == 0.0 && rs[fz][i] == 0.0)
        .count();
    assert!(free >= 40, "only {free} free-flight rows");
    for (c, name) in STATE.iter().enumerate() {
        let worst = (0..free)
            .map(|i| (mj[c][i] - rs[c][i]).abs())
            .fold(0.0, f64::max);
        eprintln!("free flight, {name}: max |MuJoCo - Rust| = {worst:.3e}");
        assert!(
            worst < tol,
            "{name}: MuJoCo and Rust differ by {worst:e} in free flight"
        );
    }
    free
}

/// Impact metrics of both runs, each within its relative tolerance.
fn impact_agrees(mj_dir: &Path, rs_dir: &Path, pairs: &[(&str, f64)]) {
    let (sm, sr) = (summary(mj_dir), summary(rs_dir));
    for &(key, tol) in pairs {
        let (a, b) = (metric(&sm, key), metric(&sr, key));
        let rel = relative(a, b);
        eprintln!("{key}: MuJoCo {a}, Rust {b}, relative difference {rel:.3e}");
        assert!(
            rel < tol,
            "{key}: MuJoCo {a} vs Rust {b} ({rel:.3e} > {tol})"
        );
    }
}

#[test]
fn mujoco_matches_the_rust_solver_on_sphere_drop_small() {
    let (mj_dir, rs_dir) = mujoco_and_rust("drop", &[], &[]);
    // Free fall: both integrate a constant acceleration with RK4, exact up
    // to round-off, so the rows agree with each other and with
    // z0 + v0 t - g t^2/2 to 1e-9 m.
    let free = free_flight_agrees(&mj_dir, &rs_dir, 1e-9);
    let mj = csv_columns(&mj_dir.join("bodies.csv"), &["t", "sphere_z", "sphere_vz"]);
    let rows = mj[0].iter().zip(&mj[1]).zip(&mj[2]).take(free);
    for ((&t, &z), &vz) in rows {
        let (z0, vz0) = (0.13 - 2.0 * t - 0.5 * 9.81 * t * t, -2.0 - 9.81 * t);
        assert!((z - z0).abs() < 1e-9, "t = {t}: z {z} vs {z0}");
        assert!((vz - vz0).abs() < 1e-9, "t = {t}: vz {vz} vs {vz0}");
    }
    // In contact the DEM side is the same deterministic code; the runs
    // differ by the multibody integrators' round-off (MuJoCo's RK4 works in
    // generalized coordinates with its own quaternion update), which the
    // granular contact amplifies over ~330 contact intervals: measured below
    // 0.06 %. The bounds catch a wrong mass, lag, sign or unit, which move
    // these figures by far more.
    impact_agrees(
        &mj_dir,
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.01),
            ("rebound_velocity_m_s", 0.02),
            ("max_penetration_m", 0.02),
        ],
    );
}

/// The offset body's MJCF: the scene's mass properties, centre of mass
/// off the reference point (the body frame origin), full inertia tensor.
const OFFSET_MJCF: &str = r#"<mujoco model="offset_spinning_sphere">
  <option integrator="RK4"/>
  <worldbody>
    <body name="sphere">
      <freejoint/>
      <inertial pos="0.004 0 -0.003" mass="0.5105" fullinertia="1.1e-4 1.276e-4 1.45e-4 4e-6 -3e-6 2e-6"/>
    </body>
  </worldbody>
</mujoco>
"#;

#[test]
fn an_offset_spinning_body_follows_the_rust_solver() {
    let python = mujoco_env();
    let model = out_dir("offset-model").with_extension("xml");
    std::fs::write(&model, OFFSET_MJCF).unwrap();
    // The sphere's contact shape stays centred on the reference point, so
    // every contact force has an arm about the centre of mass; the body is
    // turned and spins about an axis off its principal axes.
    let body = [
        "bodies[0].com_offset=[0.004, 0.0, -0.003]",
        "bodies[0].inertia=[1.1e-4, 1.276e-4, 1.45e-4]",
        "bodies[0].inertia_products=[4e-6, -3e-6, 2e-6]",
        "bodies[0].orientation=[0.923380516876639, 0.102597835208515, 0.307793505625546, 0.205195670417031]",
        "bodies[0].angular_velocity=[0.0, 30.0, 10.0]",
    ]
    .map(String::from);
    let command = adapter_command(python.to_str().unwrap(), &[], model.to_str().unwrap());
    let (mj_dir, rs_dir) = mujoco_and_rust("offset", &[command], &body);
    // Free flight with gyroscopic precession: the reference point circles
    // the centre of mass and the world angular velocity changes. Equal to
    // round-off (measured below 2e-13); a body-frame angular velocity, a
    // centre-of-mass position or a swapped quaternion order would differ
    // by the size of the quantity itself.
    free_flight_agrees(&mj_dir, &rs_dir, 1e-9);
    // The contact torque about the centre of mass: a wrong conversion
    // (torque_ref + r x F) moves the peak by 7 % and the rebound by 27 %.
    // Correct, the gap is that of two integrators on a chaotic contact:
    // measured 0.05 % and 0.03 %; our own solver with 2 substeps differs
    // from itself with 1 by 0.008 % and 0.06 %.
    impact_agrees(
        &mj_dir,
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.01),
            ("rebound_velocity_m_s", 0.02),
        ],
    );
    // The spin left after the impact: measured within 4 % (the chaotic
    // contact gives our solver 10 % between 1 and 2 substeps); a wrong
    // torque conversion leaves it spinning another way (300 % off).
    let w = ["sphere_wx", "sphere_wy", "sphere_wz"];
    let last = |dir: &Path| -> [f64; 3] {
        let c = csv_columns(&dir.join("bodies.csv"), &w);
        std::array::from_fn(|k| *c[k].last().unwrap())
    };
    let (wm, wr) = (last(&mj_dir), last(&rs_dir));
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let gap = norm(std::array::from_fn(|k| wm[k] - wr[k])) / norm(wr);
    eprintln!("final angular velocity: MuJoCo {wm:?}, Rust {wr:?}, relative gap {gap:.3}");
    assert!(
        gap < 0.5,
        "final angular velocity MuJoCo {wm:?} vs Rust {wr:?}"
    );
}

#[test]
fn mujoco_adapter_passes_multibody_conformance_with_checkpoints() {
    let python = mujoco_env();
    let out = Command::new(COSIM)
        .args(["conformance", "multibody", "--"])
        .arg(&python)
        .args([ADAPTER, "--model", "solvers/mujoco/conformance.xml"])
        .current_dir(repo())
        .output()
        .expect("start cosim conformance");
    let what = "cosim conformance multibody -- <MuJoCo adapter>";
    assert!(out.status.success(), "{}", describe(what, &out));
    // Checkpoints are supported: a restored instance repeats the steps.
    let report = String::from_utf8_lossy(&out.stdout);
    let row = report
        .lines()
        .find(|l| l.starts_with("checkpoint_restart"))
        .unwrap_or_else(|| panic!("no checkpoint_restart row: {}", describe(what, &out)));
    assert!(
        row.contains("PASS") && row.contains("bitwise equal"),
        "{row}"
    );
}

/// A run of the MuJoCo scene that must stop during start-up; its stderr and
/// the adapter's log.
fn failed_start(tag: &str, command: String) -> (String, String) {
    let dir = out_dir(tag);
    let out = cosim_run(SCENE, &dir, &[command]);
    assert_eq!(out.status.code(), Some(1), "{}", describe(tag, &out));
    let log = std::fs::read_to_string(dir.join("multibody.log")).unwrap_or_default();
    assert!(
        !log.contains("Traceback"),
        "a Python traceback in the log:\n{log}"
    );
    no_run_files(&dir);
    (String::from_utf8_lossy(&out.stderr).into_owned(), log)
}

#[test]
fn a_missing_environment_names_the_setup_command() {
    let python = mujoco_env();
    let python = python.to_str().unwrap();
    let model = "configs/sphere_drop_small_mujoco.xml";
    // A Python with iceoryx2 but without mujoco: the adapter answers Hello
    // with the reason, so cosim prints it.
    let hide_mujoco = "import runpy, sys; sys.modules['mujoco'] = None; \
                       sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')";
    let (err, _) = failed_start(
        "no-mujoco",
        adapter_command(python, &["-c", hide_mujoco], model),
    );
    assert!(
        err.contains("the multibody server reported an error during start-up: the MuJoCo adapter's environment is missing")
            && err.contains("cannot import mujoco; create it with `solvers/mujoco/setup.sh`"),
        "{err}"
    );
    // A Python without any package (-S: no site-packages): only the log
    // can say it, in one line.
    let (err, log) = failed_start("bare-python", adapter_command(python, &["-S"], model));
    // cosim names the log, since the adapter could say nothing itself.
    assert!(
        err.contains("ended with exit code 1 during start-up; its output is in ")
            && err.contains("multibody.log"),
        "{err}"
    );
    assert!(log.contains("`solvers/mujoco/setup.sh`"), "{log}");
}

#[test]
fn mjcf_mistakes_are_refused_naming_the_body() {
    let python = mujoco_env();
    let python = python.to_str().unwrap();
    let original =
        std::fs::read_to_string(repo().join("configs/sphere_drop_small_mujoco.xml")).unwrap();
    let write = |tag: &str, from: &str, to: &str| {
        assert!(original.contains(from));
        let path = out_dir(tag).with_extension("xml");
        std::fs::write(&path, original.replace(from, to)).unwrap();
        path.to_str().unwrap().to_string()
    };
    let renamed = write("renamed", r#"body name="sphere""#, r#"body name="ball""#);
    let (err, _) = failed_start("renamed", adapter_command(python, &[], &renamed));
    assert!(
        err.contains(&format!("the MJCF model {renamed} has no body named 'sphere' (scene body bodies[0]); its bodies: ball")),
        "{err}"
    );
    let heavy = write("heavy", r#"mass="0.5105""#, r#"mass="510.5""#);
    let (err, _) = failed_start("heavy", adapter_command(python, &[], &heavy));
    assert!(
        err.contains("body 'sphere': the scene's mass is 0.5105 kg, the MJCF model")
            && err.contains("gives 510.5 kg"),
        "{err}"
    );
}

#[test]
fn the_mujoco_lander_agrees_with_ours_on_soil() {
    mujoco_env();
    let (rs_dir, mj_dir) =
        run_lander_pair("configs/lander_legs_mujoco.toml", "lander-mujoco", "MuJoCo");
    // The same legs on the same bed: ours integrates the joints as
    // constraints with generalized-alpha, MuJoCo as slide joints in reduced
    // coordinates with implicitfast, both at 1e-4 s. Measured: peak 0.15 %,
    // penetration 0.7 %, impulse 0.5 %.
    impact_agrees(
        &mj_dir,
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.02),
            ("max_penetration_m", 0.03),
            ("impulse_n_s", 0.03),
        ],
    );
    // Our strut force is positive in compression; MuJoCo's passive joint force
    // on the leg is negative then (it pushes the leg down).
    // Measured within 0.6 % (impulse), 0.1 % (peak) and 0.2 % (stroke).
    lander_struts_agree(
        &rs_dir,
        &mj_dir,
        "MuJoCo",
        |leg| format!("joint:strut_{leg}:passive_force"),
        -1.0,
        &StrutBounds {
            impulse: 0.03,
            peak_force: 0.02,
            stroke: 0.05,
        },
    );
}
