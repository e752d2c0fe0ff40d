//! Scheme `implicit`: each coupling interval is run in the serial order,
//! then repeated from its start (a second `Advance{k}`; each server
//! returns to its in-memory copy of its state at t_k) with a new wrench
//! iterate until the wrench the DEM side returns agrees with the one the
//! multibody side was given, and the end pose stops changing.
//!
//! The first run of interval k is given the DEM wrench of interval k−1
//! (zero on step 0), as the serial scheme is, so an interval that
//! converges on its first run is the serial scheme's bit for bit. Later
//! runs are given what [`InterfaceAcceleration`] makes of the runs before.
//!
//! Residuals of run i of an interval, over the dynamic bodies:
//! * wrench: ‖x̃ⁱ − xⁱ‖ / max(‖x̃ⁱ‖, ‖xⁱ‖, Σ m |g|), x the stacked (F, τ)
//!   given to the multibody side and x̃ those the DEM side returned (the
//!   bodies' weight keeps a nearly unloaded body from demanding relative
//!   precision on a vanishing force);
//! * pose: ‖Vⁱ − Vⁱ⁻¹‖ / max(‖Vⁱ‖, |g| Δ), V the stacked end velocities
//!   (v, ω) of the multibody side (the positions follow from them); 0 on
//!   the first run, which has nothing to differ from.
//!
//! Both at most `tolerance`: converged. After `max_iterations` runs the
//! interval is kept as it is and counted as unconverged.

use cosim_protocol::names::Party;
use cosim_protocol::transport::DataOut;
use cosim_protocol::{BodyWrench, Role};
use cosim_scene::{ImplicitCoupling, Motion, Scene};
use tracing::warn;

use super::{Lockstep, RunError};
use crate::interface_acceleration::InterfaceAcceleration;

/// What the runs of one interval came to.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IntervalIterations {
    /// Runs of the interval (1: converged on the serial scheme's run).
    pub runs: u32,
    pub converged: bool,
    /// The residuals of the last run (module docs).
    pub wrench_residual: f64,
    pub pose_residual: f64,
}

/// The iteration counts of a run so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IterationTotals {
    pub intervals: u64,
    pub runs: u64,
    pub max_runs: u32,
    pub unconverged: u64,
    /// The first interval that ran out of runs.
    pub first_unconverged: Option<u64>,
}

impl IterationTotals {
    pub fn add(&mut self, step: u64, i: &IntervalIterations) {
        self.intervals += 1;
        self.runs += u64::from(i.runs);
        self.max_runs = self.max_runs.max(i.runs);
        if !i.converged {
            self.unconverged += 1;
            self.first_unconverged.get_or_insert(step);
        }
    }

    /// Runs per interval on average.
    pub fn mean_runs(&self) -> f64 {
        self.runs as f64 / self.intervals.max(1) as f64
    }
}

/// The implicit scheme's state in a run.
pub(super) struct Iterations {
    settings: ImplicitCoupling,
    acceleration: InterfaceAcceleration,
    /// The bodies whose wrench is iterated (the dynamic ones).
    dynamic: Vec<usize>,
    /// Σ m |g| of the dynamic bodies \[N\].
    weight: f64,
    /// |g| Δ [m/s].
    velocity_floor: f64,
    /// The wrench iterate each run of an interval is given.
    out: DataOut<BodyWrench>,
}

impl Iterations {
    /// The state of a run of `scene` (scheme `implicit`), publishing the
    /// iterates on `out`.
    pub(super) fn new(scene: &Scene, out: DataOut<BodyWrench>) -> Self {
        let settings = scene.coupling.implicit_settings();
        let dynamic: Vec<usize> = scene
            .bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| b.motion == Motion::Dynamic)
            .map(|(i, _)| i)
            .collect();
        let g = scene.gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
        let weight = dynamic.iter().map(|&i| scene.bodies[i].mass).sum::<f64>() * g;
        Self {
            acceleration: InterfaceAcceleration::new(&settings),
            settings,
            dynamic,
            weight,
            velocity_floor: g * scene.coupling.interval,
            out,
        }
    }

    /// The stacked (F, τ) of the dynamic bodies.
    fn interface(&self, wrenches: &[BodyWrench]) -> Vec<f64> {
        let mut x = Vec::with_capacity(6 * self.dynamic.len());
        for &i in &self.dynamic {
            x.extend(wrenches[i].force);
            x.extend(wrenches[i].torque);
        }
        x
    }

    /// `x` written back into the dynamic bodies' force and torque.
    fn set_interface(&self, wrenches: &mut [BodyWrench], x: &[f64]) {
        for (k, &i) in self.dynamic.iter().enumerate() {
            let w = &x[6 * k..6 * k + 6];
            wrenches[i].force.copy_from_slice(&w[..3]);
            wrenches[i].torque.copy_from_slice(&w[3..]);
        }
    }
}

