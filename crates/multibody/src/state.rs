//! Body coordinates: the position vector (per body: origin r, unit quaternion p scalar
//! first, modal coordinates q_f) and the velocity vector (per body: ṙ in the inertial frame,
//! angular velocity ω̄ in body axes, q̇_f; then one rotor angle rate per joint).

use crate::layout::BodyLayout;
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
        let layout = &model.layout;
        let mut position = DVector::zeros(layout.position_len());
        for body in layout.bodies() {
            position[body.quaternion()] = 1.0;
        }
        Self {
            position,
            velocity: DVector::zeros(layout.velocity_len()),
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

/// The (normalised) orientation of `body` in `position`.
pub fn quaternion_at(position: &DVector<f64>, body: &BodyLayout) -> UnitQuaternion<f64> {
    let p = body.quaternion();
    UnitQuaternion::new_normalize(Quaternion::new(
        position[p],
        position[p + 1],
        position[p + 2],
        position[p + 3],
    ))
}

/// Writes the orientation `q` of `body` into `position`.
pub fn set_quaternion(position: &mut DVector<f64>, body: &BodyLayout, q: &UnitQuaternion<f64>) {
    let p = body.quaternion();
    position[p] = q.w;
    position[p + 1] = q.i;
    position[p + 2] = q.j;
    position[p + 3] = q.k;
}

impl ArmModel {
    pub fn body_frame(&self, c: &Coordinates, body: usize) -> BodyFrame {
        let l = self.layout.body(body);
        let (r, v, w) = (l.origin(), l.linear(), l.angular());
        BodyFrame {
            origin: Vector3::new(c.position[r], c.position[r + 1], c.position[r + 2]),
            rotation: quaternion_at(&c.position, &l)
                .to_rotation_matrix()
                .into_inner(),
            linear_velocity: Vector3::new(c.velocity[v], c.velocity[v + 1], c.velocity[v + 2]),
            angular_velocity: Vector3::new(c.velocity[w], c.velocity[w + 1], c.velocity[w + 2]),
        }
    }

    /// Offset of joint `j`'s rotor rate in the velocity vector.
    pub fn rotor_offset(&self, j: usize) -> usize {
        self.layout.rotor_rate(j)
    }

    /// Modal coordinates and rates of `body` (empty for a rigid body), as views into `c`.
    pub fn modal<'a>(
        &self,
        c: &'a Coordinates,
        body: usize,
    ) -> (DVectorView<'a, f64>, DVectorView<'a, f64>) {
        let l = self.layout.body(body);
        (
            c.position.rows(l.modal_position(), l.modal_count),
            c.velocity.rows(l.modal_velocity(), l.modal_count),
        )
    }
}
