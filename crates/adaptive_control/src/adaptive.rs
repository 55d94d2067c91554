//! The passivity-based adaptive law (35)-(38) with the switching robust term (43)-(44).
//!
//! With the tracking error q̃ = q − q_d, the reference velocity v = q̇_d − Λ q̃, its derivative
//! a = q̈_d − Λ (q̇ − q̇_d) and the sliding variable ξ = q̇ − v, the control is
//! u = M̂ a + Ĉ v + ĝ − E ξ + ε (36), where the model terms are linear in the payload's
//! inertial parameters: M̂ a + Ĉ v + ĝ = τ_arm + Y(q, q̇, v, a) θ̂. The closed loop is
//! M ξ̇ + C ξ + E ξ = Y θ̃ (37), and the gradient update θ̂̇ = −Γ⁻¹ Yᵀ ξ (38) makes the
//! Lyapunov function V = ½ ξᵀ M ξ + q̃ᵀ Λ E q̃ + ½ θ̃ᵀ Γ θ̃ (39) non-increasing:
//! V̇ = −q̃ᵀ Λ E Λ q̃ − q̃̇ᵀ E q̃̇ (41) for diagonal Λ and E. The switching term (44) with
//! AᵀP e = ξ adds ξᵀ ε ≤ 0.
//!
//! On a free-floating arm (`crate::model`) the rigid model's torque is the free-floating
//! one: the payload's regressor stays the fixed-base arm's (the reduced model is not linear
//! in the payload's parameters, H_b⁻¹ carries them), and what the base's reaction changes
//! at the model's payload is added to it, `τ*(q, q̇, a) − τ(q, q̇, a)`.

use crate::model::{ArmModel, BasePose};
use rigid_arm::payload::{project_dynamic_parameters, PhysicalBounds};
use rigid_arm::{DynamicParameters, JointVector, Workspace};
use serde::{Deserialize, Serialize};

/// The joint-space reference the law tracks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointReference {
    pub q: JointVector,
    pub dq: JointVector,
    pub ddq: JointVector,
}

/// Gains of the adaptive law; all must be positive (Λ, E, Γ⁻¹ diagonal).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveGains {
    /// Λ, 1/s: bandwidth of the sliding surface ξ = q̃̇ + Λ q̃.
    pub lambda: JointVector,
    /// E, N m s/rad: damping on ξ.
    pub damping: JointVector,
    /// Diagonal of Γ⁻¹: adaptation rates of the ten payload parameters.
    pub adaptation: DynamicParameters,
    /// ρ, N m: bound of the switching term (44); zero switches it off.
    pub robust_gain: f64,
    /// η, rad/s: boundary layer of the switching term, against chattering.
    pub boundary_layer: f64,
}

impl AdaptiveGains {
    /// Refuses gains that would make the law unstable, naming the gain.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, values: &[f64]| -> Result<(), String> {
            match values.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
                Some(i) => Err(format!(
                    "gain {name}[{}] = {} must be positive",
                    i + 1,
                    values[i]
                )),
                None => Ok(()),
            }
        };
        positive("Lambda", self.lambda.as_slice())?;
        positive("E", self.damping.as_slice())?;
        positive("Gamma_inv", self.adaptation.as_slice())?;
        if !(self.robust_gain.is_finite() && self.robust_gain >= 0.0) {
            return Err(format!(
                "gain rho = {} must be zero or positive",
                self.robust_gain
            ));
        }
        positive("eta", &[self.boundary_layer])
    }
}

/// What one evaluation of the law gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveOutput {
    pub torque: JointVector,
    /// The sliding variable ξ.
    pub sliding: JointVector,
    /// q̃ = q − q_d.
    pub error: JointVector,
    /// θ̂̇ = −Γ⁻¹ Yᵀ ξ (38).
    pub parameter_rate: DynamicParameters,
    /// The switching term ε (44).
    pub robust: JointVector,
}

/// The adaptive law's design: its gains and the physical bounds the estimate is kept in.
/// The payload estimate θ̂ is the law's signal, the caller's to keep (the FMU keeps it in
/// its state): every call that needs it takes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveController {
    pub gains: AdaptiveGains,
    pub bounds: PhysicalBounds,
}

