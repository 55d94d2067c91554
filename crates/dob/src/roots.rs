//! Roots of real polynomials.
//!
//! The roots are the eigenvalues of the balanced companion matrix (real Schur
//! form from nalgebra), each polished by at most a few Newton steps on the
//! original coefficients. Accuracy: the eigenvalue step is backward stable,
//! so every root is an exact root of a polynomial whose coefficients differ
//! from the given ones by a few ulps of the largest coefficient. For a simple
//! root r this means an error of about `eps * |p|_max / |p'(r)|`; a root of
//! multiplicity m is only determined to about `eps^(1/m)` (relative), but the
//! centroid of its cluster is again well conditioned (an error of about
//! `eps`, scaled by how close the other roots are). Roots are returned with
//! complex ones in exact conjugate pairs (`a + bi` directly followed by
//! `a - bi`), so that rebuilding the polynomial from them gives real
//! coefficients.

use nalgebra::{Complex, DMatrix, Schur};

use crate::error::{require_all_finite, DesignError};

/// Upper bound on the QR iterations of the Schur decomposition; the
/// companion matrices here are small, so needing more means the input is
/// pathological, and an error is better than an endless loop.
pub(crate) const MAX_SCHUR_ITERATIONS: usize = 10_000;

/// Newton polishing steps per root. A step is taken only while the residual
/// is above its round-off floor and kept only if it lowers the residual:
/// inside a cluster of (near) multiple roots the residual is pure round-off
/// and a Newton step would move each root by a random, large amount
/// (destroying the cluster's accurate centroid).
const POLISH_STEPS: usize = 3;

/// Roots of `c[0] x^n + c[1] x^(n-1) + ... + c[n]` (highest power first, like
/// numpy's `roots`). Leading zeros are dropped; trailing zeros give exact
/// zero roots (which matters for integrators: `s (J s + b)` has the root
/// `s = 0` exactly, not `1e-17`).
///
/// Errors on non-finite or all-zero coefficients, or when the eigenvalue
/// iteration does not converge.
pub fn polynomial_roots(highest_first: &[f64]) -> Result<Vec<Complex<f64>>, DesignError> {
    require_all_finite("polynomial coefficients", highest_first)?;
    let first = highest_first
        .iter()
        .position(|&c| c != 0.0)
        .ok_or_else(|| {
            DesignError::invalid(
                "polynomial coefficients",
                "the zero polynomial has no well-defined roots",
            )
        })?;
    let last = highest_first
        .iter()
        .rposition(|&c| c != 0.0)
        .unwrap_or(first);
    let coeffs = &highest_first[first..=last];
    let zero_roots = highest_first.len() - 1 - last;

    let mut roots = vec![Complex::new(0.0, 0.0); zero_roots];
    roots.extend(nonzero_roots(coeffs)?);
    Ok(roots)
}

/// Roots of a polynomial whose first and last coefficients are non-zero.
fn nonzero_roots(coeffs: &[f64]) -> Result<Vec<Complex<f64>>, DesignError> {
    let degree = coeffs.len() - 1;
    match degree {
        0 => Ok(Vec::new()),
        1 => Ok(vec![Complex::new(-coeffs[1] / coeffs[0], 0.0)]),
        2 => Ok(quadratic_roots(coeffs[0], coeffs[1], coeffs[2])),
        _ => companion_roots(coeffs),
    }
}

/// Closed-form quadratic roots, in the cancellation-free form (the smaller
/// real root from the product of the roots, not from `-b + sqrt(..)`).
fn quadratic_roots(a: f64, b: f64, c: f64) -> Vec<Complex<f64>> {
    // Scale first so that b^2 and 4ac cannot overflow for extreme inputs.
    let scale = a.abs().max(b.abs()).max(c.abs());
    let (a, b, c) = (a / scale, b / scale, c / scale);
    let discriminant = b * b - 4.0 * a * c;
    if discriminant >= 0.0 {
        // q != 0: it could only vanish for b == 0 and a*c == 0, and the
        // caller guarantees a != 0 and c != 0.
        let q = -0.5 * (b + b.signum() * discriminant.sqrt());
        let mut roots = [q / a, c / q];
        roots.sort_by(|x, y| y.total_cmp(x));
        roots.iter().map(|&r| Complex::new(r, 0.0)).collect()
    } else {
        let re = -b / (2.0 * a);
        let im = (-discriminant).sqrt() / (2.0 * a).abs();
        vec![Complex::new(re, im), Complex::new(re, -im)]
    }
}

