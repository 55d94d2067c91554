//! Beam models for the modes' convergence tests: a finite-element model of Euler-Bernoulli
//! beam elements the tests assemble themselves, the Ritz model of a link's modal integrals
//! (`LinkModes`, as the plant gets them), both clamped at the root and optionally carrying
//! a rigid body at the tip, and their natural frequencies.

use arm::modes::LinkModes;
use nalgebra::{DMatrix, SymmetricEigen};

/// A rigid body at a beam's tip, for bending in one plane: its mass (kg), its first moment
/// along the beam axis about the tip (kg m) and its moment of inertia about the tip's
/// bending axis (kg m²).
#[derive(Clone, Copy, Debug, Default)]
pub struct TipBody {
    pub mass: f64,
    pub moment: f64,
    pub inertia: f64,
}

/// The ascending natural frequencies (rad/s) of K x = ω² M x, from the eigenvalues 1/ω² of
/// L⁻¹ M L⁻ᵀ with K = L Lᵀ: the low modes, the largest of these, come out to rounding
/// however fine the mesh (the other way round a fine mesh's ω_max² swamps them).
pub fn frequencies(mass: &DMatrix<f64>, stiffness: &DMatrix<f64>) -> Vec<f64> {
    let factor = stiffness
        .clone()
        .cholesky()
        .expect("a positive definite stiffness matrix (clamped)");
    let l = factor.l();
    let half = l.solve_lower_triangular(mass).unwrap();
    let reduced = l.solve_lower_triangular(&half.transpose()).unwrap();
    let eigen = SymmetricEigen::new((&reduced + reduced.transpose()) * 0.5);
    let mut w: Vec<f64> = eigen.eigenvalues.iter().map(|mu| 1.0 / mu.sqrt()).collect();
    w.sort_by(f64::total_cmp);
    w
}

/// A clamped uniform beam (length m, ρA kg/m, EI N m²) in `elements` Hermite elements
/// (deflection and slope at each node, consistent mass), `tip` at its free end.
pub fn finite_elements(
    length: f64,
    rho_a: f64,
    ei: f64,
    tip: TipBody,
    elements: usize,
) -> Vec<f64> {
    let h = length / elements as f64;
    let dofs = 2 * elements; // the root node's two are clamped
    let (mut mass, mut stiffness) = (DMatrix::zeros(dofs, dofs), DMatrix::zeros(dofs, dofs));
    let k_e = [
        [12.0, 6.0 * h, -12.0, 6.0 * h],
        [6.0 * h, 4.0 * h * h, -6.0 * h, 2.0 * h * h],
        [-12.0, -6.0 * h, 12.0, -6.0 * h],
        [6.0 * h, 2.0 * h * h, -6.0 * h, 4.0 * h * h],
    ];
    let m_e = [
        [156.0, 22.0 * h, 54.0, -13.0 * h],
        [22.0 * h, 4.0 * h * h, 13.0 * h, -3.0 * h * h],
        [54.0, 13.0 * h, 156.0, -22.0 * h],
        [-13.0 * h, -3.0 * h * h, -22.0 * h, 4.0 * h * h],
    ];
    for e in 0..elements {
        for r in 0..4 {
            for c in 0..4 {
                // Global index of the element's local dof, minus the clamped root's two.
                let (gr, gc) = (2 * e + r, 2 * e + c);
                if gr < 2 || gc < 2 {
                    continue;
                }
                stiffness[(gr - 2, gc - 2)] += ei / (h * h * h) * k_e[r][c];
                mass[(gr - 2, gc - 2)] += rho_a * h / 420.0 * m_e[r][c];
            }
        }
    }
    let (w, theta) = (dofs - 2, dofs - 1);
    mass[(w, w)] += tip.mass;
    mass[(w, theta)] += tip.moment;
    mass[(theta, w)] += tip.moment;
    mass[(theta, theta)] += tip.inertia;
    frequencies(&mass, &stiffness)
}

/// The Ritz model of `link` bending along y (`direction` 1) or z (2), clamped, `tip` at its
/// free end; `carried`, if any, is a second link on the tip, locked straight, whose own
/// functions join the model.
pub fn ritz(
    link: &LinkModes,
    direction: usize,
    tip: TipBody,
    carried: Option<&LinkModes>,
) -> Vec<f64> {
    let m = link.modes_per_direction();
    let first = if direction == 1 { 0 } else { m };
    let end = link.attachment(link.flexible().length).unwrap();
    // The tip's deflection and slope (a z deflection turns the section about −y).
    let a: Vec<f64> = (0..m)
        .map(|i| end.shape()[(direction, first + i)])
        .collect();
    let b: Vec<f64> = (0..m)
        .map(|i| {
            if direction == 1 {
                end.slope()[(2, first + i)]
            } else {
                -end.slope()[(1, first + i)]
            }
        })
        .collect();
    let mut body = tip;
    if let Some(c) = carried {
        body.mass += c.mass();
        body.moment += c.first_moment()[0];
        body.inertia += c.second_moment();
    }
    let extra = carried.map_or(0, |c| c.modes_per_direction());
    let n = m + extra;
    let (mut mass, mut stiffness) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
    for i in 0..m {
        for j in 0..m {
            mass[(i, j)] = link.shape_products()[direction][direction][(first + i, first + j)]
                + body.mass * a[i] * a[j]
                + body.moment * (a[i] * b[j] + b[i] * a[j])
                + body.inertia * b[i] * b[j];
            stiffness[(i, j)] = link.modal_stiffness()[(first + i, first + j)];
        }
    }
    if let Some(c) = carried {
        let cf = if direction == 1 { 0 } else { extra };
        for i in 0..m {
            for j in 0..extra {
                // The carried link's deflection against the motion the tip gives it.
                let coupling = a[i] * c.modal_first_moment()[(direction, cf + j)]
                    + b[i] * c.reference_shape_products()[0][direction][cf + j];
                mass[(i, m + j)] = coupling;
                mass[(m + j, i)] = coupling;
            }
        }
        for i in 0..extra {
            for j in 0..extra {
                mass[(m + i, m + j)] = c.shape_products()[direction][direction][(cf + i, cf + j)];
                stiffness[(m + i, m + j)] = c.modal_stiffness()[(cf + i, cf + j)];
            }
        }
    }
    frequencies(&mass, &stiffness)
}
