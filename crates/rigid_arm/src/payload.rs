//! The payload: a rigid body fixed to the end-effector frame, and its ten inertial
//! parameters θ, the quantities the adaptive law (the paper's (37), (38)) estimates.
//!
//! θ is ordered as Pinocchio's `Inertia.toDynamicParameters()`:
//! `[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`, with c the centre of
//! mass in the end-effector frame and I the rotational inertia about the end-effector frame's
//! ORIGIN, in end-effector axes (I = I_c + m (|c|² 1 - c cᵀ)). M, C and g are linear in θ.

use crate::spatial::{DynamicParameters, SpatialInertia};
use arm::ArmDescription;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The payload's mass, centre of mass and inertia, all in the end-effector frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadParameters {
    /// kg (0: no payload).
    pub mass: f64,
    /// Centre of mass in the end-effector frame, m.
    pub com: [f64; 3],
    /// Rotational inertia about the centre of mass in end-effector axes (symmetric, row by
    /// row), kg m^2.
    pub inertia: [[f64; 3]; 3],
}

/// Bounds of the physically consistent set that [`project_dynamic_parameters`] maps into.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhysicalBounds {
    /// Smallest admissible mass, kg (> 0).
    pub min_mass: f64,
    /// Smallest admissible eigenvalue of the second moment of mass about the centre of mass,
    /// `Σ = ½ tr(I_c) 1 - I_c`, kg m^2 (> 0). Σ ⪰ 0 is the triangle inequality of the
    /// principal moments; Σ's eigenvalues σ_k give the principal moments `I_k = σ_i + σ_j`,
    /// so a positive bound also makes I_c positive definite.
    pub min_second_moment: f64,
    /// Largest admissible distance of the centre of mass from the end-effector origin, m
    /// (> 0, may be infinite). It keeps `c = h / m` bounded when the mass estimate is small.
    pub max_com_distance: f64,
}

impl Default for PhysicalBounds {
    fn default() -> Self {
        Self {
            min_mass: 1e-3,
            min_second_moment: 1e-9,
            max_com_distance: 1.0,
        }
    }
}

fn finite(values: &[f64]) -> bool {
    values.iter().all(|x| x.is_finite())
}

impl PayloadParameters {
    /// No payload.
    pub fn none() -> Self {
        Self {
            mass: 0.0,
            com: [0.0; 3],
            inertia: [[0.0; 3]; 3],
        }
    }

