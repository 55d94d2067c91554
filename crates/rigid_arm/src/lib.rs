//! The outer controller's rigid-body model of the 9-joint arm (the paper's section III):
//! the `M(q) q̈ + C(q, q̇) q̇ + g(q) = u` of (34) that the passivity-based adaptive law
//! (35)-(38) and the trainer of the neural network (27)-(33) work with.
//!
//! # The model
//!
//! [`RigidArm`] is the rigid-equivalent arm of `arm::urdf::to_urdf`, exactly: every body is
//! one rigid link with the description's `inertial` (a flexible body's inertial includes its
//! beam), every joint is rigid, the rotors enter as armature `N² J_rotor` on the diagonal of
//! M (Spong's reduced model of an elastic-joint arm, the armature of Pinocchio's
//! `model.armature`), gravity is the description's, and the payload is a rigid body fixed to
//! the end-effector frame with the [`PayloadParameters`] given (the quantities the adaptive
//! law estimates, see [`payload`]). No friction, no flexibility.
//!
//! The base is fixed: the base frame is the inertial (world) frame. For the free-floating
//! `orbit9` that alone would be a model mismatch the controller cannot afford: the 6000 kg
//! spacecraft turns by centiradians under the arm's motion (a 15 m arm), and at zero
//! momentum the shoulder's generalized inertia is a twelfth of the fixed-base M_ii.
//! [`floating::FloatingArm`] is the same arm on a free-flying base (the description's
//! `base.inertial` on a 6-DoF root): mass matrix, inverse dynamics, momentum, centroidal
//! map, the generalized Jacobian, the free-floating inverse dynamics at zero momentum and
//! the generalized inertia; the controller's reference and laws use it on a free-floating
//! arm (`adaptive_control::model`). The payload regressor stays this model's (the reduced
//! model is not linear in the payload's parameters).
//!
//! # Conventions
//!
//! * Joint i (1-based in the description, index i-1 here) turns body i about `joint.axis`;
//!   `q`, `q̇`, `q̈`, `τ` are `SVector<f64, 9>` in chain order; `τ` is the joint torque,
//!   link side (the gear output), positive along the joint axis.
//! * World frame = base frame. Placements (`a_M_b`, [`IsometryMatrix3`]) map frame-b
//!   coordinates to frame a. Body i's frame is the joint frame turned by `q_i` (see the `arm`
//!   crate's module documentation); the end-effector frame is fixed to body 9 by
//!   `end_effector.origin`/`rpy`.
//! * Spatial vectors are Pinocchio's `[linear; angular]` ([`spatial`]).
//! * The end-effector Jacobian (6 x 9) maps `q̇` to `[ṗ; ω]`: the velocity of the
//!   end-effector frame's origin and the angular velocity, both in world axes (Pinocchio's
//!   `LOCAL_WORLD_ALIGNED`).
//! * The payload parameters θ are Pinocchio's dynamic parameters
//!   `[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]` in the END-EFFECTOR
//!   frame, the inertia taken about its origin.
//!
//! # Style
//!
//! Pinocchio's separation of a constant model ([`RigidArm`]) and a workspace of
//! preallocated buffers ([`Workspace`]); the algorithms ([`RigidArm::rnea`],
//! [`RigidArm::crba`], [`RigidArm::coriolis_matrix`], [`RigidArm::slotine_li`],
//! [`RigidArm::payload_regressor`], ...) are methods named after the textbook algorithm,
//! work on fixed-size nalgebra types and allocate nothing.

#![forbid(unsafe_code)]

pub mod dynamics;
pub mod floating;
pub mod ik;
pub mod inertia_range;
pub mod kinematics;
pub mod payload;
pub mod spatial;

pub use dynamics::Regression;
pub use floating::{
    FloatingArm, FloatingConfiguration, FloatingJacobian, FloatingMatrix, FloatingVector,
    FreeFloatingMotion,
};
pub use ik::{damped_least_squares, DampedLeastSquares, IkError, IkOptions, IkSolution};
pub use inertia_range::{joint_inertia_range, InertiaRange};
pub use payload::{project_dynamic_parameters, PayloadParameters, PhysicalBounds};
pub use spatial::{DynamicParameters, SpatialInertia};

