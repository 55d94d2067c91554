//! The small dense kernels of the acceleration solve, written in place on preallocated
//! storage: a Cholesky factorisation of the (6+n)² body blocks of the mass matrix with its
//! solves, and the factorisation of the banded Schur complement. nalgebra's factorisations
//! take their matrix by value and return new storage, which would allocate on every
//! evaluation of the dynamics.

use nalgebra::{DMatrix, DVectorViewMut};

/// Relative size of the smallest pivot below which the Schur complement counts as singular.
pub const RANK_TOLERANCE: f64 = 1e-12;

/// target[row0.., col0..] += aᵀ b: every entry a dot product of two contiguous columns
/// (the small blocks of the Schur complement; nalgebra's `gemm` hands dynamic sizes to a
/// general kernel that allocates packing buffers).
pub fn add_transpose_product(
    target: &mut DMatrix<f64>,
    row0: usize,
    col0: usize,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
) {
    let inner = a.nrows();
    debug_assert_eq!(inner, b.nrows());
    let stride = target.nrows();
    let t = target.as_mut_slice();
    let (a, a_cols) = (a.as_slice(), a.ncols());
    let b_cols = b.ncols();
    let b = b.as_slice();
    for c in 0..b_cols {
        let bc = &b[c * inner..(c + 1) * inner];
        let out = &mut t[(col0 + c) * stride + row0..][..a_cols];
        for (r, o) in out.iter_mut().enumerate() {
            let ar = &a[r * inner..(r + 1) * inner];
            *o += ar.iter().zip(bc).map(|(x, y)| x * y).sum::<f64>();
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

/// The inverse of the symmetric positive definite m = L Lᵀ from the factor L written by
/// [`cholesky_in_place`] (the lower triangle of `factor`, which serves as scratch and is
/// left with unspecified values), into `inverse`: m⁻¹ = L⁻ᵀ L⁻¹ in n³/3 operations. The mass
/// blocks are inverted once per evaluation, so that M_b⁻¹ Jᵀ and M_b⁻¹ F become products
/// that skip the many zeros of the constraint Jacobian.
pub fn inverse_from_cholesky(factor: &mut DMatrix<f64>, inverse: &mut DMatrix<f64>) {
    let n = factor.nrows();
    // W = L⁻¹ (lower triangular) into `inverse`, column c from L w = e_c.
    {
        let l = factor.as_slice();
        let w = inverse.as_mut_slice();
        for c in 0..n {
            let x = &mut w[c * n..(c + 1) * n];
            x.fill(0.0);
            x[c] = 1.0;
            for k in c..n {
                let lk = &l[k * n..(k + 1) * n];
                let yk = x[k] / lk[k];
                x[k] = yk;
                for (xi, &lik) in x[k + 1..].iter_mut().zip(&lk[k + 1..]) {
                    *xi -= lik * yk;
                }
            }
        }
    }
    // m⁻¹ = Wᵀ W: entry (i, j), i ≥ j, is the dot product of W's columns i and j from row i.
    {
        let w = inverse.as_slice();
        let out = factor.as_mut_slice();
        for j in 0..n {
            for i in j..n {
                let v: f64 = w[i * n + i..(i + 1) * n]
                    .iter()
                    .zip(&w[j * n + i..(j + 1) * n])
                    .map(|(a, b)| a * b)
                    .sum();
                out[j * n + i] = v;
                out[i * n + j] = v;
            }
        }
    }
    std::mem::swap(factor, inverse);
}

/// out = a b, skipping the zeros of b (a constraint Jacobian's transpose).
pub fn product_skipping_zeros(out: &mut DMatrix<f64>, a: &DMatrix<f64>, b: &DMatrix<f64>) {
    let (n, inner) = a.shape();
    debug_assert_eq!((out.nrows(), out.ncols()), (n, b.ncols()));
    let a = a.as_slice();
    let b_cols = b.ncols();
    let b = b.as_slice();
    let out = out.as_mut_slice();
    for c in 0..b_cols {
        let target = &mut out[c * n..(c + 1) * n];
        target.fill(0.0);
        for (k, &factor) in b[c * inner..(c + 1) * inner].iter().enumerate() {
            if factor != 0.0 {
                for (t, &x) in target.iter_mut().zip(&a[k * n..(k + 1) * n]) {
                    *t += x * factor;
                }
            }
        }
    }
}

/// Zeroes the lower band of `s` (the entries within `bandwidth` below the diagonal), all
/// that [`banded_cholesky_solve`] reads.
pub fn clear_lower_band(s: &mut DMatrix<f64>, bandwidth: usize) {
    let n = s.nrows();
    let s = s.as_mut_slice();
    for j in 0..n {
        let last = (j + bandwidth).min(n - 1);
        s[j * n + j..=j * n + last].fill(0.0);
    }
}

/// Solves S x = b in place for the symmetric positive definite S whose entries vanish
/// further than `bandwidth` from the diagonal, given by its lower band: a Cholesky
/// factorisation inside the band (n p² instead of n³/3 operations, S overwritten by its
/// factor) with the rank test on its pivots. Column-oriented, so that every inner loop runs
/// over contiguous storage.
pub fn banded_cholesky_solve(
    s: &mut DMatrix<f64>,
    bandwidth: usize,
    mut b: DVectorViewMut<f64>,
) -> Result<(), String> {
    let n = s.nrows();
    let s = s.as_mut_slice();
    let max_diag = (0..n).fold(0.0f64, |m, i| m.max(s[i * n + i].abs()));
    // Right-looking: column j is final once the columns before it have updated it.
    for j in 0..n {
        let last = (j + bandwidth).min(n - 1);
        let d = s[j * n + j];
        if d.is_nan() || d <= RANK_TOLERANCE * max_diag {
            return Err(format!(
                "the constraint Jacobian is numerically rank-deficient (pivot ratio {:.1e})",
                d / max_diag
            ));
        }
        let d = d.sqrt();
        s[j * n + j] = d;
        for x in &mut s[j * n + j + 1..=j * n + last] {
            *x /= d;
        }
        let (done, rest) = s.split_at_mut((j + 1) * n);
        let column = &done[j * n..];
        for i in j + 1..=last {
            let factor = column[i];
            if factor != 0.0 {
                let target = &mut rest[(i - j - 1) * n + i..=(i - j - 1) * n + last];
                for (t, &x) in target.iter_mut().zip(&column[i..=last]) {
                    *t -= factor * x;
                }
            }
        }
    }
    // L y = b, then Lᵀ x = y.
    for j in 0..n {
        let last = (j + bandwidth).min(n - 1);
        let column = &s[j * n..(j + 1) * n];
        let y = b[j] / column[j];
        b[j] = y;
        for i in j + 1..=last {
            b[i] -= column[i] * y;
        }
    }
    for i in (0..n).rev() {
        let last = (i + bandwidth).min(n - 1);
        let column = &s[i * n..(i + 1) * n];
        let mut v = b[i];
        for k in i + 1..=last {
            v -= column[k] * b[k];
        }
        b[i] = v / column[i];
    }
    Ok(())
}
