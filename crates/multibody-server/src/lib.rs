#![forbid(unsafe_code)]
//! The multibody server: a thin adapter from the protocol's multibody role to
//! the `cosim-multibody` engine. Each coupling interval it applies the DEM
//! wrench of the previous interval (zero on the first, or when the scene has
//! no DEM side) as a constant external wrench — or, with
//! `coupling.interface_jacobian`, linearised with the interface Jacobian
//! that came with it ([`jacobian_about`]) — advances, and publishes the pose
//! at the end of the interval. Its checkpoints hold the engine's exact
//! state ([`SystemState`]) and the states the next linearisation needs.

use cosim_multibody::{
    BodyDef, BodyId, Driver, ForceElement, FunctionValue, Integrator, JointCoordinate, JointDef,
    JointId, JointKind, JointLimit, System, SystemBuilder, SystemState, TimeFunction,
    WrenchJacobian,
};
use cosim_protocol::checkpoint::{decode_payload, encode_payload};
use cosim_protocol::scheme;
use cosim_protocol::server::{load_scene, serve, ServerArgs, ServerSetup, Solver, SolverError};
use cosim_protocol::{BodyPose, BodyWrench, Diagnostics, Role};
use cosim_scene::{Scene, Scheme};
use nalgebra::{Matrix3, Matrix6, Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

mod audit;
pub use audit::{audit_model, ModelAudit, ProjectedVelocity};

/// The engine model of a scene's bodies, joints and springs.
pub fn build_system(scene: &Scene) -> Result<(System, Vec<BodyId>), String> {
    let mut b = SystemBuilder::new(Vector3::from(scene.gravity));
    let mut ids = Vec::with_capacity(scene.bodies.len());
    for body in &scene.bodies {
        let [ixx, iyy, izz] = body.inertia;
        let [ixy, ixz, iyz] = body.inertia_products;
        let inertia = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let q = body.orientation;
        ids.push(b.add_body(BodyDef {
            name: body.name.clone(),
            mass: body.mass,
            inertia,
            com_offset: Vector3::from(body.com_offset),
            position: Vector3::from(body.position),
            orientation: UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])),
            velocity: Vector3::from(body.velocity),
            angular_velocity: Vector3::from(body.angular_velocity),
        }));
    }
    let lookup = |name: &str| -> Option<BodyId> {
        scene
            .bodies
            .iter()
            .position(|b| b.name == name)
            .map(|i| ids[i])
    };
    if let Some(mb) = &scene.multibody {
        for (i, j) in mb.joints.iter().enumerate() {
            let kind = match j.kind {
                cosim_scene::JointKind::Fixed => JointKind::Fixed,
                cosim_scene::JointKind::Revolute => JointKind::Revolute,
                cosim_scene::JointKind::Prismatic => JointKind::Prismatic,
                cosim_scene::JointKind::Spherical => JointKind::Spherical,
                cosim_scene::JointKind::Cylindrical => JointKind::Cylindrical,
                cosim_scene::JointKind::Universal => JointKind::Universal,
            };
            let mut def = JointDef::world(
                format!("joints[{i}]"),
                kind,
                lookup(&j.body_a),
                lookup(&j.body_b),
                Vector3::from(j.point),
                Vector3::from(j.axis).normalize(),
            );
            if let Some([lower, upper]) = j.limits {
                def = def.with_limit(JointLimit {
                    lower,
                    upper,
                    stiffness: 1e7,
                    damping: 1e4,
                    damping_depth: 1e-3,
                });
            }
            b.add_joint(def);
        }
        for s in &mb.springs {
            let (pa, pb) = (Vector3::from(s.point_a), Vector3::from(s.point_b));
            b.add_force(ForceElement::TranslationalSpringDamper {
                name: s.name.clone(),
                body_i: lookup(&s.body_a),
                point_i: pa,
                body_j: lookup(&s.body_b),
                point_j: pb,
                stiffness: s.stiffness,
                damping: s.damping,
                free_length: s.free_length.unwrap_or((pb - pa).norm()),
                actuator: TimeFunction::Constant(s.actuator_force),
            });
        }
        for r in &mb.rotational_springs {
            b.add_force(ForceElement::RotationalSpringDamper {
                name: r.name.clone(),
                body_i: lookup(&r.body_a),
                body_j: lookup(&r.body_b),
                axis: Vector3::from(r.axis).normalize(),
                stiffness: r.stiffness,
                damping: r.damping,
                free_angle: r.free_angle,
            });
        }
        for u in &mb.bushings {
            b.add_force(ForceElement::Bushing {
                name: u.name.clone(),
                body_i: lookup(&u.body_a),
                body_j: lookup(&u.body_b),
                point: Vector3::from(u.point),
                orientation: UnitQuaternion::identity(),
                stiffness: Vector3::from(u.stiffness),
                damping: Vector3::from(u.damping),
                rot_stiffness: Vector3::from(u.rotational_stiffness),
                rot_damping: Vector3::from(u.rotational_damping),
            });
        }
        for d in &mb.drivers {
            b.add_driver(Driver::JointCoordinate {
                name: d.name.clone(),
                joint: JointId(d.joint),
                coordinate: match d.coordinate {
                    cosim_scene::DrivenCoordinate::Angle => JointCoordinate::Angle,
                    cosim_scene::DrivenCoordinate::Slide => JointCoordinate::Slide,
                },
                motion: driver_motion(d),
            });
        }
    }
    let system = b.build().map_err(|e| format!("multibody model: {e}"))?;
    Ok((system, ids))
}

