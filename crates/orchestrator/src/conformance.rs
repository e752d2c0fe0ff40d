//! `cosim conformance`: the scripted test of a solver process.
//!
//! The kit plays the orchestrator *and* the missing peer. It writes a resolved
//! scene into a fresh folder under the system temporary directory, starts the
//! solver command with the standard server arguments appended (argument
//! vector, no shell, output to a log file in that folder), waits until the
//! solver's command subscriber and wake listener exist, and then scripts the
//! session: handshake, coupling steps with the peer's data, shutdown. Every
//! outcome is a named check with an analytic expectation; the kit prints one
//! table row per check and exits non-zero when any fails. Afterwards no
//! process of the kit is alive and no iceoryx2 file of its runs remains (that
//! is a check of its own).
//!
//! Multibody checks use one scene with a `[dem]` section (so the solver waits
//! for a wrench sample of step k−1 before step k, zero wrench on step 0), zero
//! gravity and four bodies: one in free flight, one under a constant force,
//! an isotropic one under a constant torque and an asymmetric torque-free
//! tumbler. DEM checks use a container holding one particle, a body held far
//! away and a large sphere pressed onto the particle.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use cosim_protocol::cleanup;
use cosim_protocol::conformance::{checks, session_checks};
use cosim_protocol::controller::{
    advance_message, done_of, expect_checkpoint, expect_ready, expect_restored, CheckpointAnswer,
    ControlError, Controller, PeerDown,
};
use cosim_protocol::names::Party;
use cosim_protocol::transport::{DataIn, DataOut, Inbox, ReceiveError, Wait};
use cosim_protocol::{
    BodyPose, BodyWrench, ControlMessage, RunNames, StepHeader, PROTOCOL_VERSION,
};
use cosim_protocol::{Diagnostics, Role};
use cosim_scene::Scene;

use crate::children::{describe, ServerProcess};

/// Which role the solver under test plays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// A multibody server: receives wrenches, publishes poses.
    Multibody,
    /// A DEM server: receives poses, publishes wrenches.
    Dem,
}

/// Longest wait for the solver's ports after spawning \[s\].
const ATTACH_S: f64 = 30.0;
/// Longest wait for `Ready` (the DEM server settles its bed first) \[s\].
const READY_S: f64 = 120.0;
/// Longest wait for one step's reply and data \[s\].
const STEP_S: f64 = 10.0;
/// A solver must exit within this after `Shutdown` or a refused `Hello` \[s\].
const EXIT_S: f64 = 2.0;

/// One named check and its outcome.
struct Check {
    name: &'static str,
    pass: bool,
    measured: String,
    expected: String,
    tolerance: String,
}

/// The checks of one kit run, in the order they were made.
#[derive(Default)]
struct Report {
    checks: Vec<Check>,
}

impl Report {
    fn add(
        &mut self,
        name: &'static str,
        pass: bool,
        measured: impl Into<String>,
        expected: impl Into<String>,
        tolerance: impl Into<String>,
    ) {
        self.checks.push(Check {
            name,
            pass,
            measured: measured.into(),
            expected: expected.into(),
            tolerance: tolerance.into(),
        });
    }

    /// A check that compares a non-negative error with a bound.
    fn bound(&mut self, name: &'static str, error: f64, bound: f64, what: &str) {
        self.add(
            name,
            error.is_finite() && error <= bound,
            format!("{what} = {error:.3e}"),
            "0",
            format!("<= {bound:.1e}"),
        );
    }

    /// Marks every check in `names` not yet made as failed for `why`.
    fn not_run(&mut self, names: &[&'static str], why: &str) {
        for name in names {
            if !self.checks.iter().any(|c| c.name == *name) {
                self.add(name, false, format!("not run: {why}"), "-", "-");
            }
        }
    }

    /// Puts the checks in the catalogue's order; a listed check the kit did
    /// not make fails as not run, and one it made that is not listed fails.
    fn conform_to(&mut self, role: Role) {
        let listed = checks(role);
        let names: Vec<&'static str> = listed.iter().map(|c| c.name).collect();
        self.not_run(&names, "the kit did not reach it");
        for c in &mut self.checks {
            if !names.contains(&c.name) {
                c.pass = false;
                c.measured = format!("not in the {role} catalogue: {}", c.measured);
            }
        }
        self.checks.sort_by_key(|c| {
            names
                .iter()
                .position(|n| *n == c.name)
                .unwrap_or(usize::MAX)
        });
    }

    fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.pass)
    }

    fn print(&self) {
        let w = self.checks.iter().map(|c| c.name.len()).max().unwrap_or(5);
        println!("{:<w$}  result  measured | expected | tolerance", "check");
        for c in &self.checks {
            println!(
                "{:<w$}  {}    {} | {} | {}",
                c.name,
                if c.pass { "PASS" } else { "FAIL" },
                c.measured,
                c.expected,
                c.tolerance
            );
        }
        let failed = self.checks.iter().filter(|c| !c.pass).count();
        println!(
            "{} checks, {} passed, {failed} failed",
            self.checks.len(),
            self.checks.len() - failed
        );
    }
}

/// Why a scripted session could not go on.
#[derive(Debug, thiserror::Error)]
enum SessionError {
    #[error("cannot start {program:?}: {source}")]
    Spawn {
        program: String,
        source: std::io::Error,
    },
    #[error("the solver (pid {pid}) ended with {status} {during}")]
    Exited {
        pid: u32,
        status: String,
        during: String,
    },
    #[error("no {what} within {seconds} s")]
    Timeout { what: String, seconds: f64 },
    #[error("the solver reported an error: {0}")]
    Remote(String),
    #[error("protocol violation: {0}")]
    Protocol(String),
    #[error("transport: {0}")]
    Transport(String),
}

fn transport(e: impl std::fmt::Display) -> SessionError {
    SessionError::Transport(e.to_string())
}

/// The kit's side of one solver process: its control link (the same
/// [`Controller`] a run uses), data ports and the process itself.
struct Session {
    role: Role,
    process: ServerProcess,
    poses_in: Option<DataIn<BodyPose>>,
    poses_out: Option<DataOut<BodyPose>>,
    wrenches_in: Option<DataIn<BodyWrench>>,
    wrenches_out: Option<DataOut<BodyWrench>>,
    /// Dropped last: every port above belongs to its node.
    ctl: Controller,
}

