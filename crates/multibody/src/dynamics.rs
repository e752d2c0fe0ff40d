//! The equations of motion of the assembled model: generalised forces `Q`
//! (gravity, external wrenches, force elements, joint limits), Newton–Euler
//! accelerations and the constraint multipliers `λ` (see [`crate::constraint`]):
//!
//! ```text
//! u̇ = M⁻¹ (Q + Gᵀ λ),   W λ = c − 2α Φ̇ − β² Φ − G M⁻¹ Q,   W = G M⁻¹ Gᵀ
//! ```

use crate::body::{RigidBody, State};
use crate::constraint::{ConstraintWork, Manifold, Primitive, Stabilization};
use crate::force::joint_limit::eval_limits;
use crate::force::{eval_elements, Element, ForceWork, SpringForce};
use crate::joint::Joint;
use crate::kinematics::{update_kin, Kin};
use crate::linearized_wrench::WrenchJacobian;
use nalgebra::{UnitQuaternion, Vector3};

/// A driver's constraint rows: name, first row and number of rows.
pub(crate) type DriverRows = (String, usize, usize);

/// Immutable model data (the stabilisation may be changed between steps).
#[derive(Debug, Clone)]
pub(crate) struct Model {
    pub bodies: Vec<RigidBody>,
    /// Gravity `g`, world [m/s²].
    pub gravity: Vector3<f64>,
    pub joints: Vec<Joint>,
    /// Constraint primitives with their first row.
    pub prims: Vec<(Primitive, usize)>,
    pub elements: Vec<Element>,
    pub stab: Stabilization,
    /// Row ranges of the drivers, in `add_driver` order.
    pub drivers: Vec<DriverRows>,
    /// Number of constraint rows.
    pub m: usize,
}

impl Model {
    /// The constraint manifold of the model.
    pub fn manifold(&self) -> Manifold<'_> {
        Manifold {
            prims: &self.prims,
            bodies: &self.bodies,
        }
    }
}

/// External wrenches per body: force \[N\] and torque about the reference
/// point [N·m], world frame, each held or linearised about a state.
#[derive(Debug, Clone, Default)]
pub(crate) struct Ext {
    pub f: Vec<Vector3<f64>>,
    pub t: Vec<Vector3<f64>>,
    /// Where set, the wrench follows the body: (f, t) + the change
    /// [`WrenchJacobian::change_at`] its state.
    pub jacobian: Vec<Option<WrenchJacobian>>,
}

impl Ext {
    /// Zero wrenches on `n` bodies.
    pub fn zeros(n: usize) -> Self {
        Ext {
            f: vec![Vector3::zeros(); n],
            t: vec![Vector3::zeros(); n],
            jacobian: vec![None; n],
        }
    }

    /// Force \[N\] and torque about the reference point [N·m] on body `b`
    /// at its COM state (`x`, `q`, `v`, `w`): the held wrench, plus the
    /// linearised change where a Jacobian is set.
    #[inline]
    pub fn wrench_at(
        &self,
        b: usize,
        body: &RigidBody,
        x: &Vector3<f64>,
        q: &UnitQuaternion<f64>,
        v: &Vector3<f64>,
        w: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        match &self.jacobian[b] {
            None => (self.f[b], self.t[b]),
            Some(j) => {
                let (df, dt) = j.change_at(&body.reference_from_com(x, q, v, w));
                (self.f[b] + df, self.t[b] + dt)
            }
        }
    }
}

/// Output of one evaluation of the equations of motion.
#[derive(Debug, Clone, Default)]
pub(crate) struct Eval {
    pub kin: Kin,
    pub cw: ConstraintWork,
    pub fw: ForceWork,
    /// COM accelerations [m/s²].
    pub acc: Vec<Vector3<f64>>,
    /// Angular accelerations [rad/s²].
    pub alpha: Vec<Vector3<f64>>,
}

impl Eval {
    /// Buffers for `model`; `springs` holds one report per translational spring.
    pub fn new(model: &Model, springs: Vec<SpringForce>) -> Self {
        let n = model.bodies.len();
        Eval {
            kin: Kin::with_len(n),
            cw: ConstraintWork::new(model.m, n),
            fw: ForceWork {
                f: vec![Vector3::zeros(); n],
                tau: vec![Vector3::zeros(); n],
                springs,
                ..Default::default()
            },
            acc: vec![Vector3::zeros(); n],
            alpha: vec![Vector3::zeros(); n],
        }
    }
}

/// The right-hand side `u̇ = f(q, u, t)`: the model with the external wrenches
/// held during a step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dynamics<'a> {
    pub model: &'a Model,
    pub ext: &'a Ext,
}

impl Dynamics<'_> {
    /// Number of bodies.
    pub fn bodies(&self) -> usize {
        self.model.bodies.len()
    }

    /// Evaluates accelerations `u̇ = M⁻¹ (Q + Gᵀ λ)` at `(st, t)` with `λ`
    /// from the (Baumgarte-stabilised) index-1 acceleration equation, into
    /// `ev`. Allocation free.
    pub fn evaluate(&self, st: &State, t: f64, ev: &mut Eval) {
        let (model, ext) = (self.model, self.ext);
        update_kin(&mut ev.kin, &model.bodies, st);
        let fw = &mut ev.fw;
        fw.spring_energy = 0.0;
        fw.dissipation = 0.0;
        fw.actuator_power = 0.0;
        for (b, body) in model.bodies.iter().enumerate() {
            let arm = ev.kin.rot[b] * body.com_offset;
            let (f, t) = ext.wrench_at(b, body, &st.x[b], &st.p[b], &st.v[b], &st.w[b]);
            fw.f[b] = model.gravity * body.mass + f;
            fw.tau[b] = t - arm.cross(&f);
        }
        eval_elements(&model.elements, st, &ev.kin, t, fw);
        eval_limits(&model.joints, st, &ev.kin, fw);
        for (b, body) in model.bodies.iter().enumerate() {
            let w = st.w[b];
            let jw = body.inertia_world(&ev.kin.rot[b]);
            let tau = fw.tau[b] - w.cross(&(jw * w));
            ev.acc[b] = fw.f[b] / body.mass;
            ev.alpha[b] = ev.kin.jinv_w[b] * tau;
        }
        let m = model.m;
        if m == 0 {
            return;
        }
        let cw = &mut ev.cw;
        cw.eval_rows(&model.prims, st, &ev.kin, t);
        cw.factor(&ev.kin);
        for r in 0..m {
            let row = cw.rows[r];
            let mut rhs = row.c - cw.g_dot(r, &ev.acc, &ev.alpha);
            if let Some(bg) = model.stab.baumgarte {
                let phidot = cw.g_dot(r, &st.v, &st.w) + row.phi_t;
                rhs -= 2.0 * bg.alpha * phidot + bg.beta * bg.beta * row.phi;
            }
            cw.rhs[r] = rhs;
        }
        cw.solve_rhs();
        cw.lambda.copy_from_slice(&cw.rhs);
        let lam = std::mem::take(&mut cw.lambda);
        cw.add_minv_gt(&lam, &mut ev.acc, &mut ev.alpha);
        cw.lambda = lam;
    }
}