/// f(t) of a joint driver: Σ c_k t^k + A sin(ω t + φ), with its first two
/// derivatives.
fn driver_motion(d: &cosim_scene::JointDriver) -> TimeFunction {
    let c = d.coefficients.clone();
    let (a, w, phase) = (d.amplitude, d.omega, d.phase);
    if a == 0.0 {
        return TimeFunction::Polynomial(if c.is_empty() { vec![0.0] } else { c });
    }
    TimeFunction::Custom(std::sync::Arc::new(move |t: f64| {
        let (mut value, mut rate, mut accel) = (0.0, 0.0, 0.0);
        for (k, ck) in c.iter().enumerate() {
            let k = k as i32;
            value += ck * t.powi(k);
            if k >= 1 {
                rate += ck * k as f64 * t.powi(k - 1);
            }
            if k >= 2 {
                accel += ck * (k * (k - 1)) as f64 * t.powi(k - 2);
            }
        }
        let arg = w * t + phase;
        FunctionValue {
            value: value + a * arg.sin(),
            rate: rate + a * w * arg.cos(),
            accel: accel - a * w * w * arg.sin(),
        }
    }))
}

/// The integrator a scene asks for.
pub fn integrator(scene: &Scene) -> Integrator {
    match scene
        .multibody
        .as_ref()
        .map(|m| m.integrator)
        .unwrap_or_default()
    {
        cosim_scene::Integrator::Explicit => Integrator::VelocityVerlet,
        cosim_scene::Integrator::Rk4 => Integrator::Rk4,
        cosim_scene::Integrator::GeneralizedAlpha => Integrator::generalized_alpha(0.8),
    }
}

/// The multibody role over the engine.
pub struct MultibodySolver {
    system: System,
    ids: Vec<BodyId>,
    integrator: Integrator,
    substeps: usize,
    dem_present: bool,
    /// The coupling scheme: which wrench step each interval uses.
    scheme: Scheme,
    /// Whether each interval integrates under the wrench linearised with
    /// its interface Jacobian (`coupling.interface_jacobian`).
    interface_jacobian: bool,
    /// Each body's state at the start of the last interval advanced.
    interval_start: Vec<cosim_multibody::BodyState>,
    /// Waited in every interval (`multibody.emulated_call_cost_s`).
    emulated_call_cost: std::time::Duration,
    /// Names of the figures reported each step: energies, then each strut's
    /// axial force `spring:<name>` \[N\] (positive pushes apart), then each
    /// joint's reaction `joint:<index>:fx..tz` [N, N·m] on its body.
    value_names: Vec<String>,
}

