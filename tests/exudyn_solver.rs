//! Exudyn as the multibody process (`solvers/exudyn/exudyn_solver.py`): with
//! `--integrator rk4-lie-group` it passes all of `cosim conformance`, with
//! its default generalized-alpha all but the one check that integrator cannot
//! meet (named and bounded below), and on the small scene both agree with our
//! Rust multibody server on the same bed, for a plain sphere and for a body
//! whose reference point is not its centre of mass and which spins (the
//! frame conversions: inertia about the reference point, reference-point
//! velocity, world angular velocity, quaternion order).
//!
//! The adapter needs `<repo>/target/venv-exudyn` (pinned `exudyn`,
//! `iceoryx2`, `numpy`); [`exudyn_env`] runs `solvers/exudyn/setup.sh`, which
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

const SETUP: &str = "solvers/exudyn/setup.sh";
const SCENE: &str = "configs/sphere_drop_small_exudyn.toml";
const MODEL: &str = "configs/sphere_drop_small_exudyn.py";
const ADAPTER: &str = "solvers/exudyn/exudyn_solver.py";

/// The Python of `<repo>/target/venv-exudyn`, set up once per test process.
fn exudyn_env() -> PathBuf {
    static ENV: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match ENV.get_or_init(|| adapter_env("exudyn")) {
        Ok(p) => p.clone(),
        Err(e) => panic!(
            "the Exudyn adapter needs target/venv-exudyn ({SETUP}), and creating it failed:\n{e}"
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

/// `--set multibody.command=[...]`: the adapter on `model` with Exudyn's
/// explicit Lie-group RK4.
fn rk4_command(python: &str, model: &str) -> String {
    let argv = [
        python,
        ADAPTER,
        "--model",
        model,
        "--integrator",
        "rk4-lie-group",
    ];
    format!("multibody.command={argv:?}")
}

const STATE: [&str; 13] = SPHERE_STATE;

/// Runs each of `exudyn_sets` on the Exudyn scene and `common_sets` on our
/// scene, all side by side; asserts they complete and returns the Exudyn
/// folders and ours.
fn exudyn_and_rust(
    tag: &str,
    exudyn_sets: &[Vec<String>],
    common_sets: &[String],
) -> (Vec<PathBuf>, PathBuf) {
    exudyn_env();
    let ex_dirs: Vec<PathBuf> = (0..exudyn_sets.len())
        .map(|k| out_dir(&format!("{tag}-exudyn{k}")))
        .collect();
    let rs_dir = out_dir(&format!("{tag}-rust"));
    let (ex, rs) = std::thread::scope(|s| {
        let ex: Vec<_> = exudyn_sets
            .iter()
            .zip(&ex_dirs)
            .map(|(sets, dir)| {
                let sets: Vec<String> = common_sets.iter().chain(sets).cloned().collect();
                s.spawn(move || cosim_run(SCENE, dir, &sets))
            })
            .collect();
        let rs = s.spawn(|| cosim_run("configs/sphere_drop_small.toml", &rs_dir, common_sets));
        let ex: Vec<Output> = ex.into_iter().map(|h| h.join().unwrap()).collect();
        (ex, rs.join().unwrap())
    });
    for out in &ex {
        assert!(out.status.success(), "{}", describe("Exudyn run", out));
    }
    assert!(rs.status.success(), "{}", describe("Rust run", &rs));
    for (dir, sets) in ex_dirs.iter().zip(exudyn_sets) {
        let log = std::fs::read_to_string(dir.join("multibody.log")).unwrap();
        let method = if sets.iter().any(|s| s.contains("rk4-lie-group")) {
            "rk4-lie-group"
        } else {
            "generalized-alpha"
        };
        assert!(
            log.contains("ready: cosim-exudyn")
                && log.contains(&format!("Exudyn 1.13.6, {method}")),
            "Exudyn did not run with {method}:\n{log}"
        );
    }
    for dir in ex_dirs.iter().chain([&rs_dir]) {
        let s = summary(dir);
        assert_eq!(s["status"], "completed", "{s}");
        assert_eq!(s["steps_completed"], 1500, "{s}");
        no_run_files(dir);
    }
    (ex_dirs, rs_dir)
}

/// The rows before the first contact force on either side, after checking
/// that Exudyn's pose and velocity columns equal ours there within `tol`.
fn free_flight_agrees(ex_dir: &Path, rs_dir: &Path, tol: f64) -> usize {
    let mut names: Vec<&str> = STATE.to_vec();
    names.extend(["t", "sphere_fz"]);
    let ex = csv_columns(&ex_dir.join("bodies.csv"), &names);
    let rs = csv_columns(&rs_dir.join("bodies.csv"), &names);
    let (t, fz) = (STATE.len(), STATE.len() + 1);
    assert_eq!(ex[t], rs[t]);
    let free = (0..ex[t].len())
        .take_while(|&i| ex[fz][i] == 0.0 && rs[fz][i] == 0.0)
        .count();
    assert!(free >= 40, "only {free} free-flight rows");
    for (c, name) in STATE.iter().enumerate() {
        let worst = (0..free)
            .map(|i| (ex[c][i] - rs[c][i]).abs())
            .fold(0.0, f64::max);
        eprintln!("free flight, {name}: max |Exudyn - Rust| = {worst:.3e}");
        assert!(
            worst < tol,
            "{name}: Exudyn and Rust differ by {worst:e} in free flight"
        );
    }
    free
}

/// Impact metrics of both runs, each within its relative tolerance; the
/// relative differences in the order of `pairs`.
fn impact_agrees(ex_dir: &Path, rs_dir: &Path, pairs: &[(&str, f64)]) -> Vec<f64> {
    let (se, sr) = (summary(ex_dir), summary(rs_dir));
    pairs
        .iter()
        .map(|&(key, tol)| {
            let (a, b) = (metric(&se, key), metric(&sr, key));
            let rel = relative(a, b);
            eprintln!("{key}: Exudyn {a}, Rust {b}, relative difference {rel:.3e}");
            assert!(
                rel < tol,
                "{key}: Exudyn {a} vs Rust {b} ({rel:.3e} > {tol})"
            );
            rel
        })
        .collect()
}

#[test]
fn exudyn_matches_the_rust_solver_on_sphere_drop_small() {
    let python = exudyn_env();
    let four = vec!["multibody.substeps=4".to_string()];
    let rk4 = vec![rk4_command(python.to_str().unwrap(), MODEL)];
    let (ex_dirs, rs_dir) = exudyn_and_rust("drop", &[vec![], four, rk4], &[]);
    // Free fall: generalized-alpha, started from consistent accelerations,
    // integrates a constant acceleration exactly, as RK4 does: equal to
    // round-off (measured below 1e-13), and to z0 + v0 t - g t^2/2.
    let free = free_flight_agrees(&ex_dirs[0], &rs_dir, 1e-9);
    let ex = csv_columns(
        &ex_dirs[0].join("bodies.csv"),
        &["t", "sphere_z", "sphere_vz"],
    );
    let rows = ex[0].iter().zip(&ex[1]).zip(&ex[2]).take(free);
    for ((&t, &z), &vz) in rows {
        let (z0, vz0) = (0.13 - 2.0 * t - 0.5 * 9.81 * t * t, -2.0 - 9.81 * t);
        assert!((z - z0).abs() < 1e-9, "t = {t}: z {z} vs {z0}");
        assert!((vz - vz0).abs() < 1e-9, "t = {t}: vz {vz} vs {vz0}");
    }
    // Each interval's wrench acts from the interval's start: when it
    // changes, the adapter restarts the integrator with accelerations under
    // the new wrench. Through the impact what is left is generalized-alpha
    // against RK4, measured: peak 0.020 %, rebound 0.090 %, penetration
    // 0.0039 %. Without the restart the wrench acted half a step late
    // (0.28 %, 1.6 %, 0.14 %), beyond these bounds, as are a wrong mass,
    // sign or unit.
    impact_agrees(
        &ex_dirs[0],
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.001),
            ("rebound_velocity_m_s", 0.004),
            ("max_penetration_m", 0.0005),
        ],
    );
    // Four steps per interval, restarted at each interval's start as one
    // step is: measured 0.039 %, 0.10 %, 0.0045 % (the integrators' own
    // difference, amplified by the granular contact, not a lag).
    impact_agrees(
        &ex_dirs[1],
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.002),
            ("rebound_velocity_m_s", 0.004),
            ("max_penetration_m", 0.0005),
        ],
    );
    // Exudyn's explicit Lie-group RK4 is our integrator's scheme: free
    // flight equal to round-off (measured below 1e-13); through the impact
    // measured 0.051 %, 0.080 %, 0.0070 %, the granular contact amplifying
    // round-off, as large as generalized-alpha's difference.
    free_flight_agrees(&ex_dirs[2], &rs_dir, 1e-9);
    impact_agrees(
        &ex_dirs[2],
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.002),
            ("rebound_velocity_m_s", 0.004),
            ("max_penetration_m", 0.0005),
        ],
    );
}

