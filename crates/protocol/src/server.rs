//! The server side of the protocol, written once for both roles.
//!
//! A server adapter implements [`Solver`]; [`serve`] does the rest: ports in
//! the documented creation order, the handshake, in-order steps, waiting for
//! the peer's data of the right step, publishing, shutdown, exiting when
//! the orchestrator disappears, and checkpoint files (written and restored
//! here; the solver only turns its state into bytes and back).

use std::path::Path;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::checkpoint::{read_file, write_file, CheckpointHeader};
use crate::control::{check_hello, ControlMessage, Role};
use crate::names::{Party, RunNames};
pub use crate::solver::{Solver, SolverError};
use crate::transport::{ControlOut, Endpoint, Wait};
use crate::PROTOCOL_VERSION;

/// Environment variable holding the orchestrator's process id.
pub const ORCHESTRATOR_PID_ENV: &str = "COSIM_ORCHESTRATOR_PID";

/// Peer data published before a checkpoint for the step after it
/// (multibody: the wrench of step k−1; DEM, parallel: the pose of k−1),
/// with its step: after a restore nobody publishes it again.
type InFlight<I> = Option<(u64, Vec<I>)>;

/// What a server's checkpoint file holds after its header.
#[derive(Serialize, Deserialize)]
struct ServerState<I> {
    in_flight: InFlight<I>,
    /// [`Solver::save_state`].
    solver: Vec<u8>,
}

/// The command line every server process receives (appended by the
/// orchestrator to the solver command of the scene).
#[derive(Clone, Debug, clap::Args)]
pub struct ServerArgs {
    /// Run id; names the run's iceoryx2 prefix and services.
    #[arg(long)]
    pub run_id: String,
    /// The resolved scene JSON written by the orchestrator.
    #[arg(long)]
    pub scene: std::path::PathBuf,
    /// The run's output folder.
    #[arg(long)]
    pub out: std::path::PathBuf,
}

impl ServerSetup {
    /// The setup of `role` for a scene: data routing follows the scene's
    /// coupling, wait mode and deadlines come from `[coupling]`.
    pub fn for_scene(
        role: Role,
        names: RunNames,
        scene: &cosim_scene::Scene,
        scene_digest: String,
    ) -> Self {
        let k = &scene.coupling;
        let wait = match k.wait {
            cosim_scene::WaitMode::Block => Wait::Block,
            cosim_scene::WaitMode::Spin => Wait::SpinThenBlock(Duration::from_micros(k.spin_us)),
        };
        let (input_service, output_service, peer_present, peer) = match role {
            Role::Dem => (
                names.poses(),
                names.wrenches(),
                scene.needs_multibody(),
                Role::Multibody,
            ),
            Role::Multibody => (
                names.wrenches(),
                names.poses(),
                scene.needs_dem(),
                Role::Dem,
            ),
        };
        let mut output_readers = vec![Party::Orchestrator];
        if peer_present {
            output_readers.push(Party::Server(peer));
        }
        Self {
            role,
            scene_digest,
            wait,
            startup_deadline: Duration::from_secs_f64(k.startup_deadline_s),
            step_deadline: Duration::from_secs_f64(k.step_deadline_s),
            n_bodies: scene.bodies.len(),
            input_service,
            output_service,
            output_readers,
            names,
            launched: false,
        }
    }
}

/// Loads the scene a server was handed and its digest.
pub fn load_scene(args: &ServerArgs) -> Result<(cosim_scene::Scene, String, RunNames), String> {
    let names = RunNames::from_run_id(&args.run_id)?;
    let (scene, bytes) = cosim_scene::load_resolved_json(&args.scene).map_err(|e| e.to_string())?;
    Ok((scene, cosim_scene::scene_digest(&bytes), names))
}