fn companion_roots(coeffs: &[f64]) -> Result<Vec<Complex<f64>>, DesignError> {
    let degree = coeffs.len() - 1;
    let lead = coeffs[0];
    let mut companion = DMatrix::<f64>::zeros(degree, degree);
    for (column, &c) in coeffs[1..].iter().enumerate() {
        companion[(0, column)] = -c / lead;
    }
    for row in 1..degree {
        companion[(row, row - 1)] = 1.0;
    }
    balance(&mut companion);
    let schur = Schur::try_new(companion, f64::EPSILON, MAX_SCHUR_ITERATIONS).ok_or_else(|| {
        DesignError::numerical(
            "polynomial roots",
            format!("the companion-matrix eigenvalue iteration did not converge for {coeffs:?}"),
        )
    })?;
    let eigenvalues = schur.complex_eigenvalues();

    let mut roots = Vec::with_capacity(degree);
    for &root in eigenvalues.iter() {
        if root.im > 0.0 {
            let polished = polish(coeffs, root);
            roots.push(polished);
            roots.push(polished.conj());
        } else if root.im == 0.0 {
            roots.push(polish_real(coeffs, root.re));
        }
        // Roots with negative imaginary part are the mirrors of the ones
        // above: nalgebra produces complex eigenvalues in exact conjugate
        // pairs from the 2x2 blocks of the real Schur form.
    }
    if roots.len() != degree {
        return Err(DesignError::numerical(
            "polynomial roots",
            format!(
                "found {} roots for a polynomial of degree {degree}",
                roots.len()
            ),
        ));
    }
    Ok(roots)
}

/// Parlett-Reinsch balancing with powers of two (exact, so it changes no
/// eigenvalue), which keeps the companion matrix of badly scaled
/// polynomials (coefficients spanning many decades) from losing accuracy.
fn balance(matrix: &mut DMatrix<f64>) {
    const RADIX: f64 = 2.0;
    const MAX_SWEEPS: usize = 64;
    let n = matrix.nrows();
    for _ in 0..MAX_SWEEPS {
        let mut converged = true;
        for i in 0..n {
            let mut column_norm = 0.0;
            let mut row_norm = 0.0;
            for j in (0..n).filter(|&j| j != i) {
                column_norm += matrix[(j, i)].abs();
                row_norm += matrix[(i, j)].abs();
            }
            if column_norm == 0.0 || row_norm == 0.0 {
                continue;
            }
            let total = column_norm + row_norm;
            let mut factor = 1.0;
            let (mut c, mut r) = (column_norm, row_norm);
            while c < r / RADIX && factor < 1e150 {
                c *= RADIX;
                r /= RADIX;
                factor *= RADIX;
            }
            while c >= r * RADIX && factor > 1e-150 {
                c /= RADIX;
                r *= RADIX;
                factor /= RADIX;
            }
            if c + r < 0.95 * total {
                converged = false;
                for j in 0..n {
                    matrix[(j, i)] *= factor;
                    matrix[(i, j)] /= factor;
                }
            }
        }
        if converged {
            break;
        }
    }
}

/// Value and derivative at `x`, and the round-off floor of the value
/// (a bound on the error Horner's rule makes in evaluating it).
fn horner(coeffs: &[f64], x: Complex<f64>) -> (Complex<f64>, Complex<f64>, f64) {
    let mut value = Complex::new(0.0, 0.0);
    let mut derivative = Complex::new(0.0, 0.0);
    let mut magnitude = 0.0;
    let radius = x.norm();
    for &c in coeffs {
        derivative = derivative * x + value;
        value = value * x + c;
        magnitude = magnitude * radius + c.abs();
    }
    let floor = 4.0 * coeffs.len() as f64 * f64::EPSILON * magnitude;
    (value, derivative, floor)
}

fn polish(coeffs: &[f64], start: Complex<f64>) -> Complex<f64> {
    let mut root = start;
    let (mut value, mut derivative, floor) = horner(coeffs, root);
    for _ in 0..POLISH_STEPS {
        if value.norm() <= floor || derivative.norm() == 0.0 {
            break;
        }
        let candidate = root - value / derivative;
        let (candidate_value, candidate_derivative, _) = horner(coeffs, candidate);
        if candidate_value.norm().is_nan()
            || candidate_value.norm() >= value.norm()
            || candidate.im <= 0.0
        {
            // No improvement, or the step would leave the upper half plane
            // (the root is then really a real double root): keep what we have.
            break;
        }
        root = candidate;
        value = candidate_value;
        derivative = candidate_derivative;
    }
    root
}