use arm::{ArmDescription, BaseKind};
use nalgebra::{IsometryMatrix3, Rotation3, SMatrix, SVector, Translation3, Unit, Vector3};
use spatial::{Force, Motion};

/// The number of joints (the arm description's).
pub use arm::JOINTS;

/// A joint-space vector (q, q̇, q̈, τ).
pub type JointVector = SVector<f64, JOINTS>;

/// A joint-space matrix (M, C).
pub type JointMatrix = SMatrix<f64, JOINTS, JOINTS>;

/// The end-effector Jacobian, rows `[ṗ; ω]`.
pub type Jacobian = SMatrix<f64, 6, JOINTS>;

/// The end-effector position Jacobian (rows 0..3 of [`Jacobian`]).
pub type PositionJacobian = SMatrix<f64, 3, JOINTS>;

/// The payload regressor Y (9 x 10): joint torque per payload parameter.
pub type PayloadRegressor = SMatrix<f64, JOINTS, 10>;

/// The rigid-body model of the arm, built once from an arm description and a payload.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidArm {
    name: String,
    description_hash: String,
    base_kind: BaseKind,
    /// `λ(i)_M_J(i)`: joint i's frame in its parent body's frame (at q_i = 0 body i's frame).
    joint_placements: [IsometryMatrix3<f64>; JOINTS],
    /// Joint i's axis in body i's frame.
    axes: [Unit<Vector3<f64>>; JOINTS],
    /// The links' inertias in their body frames (without the payload).
    links: [SpatialInertia; JOINTS],
    /// `9_M_ee`: the end-effector frame in body 9's frame.
    end_effector: IsometryMatrix3<f64>,
    payload: PayloadParameters,
    /// The payload's inertia in body 9's frame.
    payload_inertia: SpatialInertia,
    armature: JointVector,
    gravity: Vector3<f64>,
}

/// Preallocated per-body buffers of the algorithms (Pinocchio's `Data`); one per thread of
/// computation. The kinematic quantities are those of the last algorithm run.
#[derive(Clone, Debug, PartialEq)]
pub struct Workspace {
    /// `0_M_i`: body i's frame in the world.
    pub(crate) placements: [IsometryMatrix3<f64>; JOINTS],
    /// `0_M_ee`.
    pub(crate) end_effector: IsometryMatrix3<f64>,
    /// Joint i's motion subspace S_i in world coordinates.
    pub(crate) axes: [Motion; JOINTS],
    /// Body i's spatial velocity V_i = J_i q̇ (world).
    pub(crate) velocities: [Motion; JOINTS],
    /// Body i's reference velocity W_i = J_i v (world), v the Slotine–Li reference.
    pub(crate) reference_velocities: [Motion; JOINTS],
    /// Body i's spatial acceleration `J_i a + J̇_i v - a_gravity` (world).
    pub(crate) accelerations: [Motion; JOINTS],
    /// The net force on body i (world).
    pub(crate) forces: [Force; JOINTS],
    /// Body i's inertia in world coordinates (body 9 including the payload if asked).
    pub(crate) inertias: [SpatialInertia; JOINTS],
}

impl Default for Workspace {
    fn default() -> Self {
        Self::new()
    }
}

impl Workspace {
    pub fn new() -> Self {
        Self {
            placements: [IsometryMatrix3::identity(); JOINTS],
            end_effector: IsometryMatrix3::identity(),
            axes: [Motion::zeros(); JOINTS],
            velocities: [Motion::zeros(); JOINTS],
            reference_velocities: [Motion::zeros(); JOINTS],
            accelerations: [Motion::zeros(); JOINTS],
            forces: [Force::zeros(); JOINTS],
            inertias: [SpatialInertia::zero(); JOINTS],
        }
    }

    /// `0_M_i` of every body from the last algorithm run.
    pub fn body_placements(&self) -> &[IsometryMatrix3<f64>; JOINTS] {
        &self.placements
    }

    /// `0_M_ee` from the last algorithm run.
    pub fn end_effector_placement(&self) -> &IsometryMatrix3<f64> {
        &self.end_effector
    }
}

fn vector(v: &[f64; 3]) -> Vector3<f64> {
    Vector3::from(*v)
}