/// The offset body's model script: the scene's mass properties, centre of
/// mass off the reference point (the node), full inertia tensor.
const OFFSET_MODEL: &str = r#"import exudyn as exu
import numpy as np
from exudyn.utilities import RigidBodyInertia


def build(mbs, integrator):
    nodes = {
        "generalized-alpha": exu.NodeType.RotationEulerParameters,
        "rk4-lie-group": exu.NodeType.RotationRotationVector,
    }
    inertia = np.array([[1.1e-4, 4e-6, -3e-6], [4e-6, 1.276e-4, 2e-6], [-3e-6, 2e-6, 1.45e-4]])
    mbs.CreateRigidBody(
        name="sphere",
        inertia=RigidBodyInertia(mass=0.5105, inertiaTensor=inertia, com=[0.004, 0.0, -0.003], inertiaTensorAtCOM=True),
        nodeType=nodes[integrator],
    )
"#;

#[test]
fn an_offset_spinning_body_follows_the_rust_solver() {
    let python = exudyn_env();
    let model = out_dir("offset-model").with_extension("py");
    std::fs::write(&model, OFFSET_MODEL).unwrap();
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
    let (python, model) = (python.to_str().unwrap(), model.to_str().unwrap());
    let command = adapter_command(python, &[], model);
    let rk4 = rk4_command(python, model);
    let (ex_dirs, rs_dir) = exudyn_and_rust("offset", &[vec![command], vec![rk4]], &body);
    // Free flight with gyroscopic precession: the reference point circles
    // the centre of mass and the world angular velocity changes. A
    // second-order integrator against RK4 at 1e-4 s: measured 1.5e-6 rad/s
    // on a 31.6 rad/s spin, 4e-8 on the quaternion, 2e-9 m; a body-frame
    // angular velocity, a centre-of-mass position or a swapped quaternion
    // order would differ by the size of the quantity itself.
    free_flight_agrees(&ex_dirs[0], &rs_dir, 1e-5);
    // The contact torque about the centre of mass, held from each
    // interval's start: measured 0.072 % (peak) and 0.030 % (rebound);
    // with the wrench acting half a step late, 0.24 % and 0.7 %.
    impact_agrees(
        &ex_dirs[0],
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.002),
            ("rebound_velocity_m_s", 0.003),
        ],
    );
    // The spin left after the impact: measured within 4.5 % (17 % with the
    // late wrench; the contact is chaotic); a wrong torque sign leaves it
    // spinning the other way (measured: a gap of 2.7).
    let w = ["sphere_wx", "sphere_wy", "sphere_wz"];
    let last = |dir: &Path| -> [f64; 3] {
        let c = csv_columns(&dir.join("bodies.csv"), &w);
        std::array::from_fn(|k| *c[k].last().unwrap())
    };
    let (we, wr) = (last(&ex_dirs[0]), last(&rs_dir));
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let gap = norm(std::array::from_fn(|k| we[k] - wr[k])) / norm(wr);
    eprintln!("final angular velocity: Exudyn {we:?}, Rust {wr:?}, relative gap {gap:.3}");
    assert!(
        gap < 0.1,
        "final angular velocity Exudyn {we:?} vs Rust {wr:?}"
    );
    // Lie-group RK4 on the rotation vector, body-frame angular velocity as
    // its velocity coordinates: the precessing free flight equals ours to
    // round-off (measured 2.5e-13 rad/s, 5e-15 on the quaternion), through
    // the impact 0.018 % (peak) and 0.0012 % (rebound). The spin left
    // after the chaotic contact is not compared here (measured 12 %).
    free_flight_agrees(&ex_dirs[1], &rs_dir, 1e-9);
    impact_agrees(
        &ex_dirs[1],
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.002),
            ("rebound_velocity_m_s", 0.003),
        ],
    );
}

