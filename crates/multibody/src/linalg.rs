//! The small dense kernels of the acceleration solve, written in place on preallocated
//! storage: a Cholesky factorisation of the (6+n)² body blocks of the mass matrix with its
//! solves, the products that form the Schur complement, and its factorisation (by blocks,
//! or inside its envelope). nalgebra's factorisations take their matrix by value and return
//! new storage, which would allocate on every evaluation of the dynamics.

use nalgebra::{DMatrix, DVectorViewMut};

/// Relative size of the smallest pivot below which the Schur complement counts as singular.
pub const RANK_TOLERANCE: f64 = 1e-12;

/// The most rows a constraint block has (a joint's).
const MAX_BLOCK_ROWS: usize = 5;

/// The width of a flexible body's block of M with the default two modes per bending
/// direction (6 + 4). The kernels below are written for any size, but with the loops'
/// bounds unknown they spend most of their instructions on bounds checks and loop control
/// (the 10×10 product of the Schur complement took twice the instructions); they are
/// compiled once more for this width, with constant bounds, and pick it at run time.
/// The arithmetic and its order are the same, so are the bits.
const FLEXIBLE_WIDTH: usize = 10;

/// target[row0.., col0..] += a b for a constraint block's Jacobian part a (rows × width) and
/// b = M_b⁻¹ Jᵀ of another (width × columns): the small blocks of the Schur complement.
/// Column by column as a sum of a's contiguous columns: the entries of a column accumulate
/// side by side instead of one dot product's long chain of dependent additions after
/// another, each entry's terms in the order of the dot product (the same bits). (nalgebra's
/// `gemm` hands dynamic sizes to a general kernel that allocates packing buffers.)
pub fn add_block_product(
    target: &mut DMatrix<f64>,
    row0: usize,
    col0: usize,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
) {
    let (rows, inner) = a.shape();
    if (rows, inner) == (MAX_BLOCK_ROWS, FLEXIBLE_WIDTH) {
        add_block_product_sized(target, row0, col0, a, b, MAX_BLOCK_ROWS, FLEXIBLE_WIDTH);
    } else {
        add_block_product_sized(target, row0, col0, a, b, rows, inner);
    }
}

/// [`add_block_product`] for a of `rows` × `inner` (see [`cholesky_sized`]).
#[inline(always)]
fn add_block_product_sized(
    target: &mut DMatrix<f64>,
    row0: usize,
    col0: usize,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    rows: usize,
    inner: usize,
) {
    debug_assert_eq!(a.shape(), (rows, inner));
    assert!(
        rows <= MAX_BLOCK_ROWS,
        "a constraint block has at most 5 rows"
    );
    debug_assert_eq!(inner, b.nrows());
    let stride = target.nrows();
    let t = target.as_mut_slice();
    let a = a.as_slice();
    if rows == 0 || inner == 0 {
        return;
    }
    for (c, bc) in b.as_slice().chunks_exact(inner).enumerate() {
        let mut sum = [0.0; MAX_BLOCK_ROWS];
        let sum = &mut sum[..rows];
        for (ak, &bkc) in a.chunks_exact(rows).zip(bc) {
            for (s, &x) in sum.iter_mut().zip(ak) {
                *s += x * bkc;
            }
        }
        let out = &mut t[(col0 + c) * stride + row0..][..rows];
        for (o, s) in out.iter_mut().zip(sum.iter()) {
            *o += s;
        }
    }
}

/// [`add_block_product`] for a of 5×6 and b of 6×5 (a joint's rows on a rigid body, the
/// common case): with the sizes known the loops unroll and lose their bounds checks.
/// (nalgebra's fixed-size product on views of dynamic matrices keeps the runtime strides
/// and is slower.)
pub fn add_block_product_5x6(
    target: &mut DMatrix<f64>,
    row0: usize,
    col0: usize,
    a: &[f64],
    b: &[f64],
) {
    add_block_product_5x6_from(target, row0, col0, a, b, None);
}