/// The liveness probe of a session's waits.
fn alive(role: Role, process: &mut ServerProcess) -> impl FnMut() -> Result<(), PeerDown> + '_ {
    move || match process.poll() {
        Some(status) => Err(PeerDown::Exited {
            role,
            status: describe(status),
        }),
        None => Ok(()),
    }
}

impl Session {
    /// Opens the kit's ports (all of them before the solver exists, so no
    /// sample is published before its subscriber), spawns the solver and
    /// waits for its command subscriber and wake listener.
    fn start(
        role: Role,
        command: &[String],
        names: &RunNames,
        dir: &Path,
        scene: &Path,
        n_bodies: usize,
        log: &str,
    ) -> Result<Self, SessionError> {
        let ctl = Controller::open(names, &[role], Wait::Block).map_err(transport)?;
        let endpoint = ctl.endpoint();
        let me = Party::Server(role);
        let (mut poses_in, mut poses_out, mut wrenches_in, mut wrenches_out) =
            (None, None, None, None);
        match role {
            Role::Multibody => {
                poses_in = Some(
                    endpoint
                        .data_in::<BodyPose>(&names.poses(), n_bodies)
                        .map_err(transport)?,
                );
                wrenches_out = Some(
                    endpoint
                        .data_out::<BodyWrench>(&names.wrenches(), n_bodies, &[me])
                        .map_err(transport)?,
                );
            }
            Role::Dem => {
                wrenches_in = Some(
                    endpoint
                        .data_in::<BodyWrench>(&names.wrenches(), n_bodies)
                        .map_err(transport)?,
                );
                poses_out = Some(
                    endpoint
                        .data_out::<BodyPose>(&names.poses(), n_bodies, &[me])
                        .map_err(transport)?,
                );
            }
        }
        let extra = [
            "--run-id".to_string(),
            names.run_id.clone(),
            "--scene".to_string(),
            scene.display().to_string(),
            "--out".to_string(),
            dir.display().to_string(),
        ];
        let process = ServerProcess::spawn(role, command, &extra, &dir.join(log), false, None)
            .map_err(|source| SessionError::Spawn {
                program: command[0].clone(),
                source,
            })?;
        let mut s = Self {
            role,
            process,
            poses_in,
            poses_out,
            wrenches_in,
            wrenches_out,
            ctl,
        };
        let attached = s.ctl.attach(
            Duration::from_secs_f64(ATTACH_S),
            &mut alive(role, &mut s.process),
        );
        attached.map_err(|e| s.error(e, "before attaching to the run"))?;
        Ok(s)
    }

    /// A control error as a session error; `during` says what the kit was
    /// doing.
    fn error(&self, e: ControlError, during: &str) -> SessionError {
        match e {
            ControlError::Exited {
                status, last_word, ..
            } => SessionError::Exited {
                pid: self.process.pid(),
                status: match last_word {
                    Some(reason) => format!("{status} after reporting: {reason}"),
                    None => status,
                },
                during: during.to_string(),
            },
            ControlError::Timeout { what, seconds, .. } => SessionError::Timeout { what, seconds },
            ControlError::Remote { reason, .. } => SessionError::Remote(reason),
            ControlError::Protocol { detail, .. } => SessionError::Protocol(detail),
            e @ (ControlError::Interrupted | ControlError::Transport(_)) => transport(e),
        }
    }

    fn exited(process: &mut ServerProcess, during: &str) -> Result<(), SessionError> {
        match process.poll() {
            Some(status) => Err(SessionError::Exited {
                pid: process.pid(),
                status: describe(status),
                during: during.to_string(),
            }),
            None => Ok(()),
        }
    }

    fn send(&mut self, msg: &ControlMessage) -> Result<(), SessionError> {
        let r = self.ctl.send(self.role, msg);
        r.map_err(|e| self.error(e, "while sending"))
    }

    /// The next control message from the solver, as sent. A solver that
    /// exits after publishing its last message still has that message
    /// delivered.
    fn recv(&mut self, within: f64, what: &str) -> Result<ControlMessage, SessionError> {
        let got = self.ctl.receive(
            &[self.role],
            Duration::from_secs_f64(within),
            what,
            &mut alive(self.role, &mut self.process),
        );
        got.map(|mut m| m.remove(0))
            .map_err(|e| self.error(e, &format!("while waiting for {what}")))
    }