/// The result and measured value of one row of a conformance report.
fn report_row<'a>(report: &'a str, check: &str) -> &'a str {
    report
        .lines()
        .find(|l| l.split_whitespace().next() == Some(check))
        .unwrap_or_else(|| panic!("no {check} row:\n{report}"))
}

/// The first number after `= ` in a report row.
fn measured(row: &str) -> f64 {
    let after = row.split("= ").nth(1).unwrap_or_else(|| panic!("{row}"));
    after
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no measured value in {row}"))
}

/// `cosim conformance multibody` on the adapter with these extra options:
/// its output and report.
fn conformance(options: &[&str]) -> (Output, String) {
    let python = exudyn_env();
    let out = Command::new(COSIM)
        .args(["conformance", "multibody", "--"])
        .arg(&python)
        .args([ADAPTER, "--model", "solvers/exudyn/conformance.py"])
        .args(options)
        .current_dir(repo())
        .output()
        .expect("start cosim conformance");
    let report = String::from_utf8_lossy(&out.stdout).into_owned();
    (out, report)
}

#[test]
fn exudyn_rk4_lie_group_passes_all_of_multibody_conformance() {
    let (out, report) = conformance(&["--integrator", "rk4-lie-group"]);
    let what = "cosim conformance multibody -- <Exudyn adapter> --integrator rk4-lie-group";
    assert!(
        out.status.success() && report.contains("11 checks, 11 passed, 0 failed"),
        "{}",
        describe(what, &out)
    );
    // RK4 with Lie-group updates of the rotation vector, the body-frame
    // angular velocity a velocity coordinate of its own: a constant torque
    // on the isotropic body makes it linear in time, integrated exactly
    // (measured 7.9e-13 against the kit's 1e-9; generalized-alpha gives
    // 6.1e-6), and the torque-free tumbler keeps energy and momentum to
    // 1.4e-14 and 8.7e-14.
    for (check, bound) in [
        ("constant_torque", 1e-11),
        ("torque_free_energy", 1e-12),
        ("torque_free_momentum", 1e-12),
    ] {
        let value = measured(report_row(&report, check));
        eprintln!("{check}: {value:e}");
        assert!(value < bound, "{check}: {value} >= {bound}:\n{report}");
    }
    let row = report_row(&report, "checkpoint_restart");
    assert!(
        row.contains("PASS") && row.contains("CheckpointUnsupported"),
        "{row}"
    );
}