/// a / b for residuals: 0 when a is, infinite when only b is.
fn ratio(a: f64, b: f64) -> f64 {
    if a == 0.0 {
        0.0
    } else if b > 0.0 {
        a / b
    } else {
        f64::INFINITY
    }
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt()
}

impl Lockstep<'_> {
    /// Runs interval `k` until it converges or runs out of runs; the first
    /// run is given `predictor`, the wrenches of interval k−1. Afterwards
    /// the step's samples are those of its last run.
    pub(super) fn advance_implicit(
        &mut self,
        k: u64,
        dt: f64,
        predictor: &[BodyWrench],
    ) -> Result<IntervalIterations, RunError> {
        let mut it = self.iterations.take().expect("scheme implicit");
        let result = self.iterate(&mut it, k, dt, predictor);
        it.acceleration.end_interval();
        self.iterations = Some(it);
        result
    }

    fn iterate(
        &mut self,
        it: &mut Iterations,
        k: u64,
        dt: f64,
        predictor: &[BodyWrench],
    ) -> Result<IntervalIterations, RunError> {
        let mut given = predictor.to_vec();
        let mut last_velocities: Option<Vec<f64>> = None;
        let max = it.settings.max_iterations;
        let t_end = (k + 1) as f64 * dt;
        for run in 1..=max {
            it.out
                .send(k, t_end, &given)
                .map_err(|e| RunError::Transport(e.to_string()))?;
            self.advance(k, dt)?;
            let x = it.interface(&given);
            let x_tilde = it.interface(&self.wrenches_of_step);
            let scale = norm(&x_tilde).max(norm(&x)).max(it.weight);
            let wrench_residual = ratio(distance(&x_tilde, &x), scale);
            let mut velocities = Vec::with_capacity(6 * it.dynamic.len());
            for &i in &it.dynamic {
                velocities.extend(self.poses_of_step[i].velocity);
                velocities.extend(self.poses_of_step[i].angular_velocity);
            }
            let pose_residual = last_velocities.as_ref().map_or(0.0, |last| {
                ratio(
                    distance(&velocities, last),
                    norm(&velocities).max(it.velocity_floor),
                )
            });
            let tol = it.settings.tolerance;
            let converged = wrench_residual <= tol && pose_residual <= tol;
            if converged || run == max {
                if !converged {
                    warn!(
                        step = k,
                        runs = run,
                        wrench_residual,
                        pose_residual,
                        "the implicit coupling did not converge within coupling.implicit.max_iterations runs; the interval is kept as it is"
                    );
                }
                return Ok(IntervalIterations {
                    runs: run,
                    converged,
                    wrench_residual,
                    pose_residual,
                });
            }
            let next = it.acceleration.next(&x, &x_tilde);
            if let Some(bad) = next.iter().find(|v| !v.is_finite()) {
                return Err(RunError::Implicit {
                    step: k,
                    detail: format!(
                        "the {:?} acceleration made a non-finite wrench ({bad}) after run {run}",
                        it.settings.acceleration
                    ),
                });
            }
            it.set_interface(&mut given, &next);
            last_velocities = Some(velocities);
        }
        unreachable!("max_iterations >= 1 (validated)")
    }
}

/// The port the orchestrator publishes the wrench iterates on.
pub(super) fn open_iterate_port(
    ctl: &cosim_protocol::controller::Controller,
    n_bodies: usize,
) -> Result<DataOut<BodyWrench>, cosim_protocol::transport::OpenError> {
    let names = ctl.endpoint().names.clone();
    ctl.endpoint().data_out::<BodyWrench>(
        &names.coupled_wrenches(),
        n_bodies,
        &[Party::Server(Role::Multibody)],
    )
}