/// The 5×6 product, its sum started at column 3 of `a` with s times b's first three rows
/// where `joint_sign` is s ([`joint_rows_sign`]), else at column 0. Inlined into both
/// callers, so that each is a kernel of fixed loops.
#[inline(always)]
fn add_block_product_5x6_from(
    target: &mut DMatrix<f64>,
    row0: usize,
    col0: usize,
    a: &[f64],
    b: &[f64],
    joint_sign: Option<f64>,
) {
    let (a, b): (&[f64; 30], &[f64; 30]) = (
        a.try_into().expect("a is 5×6"),
        b.try_into().expect("b is 6×5"),
    );
    let stride = target.nrows();
    let t = target.as_mut_slice();
    let first = if joint_sign.is_some() { 3 } else { 0 };
    for c in 0..5 {
        let mut sum = [0.0; 5];
        if let Some(s) = joint_sign {
            for r in 0..3 {
                sum[r] = s * b[c * 6 + r];
            }
        }
        for k in first..6 {
            let bkc = b[c * 6 + k];
            for r in 0..5 {
                sum[r] += a[k * 5 + r] * bkc;
            }
        }
        let out = &mut t[(col0 + c) * stride + row0..][..5];
        for r in 0..5 {
            out[r] += sum[r];
        }
    }
}

/// The sign s if the block `a` (column-major, `rows` rows) has the shape of a joint's rows
/// on a body: five rows, the three position rows s·I on the linear velocity (s = -1 on the
/// parent, 1 on the child), the two attitude rows zero there. The products skip the linear
/// columns' multiplications for such a block (on a rigid body 15 of 30 entries).
pub fn joint_rows_sign(a: &[f64], rows: usize) -> Option<f64> {
    if rows != 5 || a.len() < 15 {
        return None;
    }
    let s = a[0];
    if s != 1.0 && s != -1.0 {
        return None;
    }
    for c in 0..3 {
        for r in 0..5 {
            if a[c * 5 + r] != if r == c { s } else { 0.0 } {
                return None;
            }
        }
    }
    Some(s)
}

/// [`product_6x6_transpose_5x6`] for b of the joint shape with sign `s` ([`joint_rows_sign`]).
pub fn product_6x6_transpose_joint_rows(out: &mut [f64], a: &[f64], b: &[f64], s: f64) {
    let out: &mut [f64; 30] = out.try_into().expect("out is 6×5");
    let a: &[f64; 36] = a.try_into().expect("a is 6×6");
    let b: &[f64; 30] = b.try_into().expect("b is 5×6");
    for c in 0..5 {
        let mut column = [0.0; 6];
        if c < 3 {
            for i in 0..6 {
                column[i] = s * a[c * 6 + i];
            }
        }
        for k in 3..6 {
            let factor = b[k * 5 + c];
            for i in 0..6 {
                column[i] += a[k * 6 + i] * factor;
            }
        }
        out[c * 6..c * 6 + 6].copy_from_slice(&column);
    }
}

/// [`add_block_product_5x6`] for a of the joint shape with sign `s` ([`joint_rows_sign`]).
pub fn add_block_product_joint_rows(
    target: &mut DMatrix<f64>,
    row0: usize,
    col0: usize,
    a: &[f64],
    b: &[f64],
    s: f64,
) {
    add_block_product_5x6_from(target, row0, col0, a, b, Some(s));
}

/// out = a bᵀ for a of 6×6 and b of 5×6, column-major (M_b⁻¹ Jᵀ on a rigid body, from J as
/// it is stored: no transposed copy).
pub fn product_6x6_transpose_5x6(out: &mut [f64], a: &[f64], b: &[f64]) {
    let out: &mut [f64; 30] = out.try_into().expect("out is 6×5");
    let a: &[f64; 36] = a.try_into().expect("a is 6×6");
    let b: &[f64; 30] = b.try_into().expect("b is 5×6");
    for c in 0..5 {
        let mut column = [0.0; 6];
        for k in 0..6 {
            let factor = b[k * 5 + c];
            for i in 0..6 {
                column[i] += a[k * 6 + i] * factor;
            }
        }
        out[c * 6..c * 6 + 6].copy_from_slice(&column);
    }
}

/// y += alpha a x over slices, with the operations of nalgebra's `gemv` at beta = 1
/// (column by column, y_i = (alpha a_ij) x_j + y_i), so the same bits: its per-call
/// dispatch and checks cost more than the products of the small blocks here.
pub fn add_product(y: &mut [f64], alpha: f64, a: &DMatrix<f64>, x: &[f64]) {
    let rows = a.nrows();
    debug_assert_eq!((y.len(), x.len()), (rows, a.ncols()));
    if rows == 0 {
        return;
    }
    for (column, &xj) in a.as_slice().chunks_exact(rows).zip(x) {
        for (yi, &aij) in y.iter_mut().zip(column) {
            *yi += alpha * aij * xj;
        }
    }
}