#[test]
fn generalized_alpha_passes_multibody_conformance_but_constant_torque() {
    let (out, report) = conformance(&[]);
    let what = "cosim conformance multibody -- <Exudyn adapter>";
    // The force switched on at t = dt acts from the interval's start: the
    // adapter restarts the integrator with accelerations under the new
    // wrench (measured 3.3e-13, the kit's bound 1e-6; without the restart
    // half a step's impulse was lost, 1.29e-3).
    let row = report_row(&report, "constant_force");
    assert!(row.contains("PASS"), "{row}");
    // The check Exudyn cannot meet: generalized-alpha is second order, and
    // on Euler parameters the angular velocity follows from the quaternion
    // and its rate, so it carries their truncation error while the rotation
    // axis turns. Measured 6.1e-6 against the kit's 1e-9 (1.5e-6, 3.8e-7,
    // 9.9e-8 with 2, 4, 8 substeps); the lost half-step impulse gave 5.9e-3.
    let unmet = [("constant_torque", 2e-5)];
    for (check, bound) in unmet {
        let row = report_row(&report, check);
        assert!(row.contains("FAIL"), "{row}");
        let value = measured(row);
        eprintln!("{check}: {value:e} (named exception, bound {bound:e})");
        assert!(value < bound, "{check}: {value} >= {bound}: {row}");
    }
    for line in report.lines() {
        let mut words = line.split_whitespace();
        let (Some(check), Some(result)) = (words.next(), words.next()) else {
            continue;
        };
        if !["PASS", "FAIL"].contains(&result) || unmet.iter().any(|(c, _)| *c == check) {
            continue;
        }
        assert_eq!(result, "PASS", "{check}: {}", describe(what, &out));
    }
    assert!(
        report.contains("11 checks, 10 passed, 1 failed"),
        "{}",
        describe(what, &out)
    );
    // Checkpoints are declared unsupported, with the reason.
    let row = report_row(&report, "checkpoint_restart");
    assert!(
        row.contains("PASS") && row.contains("CheckpointUnsupported"),
        "{row}"
    );
}

