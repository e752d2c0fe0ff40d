//! The simulated [`System`]: state, external wrenches, stepping and the
//! quantities reported after each step (reactions, energies, violations).
//!
//! Every substep of [`System::advance`] integrates `(x, p, v, ω)`, then
//! optionally projects onto `Φ = 0` and `G u + Φ_t = 0`, re-evaluates the
//! accelerations and updates the energy audit with trapezoidal work integrals
//! `W += ½ h (P₀ + P₁)` \[J\].

use crate::body::{finite3, BodyId, BodyState, State};
use crate::constraint::{update_reactions, JointReaction, Reactions, Stabilization};
use crate::dynamics::{Dynamics, Eval, Ext, Model};
use crate::energy::{EnergyAudit, Powers};
use crate::error::StepError;
use crate::force::SpringForce;
use crate::integrate::{self, Integrator, Scratch};
use crate::linearized_wrench::WrenchJacobian;
use nalgebra::Vector3;

/// Result of one [`System::advance`] call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Time at the end of the interval \[s\].
    pub time: f64,
    /// Euclidean norm of `Φ` at the end [m, rad mixed].
    pub constraint_violation: f64,
    /// `max |Φ_k|` at the end.
    pub constraint_violation_max: f64,
    /// Euclidean norm of `G u + Φ_t` at the end.
    pub velocity_violation: f64,
    /// Largest `max |Φ_k|` seen over the substeps (after projection).
    pub worst_violation: f64,
    /// Number of constraint rows found dependent at the end.
    pub redundant_rows: usize,
    /// Newton iterations used (implicit integrator), summed over substeps.
    pub newton_iterations: usize,
    /// Energy audit at the end.
    pub energy: EnergyAudit,
}

/// The assembled, simulated multibody system.
#[derive(Debug, Clone)]
pub struct System {
    pub(crate) model: Model,
    pub(crate) state: State,
    pub(crate) ext: Ext,
    pub(crate) ev: Eval,
    pub(crate) scratch: Scratch,
    pub(crate) time: f64,
    pub(crate) energy: EnergyAudit,
    pub(crate) powers: Powers,
    reactions: Reactions,
    dof: usize,
    rank: usize,
}

impl System {
    /// The system of an assembled `model` at its initial `state` (`ev` holds
    /// the constraint rows evaluated there), with `rank(G) = rank`.
    pub(crate) fn assembled(model: Model, state: State, ev: Eval, rank: usize) -> Self {
        let n = model.bodies.len();
        let reactions = Reactions::new(model.joints.len(), model.drivers.len());
        let mut sys = System {
            dof: 6 * n - rank,
            rank,
            ext: Ext::zeros(n),
            scratch: Scratch::new(n),
            model,
            state,
            ev,
            time: 0.0,
            energy: EnergyAudit::default(),
            powers: Powers::default(),
            reactions,
        };
        sys.refresh();
        sys.energy.initial_mechanical = sys.energy.mechanical();
        sys.energy.close();
        sys
    }

    /// Number of degrees of freedom `6 n − rank(G)` at assembly.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Number of constraint equations (joints and drivers).
    pub fn constraint_count(&self) -> usize {
        self.model.m
    }

    /// Number of redundant constraint equations at assembly, `m − rank(G)`.
    pub fn redundant_constraints(&self) -> usize {
        self.model.m - self.rank
    }

    /// Number of bodies.
    pub fn body_count(&self) -> usize {
        self.model.bodies.len()
    }

    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Sets the drift control used from the next step on.
    pub fn set_stabilization(&mut self, s: Stabilization) {
        self.model.stab = s;
    }

