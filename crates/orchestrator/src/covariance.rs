//! The uncertainty of a least-squares fit by the Gauss–Newton
//! approximation: with whitened residuals rᵢ = (simᵢ − targetᵢ)/σᵢ and their
//! Jacobian Jᵢⱼ = ∂rᵢ/∂pⱼ at the optimum, the parameters' covariance is
//! C = (JᵀJ)⁻¹ (that is (JᵀWJ)⁻¹ with W = diag(1/σ²) on the raw
//! residuals). It is exact for residuals linear in the parameters with
//! Gaussian errors of the given σ, and the local approximation otherwise.

use nalgebra::DMatrix;

/// The Jacobian of whitened residuals by differences: for each parameter
/// j, `residuals` is evaluated at xⱼ ± hⱼ (clipped to `bounds`) and the
/// column is their difference over the step actually taken. `residuals`
/// gets the full parameter vector and returns one value per metric; None
/// when an evaluation failed.
pub fn difference_jacobian(
    x: &[f64],
    steps: &[f64],
    bounds: &[(f64, f64)],
    mut residuals: impl FnMut(&[f64]) -> Option<Vec<f64>>,
) -> Option<DMatrix<f64>> {
    let mut columns: Vec<Vec<f64>> = Vec::with_capacity(x.len());
    for j in 0..x.len() {
        let (low, high) = bounds[j];
        let below = (x[j] - steps[j]).max(low);
        let above = (x[j] + steps[j]).min(high);
        let at = |v: f64| {
            let mut p = x.to_vec();
            p[j] = v;
            p
        };
        let r_below = residuals(&at(below))?;
        let r_above = residuals(&at(above))?;
        let width = above - below;
        columns.push(
            r_above
                .iter()
                .zip(&r_below)
                .map(|(a, b)| (a - b) / width)
                .collect(),
        );
    }
    let rows = columns.first().map_or(0, Vec::len);
    Some(DMatrix::from_fn(rows, x.len(), |i, j| columns[j][i]))
}

/// C = (JᵀJ)⁻¹; None when JᵀJ is singular (a parameter that moves no
/// metric, or two that move them alike: not identifiable from the target).
pub fn gauss_newton_covariance(jacobian: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let normal = jacobian.transpose() * jacobian;
    normal.cholesky().map(|c| c.inverse())
}

/// The 1σ uncertainties: square roots of the covariance's diagonal.
pub fn standard_errors(covariance: &DMatrix<f64>) -> Vec<f64> {
    covariance.diagonal().iter().map(|v| v.sqrt()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// χ²(p) = Σ ((a·p − b)/σ)², a quadratic: its covariance is 2 H⁻¹ with
    /// H the (constant) Hessian of χ², here written out by hand.
    #[test]
    fn covariance_of_a_quadratic_is_twice_the_inverse_hessian() {
        let a = [[1.0, 0.5], [0.3, 2.0], [1.5, -1.0]];
        let b = [1.0, 2.0, 0.5];
        let sigma = [0.1, 0.2, 0.4];
        let residuals = |p: &[f64]| {
            Some(
                (0..3)
                    .map(|i| (a[i][0] * p[0] + a[i][1] * p[1] - b[i]) / sigma[i])
                    .collect::<Vec<f64>>(),
            )
        };
        let j = difference_jacobian(
            &[0.3, -0.2],
            &[0.05, 0.05],
            &[(-1.0, 1.0), (-1.0, 1.0)],
            residuals,
        )
        .unwrap();
        let c = gauss_newton_covariance(&j).unwrap();
        // H = 2 Σ aᵢ aᵢᵀ / σᵢ².
        let mut h = [[0.0; 2]; 2];
        for i in 0..3 {
            for (r, row) in h.iter_mut().enumerate() {
                for (s, cell) in row.iter_mut().enumerate() {
                    *cell += 2.0 * a[i][r] * a[i][s] / (sigma[i] * sigma[i]);
                }
            }
        }
        let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        let expected = [
            [2.0 * h[1][1] / det, -2.0 * h[0][1] / det],
            [-2.0 * h[1][0] / det, 2.0 * h[0][0] / det],
        ];
        for r in 0..2 {
            for s in 0..2 {
                let rel = (c[(r, s)] - expected[r][s]).abs() / expected[r][s].abs();
                assert!(
                    rel < 1e-9,
                    "C[{r},{s}] = {} vs {}",
                    c[(r, s)],
                    expected[r][s]
                );
            }
        }
        let se = standard_errors(&c);
        assert!((se[0] - expected[0][0].sqrt()).abs() < 1e-9);
    }

    #[test]
    fn a_parameter_that_moves_nothing_is_not_identifiable() {
        let j = difference_jacobian(&[0.0, 0.0], &[0.1, 0.1], &[(-1.0, 1.0); 2], |p| {
            Some(vec![p[0], 2.0 * p[0]])
        })
        .unwrap();
        assert!(gauss_newton_covariance(&j).is_none());
    }

    #[test]
    fn steps_are_clipped_to_the_range() {
        let j = difference_jacobian(&[0.95], &[0.1], &[(0.0, 1.0)], |p| Some(vec![p[0] * p[0]]))
            .unwrap();
        // (1.0² − 0.85²) / 0.15
        assert!((j[(0, 0)] - 1.85).abs() < 1e-12);
    }
}
