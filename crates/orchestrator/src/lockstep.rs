//! The lock-step loop: the orchestrator owns time (integer step × interval),
//! the order of the two servers, and the run's output.
//!
//! Serial (Gauss–Seidel) step k: multibody advances [t_k, t_k+1] with the
//! wrench of step k−1 and publishes the pose at t_k+1; then DEM moves the body
//! from the pose at t_k to that pose and publishes the mean wrench of step k.
//! Parallel (Jacobi) step k: both advance at once, multibody on wrench k−1,
//! DEM extrapolating the pose of step k−1.
//! Implicit step k: the serial order, repeated until the wrench converges
//! ([`implicit`]).

mod implicit;

pub use implicit::{IntervalIterations, IterationTotals};

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cosim_protocol::cleanup;
use cosim_protocol::controller::{
    advance_message, expect_done, CheckpointAnswer, ControlError, Controller, PeerDown, Peers,
};
use cosim_protocol::scheme;
use cosim_protocol::transport::{DataIn, ReceiveError, Wait};
use cosim_protocol::wire::CheckedElement;
use cosim_protocol::*;
use cosim_scene::prescribed::PrescribedMotion;
use cosim_scene::{Motion, Scene};
use tracing::{info, warn};

use crate::atomic_file;
use crate::bed_grading;
use crate::checkpoint::{OrchestratorState, Resume};
use crate::children::{describe, ServerProcess};
use crate::memory_budget::MemoryBudget;
use crate::metrics::{self, Sample};
use crate::output_folder::{self, Contents};
use crate::progress::Progress;
use crate::record::{dot, up_axis, Recorder};

/// Why a run stopped early. Every variant names the process and the step.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("cannot start the {role} server {program:?}: {source}")]
    Spawn {
        role: Role,
        program: String,
        source: std::io::Error,
    },
    #[error("the {role} server {program:?} (pid {pid}) ended with {status} {at}{log_hint}")]
    ServerExited {
        role: Role,
        program: String,
        pid: u32,
        status: String,
        at: String,
        /// Where to read why, when the server said nothing before it ended
        /// during start-up (`; its output is in ...`), else empty.
        log_hint: String,
    },
    #[error("the {role} server {program:?} (pid {pid}) did not answer within {seconds} s {at} (hung or stopped)")]
    ServerHung {
        role: Role,
        program: String,
        pid: u32,
        seconds: f64,
        at: String,
    },
    #[error("the {role} server reported an error {at}: {reason}")]
    ServerError {
        role: Role,
        reason: String,
        at: String,
    },
    #[error("the {role} server {program:?} (pid {pid}) sent data that is refused {at}: {detail}")]
    BadData {
        role: Role,
        program: String,
        pid: u32,
        detail: String,
        at: String,
    },
    #[error("protocol violation by the {role} server {at}: {detail}")]
    Protocol {
        role: Role,
        detail: String,
        at: String,
    },
    #[error("interrupted (Ctrl-C) {at}")]
    Interrupted { at: String },
    #[error("{0}")]
    Transport(String),
    #[error("cannot write output: {0}")]
    Output(#[from] std::io::Error),
    #[error("{0}")]
    Write(#[from] crate::output::WriteError),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error("implicit coupling at step {step}: {detail}")]
    Implicit { step: u64, detail: String },
}

fn at(step: Option<u64>) -> String {
    match step {
        None => "during start-up".to_string(),
        Some(k) => format!("at step {k}"),
    }
}

struct Lockstep<'a> {
    scene: &'a Scene,
    ctl: Controller,
    processes: Vec<ServerProcess>,
    poses_in: Option<DataIn<BodyPose>>,
    wrenches_in: Option<DataIn<BodyWrench>>,
    /// The checked data samples of the current step.
    poses_of_step: Vec<BodyPose>,
    wrenches_of_step: Vec<BodyWrench>,
    prescribed: Vec<Option<PrescribedMotion>>,
    interrupted: Arc<AtomicBool>,
    step: Option<u64>,
    /// The last diagnostics of each server, in the controller's role order.
    last_diagnostics: Vec<Diagnostics>,
    /// The scheme's order of the servers within a step ([`scheme::stages`]).
    stages: Vec<Vec<Role>>,
    /// Scheme `implicit`: its iterations' state.
    iterations: Option<implicit::Iterations>,
}

/// Everything a finished or failed run reports.
pub struct RunOutcome {
    pub steps_completed: u64,
    pub samples: Vec<Sample>,
    /// The bed the DEM server announced in its `Ready` (kept by the
    /// checkpoint, so a resumed run reports the bed it started on).
    pub bed: Option<BedReport>,
    /// Scheme `implicit`: the runs its intervals took so far.
    pub iterations: Option<IterationTotals>,
    pub error: Option<RunError>,
}

/// The liveness probe of a run's waits: every server process, then Ctrl-C.
struct RunPeers<'p> {
    processes: &'p mut [ServerProcess],
    interrupted: &'p AtomicBool,
}