impl AdaptiveController {
    pub fn new(gains: AdaptiveGains, bounds: PhysicalBounds) -> Result<Self, String> {
        gains.validate()?;
        Ok(Self { gains, bounds })
    }

    /// The estimate to start from: `estimate` made physically consistent within the
    /// bounds (the projection of `rigid_arm::payload`).
    pub fn start_estimate(
        &self,
        estimate: &DynamicParameters,
    ) -> Result<DynamicParameters, String> {
        project_dynamic_parameters(estimate, &self.bounds)
    }

    /// Whether `estimate`, given from outside (a restored FMU state), is one this law can
    /// reach: one the projection leaves as it is (physically consistent, within the bounds).
    pub fn check_estimate(&self, estimate: &DynamicParameters) -> Result<(), String> {
        let projected = project_dynamic_parameters(estimate, &self.bounds)?;
        // The projection is the identity on consistent parameters up to the rounding of
        // its eigen-decomposition.
        let off = (projected - estimate).norm();
        if off > 1e-9 * (1.0 + estimate.norm()) {
            return Err(format!(
                "{:?} is not physically consistent within the bounds (the projection moves it by {off:.3e})",
                estimate.as_slice()
            ));
        }
        Ok(())
    }

    /// The control (36) plus ε (44) at the measured state with the estimate `estimate`,
    /// and the update direction (38), on `model` with the base where the reference puts it.
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &self,
        model: ArmModel<'_>,
        base: &BasePose,
        ws: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
        reference: &JointReference,
        estimate: &DynamicParameters,
    ) -> AdaptiveOutput {
        let g = &self.gains;
        let error = q - reference.q;
        let error_rate = dq - reference.dq;
        let v = reference.dq - g.lambda.component_mul(&error);
        let a = reference.ddq - g.lambda.component_mul(&error_rate);
        let sliding = dq - v;
        let regression = model.arm().payload_regressor(ws, q, dq, &v, &a);
        let base_reaction = model.base_reaction_torque(ws, base, q, dq, &a);
        let norm = sliding.norm();
        let robust = if g.robust_gain == 0.0 {
            JointVector::zeros()
        } else if norm > g.boundary_layer {
            -g.robust_gain * sliding / norm
        } else {
            -(g.robust_gain / g.boundary_layer) * sliding
        };
        let torque = regression.without_payload + regression.regressor * estimate + base_reaction
            - g.damping.component_mul(&sliding)
            + robust;
        let parameter_rate = -g
            .adaptation
            .component_mul(&(regression.regressor.transpose() * sliding));
        AdaptiveOutput {
            torque,
            sliding,
            error,
            parameter_rate,
            robust,
        }
    }

    /// One explicit update of `estimate` over `dt` along (38), kept physically consistent
    /// by the projection of `rigid_arm::payload` (mass, centre of mass and inertia of a real
    /// body). On an error `estimate` is unchanged.
    pub fn adapt(
        &self,
        estimate: &mut DynamicParameters,
        rate: &DynamicParameters,
        dt: f64,
    ) -> Result<(), String> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(format!("adaptation step {dt} must be positive"));
        }
        let next = *estimate + dt * rate;
        *estimate = project_dynamic_parameters(&next, &self.bounds)?;
        Ok(())
    }

    /// The tracking part of (39), ½ ξᵀ M ξ + q̃ᵀ Λ E q̃, with the mass matrix `m`.
    pub fn tracking_energy(
        &self,
        mass_matrix: &rigid_arm::JointMatrix,
        output: &AdaptiveOutput,
    ) -> f64 {
        let g = &self.gains;
        0.5 * output.sliding.dot(&(mass_matrix * output.sliding))
            + output.error.dot(
                &g.lambda
                    .component_mul(&g.damping)
                    .component_mul(&output.error),
            )
    }

    /// The parameter part of (39), ½ θ̃ᵀ Γ θ̃, against the true (or a reference) θ.
    pub fn parameter_energy(&self, estimate: &DynamicParameters, truth: &DynamicParameters) -> f64 {
        let d = estimate - truth;
        0.5 * d.component_div(&self.gains.adaptation).dot(&d)
    }
}