impl MultibodySolver {
    pub fn new(scene: &Scene) -> Result<Self, String> {
        let (system, ids) = build_system(scene)?;
        let mut value_names: Vec<String> =
            ["potential_energy", "work_external", "energy_balance_error"]
                .iter()
                .map(|s| s.to_string())
                .collect();
        value_names.extend(
            system
                .spring_forces()
                .iter()
                .map(|s| format!("spring:{}", s.name)),
        );
        for i in 0..system.joint_reactions().len() {
            value_names.extend(
                ["fx", "fy", "fz", "tx", "ty", "tz"]
                    .iter()
                    .map(|a| format!("joint:{i}:{a}")),
            );
        }
        Ok(Self {
            value_names,
            integrator: integrator(scene),
            substeps: scene
                .multibody
                .as_ref()
                .map(|m| m.substeps as usize)
                .unwrap_or(1),
            dem_present: scene.needs_dem(),
            scheme: scene.coupling.scheme,
            interface_jacobian: scene.coupling.interface_jacobian,
            interval_start: ids.iter().map(|id| system.body_state(*id)).collect(),
            emulated_call_cost: std::time::Duration::from_secs_f64(
                scene
                    .multibody
                    .as_ref()
                    .map_or(0.0, |m| m.emulated_call_cost_s),
            ),
            system,
            ids,
        })
    }
}

impl Solver for MultibodySolver {
    type Input = BodyWrench;
    type Output = BodyPose;

    fn n_bodies(&self) -> usize {
        self.ids.len()
    }

    fn name(&self) -> String {
        format!(
            "cosim-multibody {} ({} DOF)",
            env!("CARGO_PKG_VERSION"),
            self.system.dof()
        )
    }

    fn input_step(&self, step: u64) -> Option<u64> {
        scheme::input_step(self.scheme, Role::Multibody, self.dem_present, step)
    }

    fn advance(
        &mut self,
        _step: u64,
        _t: f64,
        dt: f64,
        input: &[BodyWrench],
        output: &mut Vec<BodyPose>,
    ) -> Result<Diagnostics, SolverError> {
        for (i, id) in self.ids.iter().enumerate() {
            let (f, t) = input
                .get(i)
                .map(|w| (Vector3::from(w.force), Vector3::from(w.torque)))
                .unwrap_or_else(|| (Vector3::zeros(), Vector3::zeros()));
            self.system
                .set_external_wrench(*id, f, t)
                .map_err(|e| SolverError::Step(e.into()))?;
            if self.interface_jacobian {
                let about = midpoint(&self.interval_start[i], &self.system.body_state(*id));
                self.system
                    .set_external_jacobian(*id, input.get(i).map(|w| jacobian_about(w, about)))
                    .map_err(|e| SolverError::Step(e.into()))?;
            }
        }
        for (start, id) in self.interval_start.iter_mut().zip(&self.ids) {
            *start = self.system.body_state(*id);
        }
        let report = self
            .system
            .advance(dt, self.substeps, self.integrator)
            .map_err(|e| SolverError::Step(e.into()))?;
        if !self.emulated_call_cost.is_zero() {
            std::thread::sleep(self.emulated_call_cost);
        }
        for (i, id) in self.ids.iter().enumerate() {
            let s = self.system.body_state(*id);
            let q = s.orientation.quaternion();
            output.push(BodyPose {
                body_id: i as u32,
                reserved: 0,
                position: s.position.into(),
                orientation: [q.w, q.i, q.j, q.k],
                velocity: s.velocity.into(),
                angular_velocity: s.angular_velocity.into(),
            });
        }
        let e = report.energy;
        let figures = [
            e.potential_gravity + e.potential_spring,
            e.work_external,
            e.balance_error,
        ];
        let springs = self.system.spring_forces().iter().map(|s| s.force);
        let joints = self
            .system
            .joint_reactions()
            .iter()
            .flat_map(|r| r.force.iter().chain(r.torque.iter()).copied());
        let values = self
            .value_names
            .iter()
            .cloned()
            .zip(figures.into_iter().chain(springs).chain(joints))
            .collect();
        Ok(Diagnostics {
            kinetic_energy: e.kinetic,
            dissipated_energy: e.dissipated,
            contacts: 0,
            max_overlap_ratio: 0.0,
            constraint_violation: report.constraint_violation,
            step_wall_s: 0.0,
            values,
        })
    }

