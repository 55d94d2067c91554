//! Gauss-Legendre quadrature, plain and composite, for the modal integrals.

use std::f64::consts::PI;

/// A Gauss-Legendre rule on [−1, 1]: `points` nodes that integrate polynomials of degree up to
/// `2 points − 1` exactly. Nodes are the roots of the Legendre polynomial P_points, found by
/// Newton's method from the estimate `cos(π (i + 3/4) / (points + 1/2))`; the weights are
/// `2 / ((1 − z²) P'(z)²)`.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussLegendre {
    nodes: Vec<f64>,
    weights: Vec<f64>,
}

impl GaussLegendre {
    /// Most points a rule accepts (tested up to this); no integral here needs more.
    pub const MAX_POINTS: usize = 512;

    pub fn new(points: usize) -> Result<Self, String> {
        if !(1..=Self::MAX_POINTS).contains(&points) {
            return Err(format!(
                "points = {points}: a Gauss-Legendre rule takes 1..={} points",
                Self::MAX_POINTS
            ));
        }
        let order = points as f64;
        // The non-negative roots, largest first; the others are their mirror images.
        let roots: Vec<(f64, f64)> = (0..points.div_ceil(2))
            .map(|i| {
                let mut z = (PI * (i as f64 + 0.75) / (order + 0.5)).cos();
                for _ in 0..100 {
                    let (value, derivative) = legendre(points, z);
                    let step = value / derivative;
                    z -= step;
                    if step.abs() <= 1e-15 {
                        break;
                    }
                }
                let (_, derivative) = legendre(points, z);
                (z, 2.0 / ((1.0 - z * z) * derivative * derivative))
            })
            .collect();
        // With an odd count the last root is the middle node 0, which has no mirror image.
        let mirrored = &roots[..points / 2];
        let ascending: Vec<(f64, f64)> = roots
            .iter()
            .map(|&(z, w)| (-z, w))
            .chain(mirrored.iter().rev().copied())
            .collect();
        Ok(Self {
            nodes: ascending.iter().map(|&(z, _)| z).collect(),
            weights: ascending.iter().map(|&(_, w)| w).collect(),
        })
    }

    /// Nodes on [−1, 1], ascending.
    pub fn nodes(&self) -> &[f64] {
        &self.nodes
    }

    /// Weights of [`Self::nodes`]; they sum to 2.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// `∫_a^b f(x) dx` by this rule on each of `panels` equal panels.
    pub fn integrate(
        &self,
        a: f64,
        b: f64,
        panels: usize,
        mut integrand: impl FnMut(f64) -> f64,
    ) -> Result<f64, String> {
        if !(a.is_finite() && b.is_finite()) {
            return Err(format!(
                "integration bounds a = {a}, b = {b} must be finite"
            ));
        }
        if panels == 0 {
            return Err("panels = 0: the composite rule needs at least one panel".into());
        }
        Ok(self
            .composite(a, b, panels)
            .map(|(x, w)| w * integrand(x))
            .sum())
    }

    /// The nodes and weights of the composite rule on [a, b] with `panels` equal panels.
    pub(super) fn composite(
        &self,
        a: f64,
        b: f64,
        panels: usize,
    ) -> impl Iterator<Item = (f64, f64)> + '_ {
        let half_width = 0.5 * (b - a) / panels as f64;
        (0..panels).flat_map(move |panel| {
            let centre = a + (2 * panel + 1) as f64 * half_width;
            self.nodes
                .iter()
                .zip(&self.weights)
                .map(move |(&z, &w)| (centre + half_width * z, half_width * w))
        })
    }
}

/// `(P_n(z), P_n'(z))` by the three-term recurrence, for |z| < 1.
fn legendre(n: usize, z: f64) -> (f64, f64) {
    let (mut current, mut previous) = (1.0, 0.0);
    for j in 1..=n {
        let j = j as f64;
        let next = ((2.0 * j - 1.0) * z * current - (j - 1.0) * previous) / j;
        previous = current;
        current = next;
    }
    let derivative = n as f64 * (z * current - previous) / (z * z - 1.0);
    (current, derivative)
}