/// Everything a server needs to join a run.
pub struct ServerSetup {
    pub role: Role,
    pub names: RunNames,
    /// Digest of the scene file this server loaded.
    pub scene_digest: String,
    pub wait: Wait,
    /// Deadline for the handshake and for model building \[s\].
    pub startup_deadline: Duration,
    /// Deadline for one step, peer data included \[s\].
    pub step_deadline: Duration,
    /// Service the input arrives on and the one the output goes to, and who
    /// else reads the output.
    /// Bodies in every data slice: all scene bodies, in scene order.
    pub n_bodies: usize,
    pub input_service: iceoryx2::prelude::ServiceName,
    pub output_service: iceoryx2::prelude::ServiceName,
    pub output_readers: Vec<Party>,
    /// Started through a launcher (`mpirun`): the parent to watch is the
    /// launcher, and the orchestrator, its parent, must still exist.
    pub launched: bool,
}

/// Why a server stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{0}")]
    Open(#[from] crate::transport::OpenError),
    #[error("the orchestrator (pid {pid}) is gone after {steps_done} completed steps")]
    OrphanedByOrchestrator { pid: u32, steps_done: u64 },
    #[error("no {what} within {seconds} s")]
    Timeout { what: String, seconds: f64 },
    #[error("refused handshake: {0}")]
    Handshake(#[from] crate::control::HandshakeError),
    #[error("protocol violation: {0}")]
    Protocol(String),
    #[error("the orchestrator reported an error: {0}")]
    Remote(String),
    #[error("solver failed at step {step}: {source}")]
    Solver { step: u64, source: SolverError },
}

/// Runs the server until Shutdown (Ok) or an error (after telling the
/// orchestrator). `build` is called after a valid Hello and constructs the model.
///
/// Between steps the orchestrator may ask for a checkpoint; right after
/// `Ready` it may ask to restore one, and steps then go on from there.
pub fn serve<S: Solver>(
    setup: ServerSetup,
    build: impl FnOnce() -> Result<S, SolverError>,
) -> Result<(), ServeError> {
    // The orchestrator names itself, so a server started just as it died
    // notices at once instead of adopting its new parent as the orchestrator.
    let orchestrator = std::env::var(ORCHESTRATOR_PID_ENV)
        .ok()
        .and_then(|v| v.parse::<u32>().ok());
    // Under a launcher, the launcher is the parent to watch, and the
    // orchestrator must still exist.
    let launched = setup.launched;
    let parent = match orchestrator {
        Some(pid) if !launched => pid,
        _ => std::os::unix::process::parent_id(),
    };
    let orchestrator_gone = move || {
        launched && orchestrator.is_some_and(|pid| !Path::new(&format!("/proc/{pid}")).exists())
    };
    let me = Party::Server(setup.role);
    let names = &setup.names;
    let endpoint = Endpoint::open(names, me)?;
    // Creation order is part of the protocol: data ports, then control ports,
    // then the wake listener, whose existence tells the orchestrator that
    // everything else exists.
    let n = setup.n_bodies;
    let input = endpoint.data_in::<S::Input>(&setup.input_service, n)?;
    let mut output =
        endpoint.data_out::<S::Output>(&setup.output_service, n, &setup.output_readers)?;
    let reply = endpoint.control_out(&names.reply(setup.role), Party::Orchestrator)?;
    let commands = endpoint.control_in(&names.command(setup.role))?;
    let inbox = endpoint.inbox(me, setup.wait)?;
    let mut reply = ReplyGuard {
        out: reply,
        sent_error: false,
    };

    // Steps answered with Done, for the orphan's last word: the orchestrator
    // had recorded every step before the last one it asked for.
    let steps_done = std::cell::Cell::new(0u64);
    let alive = || {
        if std::os::unix::process::parent_id() != parent || orchestrator_gone() {
            Err(ServeError::OrphanedByOrchestrator {
                pid: orchestrator.unwrap_or(parent),
                steps_done: steps_done.get(),
            })
        } else {
            Ok(())
        }
    };
    let recv = |within: Duration, what: &str| -> Result<ControlMessage, ServeError> {
        inbox
            .wait_until(
                Instant::now() + within,
                || {
                    commands
                        .try_recv()
                        .map_err(|e| ServeError::Protocol(e.to_string()))
                },
                alive,
            )?
            .ok_or_else(|| ServeError::Timeout {
                what: what.to_string(),
                seconds: within.as_secs_f64(),
            })
    };

    let result = (|| {
        let hello = recv(setup.startup_deadline, "Hello from the orchestrator")?;
        if let ControlMessage::Error { reason } = &hello {
            return Err(ServeError::Remote(reason.clone()));
        }
        check_hello(&hello, setup.role, &setup.scene_digest)?;
        let mut solver = build().map_err(|source| ServeError::Solver { step: 0, source })?;
        if solver.n_bodies() != n {
            return Err(ServeError::Solver {
                step: 0,
                source: SolverError::Build(
                    format!("model has {} bodies, the scene {n}", solver.n_bodies()).into(),
                ),
            });
        }
        reply.send(&ControlMessage::Ready {
            protocol_version: PROTOCOL_VERSION,
            role: setup.role,
            scene_digest: setup.scene_digest.clone(),
            solver: solver.name(),
            bed: solver.bed_report(),
        })?;
        let mut expected = 0u64;
        // Steps before this one were run by an earlier process (restore).
        let mut first_step = 0u64;
        let mut started = false;
        let mut in_flight: InFlight<S::Input> = None;
        let mut in_buf: Vec<S::Input> = Vec::with_capacity(n);
        let mut out_buf: Vec<S::Output> = Vec::with_capacity(n);
        let receive_input = |input_step: u64, buf: &mut Vec<S::Input>| {
            inbox
                .wait_until(
                    Instant::now() + setup.step_deadline,
                    || {
                        input
                            .try_recv_step(input_step, buf)
                            .map_err(|e| ServeError::Protocol(e.to_string()))
                    },
                    alive,
                )?
                .map(|_| ())
                .ok_or_else(|| ServeError::Timeout {
                    what: format!("peer data for step {input_step}"),
                    seconds: setup.step_deadline.as_secs_f64(),
                })
        };
        loop {
            // The peer server may still be building (or restoring) its model
            // when this one is ready, so the first command after the handshake
            // or a restore gets the start-up deadline.
            let within = if started {
                setup.step_deadline
            } else {
                setup.startup_deadline
            };
            let msg = recv(within, "command")?;
            match msg {
                ControlMessage::Advance { step, t, dt } => {
                    if step != expected {
                        return Err(ServeError::Protocol(format!(
                            "Advance for step {step}, expected step {expected}"
                        )));
                    }
                    started = true;
                    let clock = Instant::now();
                    in_buf.clear();
                    if let Some(input_step) = solver.input_step(step) {
                        match in_flight.take() {
                            Some((s, data)) if s == input_step => in_buf.extend_from_slice(&data),
                            _ if input_step < first_step => {
                                return Err(ServeError::Protocol(format!(
                                    "step {step} needs peer data of step {input_step}, \
                                     published before the restored step {first_step} and not in the checkpoint"
                                )))
                            }
                            _ => receive_input(input_step, &mut in_buf)?,
                        }
                    }
                    out_buf.clear();
                    let mut diagnostics = solver
                        .advance(step, t, dt, &in_buf, &mut out_buf)
                        .map_err(|source| ServeError::Solver { step, source })?;
                    if out_buf.len() != n {
                        return Err(ServeError::Solver {
                            step,
                            source: SolverError::Step(
                                format!("produced {} outputs for {n} bodies", out_buf.len()).into(),
                            ),
                        });
                    }
                    output
                        .send(step, t + dt, &out_buf)
                        .map_err(|e| ServeError::Protocol(e.to_string()))?;
                    diagnostics.step_wall_s = clock.elapsed().as_secs_f64();
                    reply.send(&ControlMessage::Done { step, diagnostics })?;
                    expected += 1;
                    steps_done.set(expected);
                }
                ControlMessage::Checkpoint { step, path } => {
                    if step != expected || step == 0 {
                        return Err(ServeError::Protocol(format!(
                            "Checkpoint of step {step} after {expected} steps"
                        )));
                    }
                    if !solver.supports_checkpoints() {
                        reply.send(&ControlMessage::CheckpointUnsupported {
                            reason: format!("{} cannot write checkpoints", solver.name()),
                        })?;
                        continue;
                    }
                    // Peer data of the next step already published belongs to
                    // this checkpoint: receive it now and keep it for the step.
                    if let Some(input_step) = solver.input_step(step).filter(|s| *s < step) {
                        if in_flight.as_ref().map(|f| f.0) != Some(input_step) {
                            let mut data = Vec::with_capacity(n);
                            receive_input(input_step, &mut data)?;
                            in_flight = Some((input_step, data));
                        }
                    }
                    let solver_state = solver
                        .save_state()
                        .map_err(|source| ServeError::Solver { step, source })?;
                    let header = CheckpointHeader {
                        owner: setup.role.as_str().to_string(),
                        step,
                        scene_digest: setup.scene_digest.clone(),
                    };
                    let state = ServerState {
                        in_flight: in_flight.clone(),
                        solver: solver_state,
                    };
                    write_file(std::path::Path::new(&path), &header, &state).map_err(|e| {
                        ServeError::Solver {
                            step,
                            source: SolverError::State(e.into()),
                        }
                    })?;
                    reply.send(&ControlMessage::CheckpointDone { step })?;
                }
                ControlMessage::Restore { step, path } => {
                    if started || expected != 0 {
                        return Err(ServeError::Protocol(format!(
                            "Restore after {expected} steps; only allowed before the first Advance"
                        )));
                    }
                    let path = std::path::Path::new(&path);
                    let mut restore = || -> Result<InFlight<S::Input>, SolverError> {
                        let (header, state): (CheckpointHeader, ServerState<S::Input>) =
                            read_file(path).map_err(|e| SolverError::State(e.into()))?;
                        header
                            .expect(path, setup.role.as_str(), Some(step), &setup.scene_digest)
                            .map_err(|e| SolverError::State(e.into()))?;
                        solver.restore_state(&state.solver)?;
                        Ok(state.in_flight)
                    };
                    in_flight = restore().map_err(|source| ServeError::Solver { step, source })?;
                    expected = step;
                    first_step = step;
                    reply.send(&ControlMessage::Restored { step })?;
                }
                ControlMessage::Shutdown => {
                    solver.finish().map_err(|source| ServeError::Solver {
                        step: expected,
                        source,
                    })?;
                    return Ok(());
                }
                ControlMessage::Error { reason } => return Err(ServeError::Remote(reason)),
                other => {
                    return Err(ServeError::Protocol(format!(
                        "unexpected {} during the run",
                        other.kind()
                    )))
                }
            }
        }
    })();
    if let Err(e) = &result {
        if !matches!(
            e,
            ServeError::Remote(_) | ServeError::OrphanedByOrchestrator { .. }
        ) {
            reply.send_error(&e.to_string());
        }
    }
    result
}

/// How long a failing server keeps its reply port after its Error message.
pub const ERROR_LINGER: Duration = Duration::from_millis(250);

struct ReplyGuard {
    out: ControlOut,
    sent_error: bool,
}

impl ReplyGuard {
    fn send(&mut self, msg: &ControlMessage) -> Result<(), ServeError> {
        self.out
            .send(msg)
            .map_err(|e| ServeError::Protocol(e.to_string()))
    }

    /// Sends the last word, then keeps the publisher alive for [`ERROR_LINGER`]:
    /// a sample whose publisher is already gone may never be read.
    fn send_error(&mut self, reason: &str) {
        if !self.sent_error {
            self.sent_error = true;
            let msg = ControlMessage::Error {
                reason: reason.to_string(),
            };
            if self.out.send(&msg).is_ok() {
                std::thread::sleep(ERROR_LINGER);
            }
        }
    }
}