    /// Waits for the solver to exit; returns its status and how long it took.
    fn wait_exit(&mut self, within: f64) -> (Option<std::process::ExitStatus>, f64) {
        let clock = Instant::now();
        while clock.elapsed().as_secs_f64() < within {
            if let Some(s) = self.process.poll() {
                return (Some(s), clock.elapsed().as_secs_f64());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        (None, clock.elapsed().as_secs_f64())
    }

    /// Sends `Hello` with `version` and waits for the answer.
    fn hello(&mut self, version: u32, digest: &str) -> Result<ControlMessage, SessionError> {
        let msg = self.ctl.hello_message(self.role, version, digest);
        self.send(&msg)?;
        self.recv(READY_S, "the answer to Hello")
    }

    /// Sends `Checkpoint{step, path}` and waits for the answer.
    fn checkpoint(&mut self, step: u64, path: &Path) -> Result<CheckpointAnswer, SessionError> {
        self.send(&ControlMessage::Checkpoint {
            step,
            path: path.display().to_string(),
        })?;
        let what = format!("the answer to Checkpoint {step}");
        let reply = self.recv(STEP_S, &what)?;
        expect_checkpoint(self.role, reply, step).map_err(|e| self.error(e, &what))
    }

    /// Sends `Restore{step, path}` and waits for `Restored{step}`.
    fn restore(&mut self, step: u64, path: &Path) -> Result<(), SessionError> {
        self.send(&ControlMessage::Restore {
            step,
            path: path.display().to_string(),
        })?;
        let what = format!("the answer to Restore {step}");
        let reply = self.recv(READY_S, &what)?;
        expect_restored(self.role, reply, step).map_err(|e| self.error(e, &what))
    }

    /// Sends `Advance{k}` and waits for `Done`; returns the step it named
    /// (the `step_order` check compares it with `k`).
    fn advance(&mut self, k: u64, dt: f64) -> Result<(u64, Diagnostics), SessionError> {
        self.send(&advance_message(k, dt))?;
        let what = format!("Done for step {k}");
        let reply = self.recv(STEP_S, &what)?;
        done_of(self.role, reply, k).map_err(|e| self.error(e, &what))
    }
}

/// Waits for the data sample of `step`: `poll` tries to take it (checked for
/// step, length, body order and finiteness by the protocol crate).
fn recv_data(
    inbox: &Inbox,
    process: &mut ServerProcess,
    step: u64,
    mut poll: impl FnMut() -> Result<Option<StepHeader>, ReceiveError>,
) -> Result<StepHeader, SessionError> {
    inbox
        .wait_until(
            Instant::now() + Duration::from_secs_f64(STEP_S),
            || poll().map_err(|e| SessionError::Protocol(e.to_string())),
            || Session::exited(process, &format!("while waiting for data of step {step}")),
        )?
        .ok_or_else(|| SessionError::Timeout {
            what: format!("data sample of step {step} (after its Done)"),
            seconds: STEP_S,
        })
}

/// Checks the `Ready` answer to a valid `Hello`.
fn check_ready(report: &mut Report, answer: &ControlMessage, role: Role, digest: &str) -> bool {
    let expected = format!("Ready v{PROTOCOL_VERSION} {role} {digest}");
    let verdict = expect_ready(answer, role, digest);
    let measured = match (&verdict, answer) {
        (Ok(ready), _) => format!("{expected} ({})", ready.solver),
        (Err(_), ControlMessage::Error { reason }) => format!("Error {reason:?}"),
        (Err(why), _) => why.clone(),
    };
    let ok = verdict.is_ok();
    report.add("handshake", ok, measured, expected, "exact");
    ok
}

/// Sends `Shutdown` and checks for exit status 0 within [`EXIT_S`].
fn check_shutdown(report: &mut Report, s: &mut Session) {
    if let Err(e) = s.send(&ControlMessage::Shutdown) {
        report.add("clean_shutdown", false, e.to_string(), "exit 0", "-");
        return;
    }
    let (status, took) = s.wait_exit(EXIT_S);
    report.add(
        "clean_shutdown",
        status.is_some_and(|st| st.success()),
        match status {
            Some(st) => format!("{} after {took:.3} s", describe(st)),
            None => format!("still running after {took:.3} s"),
        },
        "exit code 0",
        format!("within {EXIT_S} s"),
    );
}

/// Removes every iceoryx2 file of the kit's runs, then checks none is left.
fn check_cleanup(report: &mut Report, runs: &[RunNames]) {
    let mut left = Vec::new();
    for names in runs {
        cleanup::remove_all(names);
        left.extend(cleanup::remaining_files(names));
    }
    report.add(
        "no_leftover_files",
        left.is_empty(),
        if left.is_empty() {
            "0 files".to_string()
        } else {
            format!("{} files, e.g. {}", left.len(), left[0].display())
        },
        "0 files",
        "exact",
    );
}

/// Writes the resolved scene; returns its path and digest.
fn write_scene(scene: &Scene, dir: &Path) -> Result<(PathBuf, String), String> {
    let issues = cosim_scene::validate(scene, dir);
    if !issues.is_empty() {
        let text: Vec<String> = issues.iter().map(|i| i.to_string()).collect();
        return Err(format!("the kit's scene is invalid: {}", text.join("; ")));
    }
    let json = scene.to_resolved_json();
    let path = dir.join("scene.resolved.json");
    std::fs::write(&path, &json).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok((path, cosim_scene::scene_digest(&json)))
}

fn scene_from(value: serde_json::Value) -> Scene {
    serde_json::from_value(value).expect("the kit's scenes match the schema")
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// Rotation matrix (rows) of a quaternion (w, x, y, z), normalised first.
fn rotation(q: [f64; 4]) -> [V3; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = q.map(|c| c / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// World-frame angular momentum R I Rᵀ ω and kinetic energy ½ ωᵀ R I Rᵀ ω
/// of a body with principal moments `inertia` [kg·m²].
fn rotational_state(inertia: V3, q: [f64; 4], w: V3) -> (V3, f64) {
    let r = rotation(q);
    let body_w = [0, 1, 2].map(|j| r[0][j] * w[0] + r[1][j] * w[1] + r[2][j] * w[2]);
    let body_l = [0, 1, 2].map(|j| inertia[j] * body_w[j]);
    let l = [0, 1, 2].map(|i| dot(r[i], body_l));
    (l, 0.5 * dot(w, l))
}

/// Output folder of one kit run: `<temp>/cosim-conformance-<run id>`.
fn out_dir(names: &RunNames) -> Result<PathBuf, String> {
    let dir = std::env::temp_dir().join(format!("cosim-conformance-{}", names.run_id));
    std::fs::create_dir_all(&dir)
        .map_err(|e| format!("cannot create output folder {}: {e}", dir.display()))?;
    Ok(dir)
}

/// `cosim conformance <role> -- <command...>`: runs the checks of `target`
/// against the solver started by `command`. Exit 0 only when every check
/// passes; 2 when the kit itself cannot set up.
pub fn run(target: Target, command: &[String]) -> ExitCode {
    if command.is_empty() {
        eprintln!("error: no solver command given after --");
        return ExitCode::from(2);
    }
    let names = RunNames::unique();
    let dir = match out_dir(&names) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    println!(
        "conformance of {:?} as the {} role; scene and logs in {}",
        command.join(" "),
        match target {
            Target::Multibody => "multibody",
            Target::Dem => "DEM",
        },
        dir.display()
    );
    let mut report = Report::default();
    let outcome = match target {
        Target::Multibody => multibody(&mut report, command, &dir, names),
        Target::Dem => dem(&mut report, command, &dir, names),
    };
    if let Err(e) = outcome {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    report.conform_to(match target {
        Target::Multibody => Role::Multibody,
        Target::Dem => Role::Dem,
    });
    report.print();
    if report.passed() {
        let _ = std::fs::remove_dir_all(&dir);
        ExitCode::SUCCESS
    } else {
        println!("logs in {}", dir.display());
        ExitCode::FAILURE
    }
}

/// Coupling interval of the multibody session \[s\].
const MB_DT: f64 = 1e-3;
/// Steps of the multibody session.
const MB_STEPS: u64 = 1000;

/// The bodies of the multibody scene, their load and the quantities the
/// analytic answers need.
struct MbBody {
    name: &'static str,
    mass: f64,
    inertia: V3,
    position: V3,
    velocity: V3,
    angular_velocity: V3,
    orientation: [f64; 4],
    force: V3,
    torque: V3,
}

fn mb_bodies() -> Vec<MbBody> {
    let s = (0.5f64).sqrt();
    vec![
        MbBody {
            name: "free",
            mass: 2.0,
            inertia: [0.1, 0.1, 0.1],
            position: [0.1, 0.2, 0.3],
            velocity: [0.5, -0.25, 1.0],
            angular_velocity: [0.0; 3],
            orientation: [1.0, 0.0, 0.0, 0.0],
            force: [0.0; 3],
            torque: [0.0; 3],
        },
        MbBody {
            name: "pushed",
            mass: 3.0,
            inertia: [0.2, 0.2, 0.2],
            position: [1.0, 0.0, 0.0],
            velocity: [0.2, 0.0, -0.1],
            angular_velocity: [0.0; 3],
            orientation: [1.0, 0.0, 0.0, 0.0],
            force: [1.5, -0.6, 0.9],
            torque: [0.0; 3],
        },
        MbBody {
            name: "spun",
            mass: 1.0,
            inertia: [0.02, 0.02, 0.02],
            position: [2.0, 0.0, 0.0],
            velocity: [0.0; 3],
            angular_velocity: [0.0, 0.0, 2.0],
            orientation: [s, s, 0.0, 0.0],
            force: [0.0; 3],
            torque: [0.1, 0.05, -0.2],
        },
        MbBody {
            name: "tumbler",
            mass: 4.0,
            inertia: [1.0, 2.0, 2.5],
            position: [3.0, 0.0, 0.0],
            velocity: [0.0; 3],
            angular_velocity: [0.4, 1.2, -0.7],
            orientation: [0.9, 0.3, -0.2, 0.1],
            force: [0.0; 3],
            torque: [0.0; 3],
        },
    ]
}

fn unit(q: [f64; 4]) -> [f64; 4] {
    let n = (q.iter().map(|c| c * c).sum::<f64>()).sqrt();
    q.map(|c| c / n)
}

/// A tiny DEM section (one particle) that only makes the scene coupled; the
/// kit plays the DEM side in the multibody session.
fn dem_section(dir: &Path, gravity: V3, count: usize) -> serde_json::Value {
    serde_json::json!({
        "gravity": gravity,
        "dem": { "dt": 2e-5, "threads": 1, "rolling": "none" },
        "materials": [
            { "name": "grain", "density": 2500.0, "shear_modulus": 1e7, "poisson": 0.3 },
            { "name": "steel", "density": 7800.0, "shear_modulus": 79e9, "poisson": 0.3 },
        ],
        "interactions": [
            { "materials": ["grain", "grain"], "restitution": 0.2, "friction": 0.5 },
            { "materials": ["grain", "steel"], "restitution": 0.2, "friction": 0.5 },
        ],
        "particles": { "material": "grain", "size": { "kind": "mono", "radius": PARTICLE_R } },
        "bed": {
            "container_min": [-0.01, -0.01, 0.0],
            "container_max": [0.01, 0.01, 0.04],
            "count": count,
            "seed": 3,
            "settle_ke_per_particle": 1e-12,
            "cache_dir": dir.join("beds").display().to_string(),
        },
    })
}

fn merge(mut a: serde_json::Value, b: serde_json::Value) -> serde_json::Value {
    if let (Some(a), serde_json::Value::Object(b)) = (a.as_object_mut(), b) {
        a.extend(b);
    }
    a
}

/// The multibody session is checkpointed after this many steps; a second
/// instance restored from it must then give the same poses for
/// [`MB_RESTART_STEPS`] steps.
const MB_CHECKPOINT_STEP: u64 = 500;
const MB_RESTART_STEPS: u64 = 20;

fn multibody(
    report: &mut Report,
    command: &[String],
    dir: &Path,
    names: RunNames,
) -> Result<(), String> {
    let bodies = mb_bodies();
    let body_json: Vec<serde_json::Value> = bodies
        .iter()
        .map(|b| {
            serde_json::json!({
                "name": b.name,
                "mass": b.mass,
                "inertia": b.inertia,
                "position": b.position,
                "velocity": b.velocity,
                "angular_velocity": b.angular_velocity,
                "orientation": unit(b.orientation),
            })
        })
        .collect();
    let scene = scene_from(merge(
        serde_json::json!({
            "name": "conformance_multibody",
            "duration": MB_DT * MB_STEPS as f64,
            "coupling": {
                "scheme": "serial",
                "interval": MB_DT,
                "step_deadline_s": STEP_S,
                "startup_deadline_s": READY_S,
            },
            "multibody": { "integrator": "rk4", "substeps": 1 },
            "bodies": body_json,
        }),
        dem_section(dir, [0.0; 3], 1),
    ));
    let (scene_path, digest) = write_scene(&scene, dir)?;
    let n = bodies.len();
    let mut runs = vec![names.clone()];

    let session = Session::start(
        Role::Multibody,
        command,
        &names,
        dir,
        &scene_path,
        n,
        "multibody.log",
    );
    let checkpoint = dir.join("multibody-checkpoint.state");
    let mut answer = None;
    match session {
        Err(e) => report.not_run(&session_checks(Role::Multibody), &e.to_string()),
        Ok(mut s) => {
            let poses = mb_session(report, &mut s, &digest, &bodies, &checkpoint, &mut answer);
            match poses {
                Err(e) => report.not_run(&session_checks(Role::Multibody), &e.to_string()),
                Ok(poses) => {
                    mb_physics(report, &bodies, &poses);
                    check_shutdown(report, &mut s);
                    let restart = RunNames::unique();
                    runs.push(restart.clone());
                    let setup = Restart {
                        command,
                        names: &restart,
                        dir,
                        scene: &scene_path,
                        digest: &digest,
                        checkpoint: &checkpoint,
                    };
                    checkpoint_restart(report, answer, &setup, &bodies, &poses);
                }
            }
        }
    }

    let refusal = RunNames::unique();
    runs.push(refusal.clone());
    version_refusal(report, command, &refusal, dir, &scene_path, n, &digest);
    check_cleanup(report, &runs);
    Ok(())
}

/// The interface Jacobian the kit sends with every wrench to a multibody
/// solver whose scene does not ask for it: a solver must ignore it, which
/// the motion checks see (stiffness [N/m, N·m/rad], damping [N·s/m, N·m·s/rad]).
const IGNORED_STIFFNESS: f64 = -1e3;
const IGNORED_DAMPING: f64 = -10.0;

/// The constant load of each kit body, published for every step.
fn mb_wrenches(bodies: &[MbBody]) -> Vec<BodyWrench> {
    bodies
        .iter()
        .enumerate()
        .map(|(i, b)| BodyWrench {
            body_id: i as u32,
            reserved: 0,
            force: b.force,
            torque: b.torque,
            peak_force: norm(b.force),
            stiffness: std::array::from_fn(|r| {
                std::array::from_fn(|c| if r == c { IGNORED_STIFFNESS } else { 0.0 })
            }),
            damping: std::array::from_fn(|r| {
                std::array::from_fn(|c| if r == c { IGNORED_DAMPING } else { 0.0 })
            }),
        })
        .collect()
}

/// Handshake and every step, with a `Checkpoint` after
/// [`MB_CHECKPOINT_STEP`] steps (its answer goes to `answer`); returns the
/// poses of steps 0, 1, ….
fn mb_session(
    report: &mut Report,
    s: &mut Session,
    digest: &str,
    bodies: &[MbBody],
    checkpoint: &Path,
    answer: &mut Option<Result<CheckpointAnswer, String>>,
) -> Result<Vec<Vec<BodyPose>>, SessionError> {
    let ready = s.hello(PROTOCOL_VERSION, digest)?;
    if !check_ready(report, &ready, Role::Multibody, digest) {
        return Err(SessionError::Protocol("handshake refused".into()));
    }
    let n = bodies.len();
    let wrench = mb_wrenches(bodies);
    let mut poses = Vec::with_capacity(MB_STEPS as usize);
    let mut order_problems = Vec::new();
    let mut buf = Vec::with_capacity(n);
    for k in 0..MB_STEPS {
        if k > 0 {
            let out = s.wrenches_out.as_mut().expect("multibody session");
            out.send(k - 1, k as f64 * MB_DT, &wrench)
                .map_err(transport)?;
        }
        if k == MB_CHECKPOINT_STEP {
            // As in a run: after Done of step k−1 and the wrench of step k−1.
            let got = s.checkpoint(k, checkpoint);
            let failed = got.is_err();
            *answer = Some(got.map_err(|e| e.to_string()));
            if failed {
                break;
            }
        }
        let (done, _) = s.advance(k, MB_DT)?;
        if done != k {
            order_problems.push(format!("Done for step {done} answering Advance {k}"));
        }
        let Session {
            ctl,
            process,
            poses_in,
            ..
        } = &mut *s;
        let input = poses_in.as_ref().expect("multibody session");
        let header = recv_data(ctl.inbox(), process, k, || input.try_recv_step(k, &mut buf));
        match header {
            Ok(h) if h.n_bodies as usize == n => {}
            Ok(h) => order_problems.push(format!("pose of step {k} has {} bodies", h.n_bodies)),
            Err(e) => {
                order_problems.push(e.to_string());
                break;
            }
        }
        poses.push(buf.clone());
    }
    report.add(
        "step_order",
        order_problems.is_empty() && poses.len() == MB_STEPS as usize,
        if order_problems.is_empty() {
            format!("{} steps in order, {n} bodies each", poses.len())
        } else {
            order_problems[0].clone()
        },
        format!("Done.step = Advance.step = pose step, {n} bodies, {MB_STEPS} steps"),
        "exact",
    );
    Ok(poses)
}

/// Where a restarted instance runs and what it restores.
struct Restart<'a> {
    command: &'a [String],
    names: &'a RunNames,
    dir: &'a Path,
    scene: &'a Path,
    digest: &'a str,
    checkpoint: &'a Path,
}

/// `checkpoint_restart`: a solver that answered `CheckpointDone` must, in a
/// new instance given `Restore`, continue with bitwise the poses of the
/// uninterrupted session, taking the wrench of step k−1 published before
/// the checkpoint from its file (the kit does not publish it again). A
/// solver that answered `CheckpointUnsupported` passes (checkpoints are
/// optional); one that answered anything else fails.
fn checkpoint_restart(
    report: &mut Report,
    answer: Option<Result<CheckpointAnswer, String>>,
    r: &Restart,
    bodies: &[MbBody],
    poses: &[Vec<BodyPose>],
) {
    let k0 = MB_CHECKPOINT_STEP;
    let expected = format!(
        "CheckpointUnsupported, or CheckpointDone at step {k0} and a restored instance \
         repeating steps {k0}..{}",
        k0 + MB_RESTART_STEPS
    );
    let answer = match answer {
        None => Err("the session ended before the checkpoint".to_string()),
        Some(a) => a,
    };
    let (pass, measured) = match answer {
        Err(e) => (false, e),
        Ok(CheckpointAnswer::Unsupported(reason)) => {
            (true, format!("CheckpointUnsupported {reason:?}"))
        }
        Ok(CheckpointAnswer::Done) => match restarted_poses(r, bodies) {
            Err(e) => (false, format!("restored instance: {e}")),
            Ok(again) => {
                let differing = again
                    .iter()
                    .zip(&poses[k0 as usize..])
                    .position(|(a, b)| a.iter().zip(b).any(|(p, q)| !p.bitwise_eq(q)));
                match differing {
                    None if again.len() == MB_RESTART_STEPS as usize => {
                        (true, format!("{} steps bitwise equal", again.len()))
                    }
                    None => (false, format!("only {} steps", again.len())),
                    Some(i) => (false, format!("pose of step {} differs", k0 + i as u64)),
                }
            }
        },
    };
    report.add("checkpoint_restart", pass, measured, expected, "bitwise");
}

/// Starts a second instance, restores the checkpoint and runs
/// [`MB_RESTART_STEPS`] steps; returns their poses.
fn restarted_poses(r: &Restart, bodies: &[MbBody]) -> Result<Vec<Vec<BodyPose>>, SessionError> {
    let n = bodies.len();
    let mut s = Session::start(
        Role::Multibody,
        r.command,
        r.names,
        r.dir,
        r.scene,
        n,
        "multibody-restart.log",
    )?;
    let ready = s.hello(PROTOCOL_VERSION, r.digest)?;
    if !matches!(ready, ControlMessage::Ready { .. }) {
        return Err(SessionError::Protocol(format!(
            "expected Ready, got {}",
            ready.kind()
        )));
    }
    let k0 = MB_CHECKPOINT_STEP;
    s.restore(k0, r.checkpoint)?;
    let wrench = mb_wrenches(bodies);
    let mut poses = Vec::new();
    let mut buf = Vec::with_capacity(n);
    for k in k0..k0 + MB_RESTART_STEPS {
        if k > k0 {
            let out = s.wrenches_out.as_mut().expect("multibody session");
            out.send(k - 1, k as f64 * MB_DT, &wrench)
                .map_err(transport)?;
        }
        let (done, _) = s.advance(k, MB_DT)?;
        if done != k {
            return Err(SessionError::Protocol(format!(
                "Done for step {done} answering Advance {k}"
            )));
        }
        let Session {
            ctl,
            process,
            poses_in,
            ..
        } = &mut s;
        let input = poses_in.as_ref().expect("multibody session");
        recv_data(ctl.inbox(), process, k, || input.try_recv_step(k, &mut buf))?;
        poses.push(buf.clone());
    }
    s.send(&ControlMessage::Shutdown)?;
    s.wait_exit(EXIT_S);
    Ok(poses)
}

/// The analytic checks over the recorded poses. The load published for step
/// k−1 acts on interval k, so it acts from t = Δ on (step 0 has zero wrench).
fn mb_physics(report: &mut Report, bodies: &[MbBody], poses: &[Vec<BodyPose>]) {
    let lag = |t: f64| (t - MB_DT).max(0.0);
    let (mut free, mut force, mut torque) = (0.0f64, 0.0f64, 0.0f64);
    let (mut energy, mut momentum) = (0.0f64, 0.0f64);
    let tumbler = &bodies[3];
    let (l0, e0) = rotational_state(
        tumbler.inertia,
        unit(tumbler.orientation),
        tumbler.angular_velocity,
    );
    for (k, step) in poses.iter().enumerate() {
        let t = (k + 1) as f64 * MB_DT;
        let b = &bodies[0];
        let exact = add(b.position, scale(b.velocity, t));
        free = free.max(norm(sub(step[0].position, exact)));

        let b = &bodies[1];
        let drift = add(b.position, scale(b.velocity, t));
        let exact = add(drift, scale(b.force, lag(t).powi(2) / (2.0 * b.mass)));
        let displacement = norm(sub(exact, b.position));
        force = force.max(norm(sub(step[1].position, exact)) / displacement);

        let b = &bodies[2];
        let exact = add(b.angular_velocity, scale(b.torque, lag(t) / b.inertia[0]));
        torque = torque.max(norm(sub(step[2].angular_velocity, exact)) / norm(exact));

        let p = &step[3];
        let (l, e) = rotational_state(tumbler.inertia, p.orientation, p.angular_velocity);
        energy = energy.max((e - e0).abs() / e0);
        momentum = momentum.max(norm(sub(l, l0)) / norm(l0));
    }
    let empty = poses.is_empty();
    let nan_if = |x: f64| if empty { f64::NAN } else { x };
    report.bound(
        "free_flight",
        nan_if(free),
        1e-9,
        "max |x - (x0 + v0 t)| [m]",
    );
    report.bound(
        "constant_force",
        nan_if(force),
        1e-6,
        "max |x - (x0 + v0 t + F (t-dt)^2/2m)| / |x - x0|",
    );
    report.bound(
        "constant_torque",
        nan_if(torque),
        1e-9,
        "max |w - (w0 + tau (t-dt)/I)| / |w|",
    );
    report.bound(
        "torque_free_energy",
        nan_if(energy),
        1e-6,
        "max |T - T0| / T0",
    );
    report.bound(
        "torque_free_momentum",
        nan_if(momentum),
        1e-6,
        "max |L - L0| / |L0|",
    );
}

/// A second instance gets `Hello` with the next protocol version: it must answer
/// `Error` naming both versions and exit non-zero within [`EXIT_S`].
fn version_refusal(
    report: &mut Report,
    command: &[String],
    names: &RunNames,
    dir: &Path,
    scene: &Path,
    n: usize,
    digest: &str,
) {
    let expected = format!(
        "Error naming versions {PROTOCOL_VERSION} and {}, then exit != 0",
        PROTOCOL_VERSION + 1
    );
    let tolerance = format!("exit within {EXIT_S} s");
    let mut s = match Session::start(
        Role::Multibody,
        command,
        names,
        dir,
        scene,
        n,
        "multibody-refusal.log",
    ) {
        Ok(s) => s,
        Err(e) => {
            report.add("version_refusal", false, e.to_string(), expected, tolerance);
            return;
        }
    };
    let wrong = PROTOCOL_VERSION + 1;
    let answer = s.hello(wrong, digest);
    let (reason_ok, measured) = match &answer {
        Ok(ControlMessage::Error { reason }) => {
            let numbers: Vec<u64> = reason
                .split(|c: char| !c.is_ascii_digit())
                .filter_map(|w| w.parse().ok())
                .collect();
            (
                numbers.contains(&(PROTOCOL_VERSION as u64)) && numbers.contains(&(wrong as u64)),
                format!("Error {reason:?}"),
            )
        }
        Ok(other) => (false, format!("answered {}", other.kind())),
        Err(e) => (false, e.to_string()),
    };
    let (status, took) = s.wait_exit(EXIT_S);
    let exit_ok = status.is_some_and(|st| !st.success());
    let exit = match status {
        Some(st) => format!("{} after {took:.3} s", describe(st)),
        None => format!("still running after {took:.3} s"),
    };
    report.add(
        "version_refusal",
        reason_ok && exit_ok,
        format!("{measured}; {exit}"),
        expected,
        tolerance,
    );
}

/// Particle radius of the DEM scenes \[m\].
const PARTICLE_R: f64 = 0.005;
/// Radius of the pressing sphere \[m\]: large, so the particle's lateral
/// position hardly matters and R* = rR/(r+R) is close to r.
const PRESS_R: f64 = 0.5;
/// Total overlap body–particle plus particle–floor while held \[m\].
const PRESS_OVERLAP: f64 = 1e-4;
/// Coupling interval of the DEM session \[s\] (5 DEM steps).
const DEM_INTERVAL: f64 = 1e-4;
/// Phases of the pressing body \[s\]: fast approach to 1 mm above contact,
/// slow approach to the held height, hold; the force is averaged over the
/// last `DEM_MEASURE` of the hold.
const DEM_APPROACH: f64 = 0.01;
const DEM_PRESS: f64 = 0.01;
const DEM_HOLD: f64 = 0.03;
const DEM_MEASURE: f64 = 0.01;
/// Height of the far body's centre and its radius \[m\].
const FAR_POSITION: V3 = [2.0, 0.0, 0.0];

/// Hertz normal force 4/3 E* √R* δ^{3/2} \[N\].
fn hertz(e_star: f64, r_star: f64, delta: f64) -> f64 {
    4.0 / 3.0 * e_star * r_star.sqrt() * delta.max(0.0).powf(1.5)
}

/// E* of two materials (shear modulus G, Poisson ν): 1/E* = Σ (1−ν²)/E,
/// E = 2G(1+ν).
fn e_star(a: &cosim_scene::Material, b: &cosim_scene::Material) -> f64 {
    let c = |m: &cosim_scene::Material| {
        (1.0 - m.poisson * m.poisson) / (2.0 * m.shear_modulus * (1.0 + m.poisson))
    };
    1.0 / (c(a) + c(b))
}

/// Equilibrium of a particle squeezed between a body above and the floor
/// below: F_floor(δ2) = F_body(δ1) + m g with δ1 + δ2 = `total`. Returns
/// (δ1, F_body).
fn squeezed(body: (f64, f64), floor: (f64, f64), weight: f64, total: f64) -> (f64, f64) {
    let residual =
        |d1: f64| hertz(floor.0, floor.1, total - d1) - hertz(body.0, body.1, d1) - weight;
    let (mut lo, mut hi) = (0.0, total);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if residual(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let d1 = 0.5 * (lo + hi);
    (d1, hertz(body.0, body.1, d1))
}

/// Centre of the single settled particle, read from the DEM server's bed
/// cache (`beds/bed-<key>.bin`: magic, version u32, time f64, three u64
/// counts, then id u32, radius f64, position 3 × f64 of the first particle).
/// A solver that writes no such file gets the container centre at rest.
fn settled_particle(dir: &Path) -> Option<(V3, f64)> {
    let entries = std::fs::read_dir(dir.join("beds")).ok()?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !(name.starts_with("bed-") && name.ends_with(".bin")) {
            continue;
        }
        let bytes = std::fs::read(e.path()).ok()?;
        if bytes.len() < 80 || &bytes[..8] != b"CSDEMBED" {
            continue;
        }
        let f = |at: usize| f64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
        return Some(([f(56), f(64), f(72)], f(48)));
    }
    None
}

fn dem(report: &mut Report, command: &[String], dir: &Path, names: RunNames) -> Result<(), String> {
    let g = 9.81;
    let duration = DEM_APPROACH + DEM_PRESS + DEM_HOLD;
    let start = [0.0, 0.0, PRESS_R + 2.0 * PARTICLE_R + 0.02];
    let scene = scene_from(merge(
        serde_json::json!({
            "name": "conformance_dem",
            "duration": duration,
            "coupling": {
                "scheme": "serial",
                "interface_jacobian": true,
                "interval": DEM_INTERVAL,
                "step_deadline_s": STEP_S,
                "startup_deadline_s": READY_S,
            },
            "bodies": [
                {
                    "name": "far", "mass": 1.0, "inertia": [1e-4, 1e-4, 1e-4],
                    "position": FAR_POSITION, "material": "steel",
                    "shape": { "kind": "sphere", "radius": 0.01 },
                },
                {
                    "name": "press", "mass": 1.0, "inertia": [0.1, 0.1, 0.1],
                    "position": start, "material": "steel",
                    "shape": { "kind": "sphere", "radius": PRESS_R },
                },
            ],
        }),
        dem_section(dir, [0.0, 0.0, -g], 1),
    ));
    if let Ok((_, Err(e))) = cosim_dem_server::time_step_report(&scene) {
        return Err(format!(
            "the kit's DEM scene fails the time-step check: {e}"
        ));
    }
    let (scene_path, digest) = write_scene(&scene, dir)?;
    let grain = scene.material("grain").expect("kit scene").clone();
    let steel = scene.material("steel").expect("kit scene").clone();

    let session = Session::start(Role::Dem, command, &names, dir, &scene_path, 2, "dem.log");
    match session {
        Err(e) => report.not_run(&session_checks(Role::Dem), &e.to_string()),
        Ok(mut s) => match dem_session(report, &mut s, &digest, dir, start) {
            Err(e) => report.not_run(&session_checks(Role::Dem), &e.to_string()),
            Ok(run) => {
                let zero = run
                    .far
                    .iter()
                    .flat_map(|w| w.force.iter().chain(&w.torque).chain([&w.peak_force]))
                    .fold(0.0f64, |m, x| m.max(x.abs()));
                report.add(
                    "zero_wrench_clear",
                    zero == 0.0 && !run.far.is_empty(),
                    format!("max |F|, |T|, peak of the far body {zero:e}"),
                    "0 exactly",
                    "exact",
                );
                let mass = grain.density * 4.0 / 3.0 * std::f64::consts::PI * PARTICLE_R.powi(3);
                let body = (
                    e_star(&grain, &steel),
                    PARTICLE_R * PRESS_R / (PARTICLE_R + PRESS_R),
                );
                let floor = (e_star(&grain, &grain), PARTICLE_R);
                let (d1, f) = squeezed(body, floor, mass * g, PRESS_OVERLAP);
                check_interface_stiffness(report, &run.last_press, body, d1);
                let rel = (run.mean_force - f).abs() / f;
                report.add(
                    "hertz_force",
                    rel <= 0.02,
                    format!(
                        "mean F_z {:.5e} N ({:+.3} %){}",
                        run.mean_force,
                        100.0 * (run.mean_force - f) / f,
                        if run.particle_known {
                            ""
                        } else {
                            ", particle position assumed"
                        }
                    ),
                    format!(
                        "{f:.5e} N (delta body {d1:.3e} m, floor {:.3e} m)",
                        PRESS_OVERLAP - d1
                    ),
                    "2 %",
                );
                check_shutdown(report, &mut s);
            }
        },
    }
    check_cleanup(report, &[names]);
    Ok(())
}

/// The DEM's interface Jacobian of the held body against the Hertz tangent
/// stiffness dF/dδ = 2E*√(R*δ1) of its one contact, `body` = (E*, R*). The
/// Jacobian is optional: one that is all zero passes, and the row says so.
fn check_interface_stiffness(report: &mut Report, w: &BodyWrench, body: (f64, f64), d1: f64) {
    let entries = || w.stiffness.iter().chain(&w.damping).flatten();
    let expected = -2.0 * body.0 * (body.1 * d1).sqrt();
    let k = w.stiffness;
    let scale = entries().fold(0.0f64, |m, x| m.max(x.abs()));
    let asymmetry = (0..6)
        .flat_map(|r| (0..6).map(move |c| (r, c)))
        .map(|(r, c)| {
            (k[r][c] - k[c][r])
                .abs()
                .max((w.damping[r][c] - w.damping[c][r]).abs())
        })
        .fold(0.0f64, f64::max);
    let (pass, measured) = if entries().all(|x| *x == 0.0) {
        (true, "no Jacobian sent (all zero)".to_string())
    } else {
        let rel = (k[2][2] - expected) / expected;
        (
            rel.abs() <= 0.05 && asymmetry <= 1e-9 * scale && w.damping[2][2] < 0.0,
            format!(
                "K_zz {:.5e} N/m ({:+.3} %), C_zz {:.3e} N*s/m, max asymmetry {asymmetry:.1e}",
                k[2][2],
                100.0 * rel,
                w.damping[2][2]
            ),
        )
    };
    report.add(
        "interface_stiffness",
        pass,
        measured,
        format!("K_zz {expected:.5e} N/m, K and C symmetric, C_zz < 0 (or no Jacobian)"),
        "5 %",
    );
}

/// What the DEM session measured.
struct DemRun {
    /// Wrench of the far body, every step.
    far: Vec<BodyWrench>,
    /// Wrench of the pressing body at the last step.
    last_press: BodyWrench,
    /// Mean vertical force on the pressing body over the measuring window \[N\].
    mean_force: f64,
    /// Whether the particle's position came from the solver's bed file.
    particle_known: bool,
}

/// Position of the pressing body at time `t` \[s\]: straight to 1 mm above
/// contact over the particle, slowly down to the held height, then held.
fn press_path(t: f64, start: V3, above: V3, held: V3) -> V3 {
    let lerp = |a: V3, b: V3, s: f64| add(a, scale(sub(b, a), s.clamp(0.0, 1.0)));
    if t <= DEM_APPROACH {
        lerp(start, above, t / DEM_APPROACH)
    } else {
        lerp(above, held, (t - DEM_APPROACH) / DEM_PRESS)
    }
}

fn dem_session(
    report: &mut Report,
    s: &mut Session,
    digest: &str,
    dir: &Path,
    start: V3,
) -> Result<DemRun, SessionError> {
    let answer = s.hello(PROTOCOL_VERSION, digest)?;
    if !check_ready(report, &answer, Role::Dem, digest) {
        return Err(SessionError::Protocol("handshake refused".into()));
    }
    let found = settled_particle(dir);
    let (particle, _) = found.unwrap_or(([0.0, 0.0, PARTICLE_R], PARTICLE_R));
    let floor = 0.0;
    let held_z = floor + 2.0 * PARTICLE_R + PRESS_R - PRESS_OVERLAP;
    let held = [particle[0], particle[1], held_z];
    let above = [particle[0], particle[1], held_z + PRESS_OVERLAP + 1e-3];
    let steps = ((DEM_APPROACH + DEM_PRESS + DEM_HOLD) / DEM_INTERVAL).round() as u64;
    let measure_from = steps - (DEM_MEASURE / DEM_INTERVAL).round() as u64;
    let pose = |id: u32, p: V3, v: V3| BodyPose {
        body_id: id,
        reserved: 0,
        position: p,
        orientation: [1.0, 0.0, 0.0, 0.0],
        velocity: v,
        angular_velocity: [0.0; 3],
    };
    let mut far = Vec::with_capacity(steps as usize);
    let mut last_press = BodyWrench::default();
    let (mut sum, mut count) = (0.0, 0u64);
    let mut order_problems = Vec::new();
    let mut buf = Vec::with_capacity(2);
    for k in 0..steps {
        let (t0, t1) = (k as f64 * DEM_INTERVAL, (k + 1) as f64 * DEM_INTERVAL);
        let (p0, p1) = (
            press_path(t0, start, above, held),
            press_path(t1, start, above, held),
        );
        let v = scale(sub(p1, p0), 1.0 / DEM_INTERVAL);
        let poses = [pose(0, FAR_POSITION, [0.0; 3]), pose(1, p1, v)];
        s.poses_out
            .as_mut()
            .expect("DEM session")
            .send(k, t1, &poses)
            .map_err(transport)?;
        let (done, _) = s.advance(k, DEM_INTERVAL)?;
        if done != k {
            order_problems.push(format!("Done for step {done} answering Advance {k}"));
        }
        let Session {
            ctl,
            process,
            wrenches_in,
            ..
        } = &mut *s;
        let input = wrenches_in.as_ref().expect("DEM session");
        match recv_data(ctl.inbox(), process, k, || input.try_recv_step(k, &mut buf)) {
            Ok(h) if h.n_bodies == 2 => {}
            Ok(h) => order_problems.push(format!("wrench of step {k} has {} bodies", h.n_bodies)),
            Err(e) => {
                order_problems.push(e.to_string());
                break;
            }
        }
        far.push(buf[0]);
        last_press = buf[1];
        if k >= measure_from {
            sum += buf[1].force[2];
            count += 1;
        }
    }
    report.add(
        "step_order",
        order_problems.is_empty() && far.len() == steps as usize,
        if order_problems.is_empty() {
            format!("{} steps in order, 2 bodies each", far.len())
        } else {
            order_problems[0].clone()
        },
        format!("Done.step = Advance.step = wrench step, 2 bodies, {steps} steps"),
        "exact",
    );
    Ok(DemRun {
        far,
        last_press,
        mean_force: if count > 0 {
            sum / count as f64
        } else {
            f64::NAN
        },
        particle_known: found.is_some(),
    })
}