impl Peers for RunPeers<'_> {
    fn check(&mut self) -> Result<(), PeerDown> {
        for p in self.processes.iter_mut() {
            if let Some(status) = p.poll() {
                return Err(PeerDown::Exited {
                    role: p.role,
                    status: describe(status),
                });
            }
        }
        if self.interrupted.load(Ordering::Relaxed) {
            return Err(PeerDown::Interrupted);
        }
        Ok(())
    }
}

impl<'a> Lockstep<'a> {
    fn process(&self, role: Role) -> &ServerProcess {
        self.processes
            .iter()
            .find(|p| p.role == role)
            .expect("a process per role")
    }

    /// A control error as a run error, naming the process and the step.
    fn run_error(&self, e: ControlError) -> RunError {
        let at = at(self.step);
        match e {
            ControlError::Exited {
                role,
                status,
                last_word,
            } => {
                let p = self.process(role);
                let log_hint = match (&last_word, self.step) {
                    (None, None) => format!("; its output is in {}", p.log_path().display()),
                    _ => String::new(),
                };
                RunError::ServerExited {
                    role,
                    program: p.program.clone(),
                    pid: p.pid(),
                    status: match last_word {
                        Some(reason) => format!("{status} after reporting: {reason}"),
                        None => status,
                    },
                    at,
                    log_hint,
                }
            }
            ControlError::Interrupted => RunError::Interrupted { at },
            ControlError::Timeout { role, seconds, .. } => {
                let p = self.process(role);
                RunError::ServerHung {
                    role,
                    program: p.program.clone(),
                    pid: p.pid(),
                    seconds,
                    at,
                }
            }
            ControlError::Remote { role, reason } => RunError::ServerError { role, reason, at },
            ControlError::Protocol { role, detail } => RunError::Protocol { role, detail, at },
            ControlError::Transport(t) => RunError::Transport(t),
        }
    }

    fn roles(&self) -> Vec<Role> {
        self.ctl.roles()
    }

