//! Placing the arm: body coordinates from joint angles and rates (modes at rest), and the
//! end-effector frame and twist from body coordinates.

use crate::model::ArmModel;
use crate::state::{set_quaternion, Coordinates};
use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

/// Initial conditions: joint angles and rates, and the base's pose and twist (used only for
/// a free-floating base).
#[derive(Clone, Debug, Default)]
pub struct Placement {
    pub joint_angle: Vec<f64>,
    pub joint_rate: Vec<f64>,
    /// Base origin (inertial) and orientation.
    pub base_origin: Vector3<f64>,
    pub base_rotation: Option<UnitQuaternion<f64>>,
    /// Base twist: linear velocity of the base origin and angular velocity, inertial frame.
    pub base_twist: [f64; 6],
}

/// A body frame with its inertial-frame velocities, used while placing.
#[derive(Clone, Copy)]
struct Moving {
    origin: Vector3<f64>,
    rotation: Matrix3<f64>,
    velocity: Vector3<f64>,
    omega: Vector3<f64>,
}

impl ArmModel {
    /// Body coordinates of the arm at `placement`, all modal coordinates and rates zero, every
    /// constraint satisfied exactly. Rotors start at their joints' angles and rates.
    pub fn place(&self, placement: &Placement) -> Result<Coordinates, String> {
        let n = self.joint_count();
        if placement.joint_angle.len() != n || placement.joint_rate.len() != n {
            return Err(format!("{n} joint angles and rates are needed"));
        }
        let mut c = Coordinates::zeros(self);
        let base_rotation = placement
            .base_rotation
            .unwrap_or_else(UnitQuaternion::identity);
        let mut parent = Moving {
            origin: Vector3::zeros(),
            rotation: Matrix3::identity(),
            velocity: Vector3::zeros(),
            omega: Vector3::zeros(),
        };
        let write = |c: &mut Coordinates, body: usize, m: &Moving| {
            let p = self.position_offset[body];
            let v = self.velocity_offset[body];
            for k in 0..3 {
                c.position[p + k] = m.origin[k];
                c.velocity[v + k] = m.velocity[k];
            }
            let q =
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m.rotation));
            set_quaternion(&mut c.position, p, &q);
            let omega_body = m.rotation.transpose() * m.omega;
            for k in 0..3 {
                c.velocity[v + 3 + k] = omega_body[k];
            }
        };
        if self.first_link == 1 {
            let t = &placement.base_twist;
            parent = Moving {
                origin: placement.base_origin,
                rotation: base_rotation.to_rotation_matrix().into_inner(),
                velocity: Vector3::new(t[0], t[1], t[2]),
                omega: Vector3::new(t[3], t[4], t[5]),
            };
            write(&mut c, 0, &parent);
        }
        for (j, joint) in self.joints.iter().enumerate() {
            let origin = parent.origin + parent.rotation * joint.origin;
            let joint_rotation = parent.rotation * joint.rotation;
            let turn = Rotation3::from_axis_angle(
                &Unit::new_normalize(joint.axis),
                placement.joint_angle[j],
            );
            let child = Moving {
                origin,
                rotation: joint_rotation * turn.matrix(),
                velocity: parent.velocity + parent.omega.cross(&(origin - parent.origin)),
                omega: parent.omega + joint_rotation * joint.axis * placement.joint_rate[j],
            };
            write(&mut c, joint.child, &child);
            c.rotor_angle[j] = placement.joint_angle[j];
            c.velocity[self.rotor_offset(j)] = placement.joint_rate[j];
            parent = child;
        }
        Ok(c)
    }

    /// End-effector frame (origin, rotation) in the inertial frame.
    pub fn end_effector(&self, c: &Coordinates) -> (Vector3<f64>, Matrix3<f64>) {
        let last = self.bodies.len() - 1;
        let f = self.body_frame(c, last);
        (
            f.origin + f.rotation * self.ee_origin,
            f.rotation * self.ee_rotation,
        )
    }

    /// End-effector twist (linear velocity of its origin, angular velocity), inertial frame.
    pub fn end_effector_twist(&self, c: &Coordinates) -> [f64; 6] {
        let last = self.bodies.len() - 1;
        let f = self.body_frame(c, last);
        let omega = f.rotation * f.angular_velocity;
        let v = f.linear_velocity + omega.cross(&(f.rotation * self.ee_origin));
        [v[0], v[1], v[2], omega[0], omega[1], omega[2]]
    }
}