    fn finish(&mut self) -> Result<(), SolverError> {
        Ok(())
    }

    fn supports_checkpoints(&self) -> bool {
        true
    }

    fn save_state(&self) -> Result<Vec<u8>, SolverError> {
        Ok(encode_payload(&ServerState {
            system: self.system.save_state(),
            interval_start: self.interval_start.clone(),
        }))
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), SolverError> {
        let state: ServerState = decode_payload(state)
            .map_err(|e| SolverError::State(format!("multibody state: {e}").into()))?;
        if state.interval_start.len() != self.ids.len() {
            return Err(SolverError::State(
                format!(
                    "multibody state: {} interval start states for {} bodies",
                    state.interval_start.len(),
                    self.ids.len()
                )
                .into(),
            ));
        }
        if let Some(problem) = state.unsound_interval_start() {
            return Err(SolverError::State(
                format!("multibody state: {problem}").into(),
            ));
        }
        self.interval_start = state.interval_start;
        self.system
            .restore_state(&state.system)
            .map_err(|e| SolverError::State(e.into()))
    }
}

/// What the multibody server's checkpoint holds (the payload of its
/// `save_state`).
#[derive(Serialize, Deserialize)]
pub struct ServerState {
    /// The multibody system's coordinates and integrator state.
    pub system: SystemState,
    /// Each body's state at the start of the last interval advanced (the
    /// linearised wrench of `coupling.interface_jacobian` is taken about the
    /// midpoint of it and the interval's end).
    pub interval_start: Vec<cosim_multibody::BodyState>,
}

impl ServerState {
    /// The first interval-start state no run can have saved: a non-finite
    /// number or an orientation that is not a unit quaternion (to 1e-9 in
    /// its squared norm, as [`SystemState`] checks its own).
    fn unsound_interval_start(&self) -> Option<String> {
        self.interval_start.iter().enumerate().find_map(|(i, s)| {
            let finite = s
                .position
                .iter()
                .chain(s.velocity.iter())
                .chain(s.angular_velocity.iter())
                .chain(s.orientation.coords.iter())
                .all(|v| v.is_finite());
            let off_unit = (s.orientation.coords.norm_squared() - 1.0).abs();
            (!finite || off_unit.is_nan() || off_unit > 1e-9)
                .then(|| format!("interval_start[{i}] is not finite or not a unit quaternion"))
        })
    }
}

/// The state halfway along an interval from `a` to `b`: mean position,
/// velocity and angular velocity, orientation halfway by slerp. The DEM
/// side moves a body linearly between the interval's ends, so its
/// interval-mean wrench belongs to this state.
pub fn midpoint(
    a: &cosim_multibody::BodyState,
    b: &cosim_multibody::BodyState,
) -> cosim_multibody::BodyState {
    cosim_multibody::BodyState {
        position: (a.position + b.position) * 0.5,
        orientation: a
            .orientation
            .try_slerp(&b.orientation, 0.5, 1e-12)
            .unwrap_or(b.orientation),
        velocity: (a.velocity + b.velocity) * 0.5,
        angular_velocity: (a.angular_velocity + b.angular_velocity) * 0.5,
    }
}

/// The interface Jacobian of a wrench sample, about the state its mean
/// wrench belongs to: F(x, v) = F̄ + K (x − x̄) + C (v − v̄) over the next
/// interval, with (x̄, v̄) = `about`, the previous interval's [`midpoint`].
pub fn jacobian_about(w: &BodyWrench, about: cosim_multibody::BodyState) -> WrenchJacobian {
    WrenchJacobian {
        stiffness: Matrix6::from_fn(|r, c| w.stiffness[r][c]),
        damping: Matrix6::from_fn(|r, c| w.damping[r][c]),
        about,
    }
}

/// Entry point of `cosim multibody-server`.
pub fn main(args: ServerArgs) -> Result<(), String> {
    let (scene, digest, names) = load_scene(&args)?;
    let setup = ServerSetup::for_scene(Role::Multibody, names, &scene, digest);
    serve(setup, || {
        MultibodySolver::new(&scene).map_err(|e| SolverError::Build(e.into()))
    })
    .map_err(|e| e.to_string())
}