    /// One control exchange, its waits watched by the run's liveness probe;
    /// its error as a run error.
    fn control<T>(
        &mut self,
        op: impl FnOnce(&mut Controller, &mut RunPeers<'_>) -> Result<T, ControlError>,
    ) -> Result<T, RunError> {
        let mut alive = RunPeers {
            processes: &mut self.processes,
            interrupted: &self.interrupted,
        };
        let r = op(&mut self.ctl, &mut alive);
        r.map_err(|e| self.run_error(e))
    }

    fn send(&mut self, role: Role, msg: &ControlMessage) -> Result<(), RunError> {
        self.ctl.send(role, msg).map_err(|e| self.run_error(e))
    }

    /// Waits until every server has attached to the run.
    fn attach(&mut self, within: Duration) -> Result<(), RunError> {
        self.control(|ctl, alive| ctl.attach(within, alive))
            .map_err(|e| match e {
                RunError::ServerHung {
                    role,
                    program,
                    pid,
                    seconds,
                    ..
                } => RunError::ServerHung {
                    role,
                    program,
                    pid,
                    seconds,
                    at: "while attaching to the run".into(),
                },
                e => e,
            })
    }

    /// Greets the servers; returns the bed the DEM server announced.
    fn handshake(&mut self, digest: &str, within: Duration) -> Result<Option<BedReport>, RunError> {
        let answers = self.control(|ctl, alive| ctl.handshake(digest, within, alive))?;
        let mut bed = None;
        for (role, ready) in self.roles().iter().zip(answers) {
            info!(%role, solver = %ready.solver, "server ready");
            if *role == Role::Dem {
                bed = ready.bed;
            }
        }
        Ok(bed)
    }

    /// Step `k` on every server, in the order of the scene's coupling
    /// scheme. Each server's data sample is checked as soon as its Done
    /// arrives, so in the serial scheme a bad pose stops the run, naming the
    /// multibody server, before the DEM server is asked to use it.
    fn advance(&mut self, k: u64, dt: f64) -> Result<(), RunError> {
        self.step = Some(k);
        let stages = std::mem::take(&mut self.stages);
        let result = self.advance_stages(&stages, k, dt);
        self.stages = stages;
        result
    }

    fn advance_stages(&mut self, stages: &[Vec<Role>], k: u64, dt: f64) -> Result<(), RunError> {
        let deadline = Duration::from_secs_f64(self.scene.coupling.step_deadline_s);
        for stage in stages {
            for role in stage {
                self.send(*role, &advance_message(k, dt))?;
            }
            // A timeout is reported as ServerHung, which names the step.
            let replies = self.control(|ctl, alive| ctl.replies(stage, deadline, "Done", alive))?;
            for (role, reply) in stage.iter().zip(replies) {
                let d = expect_done(*role, reply, k).map_err(|e| self.run_error(e))?;
                let i = self
                    .ctl
                    .roles_linked()
                    .iter()
                    .position(|r| r == role)
                    .expect("role");
                self.last_diagnostics[i] = d;
            }
            for role in stage {
                self.receive_sample(*role, k)?;
            }
        }
        Ok(())
    }

    /// The data sample of step `k` the server published before its Done.
    fn receive_sample(&mut self, role: Role, k: u64) -> Result<(), RunError> {
        let got = match role {
            Role::Multibody => self
                .poses_in
                .as_ref()
                .map(|sub| sub.try_recv_step(k, &mut self.poses_of_step)),
            Role::Dem => self
                .wrenches_in
                .as_ref()
                .map(|sub| sub.try_recv_step(k, &mut self.wrenches_of_step)),
        };
        let what = match role {
            Role::Multibody => BodyPose::WHAT,
            Role::Dem => BodyWrench::WHAT,
        };
        match got {
            None | Some(Ok(Some(_))) => Ok(()),
            Some(Ok(None)) => Err(RunError::Protocol {
                role,
                detail: format!("Done for step {k} without its {what}"),
                at: at(Some(k)),
            }),
            Some(Err(ReceiveError::Data(e))) => {
                let p = self.process(role);
                Err(RunError::BadData {
                    role,
                    program: p.program.clone(),
                    pid: p.pid(),
                    detail: e.to_string(),
                    at: at(Some(k)),
                })
            }
            Some(Err(e)) => Err(RunError::Protocol {
                role,
                detail: e.to_string(),
                at: at(Some(k)),
            }),
        }
    }

    /// Asks every server to write its state of `step` completed steps into
    /// `folder`. `Ok(false)` when a server cannot checkpoint.
    fn checkpoint_servers(&mut self, step: u64, folder: &Path) -> Result<bool, RunError> {
        let deadline = Duration::from_secs_f64(self.scene.coupling.step_deadline_s);
        let path = |role| {
            crate::checkpoint::server_file(folder, role)
                .display()
                .to_string()
        };
        let answers = self.control(|ctl, alive| ctl.checkpoint(step, path, deadline, alive))?;
        let mut supported = true;
        for (role, answer) in self.roles().iter().zip(answers) {
            if let CheckpointAnswer::Unsupported(reason) = answer {
                warn!(%role, %reason, "the server cannot checkpoint: this run writes no checkpoints");
                supported = false;
            }
        }
        Ok(supported)
    }

    /// Has every server load its state from the checkpoint `resume`.
    fn restore_servers(&mut self, resume: &Resume, within: Duration) -> Result<(), RunError> {
        let step = resume.state.steps_completed;
        let roles = self.roles();
        if roles != resume.state.servers {
            return Err(RunError::Checkpoint(format!(
                "it holds the states of {:?}, the scene runs {roles:?}",
                resume.state.servers
            )));
        }
        let path = |role| {
            crate::checkpoint::server_file(&resume.folder, role)
                .display()
                .to_string()
        };
        self.control(|ctl, alive| ctl.restore(step, path, within, alive))?;
        info!(step, folder = %resume.folder.display(), "servers restored");
        Ok(())
    }

    /// The poses and wrenches at `t_end` \[s\], the end of the step just
    /// advanced: the multibody server's poses (prescribed bodies follow
    /// their motion) and the DEM server's wrenches.
    fn exchanged(&self, t_end: f64, poses: &mut [BodyPose], wrenches: &mut [BodyWrench]) {
        if self.poses_in.is_some() {
            for (i, p) in self.poses_of_step.iter().enumerate() {
                if self.prescribed[i].is_none() {
                    poses[i] = *p;
                }
            }
        }
        for (i, m) in self.prescribed.iter().enumerate() {
            if let Some(m) = m {
                let s = m.at(t_end);
                poses[i] = BodyPose {
                    body_id: i as u32,
                    reserved: 0,
                    position: s.position,
                    orientation: s.orientation,
                    velocity: s.velocity,
                    angular_velocity: s.angular_velocity,
                };
            }
        }
        if self.wrenches_in.is_some() {
            wrenches.copy_from_slice(&self.wrenches_of_step);
        }
    }
}

/// Runs a validated scene with its output in `dir`, from its start or from
/// the checkpoint `resume`.
pub fn execute(
    scene: &Scene,
    scene_dir: &Path,
    digest: &str,
    dir: &Path,
    names: &RunNames,
    interrupted: Arc<AtomicBool>,
    resume: Option<&Resume>,
) -> Result<RunOutcome, RunError> {
    let stale = cleanup::remove_stale_runs();
    if !stale.is_empty() {
        info!(runs = ?stale, "removed stale iceoryx2 resources of dead runs");
    }
    let scratch = crate::stale_scratch::remove_stale_scratch(&std::env::temp_dir());
    if !scratch.is_empty() {
        info!(folders = ?scratch, "removed scratch folders of dead runs");
    }
    info!(run_id = %names.run_id, "starting run");
    let result = execute_with(scene, scene_dir, digest, dir, names, interrupted, resume);
    let removed = cleanup::remove_all(names);
    if removed > 0 {
        info!(removed, "removed leftover iceoryx2 files of this run");
    }
    let left = cleanup::remaining_files(names);
    if !left.is_empty() {
        warn!(?left, "iceoryx2 files of this run remain");
    }
    result
}

fn execute_with(
    scene: &Scene,
    scene_dir: &Path,
    digest: &str,
    dir: &Path,
    names: &RunNames,
    interrupted: Arc<AtomicBool>,
    resume: Option<&Resume>,
) -> Result<RunOutcome, RunError> {
    let wait = match scene.coupling.wait {
        cosim_scene::WaitMode::Block => Wait::Block,
        cosim_scene::WaitMode::Spin => {
            Wait::SpinThenBlock(Duration::from_micros(scene.coupling.spin_us))
        }
    };
    let n = scene.bodies.len();
    let mut roles = Vec::new();
    if scene.needs_multibody() {
        roles.push(Role::Multibody);
    }
    if scene.needs_dem() {
        roles.push(Role::Dem);
    }
    let tx = |e: cosim_protocol::transport::OpenError| RunError::Transport(e.to_string());
    let ctl = Controller::open(names, &roles, wait).map_err(tx)?;
    let poses_in = if scene.needs_multibody() {
        Some(
            ctl.endpoint()
                .data_in::<BodyPose>(&names.poses(), n)
                .map_err(tx)?,
        )
    } else {
        None
    };
    let wrenches_in = if scene.needs_dem() {
        Some(
            ctl.endpoint()
                .data_in::<BodyWrench>(&names.wrenches(), n)
                .map_err(tx)?,
        )
    } else {
        None
    };
    let iterate_port = if scene.coupling.scheme == cosim_scene::Scheme::Implicit {
        Some(implicit::open_iterate_port(&ctl, n).map_err(tx)?)
    } else {
        None
    };
    let prescribed = scene
        .bodies
        .iter()
        .map(|b| match b.motion {
            Motion::Prescribed { .. } => PrescribedMotion::from_body(b, scene_dir).map(Some),
            Motion::Dynamic => Ok(None),
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(RunError::Transport)?;

    let me = crate::children::SELF_EXE;
    // Absolute: a solver command runs in its own working directory.
    let out = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    let resolved = out.join("scene.resolved.json");
    let extra = vec![
        "--run-id".to_string(),
        names.run_id.clone(),
        "--scene".to_string(),
        resolved.display().to_string(),
        "--out".to_string(),
        out.display().to_string(),
    ];
    let mut processes = Vec::new();
    for role in &roles {
        let ours = |server: &str| (vec![me.to_string(), server.to_string()], None);
        let (argv, cwd) = match role {
            Role::Dem => match scene.dem.as_ref().map_or(1, |d| d.ranks) {
                1 => ours("dem-server"),
                ranks => (dem_launch(scene, ranks), None),
            },
            Role::Multibody => match scene.multibody.as_ref() {
                Some(m) if m.command.is_some() => (
                    m.command.clone().unwrap_or_default(),
                    m.working_dir.as_deref().map(Path::new),
                ),
                _ => ours("multibody-server"),
            },
        };
        let log = dir.join(format!("{role}.log"));
        let p = ServerProcess::spawn(*role, &argv, &extra, &log, resume.is_some(), cwd).map_err(
            |source| RunError::Spawn {
                role: *role,
                program: argv[0].clone(),
                source,
            },
        )?;
        info!(%role, pid = p.pid(), program = %argv[0], log_pump = p.log_pump_pid(), "spawned server");
        processes.push(p);
    }
    let n_links = roles.len();
    let mut run = Lockstep {
        scene,
        ctl,
        processes,
        poses_in,
        wrenches_in,
        poses_of_step: Vec::with_capacity(n),
        wrenches_of_step: Vec::with_capacity(n),
        prescribed,
        interrupted,
        step: None,
        last_diagnostics: vec![Diagnostics::default(); n_links],
        stages: scheme::stages(scene.coupling.scheme, &roles),
        iterations: iterate_port.map(|out| implicit::Iterations::new(scene, out)),
    };
    let mut outcome = RunOutcome {
        steps_completed: 0,
        samples: Vec::new(),
        bed: None,
        iterations: None,
        error: None,
    };
    if let Some(r) = resume {
        outcome.steps_completed = r.state.steps_completed;
        outcome.samples = r.state.samples();
        outcome.bed = r.state.bed;
    }
    let result = drive(&mut run, digest, dir, &mut outcome, resume);
    // Stop the servers: a voluntary exit after Shutdown (or after the error the
    // failing side already reported), else killed.
    let grace = if result.is_ok() {
        Duration::from_secs(10)
    } else {
        Duration::from_millis(1500)
    };
    if result.is_err() {
        run.ctl.shutdown_all();
    }
    let mut exit_problem = None;
    for p in run.processes.iter_mut() {
        let status = p.stop(grace);
        if result.is_ok() && !status.is_some_and(|s| s.success()) {
            exit_problem = Some(RunError::ServerExited {
                role: p.role,
                program: p.program.clone(),
                pid: p.pid(),
                status: status
                    .map(describe)
                    .unwrap_or_else(|| "unknown status".into()),
                at: "after Shutdown".into(),
                log_hint: String::new(),
            });
        }
    }
    drop(run);
    match (result, exit_problem) {
        (Ok(()), None) => Ok(outcome),
        (Ok(()), Some(e)) | (Err(e), _) => {
            outcome.error = Some(e);
            Ok(outcome)
        }
    }
}

/// The step loop: start-up, then every coupling step in the scheme's order,
/// its record, and a checkpoint when one is due.
fn drive(
    run: &mut Lockstep,
    digest: &str,
    dir: &Path,
    outcome: &mut RunOutcome,
    resume: Option<&Resume>,
) -> Result<(), RunError> {
    let session = Instant::now();
    let scene = run.scene;
    let startup = Duration::from_secs_f64(scene.coupling.startup_deadline_s);
    run.attach(startup)?;
    let bed = run.handshake(digest, startup)?;
    if resume.is_none() {
        outcome.bed = bed;
    }
    if let Some(r) = resume {
        run.restore_servers(r, startup)?;
    }
    let dt = scene.coupling.interval;
    let steps = scene.coupling_steps();
    let first = resume.map_or(0, |r| r.state.steps_completed);
    let earlier_wall = resume.map_or(0.0, |r| r.state.wall_time_s);
    let mut policy = crate::checkpoint::Policy::of(scene);
    let roles = run.roles();
    let mut record = Recorder::open(scene, dir, &roles, resume)?;
    let (mut poses, mut wrenches) = initial_exchange(scene, resume)?;
    let progress = Progress::new(steps, first);
    for k in first..steps {
        let coupling = if run.iterations.is_some() {
            let i = run.advance_implicit(k, dt, &wrenches)?;
            outcome.iterations.get_or_insert_default().add(k, &i);
            Some(i)
        } else {
            run.advance(k, dt)?;
            None
        };
        let t_end = (k + 1) as f64 * dt;
        run.exchanged(t_end, &mut poses, &mut wrenches);
        let diagnostics = &run.last_diagnostics;
        record.step(k, t_end, &poses, &wrenches, diagnostics, coupling, outcome)?;
        outcome.steps_completed = k + 1;
        if policy.as_ref().is_some_and(|p| p.due(k + 1, steps)) {
            let state = OrchestratorState {
                steps_completed: k + 1,
                servers: roles.clone(),
                poses: poses.clone(),
                wrenches: wrenches.clone(),
                csv: record.marks()?,
                samples: OrchestratorState::samples_from(&outcome.samples),
                bed: outcome.bed,
                wall_time_s: earlier_wall + session.elapsed().as_secs_f64(),
            };
            if !write_checkpoint(run, dir, digest, &state)? {
                policy = None;
            } else if let Some(p) = policy.as_mut() {
                p.written();
            }
        }
        progress.step_done(k, t_end);
    }
    progress.finish();
    run.step = None;
    for role in roles {
        run.send(role, &ControlMessage::Shutdown)?;
    }
    Ok(())
}

/// The poses and wrenches before the first step: the scene's initial
/// state and zero wrenches, or the checkpoint's.
fn initial_exchange(
    scene: &Scene,
    resume: Option<&Resume>,
) -> Result<(Vec<BodyPose>, Vec<BodyWrench>), RunError> {
    let n = scene.bodies.len();
    let mut poses = vec![BodyPose::default(); n];
    let mut wrenches = vec![BodyWrench::default(); n];
    for (i, b) in scene.bodies.iter().enumerate() {
        poses[i] = BodyPose {
            body_id: i as u32,
            reserved: 0,
            position: b.position,
            orientation: b.orientation,
            velocity: b.velocity,
            angular_velocity: b.angular_velocity,
        };
        wrenches[i].body_id = i as u32;
    }
    if let Some(r) = resume {
        if r.state.poses.len() != n || r.state.wrenches.len() != n {
            return Err(RunError::Checkpoint(format!(
                "it holds {} poses and {} wrenches, the scene has {n} bodies",
                r.state.poses.len(),
                r.state.wrenches.len()
            )));
        }
        poses.copy_from_slice(&r.state.poses);
        wrenches.copy_from_slice(&r.state.wrenches);
    }
    Ok((poses, wrenches))
}

/// Writes the checkpoint of `state.steps_completed` steps: the servers'
/// files, then the orchestrator's (which completes it), then drops older
/// ones. `Ok(false)` when a server cannot checkpoint (nothing is kept).
fn write_checkpoint(
    run: &mut Lockstep,
    dir: &Path,
    digest: &str,
    state: &OrchestratorState,
) -> Result<bool, RunError> {
    let step = state.steps_completed;
    let folder = crate::checkpoint::step_folder(dir, step);
    std::fs::create_dir_all(&folder)?;
    if !run.checkpoint_servers(step, &folder)? {
        std::fs::remove_dir_all(&folder)?;
        return Ok(false);
    }
    crate::checkpoint::complete(&folder, digest, state)
        .map_err(|e| RunError::Checkpoint(e.to_string()))?;
    crate::checkpoint::prune(dir)?;
    info!(step, folder = %folder.display(), "checkpoint written");
    Ok(true)
}

/// `cosim run`: load (with `--set` overrides), validate, run, write the
/// summary and the deceleration plot. Exit 0 only when the whole run completed.
/// The output folder is locked for the run's life and must be empty, or an
/// earlier output folder with `overwrite` (cleared once locked).
pub fn run_command(
    scene_path: &Path,
    overrides: &[(String, String)],
    output: Option<PathBuf>,
    overwrite: bool,
    verbose: u8,
) -> ExitCode {
    let mut scene = match cosim_scene::load_with_overrides(scene_path, overrides) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let scene_dir = scene_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    scene.absolutize_paths(&scene_dir);
    let contents = if overwrite {
        Contents::Overwrite
    } else {
        Contents::Empty
    };
    if let Some(dir) = &output {
        if let Err(e) = output_folder::check(dir, contents) {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    }
    if let Err(code) = prepare(&scene, scene_path) {
        return code;
    }
    let dir = match crate::output::chosen_or_new(output, &scene.name) {
        Ok(dir) => dir,
        Err(e) => {
            eprintln!("error: cannot create an output folder under runs/: {e}");
            return ExitCode::from(2);
        }
    };
    let _lock = match output_folder::take(&dir, contents) {
        Ok(lock) => lock,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    init_logging(&dir, verbose, false);
    let resolved = scene.to_resolved_json();
    let digest = cosim_scene::scene_digest(&resolved);
    let wrote = atomic_file::write(&dir.join("scene.resolved.json"), &resolved)
        .map_err(|e| e.to_string())
        .and_then(|()| {
            let text = std::fs::read(scene_path)
                .map_err(|e| format!("cannot read {}: {e}", scene_path.display()))?;
            atomic_file::write(&dir.join("scene.toml"), &text).map_err(|e| e.to_string())
        });
    if let Err(e) = wrote {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    run_and_report(&scene, &scene_dir, &digest, &dir, None)
}

/// The checks and the bed a run needs before any process is spawned;
/// `label` names the scene in errors. Err holds the exit code.
pub(crate) fn prepare(scene: &Scene, label: &Path) -> Result<(), ExitCode> {
    if let Err(e) = preflight(scene, label.parent().unwrap_or(Path::new("."))) {
        eprintln!("error: {}: {e}", label.display());
        return Err(ExitCode::from(2));
    }
    if let Some(budget) = MemoryBudget::of(scene) {
        eprintln!("{}", budget.describe());
    }
    if scene.needs_dem() {
        eprintln!("preparing the particle bed (generated once, then cached) ...");
        let mut bar = crate::bed_progress::BedBar::new();
        let prepared = cosim_dem_server::prepare_bed(scene, &mut bar);
        bar.finish();
        match prepared {
            Ok((bed, text)) => {
                eprintln!("{text}");
                if let Err(e) =
                    check_clear_of_bed(scene, bed.spec.container_min[2] + bed.stats.bed_height)
                {
                    eprintln!("error: {}: {e}", label.display());
                    return Err(ExitCode::from(2));
                }
            }
            Err(e) => {
                eprintln!("error: {}: {e}", label.display());
                return Err(ExitCode::FAILURE);
            }
        }
    }
    Ok(())
}

/// Runs a prepared scene whose resolved copy is in `dir` (from the start,
/// or from the checkpoint `resume`), then writes the summary and the plot.
/// A resumed run's summary covers the whole run (its wall time includes the
/// earlier sessions up to the checkpoint) and names the step it resumed at.
pub(crate) fn run_and_report(
    scene: &Scene,
    scene_dir: &Path,
    digest: &str,
    dir: &Path,
    resume: Option<&Resume>,
) -> ExitCode {
    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let flag = interrupted.clone();
        let _ = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed));
    }
    let clock = Instant::now();
    let names = RunNames::unique();
    let outcome = execute(scene, scene_dir, digest, dir, &names, interrupted, resume);
    let wall = clock.elapsed().as_secs_f64() + resume.map_or(0.0, |r| r.state.wall_time_s);
    let (outcome, error) = match outcome {
        Ok(mut o) => {
            let e = o.error.take();
            (Some(o), e)
        }
        Err(e) => (None, Some(e)),
    };
    let mut summary = summary_json(scene, outcome.as_ref(), error.as_ref(), wall);
    // The server wrote the grading before it reported its bed.
    if outcome.as_ref().is_some_and(|o| o.bed.is_some()) {
        match bed_grading::summary_figures(scene, dir) {
            Some(Ok(figures)) => {
                for (key, value) in figures {
                    summary[key] = serde_json::json!(value);
                }
            }
            Some(Err(e)) => warn!("bed grading not in summary.json: {e}"),
            None => {}
        }
    }
    if let (Some(bed), Some(wheel)) = (outcome.as_ref().and_then(|o| o.bed.as_ref()), &scene.wheel)
    {
        match crate::wheel_figures::write(scene, dir, bed.surface_height) {
            Some(Ok(figures)) => {
                for (key, value) in figures.json(wheel) {
                    summary[key] = value;
                }
            }
            Some(Err(e)) => warn!("wheel figures not in summary.json: {e}"),
            None => {}
        }
    }
    if let Ok(Some(audit)) = model_audit(scene) {
        for line in audit.lines() {
            warn!("{line}");
        }
        if audit.redundant > 0 {
            summary["redundant_constraints"] = serde_json::json!(audit.redundant);
        }
        if !audit.projected.is_empty() {
            summary["initial_velocity_projected"] = audit
                .projected
                .iter()
                .map(|p| {
                    serde_json::json!({
                        "body": p.name,
                        "velocity_given": p.velocity[0],
                        "velocity_used": p.velocity[1],
                        "angular_velocity_given": p.angular_velocity[0],
                        "angular_velocity_used": p.angular_velocity[1],
                    })
                })
                .collect();
        }
    }
    summary["run_id"] = serde_json::json!(names.run_id);
    if let Some(r) = resume {
        summary["resumed_from_step"] = serde_json::json!(r.state.steps_completed);
    }
    let summary_text = serde_json::to_string_pretty(&summary).expect("json");
    // A result file that cannot be written (a full disk) is absent or its
    // earlier whole self, and makes the exit non-zero.
    let mut unwritten = Vec::new();
    if let Err(e) = atomic_file::write(
        &dir.join("summary.json"),
        format!("{summary_text}\n").as_bytes(),
    ) {
        unwritten.push(e.to_string());
    }
    if let (Some(o), Some(b)) = (&outcome, scene.bodies.iter().find(|b| b.shape.is_some())) {
        if !o.samples.is_empty() {
            if let Err(e) = metrics::write_history(&dir.join("impact.csv"), b.mass, &o.samples) {
                unwritten.push(e.to_string());
            }
        }
    }
    if error.is_none() {
        if let Err(e) = crate::plot::run_deceleration_png(scene, dir) {
            unwritten.push(e);
        }
    }
    for e in &unwritten {
        tracing::error!("{e}");
        eprintln!("error: {e}");
    }
    if error.is_none() && !unwritten.is_empty() {
        eprintln!("results so far in {}", dir.display());
        return ExitCode::FAILURE;
    }
    match error {
        None => {
            println!("{summary_text}");
            println!("results in {}", dir.display());
            ExitCode::SUCCESS
        }
        Some(e) => {
            tracing::error!("{e}");
            eprintln!("error: {e}");
            eprintln!("results so far in {}", dir.display());
            ExitCode::FAILURE
        }
    }
}

/// A body whose contact shape starts below the top of the settled bed (and
/// over it) would begin the run buried: refused, naming the body.
fn check_clear_of_bed(scene: &Scene, bed_top: f64) -> Result<(), String> {
    let bed = scene.bed.as_ref().expect("DEM scene");
    for (i, b) in scene.bodies.iter().enumerate() {
        let Some(r) = b
            .shape
            .as_ref()
            .and_then(cosim_scene::validate::shape_radius)
        else {
            continue;
        };
        let over = (0..2).all(|k| {
            b.position[k] + r > bed.container_min[k] && b.position[k] - r < bed.container_max[k]
        });
        let lowest = b.position[2] - r;
        if over && lowest < bed_top {
            return Err(format!(
                "bodies[{i}].position: body {:?} starts inside the settled bed: its lowest point z = {lowest:.4} m is below the bed top z = {bed_top:.4} m",
                b.name
            ));
        }
    }
    Ok(())
}

/// The command line of a DEM server of `ranks` MPI ranks: the scene's
/// launcher (`{ranks}` replaced) and this binary's `dem-server`, by a path
/// that stays valid while this process lives.
fn dem_launch(scene: &Scene, ranks: usize) -> Vec<String> {
    let dem = scene.dem.as_ref().expect("a DEM scene");
    let mut argv: Vec<String> = dem
        .launcher
        .iter()
        .map(|a| a.replace("{ranks}", &ranks.to_string()))
        .collect();
    argv.push(format!("/proc/{}/exe", std::process::id()));
    argv.push("dem-server".into());
    argv
}

/// Checks that need the engines or the machine, run by `cosim validate` and
/// before any process of a run is spawned: every contact mesh loads with the
/// DEM side's loader (relative paths against `base`), the particles' memory
/// estimate fits in the available memory, the DEM time step is within its
/// stability limit, neither impacts nor the bed under gravity (settling
/// or at rest) overlap past the DEM's limits, and the bed's settling
/// threshold is above the kinetic energy it keeps under that gravity.
pub fn preflight(scene: &Scene, base: &Path) -> Result<(), String> {
    cosim_dem_server::check_meshes(scene, base)?;
    cosim_dem_server::check_ranks(scene)?;
    if let Some(budget) = MemoryBudget::of(scene) {
        budget.check()?;
    }
    if scene.needs_dem() {
        let (report, check) = cosim_dem_server::time_step_report(scene)?;
        info!("{}", cosim_dem_server::describe_report(&report));
        check?;
        cosim_dem_server::check_settling_overlap(scene)?;
        cosim_dem_server::check_settling_energy(scene)?;
        cosim_dem_server::check_impact_overlap(scene)?;
    }
    if let Some(audit) = model_audit(scene)? {
        let allowed = scene
            .multibody
            .as_ref()
            .is_some_and(|m| m.allow_redundant_constraints);
        if audit.redundant > 0 && !allowed {
            return Err(format!(
                "multibody.joints: {} of the {} constraint equations are redundant: the joints \
                 over-constrain a body, so how its reactions split between them is undetermined; \
                 remove or loosen a joint (e.g. one of two coaxial hinges spherical), or set \
                 multibody.allow_redundant_constraints = true if this is intended",
                audit.redundant, audit.constraints
            ));
        }
    }
    Ok(())
}

/// What building the scene's multibody model finds (redundant constraints,
/// projected initial velocities); none without a multibody process.
pub fn model_audit(scene: &Scene) -> Result<Option<cosim_multibody_server::ModelAudit>, String> {
    if !scene.needs_multibody() {
        return Ok(None);
    }
    cosim_multibody_server::audit_model(scene).map(Some)
}

fn summary_json(
    scene: &Scene,
    outcome: Option<&RunOutcome>,
    error: Option<&RunError>,
    wall: f64,
) -> serde_json::Value {
    let mut v = serde_json::json!({
        "scene": scene.name,
        "status": if error.is_none() { "completed" } else { "failed" },
        "error": error.map(|e| e.to_string()),
        "steps_total": scene.coupling_steps(),
        "steps_completed": outcome.map(|o| o.steps_completed).unwrap_or(0),
        "coupling_interval_s": scene.coupling.interval,
        "wall_time_s": wall,
    });
    let Some(o) = outcome else { return v };
    let obj = v.as_object_mut().expect("object");
    if let Some(bed) = &o.bed {
        obj.insert("particles".into(), serde_json::json!(bed.particles));
        for (name, value) in bed.named() {
            // JSON has no NaN: a figure that does not apply is null.
            let v = if value.is_finite() {
                serde_json::json!(value)
            } else {
                serde_json::Value::Null
            };
            obj.insert(name.into(), v);
        }
    }
    if let Some(t) = &o.iterations {
        obj.insert(
            "coupling_iterations_mean".into(),
            serde_json::json!(t.mean_runs()),
        );
        obj.insert(
            "coupling_iterations_max".into(),
            serde_json::json!(t.max_runs),
        );
        obj.insert(
            "coupling_unconverged_intervals".into(),
            serde_json::json!(t.unconverged),
        );
        if let Some(step) = t.first_unconverged {
            obj.insert(
                "coupling_first_unconverged_step".into(),
                serde_json::json!(step),
            );
        }
    }
    if let Some(b) = scene.bodies.iter().find(|b| b.shape.is_some()) {
        let g = dot(&scene.gravity, &scene.gravity).sqrt();
        let v0 = dot(&b.velocity, &up_axis(scene.gravity));
        if let Some(m) = metrics::impact(&b.name, b.mass, g, v0, &o.samples) {
            if let serde_json::Value::Object(map) = serde_json::to_value(&m).expect("json") {
                obj.extend(map);
            }
            if let Some(reference) = scene.output.reference_peak_g {
                obj.insert("reference_peak_g".into(), serde_json::json!(reference));
                obj.insert(
                    "peak_error_percent".into(),
                    serde_json::json!(100.0 * (m.peak_deceleration_g - reference) / reference),
                );
            }
        }
    }
    v
}

/// Console and `run.log` logging (appended to when `append`, e.g. a resumed run).
pub(crate) fn init_logging(dir: &Path, verbose: u8, append: bool) {
    use tracing_subscriber::prelude::*;
    use tracing_subscriber::EnvFilter;
    let console_level = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let console_filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(console_level));
    let file_filter = EnvFilter::new(if verbose >= 2 { "debug" } else { "info" });
    let registry = tracing_subscriber::registry().with(
        tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_filter(console_filter),
    );
    let log = dir.join("run.log");
    let file = if append {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
    } else {
        std::fs::File::create(&log)
    };
    match file {
        Ok(f) => {
            let file_layer = tracing_subscriber::fmt::layer()
                .with_ansi(false)
                .with_writer(std::sync::Mutex::new(f))
                .with_filter(file_filter);
            let _ = registry.with(file_layer).try_init();
        }
        Err(_) => {
            let _ = registry.try_init();
        }
    }
}
