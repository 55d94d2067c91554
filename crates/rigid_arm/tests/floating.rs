//! Physical invariants of the floating-base model: the momentum three ways (body by body,
//! the centroidal map, M's base rows), zero momentum at the generalized Jacobian's base
//! twist, the mass matrix's independence of the base pose, and the inverse dynamics against
//! M and the momentum's rate. (The comparison with Pinocchio is
//! tests/test_rigid_floating.py.)

use arm::{shipped_dir, ArmDescription};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rigid_arm::floating::{base_part, floating_vector, joint_part};
use rigid_arm::spatial::{act_force, Motion};
use rigid_arm::{FloatingArm, FloatingConfiguration, FloatingVector, PayloadParameters, Workspace};

mod common;

use common::Rng;

/// The draws these tests need beyond the shared ones.
impl Rng {
    fn twist(&mut self, scale: f64) -> Motion {
        Motion::from_fn(|_, _| self.uniform(-scale, scale))
    }

    fn configuration(&mut self) -> FloatingConfiguration {
        let q = Quaternion::new(
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
        );
        FloatingConfiguration {
            base_position: Vector3::new(
                self.uniform(-2.0, 2.0),
                self.uniform(-2.0, 2.0),
                self.uniform(-2.0, 2.0),
            ),
            base_orientation: UnitQuaternion::from_quaternion(q),
            joints: self.joints(std::f64::consts::PI),
        }
    }

    fn velocity(&mut self) -> FloatingVector {
        floating_vector(&self.twist(0.5), &self.joints(1.0))
    }
}

fn models() -> Vec<FloatingArm> {
    ["orbit9", "lab9"]
        .iter()
        .map(|name| {
            let d = ArmDescription::load(name, shipped_dir().parent()).unwrap();
            let payload = PayloadParameters::from_description(&d, d.payload.mass).unwrap();
            FloatingArm::new(&d, &payload).unwrap()
        })
        .collect()
}

fn relative(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(f64::MIN_POSITIVE, |s, x| s.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |e, (x, y)| e.max((x - y).abs()))
        / scale
}

#[test]
fn momentum_by_bodies_by_centroidal_map_and_by_mass_matrix_agree() {
    let mut rng = Rng(0xf10a7);
    for model in models() {
        let mut ws = Workspace::new();
        for _ in 0..50 {
            let config = rng.configuration();
            let v = rng.velocity();
            let by_bodies = model.momentum(&mut ws, &config, &v);
            let by_map = model.centroidal_map(&mut ws, &config) * v;
            // M's base rows give the momentum in base coordinates about the base origin;
            // moved to the centre of mass in inertial axes it is the centroidal momentum.
            let base_momentum = model
                .crba(&mut ws, &config.joints)
                .fixed_rows::<6>(0)
                .into_owned()
                * v;
            let com = model.centre_of_mass(&mut ws, &config);
            let mut g_m_b = config.base_placement();
            g_m_b.translation.vector -= com;
            let by_rows = act_force(&g_m_b, &base_momentum);
            let name = model.arm().name();
            assert!(
                relative(by_map.as_slice(), by_bodies.as_slice()) < 1e-12,
                "{name}"
            );
            assert!(
                relative(by_rows.as_slice(), by_bodies.as_slice()) < 1e-12,
                "{name}"
            );
        }
    }
}

