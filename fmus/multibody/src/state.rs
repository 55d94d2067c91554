//! Body coordinates: the position vector (per body: origin r, unit quaternion p scalar
//! first, modal coordinates q_f) and the velocity vector (per body: ṙ in the inertial frame,
//! angular velocity ω̄ in body axes, q̇_f; then one rotor angle rate per joint).

use crate::model::ArmModel;
use nalgebra::{DVector, DVectorView, Matrix3, Quaternion, UnitQuaternion, Vector3};

/// The mechanical state: positions and velocities in body coordinates, plus the rotor
/// angles (motor side, divided by the gear ratio) of the joint drives.
#[derive(Clone, Debug, PartialEq)]
pub struct Coordinates {
    pub position: DVector<f64>,
    pub velocity: DVector<f64>,
    pub rotor_angle: DVector<f64>,
}

impl Coordinates {
    pub fn zeros(model: &ArmModel) -> Self {
        let mut position = DVector::zeros(model.position_size);
        for &o in &model.position_offset {
            position[o + 3] = 1.0;
        }
        Self {
            position,
            velocity: DVector::zeros(model.velocity_size + model.joint_count()),
            rotor_angle: DVector::zeros(model.joint_count()),
        }
    }
}

/// The kinematic quantities of one body read from the coordinates.
#[derive(Clone, Debug)]
pub struct BodyFrame {
    pub origin: Vector3<f64>,
    pub rotation: Matrix3<f64>,
    pub linear_velocity: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
}

pub fn quaternion_at(position: &DVector<f64>, offset: usize) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(
        position[offset + 3],
        position[offset + 4],
        position[offset + 5],
        position[offset + 6],
    ))
}

pub fn set_quaternion(position: &mut DVector<f64>, offset: usize, q: &UnitQuaternion<f64>) {
    position[offset + 3] = q.w;
    position[offset + 4] = q.i;
    position[offset + 5] = q.j;
    position[offset + 6] = q.k;
}

impl ArmModel {
    pub fn body_frame(&self, c: &Coordinates, body: usize) -> BodyFrame {
        let p = self.position_offset[body];
        let v = self.velocity_offset[body];
        BodyFrame {
            origin: Vector3::new(c.position[p], c.position[p + 1], c.position[p + 2]),
            rotation: quaternion_at(&c.position, p)
                .to_rotation_matrix()
                .into_inner(),
            linear_velocity: Vector3::new(c.velocity[v], c.velocity[v + 1], c.velocity[v + 2]),
            angular_velocity: Vector3::new(c.velocity[v + 3], c.velocity[v + 4], c.velocity[v + 5]),
        }
    }

    /// Offset of joint `j`'s rotor rate in the velocity vector.
    pub fn rotor_offset(&self, j: usize) -> usize {
        self.velocity_size + j
    }

    /// Modal coordinates and rates of `body` (empty for a rigid body), as views into `c`.
    pub fn modal<'a>(
        &self,
        c: &'a Coordinates,
        body: usize,
    ) -> (DVectorView<'a, f64>, DVectorView<'a, f64>) {
        let n = self.bodies[body].modal_count();
        let p = self.position_offset[body] + 7;
        let v = self.velocity_offset[body] + 6;
        (c.position.rows(p, n), c.velocity.rows(v, n))
    }
}