/// A run of the Exudyn scene that must stop during start-up; its stderr and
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
    let python = exudyn_env();
    let python = python.to_str().unwrap();
    // A Python with iceoryx2 but without exudyn: the adapter answers Hello
    // with the reason, so cosim prints it.
    let hide_exudyn = "import runpy, sys; sys.modules['exudyn'] = None; \
                       sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')";
    let (err, _) = failed_start(
        "no-exudyn",
        adapter_command(python, &["-c", hide_exudyn], MODEL),
    );
    assert!(
        err.contains("the multibody server reported an error during start-up: the Exudyn adapter's environment is missing")
            && err.contains("cannot import exudyn; create it with `solvers/exudyn/setup.sh`"),
        "{err}"
    );
    // A Python without any package (-S: no site-packages): only the log
    // can say it, in one line, and cosim names the log.
    let (err, log) = failed_start("bare-python", adapter_command(python, &["-S"], MODEL));
    assert!(
        err.contains("ended with exit code 1 during start-up; its output is in ")
            && err.contains("multibody.log"),
        "{err}"
    );
    assert!(log.contains("`solvers/exudyn/setup.sh`"), "{log}");
}

#[test]
fn model_script_mistakes_are_refused_naming_the_body() {
    let python = exudyn_env();
    let python = python.to_str().unwrap();
    let original = std::fs::read_to_string(repo().join(MODEL)).unwrap();
    let write = |tag: &str, from: &str, to: &str| {
        assert!(original.contains(from));
        let path = out_dir(tag).with_extension("py");
        std::fs::write(&path, original.replace(from, to)).unwrap();
        path.to_str().unwrap().to_string()
    };
    let renamed = write("renamed", r#"name="sphere""#, r#"name="ball""#);
    let (err, _) = failed_start("renamed", adapter_command(python, &[], &renamed));
    assert!(
        err.contains(&format!("the model script {renamed} has no object named 'sphere' (scene body bodies[0]); its rigid bodies: ball")),
        "{err}"
    );
    let heavy = write("heavy", "mass=0.5105", "mass=510.5");
    let (err, _) = failed_start("heavy", adapter_command(python, &[], &heavy));
    assert!(
        err.contains("body 'sphere': the scene's mass is 0.5105 kg, the model script")
            && err.contains("gives 510.5 kg"),
        "{err}"
    );
    // Held by a spring to the ground, the sphere starts where the script
    // puts it (the origin), which is not the scene's pose.
    let held = write(
        "held",
        "        nodeType=NODE_TYPES[integrator],\n    )\n",
        "        nodeType=NODE_TYPES[integrator],\n    )\n    \
         mbs.CreateCartesianSpringDamper(itemNumbers=[mbs.CreateGround(), \
         mbs.GetObjectNumber('sphere')], stiffness=[1e3] * 3, damping=[0.0] * 3)\n",
    );
    let (err, _) = failed_start("held", adapter_command(python, &[], &held));
    assert!(
        err.contains(&format!("body 'sphere' is held by a connector, so the model script {held} sets its initial pose: position [0.0, 0.0, 0.0]"))
            && err.contains("the scene says [0.0, 0.0, 0.13]"),
        "{err}"
    );
    // A body on Euler parameters under the Lie-group integrator.
    let euler = write(
        "euler-rk4",
        "nodeType=NODE_TYPES[integrator]",
        "nodeType=exu.NodeType.RotationEulerParameters",
    );
    let (err, _) = failed_start("euler-rk4", rk4_command(python, &euler));
    assert!(
        err.contains("body 'sphere': its node is RigidBodyEP; the Exudyn adapter's --integrator rk4-lie-group needs exu.NodeType.RotationRotationVector, NodeRigidBodyRotVecLG"),
        "{err}"
    );
    // Explicit integration would ignore a joint: refused, not run.
    let joint = write(
        "joint-rk4",
        "        nodeType=NODE_TYPES[integrator],\n    )\n",
        "        nodeType=NODE_TYPES[integrator],\n    )\n    \
         mbs.CreateSphericalJoint(itemNumbers=[mbs.CreateGround(), \
         mbs.GetObjectNumber('sphere')], position=[0.0, 0.0, 0.13])\n",
    );
    let (err, _) = failed_start("joint-rk4", rk4_command(python, &joint));
    assert!(
        err.contains(&format!("the model script {joint} has 3 algebraic equations (joints, or the unit norm of Euler-parameter nodes), which Exudyn's explicit --integrator rk4-lie-group does not enforce; use --integrator generalized-alpha")),
        "{err}"
    );
}

#[test]
fn the_exudyn_lander_agrees_with_ours_on_soil() {
    exudyn_env();
    let (rs_dir, ex_dir) =
        run_lander_pair("configs/lander_legs_exudyn.toml", "lander-exudyn", "Exudyn");
    // The same legs on the same bed, both with generalized-alpha at 1e-4 s
    // and joints as constraints. Measured: peak 0.19 %, penetration 0.85 %,
    // impulse 0.17 % (0.44 %, 0.96 %, 0.23 % while the wrench acted half a
    // step late).
    impact_agrees(
        &ex_dir,
        &rs_dir,
        &[
            ("peak_deceleration_g", 0.02),
            ("max_penetration_m", 0.03),
            ("impulse_n_s", 0.03),
        ],
    );
    // Our strut force is positive in compression, Exudyn's in tension.
    // Measured within 0.37 % (impulse), 0.058 % (peak) and 0.74 % (stroke);
    // with the late wrench 0.5 %, 0.23 % and 2.2 %.
    lander_struts_agree(
        &rs_dir,
        &ex_dir,
        "Exudyn",
        |leg| format!("connector:strut_{leg}:force"),
        -1.0,
        &StrutBounds {
            impulse: 0.03,
            peak_force: 0.02,
            stroke: 0.06,
        },
    );
}