#[test]
fn the_momentum_conserving_base_twist_gives_zero_momentum() {
    let mut rng = Rng(0x2e70);
    for model in models() {
        let mut ws = Workspace::new();
        for _ in 0..50 {
            let config = rng.configuration();
            let dq = rng.joints(1.0);
            let twist = model.momentum_conserving_base_twist(&mut ws, &config.joints, &dq);
            let v = floating_vector(&twist, &dq);
            let h = model.momentum(&mut ws, &config, &v);
            let joints_only =
                model.momentum(&mut ws, &config, &floating_vector(&Motion::zeros(), &dq));
            let name = model.arm().name();
            assert!(
                h.abs().max() < 1e-12 * joints_only.abs().max(),
                "{name}: {h}"
            );
            // The end effector then moves at J* q̇.
            let full = model.end_effector_jacobian(&mut ws, &config) * v;
            let star = model.generalized_jacobian(&mut ws, &config) * dq;
            assert!(relative(star.as_slice(), full.as_slice()) < 1e-12, "{name}");
        }
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_the_centroidal_map_turns_with_the_base() {
    let mut rng = Rng(0x3a55);
    for model in models() {
        let mut ws = Workspace::new();
        for _ in 0..20 {
            let q = rng.joints(std::f64::consts::PI);
            let m = model.crba(&mut ws, &q);
            assert_eq!(m, m.transpose());
            assert!(m.cholesky().is_some());
            let fixed = model.arm().crba(&mut ws, &q);
            assert_eq!(m.fixed_view::<9, 9>(6, 6).into_owned(), fixed);
            // The base pose enters the centroidal map only as the rotation of its rows into
            // inertial axes: moving the base leaves it, turning the base turns it.
            let one = FloatingConfiguration {
                joints: q,
                ..rng.configuration()
            };
            let other = FloatingConfiguration {
                joints: q,
                ..rng.configuration()
            };
            let turn = (other.base_orientation * one.base_orientation.inverse())
                .to_rotation_matrix()
                .into_inner();
            let a_one = model.centroidal_map(&mut ws, &one);
            let a_other = model.centroidal_map(&mut ws, &other);
            let mut turned = a_one;
            turned
                .fixed_rows_mut::<3>(0)
                .copy_from(&(turn * a_one.fixed_rows::<3>(0)));
            turned
                .fixed_rows_mut::<3>(3)
                .copy_from(&(turn * a_one.fixed_rows::<3>(3)));
            let name = model.arm().name();
            assert!(
                relative(turned.as_slice(), a_other.as_slice()) < 1e-13,
                "{name}"
            );
        }
    }
}

#[test]
fn inverse_dynamics_is_mass_matrix_times_acceleration_plus_bias() {
    let mut rng = Rng(0x71d);
    for model in models() {
        let mut ws = Workspace::new();
        for _ in 0..30 {
            let config = rng.configuration();
            let v = rng.velocity();
            let a = floating_vector(&rng.twist(1.0), &rng.joints(2.0));
            let m = model.crba(&mut ws, &config.joints);
            let bias = model.rnea(&mut ws, &config, &v, &FloatingVector::zeros());
            let tau = model.rnea(&mut ws, &config, &v, &a);
            let name = model.arm().name();
            assert!(
                relative((tau - bias).as_slice(), (m * a).as_slice()) < 1e-11,
                "{name}"
            );
        }
    }
}

/// In zero gravity the base wrench is the only external wrench (the joint torques are
/// internal), so the centroidal momentum changes at the rate of that wrench moved to the
/// centre of mass: the RNEA's base rows against a central difference of [`FloatingArm::momentum`]
/// along the motion.
#[test]
fn the_base_wrench_is_the_rate_of_the_momentum() {
    let d = ArmDescription::load("orbit9", shipped_dir().parent()).unwrap();
    assert_eq!(d.gravity, [0.0; 3], "the check needs zero gravity");
    let payload = PayloadParameters::from_description(&d, 200.0).unwrap();
    let model = FloatingArm::new(&d, &payload).unwrap();
    let mut ws = Workspace::new();
    let mut rng = Rng(0x6a7e);
    for _ in 0..10 {
        let config = rng.configuration();
        let v = rng.velocity();
        let a = floating_vector(&rng.twist(1.0), &rng.joints(2.0));
        // Advance the state along (v, a) by ±h: base pose by the base twist (base axes),
        // joints by q̇, velocity by a.
        let at = |t: f64| {
            let vt = v + a * t;
            // Not the exact motion: the base position misses ½ t² R (ω × v). That error is
            // even in t and cancels in the central difference, which then stays O(h²).
            let mean = v + a * (t / 2.0);
            let twist = base_part(&mean) * t;
            let rotation = config.base_orientation.to_rotation_matrix();
            let delta =
                UnitQuaternion::from_scaled_axis(Vector3::new(twist[3], twist[4], twist[5]));
            let c = FloatingConfiguration {
                base_position: config.base_position
                    + rotation * Vector3::new(twist[0], twist[1], twist[2]),
                base_orientation: config.base_orientation * delta,
                joints: config.joints + joint_part(&mean) * t,
            };
            (c, vt)
        };
        let h = 1e-5;
        let mut ws2 = Workspace::new();
        let (cp, vp) = at(h);
        let (cm, vm) = at(-h);
        let rate =
            (model.momentum(&mut ws2, &cp, &vp) - model.momentum(&mut ws2, &cm, &vm)) / (2.0 * h);
        let wrench = base_part(&model.rnea(&mut ws, &config, &v, &a));
        let com = model.centre_of_mass(&mut ws, &config);
        let mut g_m_b = config.base_placement();
        g_m_b.translation.vector -= com;
        let external = act_force(&g_m_b, &wrench);
        // The centroidal momentum's rate is the external wrench about the moving centre of
        // mass: its angular part has no ċ × p term because p = m ċ is parallel to ċ.
        assert!(
            relative(rate.as_slice(), external.as_slice()) < 1e-8,
            "rate {rate} vs wrench {external}"
        );
    }
}
