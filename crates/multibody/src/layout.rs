//! The coordinate layout: where each body's coordinates sit in the position and velocity
//! vectors of [`crate::Coordinates`], and so in the rows and columns of the mass matrix, the
//! generalized forces and the constraint Jacobian.
//!
//! Per body, in the order of [`crate::ArmModel::bodies`]:
//! * positions: origin r (3, inertial frame), unit quaternion p (4, scalar first), modal
//!   coordinates q_f (n);
//! * velocities: ṙ (3, inertial frame), angular velocity ω̄ (3, body axes), modal rates
//!   q̇_f (n).
//!
//! After the bodies the velocity vector holds one rotor rate per joint (motor side divided
//! by the gear ratio); the rotor angles are a vector of their own. The integrator packs the
//! whole state as (positions, rotor angles, velocities, currents): [`PackedLayout`].

/// Offset of the origin r in a body's block of positions.
pub const ORIGIN: usize = 0;
/// Offset of the quaternion p (w, x, y, z) in a body's block of positions.
pub const QUATERNION: usize = ORIGIN + 3;
/// Offset of the modal coordinates q_f in a body's block of positions: the rigid positions
/// (origin and quaternion) come first.
pub const MODAL_POSITION: usize = QUATERNION + 4;

/// Offset of the linear velocity ṙ in a body's block of velocities (and of its forces, its
/// mass matrix, its Jacobian columns).
pub const LINEAR: usize = 0;
/// Offset of the angular velocity ω̄ (body axes) in a body's block of velocities.
pub const ANGULAR: usize = LINEAR + 3;
/// Offset of the modal rates q̇_f in a body's block of velocities: the rigid velocities
/// (linear and angular) come first.
pub const MODAL_VELOCITY: usize = ANGULAR + 3;

/// Where one body's coordinates start in the position and the velocity vector, and how many
/// modal coordinates it has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BodyLayout {
    /// First entry of the body's positions.
    pub position: usize,
    /// First entry of the body's velocities.
    pub velocity: usize,
    /// n, the number of modal coordinates (0 for a rigid body).
    pub modal_count: usize,
}

impl BodyLayout {
    /// Index of r_x in the position vector.
    pub fn origin(&self) -> usize {
        self.position + ORIGIN
    }

    /// Index of the quaternion's scalar part in the position vector.
    pub fn quaternion(&self) -> usize {
        self.position + QUATERNION
    }

    /// Index of the first modal coordinate in the position vector.
    pub fn modal_position(&self) -> usize {
        self.position + MODAL_POSITION
    }

    /// Index of ṙ_x in the velocity vector.
    pub fn linear(&self) -> usize {
        self.velocity + LINEAR
    }

    /// Index of ω̄_x in the velocity vector.
    pub fn angular(&self) -> usize {
        self.velocity + ANGULAR
    }

    /// Index of the first modal rate in the velocity vector.
    pub fn modal_velocity(&self) -> usize {
        self.velocity + MODAL_VELOCITY
    }

    /// How many positions the body has (7 + n).
    pub fn position_len(&self) -> usize {
        MODAL_POSITION + self.modal_count
    }

    /// How many velocities the body has (6 + n): the width of its mass matrix block.
    pub fn velocity_len(&self) -> usize {
        MODAL_VELOCITY + self.modal_count
    }
}

/// The layout of the coordinates of a model: each body's [`BodyLayout`], then the joints'
/// rotor rates at the end of the velocity vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CoordinateLayout {
    bodies: Vec<BodyLayout>,
    joints: usize,
    body_positions: usize,
    body_velocities: usize,
}

impl CoordinateLayout {
    /// The layout of bodies with these modal counts, in order, and `joints` joint drives.
    pub fn new(modal_counts: impl IntoIterator<Item = usize>, joints: usize) -> Self {
        let (mut position, mut velocity) = (0, 0);
        let bodies = modal_counts
            .into_iter()
            .map(|modal_count| {
                let body = BodyLayout {
                    position,
                    velocity,
                    modal_count,
                };
                position += body.position_len();
                velocity += body.velocity_len();
                body
            })
            .collect();
        Self {
            bodies,
            joints,
            body_positions: position,
            body_velocities: velocity,
        }
    }

    /// Body `b`'s layout.
    pub fn body(&self, b: usize) -> BodyLayout {
        self.bodies[b]
    }

    pub fn bodies(&self) -> &[BodyLayout] {
        &self.bodies
    }

    /// The number of joints (rotor rates, rotor angles).
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Length of the position vector (all bodies).
    pub fn position_len(&self) -> usize {
        self.body_positions
    }

    /// The bodies' part of the velocity vector: where the rotor rates start.
    pub fn body_velocity_len(&self) -> usize {
        self.body_velocities
    }

    /// Length of the velocity vector: the bodies' velocities and the rotor rates.
    pub fn velocity_len(&self) -> usize {
        self.body_velocities + self.joints
    }

    /// Index of joint `j`'s rotor rate in the velocity vector.
    pub fn rotor_rate(&self, j: usize) -> usize {
        self.body_velocities + j
    }

    /// The layout of the integrator's packed state.
    pub fn packed(&self) -> PackedLayout {
        PackedLayout {
            positions: self.position_len(),
            joints: self.joints,
            velocities: self.velocity_len(),
        }
    }
}

/// The integrator's packed state y = (positions, rotor angles, velocities, currents).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PackedLayout {
    /// How many positions (they start at 0).
    pub positions: usize,
    /// How many rotor angles, and how many currents.
    pub joints: usize,
    /// How many velocities (bodies and rotors).
    pub velocities: usize,
}

impl PackedLayout {
    /// Where the rotor angles start.
    pub fn rotor_angles(&self) -> usize {
        self.positions
    }

    /// Where the velocities start.
    pub fn velocity(&self) -> usize {
        self.positions + self.joints
    }

    /// Where the currents start.
    pub fn currents(&self) -> usize {
        self.velocity() + self.velocities
    }

    /// Length of the packed state.
    pub fn len(&self) -> usize {
        self.currents() + self.joints
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bodies_follow_each_other_and_the_rotors_end_the_velocities() {
        let layout = CoordinateLayout::new([0, 4, 0, 6], 3);
        let offsets: Vec<(usize, usize)> = layout
            .bodies()
            .iter()
            .map(|b| (b.position, b.velocity))
            .collect();
        assert_eq!(offsets, [(0, 0), (7, 6), (18, 16), (25, 22)]);
        let second = layout.body(1);
        assert_eq!(
            (
                second.origin(),
                second.quaternion(),
                second.modal_position()
            ),
            (7, 10, 14)
        );
        assert_eq!(
            (second.linear(), second.angular(), second.modal_velocity()),
            (6, 9, 12)
        );
        assert_eq!(
            (layout.position_len(), layout.body_velocity_len()),
            (38, 34)
        );
        assert_eq!((layout.velocity_len(), layout.rotor_rate(2)), (37, 36));
        let packed = layout.packed();
        assert_eq!(
            (packed.rotor_angles(), packed.velocity(), packed.currents()),
            (38, 41, 78)
        );
        assert_eq!(packed.len(), 81);
    }
}