/// y = a x, as nalgebra's `gemv` at alpha = 1, beta = 0 (see [`add_product`]).
pub fn set_product(y: &mut [f64], a: &DMatrix<f64>, x: &[f64]) {
    let rows = a.nrows();
    debug_assert_eq!((y.len(), x.len()), (rows, a.ncols()));
    if a.ncols() == 0 || rows == 0 {
        y.fill(0.0);
        return;
    }
    let mut columns = a.as_slice().chunks_exact(rows).zip(x);
    if let Some((column, &x0)) = columns.next() {
        for (yi, &ai0) in y.iter_mut().zip(column) {
            *yi = ai0 * x0;
        }
    }
    for (column, &xj) in columns {
        for (yi, &aij) in y.iter_mut().zip(column) {
            *yi += aij * xj;
        }
    }
}

/// Overwrites the lower triangle of the symmetric `m` with its Cholesky factor L (m = L Lᵀ),
/// and `reciprocal_pivots` (at least n long) with the reciprocals of L's diagonal. Returns
/// false if `m` is not positive definite (the upper triangle is left as it was).
pub fn cholesky_in_place(m: &mut DMatrix<f64>, reciprocal_pivots: &mut [f64]) -> bool {
    let n = m.nrows();
    if n == FLEXIBLE_WIDTH {
        cholesky_sized(m, reciprocal_pivots, FLEXIBLE_WIDTH)
    } else {
        cholesky_sized(m, reciprocal_pivots, n)
    }
}

/// [`cholesky_in_place`] for `n` = m's rows: inlined, so that a constant `n` fixes the loops'
/// bounds at compile time.
#[inline(always)]
fn cholesky_sized(m: &mut DMatrix<f64>, reciprocal_pivots: &mut [f64], n: usize) -> bool {
    debug_assert_eq!(m.nrows(), n);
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
        let r = 1.0 / d;
        reciprocal_pivots[j] = r;
        for i in j + 1..n {
            let mut v = m[(i, j)];
            for k in 0..j {
                v -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = v * r;
        }
    }
    true
}

/// Solves m x = b in place (b in `x`) for m = L Lᵀ with the factor written by
/// [`cholesky_in_place`] and its `reciprocal_pivots`.
pub fn cholesky_solve(factor: &DMatrix<f64>, reciprocal_pivots: &[f64], x: &mut [f64]) {
    let n = factor.nrows();
    if n == FLEXIBLE_WIDTH {
        cholesky_solve_sized(factor.as_slice(), reciprocal_pivots, x, FLEXIBLE_WIDTH);
    } else {
        cholesky_solve_sized(factor.as_slice(), reciprocal_pivots, x, n);
    }
}

/// [`cholesky_solve`] for `n` = the factor's rows (see [`cholesky_sized`]).
#[inline(always)]
fn cholesky_solve_sized(l: &[f64], reciprocal_pivots: &[f64], x: &mut [f64], n: usize) {
    let (l, r, x) = (&l[..n * n], &reciprocal_pivots[..n], &mut x[..n]);
    // L z = b by columns of L, then Lᵀ x = z by rows of Lᵀ (L's columns again): both walk
    // the lower triangle contiguously.
    for k in 0..n {
        let zk = x[k] * r[k];
        x[k] = zk;
        for i in k + 1..n {
            x[i] -= l[k * n + i] * zk;
        }
    }
    for k in (0..n).rev() {
        let mut v = x[k];
        for i in k + 1..n {
            v -= l[k * n + i] * x[i];
        }
        x[k] = v * r[k];
    }
}

/// out = a bᵀ, skipping the zeros of b (a constraint Jacobian's part, as it is stored).
pub fn product_transpose_skipping_zeros(
    out: &mut DMatrix<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
) {
    let (n, inner) = a.shape();
    if (n, inner, b.nrows()) == (FLEXIBLE_WIDTH, FLEXIBLE_WIDTH, MAX_BLOCK_ROWS) {
        product_transpose_sized(out, a, b, FLEXIBLE_WIDTH, FLEXIBLE_WIDTH);
    } else {
        product_transpose_sized(out, a, b, n, inner);
    }
}

/// [`product_transpose_skipping_zeros`] for a of `n` × `inner` (see [`cholesky_sized`]).
#[inline(always)]
fn product_transpose_sized(
    out: &mut DMatrix<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    n: usize,
    inner: usize,
) {
    debug_assert_eq!(a.shape(), (n, inner));
    debug_assert_eq!((out.nrows(), out.ncols()), (n, b.nrows()));
    debug_assert_eq!(b.ncols(), inner);
    let a = a.as_slice();
    let b_rows = b.nrows();
    let b = b.as_slice();
    let out = out.as_mut_slice();
    for c in 0..b_rows {
        let target = &mut out[c * n..(c + 1) * n];
        target.fill(0.0);
        for k in 0..inner {
            let factor = b[k * b_rows + c];
            if factor != 0.0 {
                for (t, &x) in target.iter_mut().zip(&a[k * n..(k + 1) * n]) {
                    *t += x * factor;
                }
            }
        }
    }
}