    /// The description's payload (a solid cylinder about the end-effector z-axis, centred at
    /// `payload.com`) with `mass` kg: the payload of the URDF export `arm::urdf::to_urdf`.
    pub fn from_description(description: &ArmDescription, mass: f64) -> Result<Self, String> {
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(format!("payload mass {mass} must be zero or positive"));
        }
        let p = &description.payload;
        let [ixx, iyy, izz, ixy, ixz, iyz] = p.inertia(mass);
        let payload = Self {
            mass,
            com: p.com,
            inertia: [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]],
        };
        payload.validate()?;
        Ok(payload)
    }

    /// The centre of mass as a vector (end-effector frame).
    pub fn com_vector(&self) -> Vector3<f64> {
        Vector3::from(self.com)
    }

    /// The inertia about the centre of mass as a matrix (end-effector axes).
    pub fn inertia_matrix(&self) -> Matrix3<f64> {
        let i = &self.inertia;
        Matrix3::new(
            i[0][0], i[0][1], i[0][2], i[1][0], i[1][1], i[1][2], i[2][0], i[2][1], i[2][2],
        )
    }

    /// The payload's spatial inertia in the end-effector frame.
    pub fn spatial_inertia(&self) -> SpatialInertia {
        SpatialInertia::from_mass_com_inertia(self.mass, &self.com_vector(), &self.inertia_matrix())
    }

    /// θ, the ten inertial parameters in the end-effector frame (module documentation).
    pub fn dynamic_parameters(&self) -> DynamicParameters {
        self.spatial_inertia().dynamic_parameters()
    }

    /// The payload with parameters θ. θ = 0 is no payload; otherwise the mass `θ[0]` must be
    /// positive (the centre of mass is `θ[1..4] / θ[0]`). The result is not checked for
    /// physical consistency: see [`Self::check_physical`].
    pub fn from_dynamic_parameters(theta: &DynamicParameters) -> Result<Self, String> {
        if !finite(theta.as_slice()) {
            return Err(format!("theta {:?} must be finite", theta.as_slice()));
        }
        if theta.iter().all(|&x| x == 0.0) {
            return Ok(Self::none());
        }
        let inertia = SpatialInertia::from_dynamic_parameters(theta);
        match (inertia.com(), inertia.rotational_about_com()) {
            (Some(c), Some(ic)) if inertia.mass > 0.0 => {
                // Symmetrize against rounding in the parallel-axis step.
                let ic = (ic + ic.transpose()) * 0.5;
                Ok(Self {
                    mass: inertia.mass,
                    com: c.into(),
                    inertia: [
                        [ic[(0, 0)], ic[(0, 1)], ic[(0, 2)]],
                        [ic[(1, 0)], ic[(1, 1)], ic[(1, 2)]],
                        [ic[(2, 0)], ic[(2, 1)], ic[(2, 2)]],
                    ],
                })
            }
            _ => Err(format!(
                "theta[0] (the payload mass) = {} must be positive",
                theta[0]
            )),
        }
    }

    /// Checks a payload for the rigid model: finite numbers, symmetric inertia, and either no
    /// payload (mass 0 and inertia 0) or a physically consistent one ([`Self::check_physical`]).
    pub fn validate(&self) -> Result<(), String> {
        let flat: Vec<f64> = self.inertia.iter().flatten().copied().collect();
        if !self.mass.is_finite() || !finite(&self.com) || !finite(&flat) {
            return Err("payload: mass, com and inertia must be finite".into());
        }
        let i = self.inertia_matrix();
        let scale = i.abs().max();
        if (i - i.transpose()).abs().max() > 1e-12 * scale {
            return Err(format!(
                "payload: inertia {:?} is not symmetric",
                self.inertia
            ));
        }
        if self.mass < 0.0 {
            return Err(format!("payload: mass {} must not be negative", self.mass));
        }
        if self.mass == 0.0 {
            if scale != 0.0 {
                return Err(format!(
                    "payload: mass 0 with a non-zero inertia {:?}",
                    self.inertia
                ));
            }
            return Ok(());
        }
        self.check_physical()
    }

    /// Physical consistency, the condition the adaptive law's projection keeps: mass > 0,
    /// inertia about the centre of mass positive definite, and its principal moments
    /// satisfying the triangle inequality `I_i + I_j >= I_k` (to 1e-9 of the trace).
    pub fn check_physical(&self) -> Result<(), String> {
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!("payload: mass {} must be positive", self.mass));
        }
        let i = self.inertia_matrix();
        if !finite(i.as_slice()) || !finite(&self.com) {
            return Err("payload: com and inertia must be finite".into());
        }
        let i = (i + i.transpose()) * 0.5;
        let moments = i.symmetric_eigenvalues();
        if moments.iter().any(|&x| x <= 0.0) {
            return Err(format!(
                "payload: inertia {:?} is not positive definite (principal moments {:?})",
                self.inertia,
                moments.as_slice()
            ));
        }
        let tolerance = 1e-9 * i.trace();
        let sum = moments.sum();
        if moments.iter().any(|&x| sum - x < x - tolerance) {
            return Err(format!(
                "payload: principal moments {:?} violate the triangle inequality",
                moments.as_slice()
            ));
        }
        Ok(())
    }
}

