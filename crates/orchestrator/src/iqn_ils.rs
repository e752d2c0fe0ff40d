//! IQN-ILS: the interface quasi-Newton method with an inverse Jacobian
//! from a least-squares model (Degroote, Bathe and Vierendeels, 2009), the
//! coupling kernel of scheme `implicit`.
//!
//! One coupling interval is the fixed-point problem x = H(x): x is the
//! interface quantity the first server is given (here the stacked wrenches
//! of the dynamic bodies), H runs both servers over the interval and
//! returns what the second one gives back, x̃ = H(x). The residual of run
//! i is rⁱ = x̃ⁱ − xⁱ.
//!
//! Every two successive runs of one interval give a column pair
//!
//! ```text
//! Δrⱼ = rʲ⁺¹ − rʲ,    Δx̃ⱼ = x̃ʲ⁺¹ − x̃ʲ,
//! ```
//!
//! stacked newest first into V = [Δr…] and W = [Δx̃…]. The model takes a
//! change of the residual as a combination V c of the columns, with the
//! output changing by W c; the c that cancels the current residual best,
//!
//! ```text
//! c = argmin ‖V c + rⁱ‖₂,
//! ```
//!
//! gives the next input
//!
//! ```text
//! xⁱ⁺¹ = x̃ⁱ + W c.
//! ```
//!
//! The least squares is solved by a thin QR factorisation V = Q R built
//! column by column (modified Gram–Schmidt, newest first): R c = −Qᵀ rⁱ by
//! back substitution. A column whose part orthogonal to the columns kept
//! before it is below [`IqnIls::FILTER`] of its own norm is nearly a
//! combination of newer ones and is dropped with its W column, so R stays
//! well conditioned (the QR filter of Haelterman et al., 2016).
//!
//! Reuse: the columns of up to `reuse_intervals` earlier intervals stay in V
//! and W after their interval ends, so the first update of a new interval
//! already has a Jacobian model. With no column at all (the first update of
//! a run without reuse), the update is constant relaxation:
//! xⁱ⁺¹ = xⁱ + ω rⁱ.

use nalgebra::{DMatrix, DVector};

/// The IQN-ILS state of a run: the columns of the current interval and of
/// the earlier intervals kept for reuse.
#[derive(Clone, Debug)]
pub struct IqnIls {
    /// ω of an update without columns.
    relaxation: f64,
    /// Earlier intervals whose columns are kept.
    reuse_intervals: usize,
    /// Column pairs (Δr, Δx̃) of the current interval, oldest first.
    current: Vec<(DVector<f64>, DVector<f64>)>,
    /// Column pairs of earlier intervals, the newest interval last.
    earlier: Vec<Vec<(DVector<f64>, DVector<f64>)>>,
    /// The residual and output of the last run of this interval.
    last: Option<(DVector<f64>, DVector<f64>)>,
}

impl IqnIls {
    /// Relative size below which a column's new direction counts as none.
    pub const FILTER: f64 = 1e-10;

    pub fn new(relaxation: f64, reuse_intervals: usize) -> Self {
        Self {
            relaxation,
            reuse_intervals,
            current: Vec::new(),
            earlier: Vec::new(),
            last: None,
        }
    }

    /// The next input after a run that was given `x` and returned
    /// `x_tilde` (same length every call of a run).
    pub fn next(&mut self, x: &[f64], x_tilde: &[f64]) -> Vec<f64> {
        let x = DVector::from_column_slice(x);
        let x_tilde = DVector::from_column_slice(x_tilde);
        let r = &x_tilde - &x;
        if let Some((r_last, x_tilde_last)) = self.last.take() {
            self.current.push((&r - r_last, &x_tilde - x_tilde_last));
        }
        self.last = Some((r.clone(), x_tilde.clone()));
        let columns: Vec<&(DVector<f64>, DVector<f64>)> = self
            .current
            .iter()
            .rev()
            .chain(self.earlier.iter().rev().flat_map(|c| c.iter().rev()))
            .collect();
        match least_squares(&columns, &r) {
            Some(c) => {
                let mut next = x_tilde;
                for (cj, (_, w)) in c.iter().zip(&columns) {
                    if let Some(cj) = cj {
                        next.axpy(*cj, w, 1.0);
                    }
                }
                next.as_slice().to_vec()
            }
            None => (x + r * self.relaxation).as_slice().to_vec(),
        }
    }

    /// Closes the current interval: its columns join the reused ones (the
    /// oldest interval beyond `reuse_intervals` is dropped).
    pub fn end_interval(&mut self) {
        self.last = None;
        let done = std::mem::take(&mut self.current);
        if self.reuse_intervals == 0 {
            return;
        }
        if !done.is_empty() {
            self.earlier.push(done);
        }
        while self.earlier.len() > self.reuse_intervals {
            self.earlier.remove(0);
        }
    }