    /// Sets the external wrench on `body`: force `force_world` \[N\] and torque
    /// `torque_world` [N·m] about the body's reference point, both world frame.
    /// It is held constant until changed (over whole `advance` calls).
    pub fn set_external_wrench(
        &mut self,
        body: BodyId,
        force_world: Vector3<f64>,
        torque_world: Vector3<f64>,
    ) -> Result<(), StepError> {
        if body.0 >= self.model.bodies.len() {
            return Err(StepError::UnknownBody { index: body.0 });
        }
        if !finite3(&force_world) || !finite3(&torque_world) {
            return Err(StepError::NonFiniteInput {
                what: format!(
                    "external wrench on body '{}'",
                    self.model.bodies[body.0].name
                ),
            });
        }
        self.ext.f[body.0] = force_world;
        self.ext.t[body.0] = torque_world;
        Ok(())
    }

    /// Makes the external wrench on `body` follow the body over the next
    /// `advance` calls, linearised with `jacobian` (see
    /// [`WrenchJacobian`]); `None` holds it constant again.
    pub fn set_external_jacobian(
        &mut self,
        body: BodyId,
        jacobian: Option<WrenchJacobian>,
    ) -> Result<(), StepError> {
        if body.0 >= self.model.bodies.len() {
            return Err(StepError::UnknownBody { index: body.0 });
        }
        if jacobian.as_ref().is_some_and(|j| !j.is_finite()) {
            return Err(StepError::NonFiniteInput {
                what: format!(
                    "external wrench Jacobian on body '{}'",
                    self.model.bodies[body.0].name
                ),
            });
        }
        self.ext.jacobian[body.0] = jacobian;
        Ok(())
    }

    /// State of `body` at its reference point, world frame.
    ///
    /// # Panics
    /// If `body` does not belong to this system.
    pub fn body_state(&self, body: BodyId) -> BodyState {
        let b = body.0;
        self.model.bodies[b].reference_from_com(
            &self.state.x[b],
            &self.state.p[b],
            &self.state.v[b],
            &self.state.w[b],
        )
    }

    /// Position of the centre of mass of `body`, world \[m\].
    pub fn com_position(&self, body: BodyId) -> Vector3<f64> {
        self.state.x[body.0]
    }

    /// Reaction wrenches of the joints, in `add_joint` order, at the current state.
    pub fn joint_reactions(&self) -> &[JointReaction] {
        &self.reactions.joints
    }

    /// Reaction wrenches of the drivers: force \[N\] and torque about the driven
    /// body's reference point [N·m] needed to impose the motion.
    pub fn driver_reactions(&self) -> &[JointReaction] {
        &self.reactions.drivers
    }

    /// Forces of the translational spring–dampers, in `add_force` order.
    pub fn spring_forces(&self) -> &[SpringForce] {
        &self.ev.fw.springs
    }

    /// Current energy audit.
    pub fn energy(&self) -> EnergyAudit {
        self.energy
    }

    /// Current Lagrange multipliers (one per constraint row).
    pub fn lagrange_multipliers(&self) -> &[f64] {
        &self.ev.cw.lambda
    }

    /// Integrates over `dt_total` \[s\] in `substeps` equal substeps with the
    /// chosen integrator, external wrenches held constant.
    pub fn advance(
        &mut self,
        dt_total: f64,
        substeps: usize,
        integrator: Integrator,
    ) -> Result<StepReport, StepError> {
        if !(dt_total.is_finite() && dt_total > 0.0) || substeps == 0 {
            return Err(StepError::InvalidStep { dt_total, substeps });
        }
        let h = dt_total / substeps as f64;
        self.refresh();
        let mut newton = 0;
        let mut worst: f64 = 0.0;
        let t_start = self.time;
        for k in 0..substeps {
            let t0 = t_start + h * k as f64;
            let t1 = t_start + h * (k + 1) as f64;
            let p0 = self.powers;
            let f = Dynamics {
                model: &self.model,
                ext: &self.ext,
            };
            newton += integrate::step(
                f,
                &mut self.state,
                &mut self.ev,
                &mut self.scratch,
                t0,
                h,
                integrator,
            )?;
            self.time = t1;
            let viol = self.post_step(t1)?;
            worst = worst.max(viol);
            let p1 = self.powers;
            let e = &mut self.energy;
            e.dissipated += 0.5 * h * (p0.dissipation + p1.dissipation);
            e.work_external += 0.5 * h * (p0.external + p1.external);
            e.work_actuators += 0.5 * h * (p0.actuators + p1.actuators);
            e.work_drivers += 0.5 * h * (p0.drivers + p1.drivers);
            e.close();
        }
        update_reactions(
            &mut self.reactions,
            &self.ev.cw,
            &self.ev.kin,
            &self.model.bodies,
            &self.model.joints,
            &self.model.drivers,
        );
        let (mx, norm) = self.ev.cw.violation();
        let mut vv = 0.0;
        for r in 0..self.model.m {
            let g = self.ev.cw.g_dot(r, &self.state.v, &self.state.w) + self.ev.cw.rows[r].phi_t;
            vv += g * g;
        }
        Ok(StepReport {
            time: self.time,
            constraint_violation: norm,
            constraint_violation_max: mx,
            velocity_violation: vv.sqrt(),
            worst_violation: worst,
            redundant_rows: self.ev.cw.rank_deficiency,
            newton_iterations: newton,
            energy: self.energy,
        })
    }

