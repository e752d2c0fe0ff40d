//! Preallocated buffers of the constraint solve: rows, `W = G M⁻¹ Gᵀ` and
//! its rank-revealing factor, right-hand side and multipliers `λ`.

use super::primitive::{Primitive, Row};
use super::REDUNDANCY_TOL;
use crate::body::State;
use crate::kinematics::Kin;
use crate::linalg::{cholesky_semidefinite, cholesky_solve};
use nalgebra::Vector3;

/// Preallocated buffers for the constraint solve.
#[derive(Debug, Clone, Default)]
pub(crate) struct ConstraintWork {
    pub rows: Vec<Row>,
    /// `M⁻¹ G_rᵀ` per row and slot: (translational, rotational).
    pub mj: Vec<[[Vector3<f64>; 2]; 2]>,
    pub w: Vec<f64>,
    pub dropped: Vec<bool>,
    pub rhs: Vec<f64>,
    pub lambda: Vec<f64>,
    pub rank_deficiency: usize,
    /// Position corrections of the projection, per body: COM shift \[m\] and
    /// rotation vector \[rad\].
    pub dv: Vec<Vector3<f64>>,
    pub dw: Vec<Vector3<f64>>,
}

impl ConstraintWork {
    /// Buffers for `m` constraint rows on `n` bodies.
    pub fn new(m: usize, n: usize) -> Self {
        ConstraintWork {
            rows: vec![Row::default(); m],
            mj: vec![[[Vector3::zeros(); 2]; 2]; m],
            w: vec![0.0; m * m],
            dropped: vec![false; m],
            rhs: vec![0.0; m],
            lambda: vec![0.0; m],
            rank_deficiency: 0,
            dv: vec![Vector3::zeros(); n],
            dw: vec![Vector3::zeros(); n],
        }
    }

    /// Evaluates all rows at `(st, t)`.
    pub fn eval_rows(&mut self, prims: &[(Primitive, usize)], st: &State, kin: &Kin, t: f64) {
        for (p, r0) in prims {
            let n = p.rows();
            p.eval(st, kin, t, &mut self.rows[*r0..*r0 + n]);
        }
    }

    /// Builds `W = G M⁻¹ Gᵀ` and factors it (rank revealing).
    pub fn factor(&mut self, kin: &Kin) {
        let m = self.rows.len();
        for r in 0..m {
            let row = &self.rows[r];
            for k in 0..2 {
                if let Some(b) = row.body[k] {
                    self.mj[r][k] = [row.jt[k] * kin.inv_mass[b], kin.jinv_w[b] * row.jr[k]];
                } else {
                    self.mj[r][k] = [Vector3::zeros(), Vector3::zeros()];
                }
            }
        }
        for r in 0..m {
            for s in 0..=r {
                let mut sum = 0.0;
                for k in 0..2 {
                    let Some(br) = self.rows[r].body[k] else {
                        continue;
                    };
                    for l in 0..2 {
                        if self.rows[s].body[l] == Some(br) {
                            sum += self.rows[s].jt[l].dot(&self.mj[r][k][0])
                                + self.rows[s].jr[l].dot(&self.mj[r][k][1]);
                        }
                    }
                }
                self.w[r * m + s] = sum;
                self.w[s * m + r] = sum;
            }
        }
        self.rank_deficiency =
            cholesky_semidefinite(&mut self.w, m, REDUNDANCY_TOL, &mut self.dropped);
    }

    /// Solves `W x = rhs` in place (`rhs` becomes `x`).
    pub fn solve_rhs(&mut self) {
        let m = self.rows.len();
        cholesky_solve(&self.w, m, &self.dropped, &mut self.rhs);
    }

    /// `G_r u`
    pub fn g_dot(&self, r: usize, v: &[Vector3<f64>], w: &[Vector3<f64>]) -> f64 {
        let row = &self.rows[r];
        let mut s = 0.0;
        for k in 0..2 {
            if let Some(b) = row.body[k] {
                s += row.jt[k].dot(&v[b]) + row.jr[k].dot(&w[b]);
            }
        }
        s
    }

    /// Adds `M⁻¹ Gᵀ x` (x = `self.rhs`) to `(dv, dw)`.
    pub fn add_minv_gt(&self, x: &[f64], dv: &mut [Vector3<f64>], dw: &mut [Vector3<f64>]) {
        for (r, row) in self.rows.iter().enumerate() {
            let lam = x[r];
            if lam == 0.0 {
                continue;
            }
            for k in 0..2 {
                if let Some(b) = row.body[k] {
                    dv[b] += self.mj[r][k][0] * lam;
                    dw[b] += self.mj[r][k][1] * lam;
                }
            }
        }
    }

    /// `max_k |Φ_k|` and Euclidean norm of `Φ`.
    pub fn violation(&self) -> (f64, f64) {
        let mut mx: f64 = 0.0;
        let mut s2 = 0.0;
        for r in &self.rows {
            mx = mx.max(r.phi.abs());
            s2 += r.phi * r.phi;
        }
        (mx, s2.sqrt())
    }
}