    /// Column pairs the next update may use.
    #[cfg(test)]
    pub fn columns(&self) -> usize {
        self.current.len() + self.earlier.iter().map(Vec::len).sum::<usize>()
    }
}

/// c = argmin ‖V c + r‖ over the V columns of `columns` (newest first),
/// by a filtered QR: `None` for a dropped column. `None` overall when no
/// column is kept.
fn least_squares(
    columns: &[&(DVector<f64>, DVector<f64>)],
    r: &DVector<f64>,
) -> Option<Vec<Option<f64>>> {
    let mut q: Vec<DVector<f64>> = Vec::new();
    let mut kept: Vec<usize> = Vec::new();
    let mut r_entries: Vec<Vec<f64>> = Vec::new();
    for (j, (v, _)) in columns.iter().enumerate() {
        let norm = v.norm();
        if norm == 0.0 || !norm.is_finite() {
            continue;
        }
        let mut u = v.clone();
        let mut coefficients = Vec::with_capacity(q.len() + 1);
        for qk in &q {
            let p = qk.dot(&u);
            u.axpy(-p, qk, 1.0);
            coefficients.push(p);
        }
        let rest = u.norm();
        if rest < IqnIls::FILTER * norm {
            continue;
        }
        coefficients.push(rest);
        q.push(u / rest);
        kept.push(j);
        r_entries.push(coefficients);
    }
    if kept.is_empty() {
        return None;
    }
    let n = kept.len();
    let rm = DMatrix::from_fn(
        n,
        n,
        |row, col| {
            if row <= col {
                r_entries[col][row]
            } else {
                0.0
            }
        },
    );
    let rhs = DVector::from_fn(n, |row, _| -q[row].dot(r));
    let c = rm.solve_upper_triangular(&rhs)?;
    let mut out = vec![None; columns.len()];
    for (k, &j) in kept.iter().enumerate() {
        out[j] = Some(c[k]);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// H(x) = A x + b with a contraction A that constant relaxation needs
    /// many runs for.
    fn affine(x: &[f64]) -> Vec<f64> {
        let a = [[0.9, 0.3, 0.0], [-0.2, 0.8, 0.1], [0.0, 0.4, -0.95]];
        let b = [1.0, -2.0, 0.5];
        (0..3)
            .map(|i| (0..3).map(|j| a[i][j] * x[j]).sum::<f64>() + b[i])
            .collect()
    }

    fn residual(x: &[f64]) -> f64 {
        let h = affine(x);
        h.iter()
            .zip(x)
            .map(|(h, x)| (h - x).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn solves_an_affine_fixed_point_in_dimension_plus_two_runs() {
        let mut iqn = IqnIls::new(0.5, 0);
        let mut x = vec![0.0; 3];
        let mut runs = 1;
        while residual(&x) > 1e-10 {
            let h = affine(&x);
            x = iqn.next(&x, &h);
            runs += 1;
            assert!(runs <= 5, "not converged after {runs} runs");
        }
        // The secant model of an affine map is exact once it has n columns.
        assert!(runs <= 5);
    }

    #[test]
    fn reused_columns_solve_the_next_interval_at_its_first_update() {
        let mut iqn = IqnIls::new(0.5, 2);
        let mut x = vec![0.0; 3];
        // Until converged, as a run stops (later columns would be rounding).
        while residual(&x) > 1e-10 {
            let h = affine(&x);
            x = iqn.next(&x, &h);
        }
        iqn.end_interval();
        assert!(iqn.columns() >= 3);
        // A new interval of the same map, from another start: one update.
        let x0 = vec![5.0, 5.0, 5.0];
        let x1 = iqn.next(&x0, &affine(&x0));
        assert!(residual(&x1) < 1e-8, "residual {}", residual(&x1));
    }

    #[test]
    fn without_columns_it_relaxes() {
        let mut iqn = IqnIls::new(0.25, 0);
        let x = iqn.next(&[0.0, 0.0], &[4.0, -8.0]);
        assert_eq!(x, vec![1.0, -2.0]);
    }

    #[test]
    fn a_repeated_column_is_filtered() {
        let v = DVector::from_vec(vec![1.0, 0.0]);
        let w = DVector::from_vec(vec![2.0, 0.0]);
        let cols = [(v.clone(), w.clone()), (v * 2.0, w * 2.0)];
        let refs: Vec<_> = cols.iter().collect();
        let c = least_squares(&refs, &DVector::from_vec(vec![-3.0, 0.0])).unwrap();
        assert_eq!(c[0], Some(3.0));
        assert_eq!(c[1], None);
    }
}
