//! Stage 5 of the build: the initial configuration on the constraint
//! manifold, and the rank of the velocity Jacobian `G = ∂Φ̇/∂u`.
//!
//! Each joint and driver must start with `max |Φ| ≤ tol` unless assembly is
//! asked for; positions are then projected to `max |Φ| ≤ 1e-12` (50 Newton
//! iterations at most, failure above `max(tol, 1e-9)`) and velocities onto
//! `G u + Φ_t = 0`. `rank(G)` counts singular values above `1e-9 σ_max`.

use super::SystemBuilder;
use crate::body::State;
use crate::constraint::{ConstraintWork, Projection};
use crate::dynamics::{Eval, Model};
use crate::error::BuildError;
use crate::kinematics::update_kin;
use nalgebra::DMatrix;

impl SystemBuilder {
    /// Checks the initial violation of every constraint in `names`
    /// (name, first row, row count) and evaluates the rows at `t = 0`.
    pub(super) fn check_initial_violation(
        &self,
        model: &Model,
        state: &State,
        ev: &mut Eval,
        names: &[(String, usize, usize)],
    ) -> Result<(), BuildError> {
        update_kin(&mut ev.kin, &model.bodies, state);
        ev.cw.eval_rows(&model.prims, state, &ev.kin, 0.0);
        for (name, r0, nr) in names {
            let res = ev.cw.rows[*r0..r0 + nr]
                .iter()
                .fold(0.0f64, |a, r| a.max(r.phi.abs()));
            let within = res <= self.assembly_tolerance;
            if !within && !self.assemble {
                return Err(BuildError::InitialConstraintViolation {
                    constraint: name.clone(),
                    residual: res,
                    tolerance: self.assembly_tolerance,
                });
            }
        }
        Ok(())
    }

    /// Projects the initial positions and velocities onto the constraints.
    pub(super) fn assemble_initial(
        &self,
        model: &Model,
        state: &mut State,
        ev: &mut Eval,
    ) -> Result<(), BuildError> {
        if model.m == 0 {
            return Ok(());
        }
        let proj = Projection {
            tolerance: 1e-12,
            max_iterations: 50,
        };
        let manifold = model.manifold();
        let res = manifold.project_positions(state, &mut ev.kin, &mut ev.cw, 0.0, &proj);
        let assembled = res <= self.assembly_tolerance.max(1e-9);
        if !assembled {
            return Err(BuildError::AssemblyFailed { residual: res });
        }
        manifold.project_velocities(state, &mut ev.kin, &mut ev.cw, 0.0);
        Ok(())
    }
}

/// `rank(G)` of the evaluated rows of `cw` on `n` bodies, by SVD.
pub(super) fn constraint_rank(cw: &ConstraintWork, n: usize) -> usize {
    let m = cw.rows.len();
    if m == 0 {
        return 0;
    }
    let mut g = DMatrix::<f64>::zeros(m, 6 * n);
    for (r, row) in cw.rows.iter().enumerate() {
        for k in 0..2 {
            if let Some(b) = row.body[k] {
                for c in 0..3 {
                    g[(r, 6 * b + c)] += row.jt[k][c];
                    g[(r, 6 * b + 3 + c)] += row.jr[k][c];
                }
            }
        }
    }
    let sv = g.svd(false, false).singular_values;
    let smax = sv.max();
    sv.iter().filter(|&&s| s > 1e-9 * smax.max(1e-300)).count()
}
