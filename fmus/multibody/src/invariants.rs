//! Energy and momentum of the arm: the invariants the tests check the dynamics against.

use crate::model::ArmModel;
use crate::state::Coordinates;
use crate::terms::{body_inertia, mass_matrix};
use nalgebra::{DMatrix, Vector3};

impl ArmModel {
    /// Kinetic + strain + gravitational potential energy, J. The joint angles for the
    /// joint springs are measured near `angle_reference`.
    pub fn energy(&self, c: &Coordinates, angle_reference: &[f64]) -> f64 {
        let mut energy = 0.0;
        for (b, body) in self.bodies.iter().enumerate() {
            let f = self.body_frame(c, b);
            let (qf, _) = self.modal(c, b);
            let bi = body_inertia(body, &qf);
            let w = 6 + body.modal_count();
            let mut m = DMatrix::zeros(w, w);
            mass_matrix(body, &bi, &f.rotation, &mut m);
            let v = c.velocity.rows(self.velocity_offset[b], w);
            energy += 0.5 * v.dot(&(&m * v));
            if let Some(modes) = &body.modes {
                energy += 0.5 * qf.dot(&(&modes.stiffness * &qf));
            }
            let centre_moment = body.mass * f.origin + f.rotation * bi.first_moment;
            energy -= self.gravity.dot(&centre_moment);
        }
        for (j, joint) in self.joints.iter().enumerate() {
            let rate = c.velocity[self.rotor_offset(j)];
            energy += 0.5 * joint.drive.reflected_inertia() * rate * rate;
            if !self.options.rigid_joints {
                let q = self.joint_terms(c, j, angle_reference[j]).angle;
                let stretch = c.rotor_angle[j] - q;
                energy += 0.5 * joint.drive.joint_stiffness * stretch * stretch;
            }
        }
        energy
    }

    /// Centre of mass of the whole arm (inertial frame).
    pub fn centre_of_mass(&self, c: &Coordinates) -> Vector3<f64> {
        let mut moment = Vector3::zeros();
        let mut mass = 0.0;
        for (b, body) in self.bodies.iter().enumerate() {
            let f = self.body_frame(c, b);
            let (qf, _) = self.modal(c, b);
            let bi = body_inertia(body, &qf);
            moment += body.mass * f.origin + f.rotation * bi.first_moment;
            mass += body.mass;
        }
        moment / mass
    }

    /// Linear momentum, then angular momentum about the centre of mass, inertial frame. The
    /// rotors' spin about their axes is relative to their joints (Spong's simplified model)
    /// and carries no momentum of its own.
    pub fn momentum(&self, c: &Coordinates) -> [f64; 6] {
        let centre = self.centre_of_mass(c);
        let mut linear = Vector3::zeros();
        let mut angular = Vector3::zeros();
        for (b, body) in self.bodies.iter().enumerate() {
            let f = self.body_frame(c, b);
            let (qf, qf_dot) = self.modal(c, b);
            let bi = body_inertia(body, &qf);
            let w = &f.angular_velocity;
            let deformation = &bi.modal_first_moment * &qf_dot;
            // ∫ρ ṙ_P = m ṙ + A (ω × S_t + ∫ρ S q̇_f)
            let p = body.mass * f.linear_velocity
                + f.rotation
                    * (w.cross(&bi.first_moment)
                        + Vector3::from_iterator(deformation.iter().copied()));
            // ∫ρ (r_P − c) × ṙ_P about the centre.
            let r = f.origin - centre;
            let own = bi.inertia * w + &bi.rotation_modal * &qf_dot;
            let own = Vector3::from_iterator(own.iter().copied());
            let h = body.mass * r.cross(&f.linear_velocity)
                + r.cross(
                    &(f.rotation
                        * (w.cross(&bi.first_moment)
                            + Vector3::from_iterator(deformation.iter().copied()))),
                )
                + (f.rotation * bi.first_moment).cross(&f.linear_velocity)
                + f.rotation * own;
            linear += p;
            angular += h;
        }
        [
            linear[0], linear[1], linear[2], angular[0], angular[1], angular[2],
        ]
    }
}
