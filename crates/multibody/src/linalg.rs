//! Small dense linear algebra on preallocated row-major buffers.
//!
//! The stepping loop must not allocate, so these routines work in place on
//! `&mut [f64]` slices owned by the system's workspace.

/// Rank-revealing Cholesky factorisation `A = L Lᵀ` of a symmetric positive
/// semi-definite `n × n` matrix stored row-major in `a` (lower triangle used,
/// overwritten by `L`).
///
/// A pivot whose Schur complement falls below `rel_tol · A_jj` marks row `j`
/// as linearly dependent on the rows before it: its column of `L` is zeroed and
/// `dropped[j]` is set. For a consistent right-hand side the solve then returns
/// the solution with the dependent multipliers set to zero, which is how
/// redundant constraints (e.g. a planar loop modelled in 3-D) are handled.
/// Returns the number of dropped rows.
pub(crate) fn cholesky_semidefinite(
    a: &mut [f64],
    n: usize,
    rel_tol: f64,
    dropped: &mut [bool],
) -> usize {
    let mut count = 0;
    for j in 0..n {
        let diag0 = a[j * n + j];
        let mut d = diag0;
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        let positive_pivot = d > rel_tol * diag0.abs();
        if !positive_pivot || diag0 <= 0.0 {
            dropped[j] = true;
            count += 1;
            for i in j..n {
                a[i * n + j] = 0.0;
            }
            continue;
        }
        dropped[j] = false;
        let l = d.sqrt();
        a[j * n + j] = l;
        for i in (j + 1)..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / l;
        }
    }
    count
}

/// Solves `L Lᵀ x = b` in place (`b` becomes `x`) with the factor from
/// [`cholesky_semidefinite`]; dropped rows get `x_j = 0`.
pub(crate) fn cholesky_solve(l: &[f64], n: usize, dropped: &[bool], b: &mut [f64]) {
    for j in 0..n {
        if dropped[j] {
            b[j] = 0.0;
            continue;
        }
        let mut s = b[j];
        for k in 0..j {
            s -= l[j * n + k] * b[k];
        }
        b[j] = s / l[j * n + j];
    }
    for j in (0..n).rev() {
        if dropped[j] {
            b[j] = 0.0;
            continue;
        }
        let mut s = b[j];
        for k in (j + 1)..n {
            s -= l[k * n + j] * b[k];
        }
        b[j] = s / l[j * n + j];
    }
}

/// LU factorisation with partial pivoting of a general `n × n` row-major
/// matrix, in place. Returns `false` when a pivot is exactly zero or not finite.
pub(crate) fn lu_factor(a: &mut [f64], n: usize, piv: &mut [usize]) -> bool {
    for k in 0..n {
        let mut p = k;
        let mut best = a[k * n + k].abs();
        for i in (k + 1)..n {
            let v = a[i * n + k].abs();
            if v > best {
                best = v;
                p = i;
            }
        }
        piv[k] = p;
        let usable_pivot = best > 0.0 && best.is_finite();
        if !usable_pivot {
            return false;
        }
        if p != k {
            for c in 0..n {
                a.swap(k * n + c, p * n + c);
            }
        }
        let pivot = a[k * n + k];
        for i in (k + 1)..n {
            let f = a[i * n + k] / pivot;
            a[i * n + k] = f;
            if f != 0.0 {
                for c in (k + 1)..n {
                    a[i * n + c] -= f * a[k * n + c];
                }
            }
        }
    }
    true
}

/// Solves `A x = b` in place with the factor from [`lu_factor`].
pub(crate) fn lu_solve(lu: &[f64], n: usize, piv: &[usize], b: &mut [f64]) {
    for (k, &p) in piv.iter().enumerate().take(n) {
        b.swap(k, p);
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= lu[i * n + k] * b[k];
        }
        b[i] = s;
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= lu[i * n + k] * b[k];
        }
        b[i] = s / lu[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn semidefinite_cholesky_drops_duplicate_row_and_solves_consistent_system() {
        // Rows 0 and 2 identical: A = G Gᵀ with G = [[1,0],[0,1],[1,0]].
        let mut a = vec![1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0];
        let mut dropped = vec![false; 3];
        assert_eq!(cholesky_semidefinite(&mut a, 3, 1e-12, &mut dropped), 1);
        assert!(dropped[2]);
        let mut b = vec![2.0, 3.0, 2.0];
        cholesky_solve(&a, 3, &dropped, &mut b);
        assert!((b[0] - 2.0).abs() < 1e-14 && (b[1] - 3.0).abs() < 1e-14 && b[2] == 0.0);
    }

    #[test]
    fn lu_solves_nonsymmetric_system() {
        let mut a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let mut piv = vec![0; 3];
        assert!(lu_factor(&mut a, 3, &mut piv));
        let mut b = vec![5.0, 3.0, 4.0];
        lu_solve(&a, 3, &piv, &mut b);
        let x = [1.0, 2.0, 1.0];
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-12);
        }
    }
}