/// Zeroes the lower envelope of `s` (in column j the rows j..=`column_end[j]`), all that
/// [`envelope_cholesky_solve`] reads.
pub fn clear_lower_envelope(s: &mut DMatrix<f64>, column_end: &[usize]) {
    let n = s.nrows();
    debug_assert_eq!(column_end.len(), n);
    let s = s.as_mut_slice();
    for (j, &last) in column_end.iter().enumerate() {
        s[j * n + j..=j * n + last].fill(0.0);
    }
}

/// Solves S x = b in place for the symmetric positive definite S given by its lower
/// envelope: in column j only the rows j..=`column_end[j]` may be non-zero, with
/// `column_end` non-decreasing (so that the factor has no fill outside the envelope). A
/// Cholesky factorisation inside the envelope (S overwritten by its factor) with the rank
/// test on its pivots. A band would do, but in the block-tridiagonal S of a chain the
/// band's width is set by a block's first row, and its last rows reach 5 rows less far:
/// the envelope skips those zeros (adding them was exact, so the result is the band's to
/// the bit). Column-oriented, so that every inner loop runs over contiguous storage. The
/// pivots' reciprocals go to `reciprocal_pivots` (n): a division's latency on the
/// dependency chains of the factorisation and of the triangular solves was a quarter of
/// their time.
pub fn envelope_cholesky_solve(
    s: &mut DMatrix<f64>,
    column_end: &[usize],
    reciprocal_pivots: &mut [f64],
    mut b: DVectorViewMut<f64>,
) -> Result<(), String> {
    let n = s.nrows();
    debug_assert_eq!((column_end.len(), reciprocal_pivots.len()), (n, n));
    let s = s.as_mut_slice();
    let max_diag = (0..n).fold(0.0f64, |m, i| m.max(s[i * n + i].abs()));
    // Right-looking: column j is final once the columns before it have updated it.
    for (j, &last) in column_end.iter().enumerate() {
        let d = s[j * n + j];
        if d.is_nan() || d <= RANK_TOLERANCE * max_diag {
            return Err(format!(
                "the constraint Jacobian is numerically rank-deficient (pivot ratio {:.1e})",
                d / max_diag
            ));
        }
        let d = d.sqrt();
        s[j * n + j] = d;
        let r = 1.0 / d;
        reciprocal_pivots[j] = r;
        for x in &mut s[j * n + j + 1..=j * n + last] {
            *x *= r;
        }
        let (done, rest) = s.split_at_mut((j + 1) * n);
        let column = &done[j * n + j..=j * n + last];
        for (offset, &factor) in column.iter().enumerate().skip(1) {
            if factor != 0.0 {
                let i = j + offset;
                let target = &mut rest[(i - j - 1) * n + i..=(i - j - 1) * n + last];
                for (t, &x) in target.iter_mut().zip(&column[offset..]) {
                    *t -= factor * x;
                }
            }
        }
    }
    // L y = b, then Lᵀ x = y.
    let b = b.as_mut_slice();
    for (j, &last) in column_end.iter().enumerate() {
        let column = &s[j * n + j..=j * n + last];
        let y = b[j] * reciprocal_pivots[j];
        b[j] = y;
        for (bi, &l) in b[j + 1..=last].iter_mut().zip(&column[1..]) {
            *bi -= l * y;
        }
    }
    for (i, &last) in column_end.iter().enumerate().rev() {
        let column = &s[i * n + i..=i * n + last];
        let mut v = b[i];
        for (&bk, &l) in b[i + 1..=last].iter().zip(&column[1..]) {
            v -= l * bk;
        }
        b[i] = v * reciprocal_pivots[i];
    }
    Ok(())
}

/// The size of the blocks of [`block_tridiagonal_cholesky_solve`]: a joint's constraint rows.
pub const BLOCK: usize = 5;