/// A description's inertial (centre of mass and inertia about it, body axes) as the spatial
/// inertia in the body frame.
pub(crate) fn inertia_of(b: &arm::Inertial) -> SpatialInertia {
    let [ixx, iyy, izz, ixy, ixz, iyz] = b.inertia;
    let ic = nalgebra::Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    SpatialInertia::from_mass_com_inertia(b.mass, &vector(&b.com), &ic)
}

fn placement(origin: &[f64; 3], rpy: &[f64; 3]) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(
        Translation3::from(vector(origin)),
        Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

impl RigidArm {
    /// The rigid model of `description` carrying `payload` at the end effector (see the
    /// crate documentation for what the model is). Fails with a message naming the
    /// parameter if the description or the payload is invalid.
    pub fn new(description: &ArmDescription, payload: &PayloadParameters) -> Result<Self, String> {
        let name = &description.name;
        description
            .validate()
            .map_err(|e| format!("arm '{name}': {e}"))?;
        payload
            .validate()
            .map_err(|e| format!("arm '{name}': {e}"))?;
        let mut joint_placements = [IsometryMatrix3::identity(); JOINTS];
        let mut axes = [Vector3::z_axis(); JOINTS];
        let mut links = [SpatialInertia::zero(); JOINTS];
        let mut armature = JointVector::zeros();
        for (i, body) in description.bodies.iter().enumerate() {
            let j = &body.joint;
            joint_placements[i] = placement(&j.origin, &j.rpy);
            axes[i] = Unit::new_normalize(vector(&j.axis));
            links[i] = inertia_of(&body.inertial);
            armature[i] = body.drive.reflected_inertia();
        }
        let ee = &description.end_effector;
        let end_effector = placement(&ee.origin, &ee.rpy);
        Ok(Self {
            name: name.clone(),
            description_hash: description.content_hash(),
            base_kind: description.base.kind,
            joint_placements,
            axes,
            links,
            end_effector,
            payload_inertia: payload.spatial_inertia().transformed(&end_effector),
            payload: payload.clone(),
            armature,
            gravity: vector(&description.gravity),
        })
    }

    /// The arm's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// `ArmDescription::content_hash` of the description the model was built from.
    pub fn description_hash(&self) -> &str {
        &self.description_hash
    }

    /// The real arm's base: for a free-floating one this model is a deliberate mismatch
    /// (crate documentation).
    pub fn base_kind(&self) -> BaseKind {
        self.base_kind
    }

    /// Gravitational acceleration in the world frame, m/s^2.
    pub fn gravity(&self) -> &Vector3<f64> {
        &self.gravity
    }

    /// The rotors' reflected inertias N² J_rotor, kg m^2.
    pub fn armature(&self) -> &JointVector {
        &self.armature
    }

    /// `9_M_ee`: the end-effector frame in the last body's frame.
    pub fn end_effector_offset(&self) -> &IsometryMatrix3<f64> {
        &self.end_effector
    }

    /// The arm's reach: the end effector's largest possible distance from joint 1's frame,
    /// the sum of the distances between consecutive joint frames and of the end-effector
    /// offset (the chain stretched along one line), m. A scale for what a plausible
    /// distance on this arm is.
    pub fn reach(&self) -> f64 {
        self.joint_placements[1..]
            .iter()
            .map(|p| p.translation.vector.norm())
            .sum::<f64>()
            + self.end_effector.translation.vector.norm()
    }

    /// The payload the model carries.
    pub fn payload(&self) -> &PayloadParameters {
        &self.payload
    }

    /// The payload's parameters θ (end-effector frame, [`DynamicParameters`] order).
    pub fn payload_parameters(&self) -> DynamicParameters {
        self.payload.dynamic_parameters()
    }

    /// Replaces the payload (validated as in [`RigidArm::new`]).
    pub fn set_payload(&mut self, payload: &PayloadParameters) -> Result<(), String> {
        payload
            .validate()
            .map_err(|e| format!("arm '{}': {e}", self.name))?;
        self.payload = payload.clone();
        self.payload_inertia = payload.spatial_inertia().transformed(&self.end_effector);
        Ok(())
    }

    /// A workspace for this model.
    pub fn workspace(&self) -> Workspace {
        Workspace::new()
    }
}
