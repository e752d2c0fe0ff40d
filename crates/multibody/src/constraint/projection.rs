//! Drift control by projection onto the constraint manifold: positions by
//! the mass-weighted Newton iteration `Δu = −M⁻¹ Gᵀ W⁺ Φ` (applied through
//! the exponential map), velocities by `u ← u − M⁻¹ Gᵀ W⁺ (G u + Φ_t)`.

use super::primitive::Primitive;
use super::{ConstraintWork, Projection};
use crate::body::{rotate_world, RigidBody, State};
use crate::kinematics::{update_kin, Kin};
use nalgebra::Vector3;

/// The constraint manifold `Φ(q, t) = 0` of a model: its primitives on its bodies.
#[derive(Clone, Copy)]
pub(crate) struct Manifold<'a> {
    pub prims: &'a [(Primitive, usize)],
    pub bodies: &'a [RigidBody],
}

impl Manifold<'_> {
    /// Projects positions onto `Φ = 0`. Returns the final `max |Φ|`.
    pub fn project_positions(
        &self,
        st: &mut State,
        kin: &mut Kin,
        cw: &mut ConstraintWork,
        t: f64,
        proj: &Projection,
    ) -> f64 {
        let (prims, bodies) = (self.prims, self.bodies);
        let m = cw.rows.len();
        let mut viol = 0.0;
        for _ in 0..=proj.max_iterations {
            update_kin(kin, bodies, st);
            cw.eval_rows(prims, st, kin, t);
            viol = cw.violation().0;
            if viol <= proj.tolerance || !viol.is_finite() {
                break;
            }
            cw.factor(kin);
            for r in 0..m {
                cw.rhs[r] = -cw.rows[r].phi;
            }
            cw.solve_rhs();
            let mut dv = std::mem::take(&mut cw.dv);
            let mut dw = std::mem::take(&mut cw.dw);
            dv.iter_mut().for_each(|x| *x = Vector3::zeros());
            dw.iter_mut().for_each(|x| *x = Vector3::zeros());
            let x = std::mem::take(&mut cw.rhs);
            cw.add_minv_gt(&x, &mut dv, &mut dw);
            cw.rhs = x;
            for b in 0..bodies.len() {
                st.x[b] += dv[b];
                st.p[b] = rotate_world(&st.p[b], &dw[b]);
            }
            cw.dv = dv;
            cw.dw = dw;
        }
        viol
    }

    /// Evaluates and factors the rows at the current positions, then projects
    /// the velocities onto `G u + Φ_t = 0`.
    pub fn project_velocities(
        &self,
        st: &mut State,
        kin: &mut Kin,
        cw: &mut ConstraintWork,
        t: f64,
    ) {
        update_kin(kin, self.bodies, st);
        cw.eval_rows(self.prims, st, kin, t);
        cw.factor(kin);
        project_velocities(st, cw);
    }
}

/// Projects velocities onto `G u + Φ_t = 0` (rows must be evaluated and
/// factored at the current positions).
fn project_velocities(st: &mut State, cw: &mut ConstraintWork) {
    let m = cw.rows.len();
    if m == 0 {
        return;
    }
    for r in 0..m {
        cw.rhs[r] = -(cw.g_dot(r, &st.v, &st.w) + cw.rows[r].phi_t);
    }
    cw.solve_rhs();
    let x = std::mem::take(&mut cw.rhs);
    cw.add_minv_gt(&x, &mut st.v, &mut st.w);
    cw.rhs = x;
}