/// Maps an estimate θ̂ into the physically consistent set (for the adaptive law's
/// projection): the mass is raised to at least `min_mass`; the centre of mass `c = h / m`
/// (with the possibly raised mass) is kept, pulled back onto the sphere of radius
/// `max_com_distance` if outside it; the inertia about the centre of mass is
/// rebuilt from the second moment `Σ = ½ tr(I_c) 1 - I_c` with its eigenvalues raised to at
/// least `min_second_moment` (`I_c = tr(Σ) 1 - Σ`), which enforces positive definiteness and
/// the triangle inequality in one step (Wensing, Kim & Slotine, "Linear matrix inequalities
/// for physically consistent inertial parameter identification", IEEE RA-L 3(1), 2018).
/// The map is the identity on parameters that already satisfy the bounds, and it is
/// continuous. It is not the Euclidean projection in θ-space.
pub fn project_dynamic_parameters(
    theta: &DynamicParameters,
    bounds: &PhysicalBounds,
) -> Result<DynamicParameters, String> {
    if !finite(theta.as_slice()) {
        return Err(format!("theta {:?} must be finite", theta.as_slice()));
    }
    if !(bounds.min_mass.is_finite() && bounds.min_mass > 0.0) {
        return Err(format!(
            "bounds.min_mass = {} must be positive",
            bounds.min_mass
        ));
    }
    if !(bounds.min_second_moment.is_finite() && bounds.min_second_moment > 0.0) {
        return Err(format!(
            "bounds.min_second_moment = {} must be positive",
            bounds.min_second_moment
        ));
    }
    if bounds.max_com_distance.is_nan() || bounds.max_com_distance <= 0.0 {
        return Err(format!(
            "bounds.max_com_distance = {} must be positive",
            bounds.max_com_distance
        ));
    }
    let estimate = SpatialInertia::from_dynamic_parameters(theta);
    let mass = estimate.mass.max(bounds.min_mass);
    // The centre of mass of the estimate; for a mass below the bound the first moment is
    // taken as an estimate of m c with the raised mass.
    let mut com = estimate.first_moment / mass;
    let distance = com.norm();
    let mass_and_com_ok = estimate.mass >= bounds.min_mass && distance <= bounds.max_com_distance;
    if distance > bounds.max_com_distance {
        com *= bounds.max_com_distance / distance;
    }
    let ic = estimate.rotational - crate::spatial::steiner(mass, &com);
    let ic = (ic + ic.transpose()) * 0.5;
    let sigma = Matrix3::identity() * (0.5 * ic.trace()) - ic;
    let eigen = sigma.symmetric_eigen();
    if mass_and_com_ok && eigen.eigenvalues.min() >= bounds.min_second_moment {
        return Ok(*theta);
    }
    let clamped = eigen.eigenvalues.map(|s| s.max(bounds.min_second_moment));
    let sigma =
        eigen.eigenvectors * Matrix3::from_diagonal(&clamped) * eigen.eigenvectors.transpose();
    let ic = Matrix3::identity() * sigma.trace() - sigma;
    Ok(SpatialInertia::from_mass_com_inertia(mass, &com, &ic).dynamic_parameters())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PayloadParameters {
        PayloadParameters {
            mass: 0.5,
            com: [0.01, -0.02, 0.1],
            inertia: [
                [0.002, 0.0001, 0.0],
                [0.0001, 0.0021, -0.0002],
                [0.0, -0.0002, 0.0003],
            ],
        }
    }

    #[test]
    fn theta_round_trips() {
        let p = sample();
        p.validate().unwrap();
        let theta = p.dynamic_parameters();
        assert_eq!(theta[0], 0.5);
        assert!((theta[3] - 0.05).abs() < 1e-17);
        // I_xx about the origin = I_c,xx + m (c_y² + c_z²)
        assert!((theta[4] - (0.002 + 0.5 * (0.0004 + 0.01))).abs() < 1e-16);
        let back = PayloadParameters::from_dynamic_parameters(&theta).unwrap();
        assert_eq!(back.mass, p.mass);
        for k in 0..3 {
            assert!((back.com[k] - p.com[k]).abs() < 1e-16);
            for l in 0..3 {
                assert!((back.inertia[k][l] - p.inertia[k][l]).abs() < 1e-16);
            }
        }
        let none = PayloadParameters::from_dynamic_parameters(&DynamicParameters::zeros());
        assert_eq!(none.unwrap(), PayloadParameters::none());
        let err = PayloadParameters::from_dynamic_parameters(&(-theta)).unwrap_err();
        assert!(err.contains("theta[0]"), "{err}");
    }

    #[test]
    fn validity_checks_name_the_problem() {
        PayloadParameters::none().validate().unwrap();
        assert!(PayloadParameters::none().check_physical().is_err());
        let mut p = sample();
        p.mass = -1.0;
        assert!(p.validate().unwrap_err().contains("mass"));
        let mut p = sample();
        p.inertia[0][1] = 0.5;
        assert!(p.validate().unwrap_err().contains("symmetric"));
        let mut p = sample();
        p.inertia = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.5]];
        assert!(p.validate().unwrap_err().contains("triangle"));
        p.inertia[2][2] = -1.0;
        assert!(p.validate().unwrap_err().contains("positive definite"));
        let mut p = sample();
        p.com[1] = f64::NAN;
        assert!(p.validate().unwrap_err().contains("finite"));
        let mut p = PayloadParameters::none();
        p.inertia[0][0] = 1.0;
        assert!(p.validate().unwrap_err().contains("mass 0"));
    }

    #[test]
    fn projection_is_identity_inside_and_lands_inside() {
        let bounds = PhysicalBounds::default();
        let theta = sample().dynamic_parameters();
        assert_eq!(project_dynamic_parameters(&theta, &bounds).unwrap(), theta);
        let mut bad = theta;
        bad[0] = -0.2; // negative mass
        bad[9] = 5.0; // I_zz far beyond the triangle inequality
        let projected = project_dynamic_parameters(&bad, &bounds).unwrap();
        let p = PayloadParameters::from_dynamic_parameters(&projected).unwrap();
        p.check_physical().unwrap();
        assert!((p.mass - bounds.min_mass).abs() < 1e-15);
        assert!((p.com_vector().norm() - bounds.max_com_distance).abs() < 1e-12);
        // Idempotent.
        let again = project_dynamic_parameters(&projected, &bounds).unwrap();
        assert!((again - projected).abs().max() < 1e-12 * projected.abs().max());
        let err = project_dynamic_parameters(
            &theta,
            &PhysicalBounds {
                min_mass: 0.0,
                ..bounds
            },
        )
        .unwrap_err();
        assert!(err.contains("min_mass"), "{err}");
    }
}