    /// Projection (if enabled), finiteness check and re-evaluation at the new state.
    fn post_step(&mut self, t: f64) -> Result<f64, StepError> {
        for b in 0..self.model.bodies.len() {
            if !self.state.is_finite(b) {
                return Err(StepError::NonFiniteState {
                    body: self.model.bodies[b].name.clone(),
                    time: t,
                });
            }
        }
        if let (Some(proj), true) = (self.model.stab.projection, self.model.m > 0) {
            let manifold = self.model.manifold();
            let (state, ev) = (&mut self.state, &mut self.ev);
            let res = manifold.project_positions(state, &mut ev.kin, &mut ev.cw, t, &proj);
            if !res.is_finite() || res > proj.tolerance.max(1e-6) {
                return Err(StepError::ProjectionFailed {
                    time: t,
                    residual: res,
                });
            }
            manifold.project_velocities(state, &mut ev.kin, &mut ev.cw, t);
        }
        self.refresh();
        for b in 0..self.model.bodies.len() {
            if !self.state.is_finite(b) || !finite3(&self.ev.acc[b]) || !finite3(&self.ev.alpha[b])
            {
                return Err(StepError::NonFiniteState {
                    body: self.model.bodies[b].name.clone(),
                    time: t,
                });
            }
        }
        Ok(self.ev.cw.violation().0)
    }

    /// Re-evaluates accelerations, energies and powers at the current state.
    pub(crate) fn refresh(&mut self) {
        let f = Dynamics {
            model: &self.model,
            ext: &self.ext,
        };
        f.evaluate(&self.state, self.time, &mut self.ev);
        let mut kinetic = 0.0;
        let mut pot = 0.0;
        let mut p_ext = 0.0;
        for (b, body) in self.model.bodies.iter().enumerate() {
            let r = &self.ev.kin.rot[b];
            kinetic += body.kinetic_energy(r, &self.state.v[b], &self.state.w[b]);
            pot -= body.mass * self.model.gravity.dot(&self.state.x[b]);
            let arm = r * body.com_offset;
            let v_ref = self.state.v[b] - self.state.w[b].cross(&arm);
            let st = &self.state;
            let (f, t) = self
                .ext
                .wrench_at(b, body, &st.x[b], &st.p[b], &st.v[b], &st.w[b]);
            p_ext += f.dot(&v_ref) + t.dot(&st.w[b]);
        }
        let mut p_drv = 0.0;
        for (_, r0, nr) in &self.model.drivers {
            for r in *r0..r0 + nr {
                p_drv -= self.ev.cw.lambda[r] * self.ev.cw.rows[r].phi_t;
            }
        }
        self.energy.kinetic = kinetic;
        self.energy.potential_gravity = pot;
        self.energy.potential_spring = self.ev.fw.spring_energy;
        self.powers = Powers {
            dissipation: self.ev.fw.dissipation,
            external: p_ext,
            actuators: self.ev.fw.actuator_power,
            drivers: p_drv,
        };
    }
}