fn polish_real(coeffs: &[f64], start: f64) -> Complex<f64> {
    let evaluate = |x: f64| {
        let (value, derivative, floor) = horner(coeffs, Complex::new(x, 0.0));
        (value.re, derivative.re, floor)
    };
    let mut root = start;
    let (mut value, mut derivative, floor) = evaluate(root);
    for _ in 0..POLISH_STEPS {
        if value.abs() <= floor || derivative == 0.0 {
            break;
        }
        let candidate = root - value / derivative;
        let (candidate_value, candidate_derivative, _) = evaluate(candidate);
        if candidate_value.is_nan() || candidate_value.abs() >= value.abs() {
            break;
        }
        root = candidate;
        value = candidate_value;
        derivative = candidate_derivative;
    }
    Complex::new(root, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(mut roots: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
        roots.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        roots
    }

    fn assert_roots(coeffs: &[f64], expected: &[Complex<f64>], tolerance: f64) {
        let found = sorted(polynomial_roots(coeffs).unwrap());
        let expected = sorted(expected.to_vec());
        assert_eq!(found.len(), expected.len(), "{found:?} vs {expected:?}");
        for (f, e) in found.iter().zip(&expected) {
            assert!((f - e).norm() <= tolerance, "{found:?} vs {expected:?}");
        }
    }

    #[test]
    fn simple_real_roots() {
        // (x - 1)(x - 2)(x - 3)(x + 4)
        let c = [1.0, -2.0, -13.0, 38.0, -24.0];
        let expected: Vec<_> = [1.0, 2.0, 3.0, -4.0]
            .iter()
            .map(|&r| Complex::new(r, 0.0))
            .collect();
        assert_roots(&c, &expected, 1e-13);
    }

    #[test]
    fn complex_roots_come_in_exact_conjugate_pairs() {
        // (x^2 + 2x + 5)(x^2 - x + 1)(x + 0.5)
        let c = [1.0, 1.5, 4.5, -1.0, 3.5, 2.5];
        let roots = polynomial_roots(&c).unwrap();
        for root in roots.iter().filter(|r| r.im > 0.0) {
            assert!(roots.contains(&root.conj()));
        }
        let h = 3f64.sqrt() / 2.0;
        let expected = [
            Complex::new(-1.0, 2.0),
            Complex::new(-1.0, -2.0),
            Complex::new(0.5, h),
            Complex::new(0.5, -h),
            Complex::new(-0.5, 0.0),
        ];
        assert_roots(&c, &expected, 1e-13);
    }

    #[test]
    fn trailing_zeros_are_exact_zero_roots_and_leading_zeros_are_dropped() {
        let roots = polynomial_roots(&[0.0, 0.05, 0.02, 0.0]).unwrap();
        assert_eq!(roots.len(), 2);
        assert!(roots.contains(&Complex::new(0.0, 0.0)));
        assert!(roots
            .iter()
            .any(|r| (r - Complex::new(-0.4, 0.0)).norm() < 1e-15));
        assert_eq!(
            polynomial_roots(&[1.0, 0.0, 0.0, 0.0]).unwrap(),
            vec![Complex::new(0.0, 0.0); 3]
        );
    }

    #[test]
    fn badly_scaled_polynomial() {
        // (x - 1e-3)(x - 1)(x - 1e3)(x - 1e5): coefficients span 11 decades.
        let roots = [1e-3, 1.0, 1e3, 1e5];
        let mut c = vec![1.0];
        for r in roots {
            let mut next = c.clone();
            next.push(0.0);
            for (k, value) in c.iter().enumerate() {
                next[k + 1] -= r * value;
            }
            c = next;
        }
        let found = sorted(polynomial_roots(&c).unwrap());
        for (f, e) in found.iter().zip(roots) {
            assert!((f.re - e).abs() <= 1e-12 * e, "{f} vs {e}");
            assert_eq!(f.im, 0.0);
        }
    }

    #[test]
    fn multiple_root_centroid_is_accurate() {
        // (x - 0.9)^4: each root only to ~eps^(1/4), the mean to ~eps.
        let c = [1.0, -3.6, 4.86, -2.916, 0.6561];
        let roots = polynomial_roots(&c).unwrap();
        let mean: Complex<f64> = roots.iter().sum::<Complex<f64>>() / 4.0;
        assert!((mean - 0.9).norm() < 1e-13, "{mean}");
        for r in &roots {
            assert!((r - 0.9).norm() < 1e-3, "{r}");
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert!(polynomial_roots(&[0.0, 0.0]).is_err());
        assert!(polynomial_roots(&[]).is_err());
        assert!(polynomial_roots(&[1.0, f64::NAN]).is_err());
        assert!(polynomial_roots(&[f64::INFINITY, 1.0]).is_err());
        assert_eq!(polynomial_roots(&[3.0]).unwrap(), vec![]);
    }
}