/// [`envelope_cholesky_solve`] for the S of a chain of compliant joints: block-tridiagonal
/// with blocks of [`BLOCK`] rows (n a multiple of it), given by its lower band. The same
/// factorisation, pivot for pivot with the same rank test, by blocks of fixed size whose
/// loops unroll: the scalar envelope's inner loops, a few entries long, spent most of their
/// time on loop and bounds overhead.
pub fn block_tridiagonal_cholesky_solve(
    s: &mut DMatrix<f64>,
    reciprocal_pivots: &mut [f64],
    mut b: DVectorViewMut<f64>,
) -> Result<(), String> {
    type Block = [[f64; BLOCK]; BLOCK];
    let n = s.nrows();
    debug_assert_eq!(n % BLOCK, 0);
    debug_assert_eq!(reciprocal_pivots.len(), n);
    let s = s.as_mut_slice();
    let max_diag = (0..n).fold(0.0f64, |m, i| m.max(s[i * n + i].abs()));
    let blocks = n / BLOCK;
    // The factor's block below the diagonal in the previous block column, row-major.
    let mut below: Block = [[0.0; BLOCK]; BLOCK];
    for k in 0..blocks {
        let first = k * BLOCK;
        // The diagonal block minus the previous column's contribution, lower triangle.
        let mut d: Block = [[0.0; BLOCK]; BLOCK];
        for j in 0..BLOCK {
            for i in j..BLOCK {
                let mut v = s[(first + j) * n + first + i];
                if k > 0 {
                    for m in 0..BLOCK {
                        v -= below[i][m] * below[j][m];
                    }
                }
                d[i][j] = v;
            }
        }
        for j in 0..BLOCK {
            let mut pivot = d[j][j];
            for m in 0..j {
                pivot -= d[j][m] * d[j][m];
            }
            if pivot.is_nan() || pivot <= RANK_TOLERANCE * max_diag {
                return Err(format!(
                    "the constraint Jacobian is numerically rank-deficient (pivot ratio {:.1e})",
                    pivot / max_diag
                ));
            }
            let pivot = pivot.sqrt();
            let r = 1.0 / pivot;
            d[j][j] = pivot;
            reciprocal_pivots[first + j] = r;
            for i in j + 1..BLOCK {
                let mut v = d[i][j];
                for m in 0..j {
                    v -= d[i][m] * d[j][m];
                }
                d[i][j] = v * r;
            }
        }
        for j in 0..BLOCK {
            for i in j..BLOCK {
                s[(first + j) * n + first + i] = d[i][j];
            }
        }
        if k + 1 < blocks {
            // The block below: S_{k+1,k} L_kk⁻ᵀ, row by row a forward substitution.
            let next = first + BLOCK;
            for (i, row) in below.iter_mut().enumerate() {
                for j in 0..BLOCK {
                    let mut v = s[(first + j) * n + next + i];
                    for m in 0..j {
                        v -= row[m] * d[j][m];
                    }
                    row[j] = v * reciprocal_pivots[first + j];
                }
                for j in 0..BLOCK {
                    s[(first + j) * n + next + i] = row[j];
                }
            }
        }
    }
    // L y = b, then Lᵀ x = y, by blocks: every entry sees the same operations in the same
    // order as in the scalar substitutions.
    let b = b.as_mut_slice();
    for k in 0..blocks {
        let first = k * BLOCK;
        let mut v = [0.0; BLOCK];
        v.copy_from_slice(&b[first..first + BLOCK]);
        if k > 0 {
            let previous = first - BLOCK;
            for m in 0..BLOCK {
                let y = b[previous + m];
                let column = &s[(previous + m) * n + first..][..BLOCK];
                for i in 0..BLOCK {
                    v[i] -= column[i] * y;
                }
            }
        }
        for j in 0..BLOCK {
            let y = v[j] * reciprocal_pivots[first + j];
            v[j] = y;
            let column = &s[(first + j) * n + first..][..BLOCK];
            for i in j + 1..BLOCK {
                v[i] -= column[i] * y;
            }
        }
        b[first..first + BLOCK].copy_from_slice(&v);
    }
    for k in (0..blocks).rev() {
        let first = k * BLOCK;
        let next = first + BLOCK;
        for i in (0..BLOCK).rev() {
            let row = first + i;
            let column = &s[row * n + first..][..BLOCK];
            let mut v = b[row];
            for m in i + 1..BLOCK {
                v -= column[m] * b[first + m];
            }
            if k + 1 < blocks {
                let below = &s[row * n + next..][..BLOCK];
                let x = &b[next..next + BLOCK];
                for m in 0..BLOCK {
                    v -= below[m] * x[m];
                }
            }
            b[row] = v * reciprocal_pivots[row];
        }
    }
    Ok(())
}
