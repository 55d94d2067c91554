//! The small dense kernels of the acceleration solve, written in place on preallocated
//! storage: a Cholesky factorisation of the (6+n)² body blocks of the mass matrix with its
//! solves, and the factorisation of the banded Schur complement. nalgebra's factorisations
//! take their matrix by value and return new storage, which would allocate on every
//! evaluation of the dynamics.

use nalgebra::{DMatrix, DVectorViewMut};

/// Relative size of the smallest pivot below which the Schur complement counts as singular.
pub const RANK_TOLERANCE: f64 = 1e-12;

/// target[row0.., col0..] += a b, for the small blocks of the Schur complement (nalgebra's
/// `gemm` hands dynamic sizes to a general kernel that allocates packing buffers).
pub fn add_product(
    target: &mut DMatrix<f64>,
    row0: usize,
    col0: usize,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
) {
    let (rows, inner) = a.shape();
    debug_assert_eq!(inner, b.nrows());
    let stride = target.nrows();
    let t = target.as_mut_slice();
    let a = a.as_slice();
    for c in 0..b.ncols() {
        let out = &mut t[(col0 + c) * stride + row0..][..rows];
        for (k, &factor) in b.column(c).iter().enumerate() {
            if factor != 0.0 {
                for (o, &x) in out.iter_mut().zip(&a[k * rows..(k + 1) * rows]) {
                    *o += x * factor;
                }
            }
        }
    }
}

/// Overwrites the lower triangle of the symmetric `m` with its Cholesky factor L (m = L Lᵀ).
/// Returns false if `m` is not positive definite (the upper triangle is left as it was).
pub fn cholesky_in_place(m: &mut DMatrix<f64>) -> bool {
    let n = m.nrows();
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        m[(j, j)] = d;
        for i in j + 1..n {
            let mut v = m[(i, j)];
            for k in 0..j {
                v -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = v / d;
        }
    }
    true
}

/// Solves L Lᵀ x = b in place, with L the lower triangle written by [`cholesky_in_place`].
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, mut b: DVectorViewMut<f64>) {
    let n = l.nrows();
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= l[(i, k)] * b[k];
        }
        b[i] = v / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= l[(k, i)] * b[k];
        }
        b[i] = v / l[(i, i)];
    }
}

/// Solves S x = b in place for the symmetric positive definite S whose entries vanish
/// further than `bandwidth` from the diagonal: a Cholesky factorisation inside the band
/// (n p² instead of n³/3 operations, S overwritten by its factor) with the rank test on its
/// pivots.
pub fn banded_cholesky_solve(
    s: &mut DMatrix<f64>,
    bandwidth: usize,
    mut b: DVectorViewMut<f64>,
) -> Result<(), String> {
    let n = s.nrows();
    let max_diag = (0..n).fold(0.0f64, |m, i| m.max(s[(i, i)].abs()));
    // Lower factor L in place (S = L Lᵀ), column by column.
    for j in 0..n {
        let first = j.saturating_sub(bandwidth);
        let mut d = s[(j, j)];
        for k in first..j {
            d -= s[(j, k)] * s[(j, k)];
        }
        if d.is_nan() || d <= RANK_TOLERANCE * max_diag {
            return Err(format!(
                "the constraint Jacobian is numerically rank-deficient (pivot ratio {:.1e})",
                d / max_diag
            ));
        }
        let d = d.sqrt();
        s[(j, j)] = d;
        let last = (j + bandwidth).min(n - 1);
        for i in j + 1..=last {
            let mut v = s[(i, j)];
            for k in i.saturating_sub(bandwidth).max(first)..j {
                v -= s[(i, k)] * s[(j, k)];
            }
            s[(i, j)] = v / d;
        }
    }
    // L y = b, then Lᵀ x = y.
    for i in 0..n {
        let mut v = b[i];
        for k in i.saturating_sub(bandwidth)..i {
            v -= s[(i, k)] * b[k];
        }
        b[i] = v / s[(i, i)];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..=(i + bandwidth).min(n - 1) {
            v -= s[(k, i)] * b[k];
        }
        b[i] = v / s[(i, i)];
    }
    Ok(())
}
