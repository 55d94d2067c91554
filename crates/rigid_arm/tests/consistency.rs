//! Internal consistency of the rigid model: the identities that tie RNEA, CRBA, the
//! Coriolis matrix, the Slotine–Li torque, the payload regressor, the kinematics and the
//! inverse kinematics together, checked by finite differences where a derivative is
//! involved. (The comparison with Pinocchio is tests/test_rigid_arm.py.)

use arm::{shipped_dir, ArmDescription};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use rigid_arm::spatial::{motion, Motion};
use rigid_arm::{
    IkError, IkOptions, JointMatrix, JointVector, PayloadParameters, RigidArm, SpatialInertia,
    Workspace, JOINTS,
};

mod common;

use common::Rng;

/// The draws these tests need beyond the shared ones.
impl Rng {
    fn unit(&mut self) -> [f64; 3] {
        let v = Vector3::new(
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
        )
        .normalize();
        [v.x, v.y, v.z]
    }
}

fn load(name: &str) -> ArmDescription {
    ArmDescription::load(name, shipped_dir().parent()).unwrap()
}

/// lab9 with what the shipped arms lack: rpy everywhere, joint axes off the coordinate
/// axes, centres of mass off the axes, products of inertia, tilted gravity, a rotated end
/// effector and an off-axis payload.
fn skewed() -> ArmDescription {
    let mut rng = Rng(0x5eed);
    let mut d = load("lab9");
    d.name = "skewed".into();
    d.gravity = [1.25, -2.5, -9.5];
    for b in &mut d.bodies {
        b.joint.rpy = [
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        ];
        b.joint.axis = rng.unit();
        for c in &mut b.inertial.com {
            *c += rng.uniform(-0.02, 0.02);
        }
        let i = &mut b.inertial.inertia;
        let smallest = i[0].min(i[1]).min(i[2]);
        for product in &mut i[3..] {
            *product = 0.05 * smallest * rng.uniform(-1.0, 1.0);
        }
    }
    d.end_effector.rpy = [0.3, -0.7, 1.1];
    d.payload.com = [0.01, -0.02, 0.1];
    d.validate().unwrap();
    d
}

/// The description of one of [`models`].
fn describe(name: &str) -> ArmDescription {
    match name {
        "skewed" => skewed(),
        shipped => load(shipped),
    }
}

/// (name, model) for the shipped arms with their default payloads and the skewed arm with
/// a payload that has products of inertia.
fn models() -> Vec<(String, RigidArm)> {
    let mut out = Vec::new();
    for d in [load("lab9"), load("orbit9")] {
        let p = PayloadParameters::from_description(&d, d.payload.mass).unwrap();
        out.push((d.name.clone(), RigidArm::new(&d, &p).unwrap()));
    }
    let d = skewed();
    let r = Rotation3::from_euler_angles(0.4, -0.2, 0.9);
    let principal = Matrix3::from_diagonal(&Vector3::new(0.004, 0.003, 0.0015));
    let ic = r.matrix() * principal * r.matrix().transpose();
    let p = PayloadParameters {
        mass: 0.8,
        com: [0.02, -0.01, 0.12],
        inertia: [
            [ic[(0, 0)], ic[(0, 1)], ic[(0, 2)]],
            [ic[(1, 0)], ic[(1, 1)], ic[(1, 2)]],
            [ic[(2, 0)], ic[(2, 1)], ic[(2, 2)]],
        ],
    };
    out.push((d.name.clone(), RigidArm::new(&d, &p).unwrap()));
    out
}

/// (q, q̇, v, a) random states.
fn states(seed: u64, count: usize) -> Vec<[JointVector; 4]> {
    let mut rng = Rng(seed);
    (0..count)
        .map(|_| {
            [
                rng.joints(std::f64::consts::PI),
                rng.joints(1.0),
                rng.joints(1.0),
                rng.joints(2.0),
            ]
        })
        .collect()
}

fn relative(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1.0f64, |s, x| s.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |e, (x, y)| e.max((x - y).abs()))
        / scale
}

/// The fourth-order central difference of f along t at 0.
fn derivative<T, F>(h: f64, mut f: F) -> T
where
    F: FnMut(f64) -> T,
    T: std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let (p1, m1, p2, m2) = (f(h), f(-h), f(2.0 * h), f(-2.0 * h));
    ((p1 - m1) * 8.0 + (m2 - p2)) * (1.0 / (12.0 * h))
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_with_armature_on_the_diagonal() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        for [q, ..] in states(1, 30) {
            let m = model.crba(&mut ws, &q);
            assert_eq!(m, m.transpose(), "{name}");
            assert!(m.cholesky().is_some(), "{name}: M not positive definite");
            let eigen = m.symmetric_eigenvalues();
            assert!(eigen.min() > 0.0, "{name}");
            // M's columns are RNEA's response to unit accelerations.
            let unit = |k| JointVector::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
            for k in 0..JOINTS {
                let column = model.rnea(&mut ws, &q, &JointVector::zeros(), &unit(k))
                    - model.generalized_gravity(&mut ws, &q);
                let col = m.column(k).into_owned();
                assert!(
                    relative(column.as_slice(), col.as_slice()) < 1e-12,
                    "{name}"
                );
            }
        }
    }
}

#[test]
fn kinetic_energy_is_the_bodies_plus_the_rotors() {
    // ½ q̇ᵀ M q̇ = Σ_b ½ V_bᵀ I_b V_b + Σ_i ½ N_i² J_rotor,i q̇_i², with the bodies'
    // inertias and velocities rebuilt here from the description.
    for (name, model) in models() {
        let description = describe(&name);
        let mut ws = Workspace::new();
        for [q, dq, ..] in states(12, 20) {
            let m = model.crba(&mut ws, &q);
            let (bodies, ee) = model.frame_placements(&mut ws, &q);
            let mut velocity = Motion::zeros();
            let mut energy = 0.0;
            for (i, (placement, body)) in bodies.iter().zip(&description.bodies).enumerate() {
                let axis = placement.rotation * Unit::new_normalize(Vector3::from(body.joint.axis));
                let origin = placement.translation.vector;
                velocity += motion(&origin.cross(&axis), &axis) * dq[i];
                let [ixx, iyy, izz, ixy, ixz, iyz] = body.inertial.inertia;
                let ic = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
                let com = Vector3::from(body.inertial.com);
                let mut inertia =
                    SpatialInertia::from_mass_com_inertia(body.inertial.mass, &com, &ic)
                        .transformed(placement);
                if i + 1 == JOINTS {
                    inertia += model.payload().spatial_inertia().transformed(&ee);
                }
                energy += 0.5 * velocity.dot(&inertia.apply(&velocity));
                energy += 0.5 * body.drive.reflected_inertia() * dq[i] * dq[i];
            }
            let quadratic = 0.5 * dq.dot(&(m * dq));
            assert!(
                (quadratic - energy).abs() <= 1e-12 * energy,
                "{name}: {quadratic} vs {energy}"
            );
        }
    }
}

#[test]
fn rnea_is_m_ddq_plus_c_dq_plus_g() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        for [q, dq, _, ddq] in states(2, 30) {
            let tau = model.rnea(&mut ws, &q, &dq, &ddq);
            let m = model.crba(&mut ws, &q);
            let c = model.coriolis_matrix(&mut ws, &q, &dq);
            let g = model.generalized_gravity(&mut ws, &q);
            let expected = m * ddq + c * dq + g;
            assert!(
                relative(tau.as_slice(), expected.as_slice()) < 1e-12,
                "{name}"
            );
        }
    }
}

#[test]
fn slotine_li_is_m_a_plus_c_v_plus_g_and_rnea_at_v_equal_dq() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        for [q, dq, v, a] in states(3, 30) {
            let tau = model.slotine_li(&mut ws, &q, &dq, &v, &a);
            let m = model.crba(&mut ws, &q);
            let c = model.coriolis_matrix(&mut ws, &q, &dq);
            let g = model.generalized_gravity(&mut ws, &q);
            let expected = m * a + c * v + g;
            assert!(
                relative(tau.as_slice(), expected.as_slice()) < 1e-12,
                "{name}"
            );
            let rnea = model.rnea(&mut ws, &q, &dq, &a);
            let at_dq = model.slotine_li(&mut ws, &q, &dq, &dq, &a);
            assert!(
                relative(at_dq.as_slice(), rnea.as_slice()) < 1e-13,
                "{name}"
            );
        }
    }
}

#[test]
fn m_dot_minus_2c_is_skew_symmetric() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        for [q, dq, ..] in states(4, 20) {
            let mut ws2 = Workspace::new();
            let m_dot: JointMatrix = derivative(1e-3, |t| model.crba(&mut ws2, &(q + dq * t)));
            let c = model.coriolis_matrix(&mut ws, &q, &dq);
            let n = m_dot - c * 2.0;
            let skew = (n + n.transpose()).amax() / model.crba(&mut ws, &q).amax();
            assert!(skew < 1e-8, "{name}: |N + Nᵀ| / |M| = {skew:e}");
            // and Ṁ = C + Cᵀ
            let sym = (m_dot - c - c.transpose()).amax() / m_dot.amax().max(1e-300);
            assert!(sym < 1e-8, "{name}: {sym:e}");
        }
    }
}

#[test]
fn coriolis_matrix_is_the_christoffel_one() {
    // C_ij = Σ_k ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j - ∂M_jk/∂q_i) q̇_k, with ∂M/∂q_k by finite
    // differences.
    for (name, model) in models() {
        let mut ws = Workspace::new();
        for [q, dq, ..] in states(5, 5) {
            let dm: Vec<JointMatrix> = (0..JOINTS)
                .map(|k| {
                    let e = JointVector::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
                    derivative(1e-3, |t| model.crba(&mut ws, &(q + e * t)))
                })
                .collect();
            let christoffel = JointMatrix::from_fn(|i, j| {
                (0..JOINTS)
                    .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * dq[k])
                    .sum()
            });
            let c = model.coriolis_matrix(&mut ws, &q, &dq);
            let err = (c - christoffel).amax() / model.crba(&mut ws, &q).amax();
            assert!(err < 1e-9, "{name}: {err:e}");
        }
    }
}

#[test]
fn gravity_is_the_gradient_of_the_potential_energy() {
    for (name, model) in models() {
        let description = describe(&name);
        let gravity = *model.gravity();
        // V(q) = -g · (Σ_i m_i c_i + m_p c_p), centres of mass in world coordinates.
        let mut ws = Workspace::new();
        let mut potential = |q: &JointVector| {
            let (bodies, ee) = model.frame_placements(&mut ws, q);
            let mut first_moment = Vector3::zeros();
            for (placement, body) in bodies.iter().zip(&description.bodies) {
                let com = placement.transform_point(&body.inertial.com.into());
                first_moment += com.coords * body.inertial.mass;
            }
            let p = model.payload();
            first_moment += ee.transform_point(&p.com_vector().into()).coords * p.mass;
            -gravity.dot(&first_moment)
        };
        for [q, ..] in states(6, 5) {
            let grad = JointVector::from_fn(|k, _| {
                let e = JointVector::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
                derivative(1e-3, |t| potential(&(q + e * t)))
            });
            let g = model.generalized_gravity(&mut Workspace::new(), &q);
            if gravity.norm() == 0.0 {
                assert_eq!(g, JointVector::zeros(), "{name}");
            } else {
                let err = (g - grad).amax() / g.amax();
                assert!(err < 1e-9, "{name}: {err:e}");
            }
        }
    }
}

#[test]
fn payload_regressor_reproduces_the_payload_torque() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        let theta = model.payload_parameters();
        let mut bare = model.clone();
        bare.set_payload(&PayloadParameters::none()).unwrap();
        for [q, dq, v, a] in states(7, 30) {
            let r = model.payload_regressor(&mut ws, &q, &dq, &v, &a);
            let full = model.slotine_li(&mut ws, &q, &dq, &v, &a);
            let rebuilt = r.without_payload + r.regressor * theta;
            assert!(
                relative(rebuilt.as_slice(), full.as_slice()) < 1e-10,
                "{name}"
            );
            let without = bare.slotine_li(&mut ws, &q, &dq, &v, &a);
            assert!(
                relative(r.without_payload.as_slice(), without.as_slice()) < 1e-13,
                "{name}"
            );
            // The regressor is the model's: independent of the payload the model carries.
            let r2 = bare.payload_regressor(&mut ws, &q, &dq, &v, &a);
            assert!(relative(r2.regressor.as_slice(), r.regressor.as_slice()) < 1e-14);
            // and it is linear: another payload, the same regressor.
            let other = PayloadParameters {
                mass: 3.0,
                com: [-0.05, 0.1, 0.2],
                inertia: [
                    [0.02, 0.001, 0.0],
                    [0.001, 0.03, 0.002],
                    [0.0, 0.002, 0.015],
                ],
            };
            let mut heavy = model.clone();
            heavy.set_payload(&other).unwrap();
            let expected = heavy.slotine_li(&mut ws, &q, &dq, &v, &a);
            let got = r.without_payload + r.regressor * other.dynamic_parameters();
            assert!(
                relative(got.as_slice(), expected.as_slice()) < 1e-10,
                "{name}"
            );
        }
    }
}

#[test]
fn jacobian_matches_finite_differences_of_forward_kinematics() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        for [q, ..] in states(8, 10) {
            let j = model.end_effector_jacobian(&mut ws, &q);
            let r0 = *model.forward_kinematics(&mut ws, &q).rotation.matrix();
            for k in 0..JOINTS {
                let e = JointVector::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
                let dp = derivative(1e-4, |t| model.end_effector_position(&mut ws, &(q + e * t)));
                let dr: Matrix3<f64> = derivative(1e-4, |t| {
                    *model
                        .forward_kinematics(&mut ws, &(q + e * t))
                        .rotation
                        .matrix()
                });
                // Ṙ Rᵀ = [ω]×
                let w = dr * r0.transpose();
                let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
                let col = j.column(k);
                let scale = 1.0 + dp.amax();
                assert!(
                    (col.fixed_rows::<3>(0) - dp).amax() / scale < 1e-10,
                    "{name}"
                );
                assert!((col.fixed_rows::<3>(3) - omega).amax() < 1e-10, "{name}");
            }
        }
    }
}

#[test]
fn jacobian_dot_times_velocity_matches_finite_differences() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        for [q, dq, ..] in states(9, 10) {
            let jdot = derivative(1e-4, |t| {
                model.end_effector_jacobian(&mut ws, &(q + dq * t))
            });
            let expected = jdot * dq;
            let got = model.jacobian_dot_times_velocity(&mut ws, &q, &dq);
            assert!(
                relative(got.as_slice(), expected.as_slice()) < 1e-9,
                "{name}"
            );
        }
    }
}

#[test]
fn forward_kinematics_at_zero_is_the_chain_of_origins() {
    let d = load("lab9");
    let model = RigidArm::new(&d, &PayloadParameters::none()).unwrap();
    let p = model.end_effector_position(&mut Workspace::new(), &JointVector::zeros());
    let reach: f64 =
        d.bodies.iter().map(|b| b.joint.origin[0]).sum::<f64>() + d.end_effector.origin[0];
    assert!((p.x - reach).abs() < 1e-15);
    let z: f64 = d.bodies.iter().map(|b| b.joint.origin[2]).sum::<f64>() + d.end_effector.origin[2];
    assert!((p.z - z).abs() < 1e-15);
}

#[test]
fn no_pose_puts_the_end_effector_beyond_the_reach_and_the_stretched_pose_comes_close() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        let reach = model.reach();
        // Joint 1's frame does not move with q: the end effector's distance from it.
        let joint1 = |ws: &mut Workspace, q: &JointVector| {
            model.forward_kinematics(ws, q);
            let base = ws.body_placements()[0].translation.vector;
            (ws.end_effector_placement().translation.vector - base).norm()
        };
        let mut largest = 0.0f64;
        for [q, ..] in states(7, 200) {
            let d = joint1(&mut ws, &q);
            assert!(
                d <= reach * (1.0 + 1e-12),
                "{name}: {d} m beyond the reach {reach} m"
            );
            largest = largest.max(d);
        }
        if name != "skewed" {
            // The shipped arms stretch along x at q = 0, up to the joints' offsets across it
            // (lab9: 1.49 of 1.58 m).
            let stretched = joint1(&mut ws, &JointVector::zeros());
            assert!(stretched > 0.9 * reach, "{name}: {stretched} of {reach} m");
        }
        assert!(largest > 0.3 * reach, "{name}: the poses did not spread");
    }
}

#[test]
fn position_ik_converges_to_reachable_targets() {
    let options = IkOptions::default();
    for (name, model) in models() {
        let mut ws = Workspace::new();
        let mut rng = Rng(10);
        let mut total_iterations = 0;
        for trial in 0..20 {
            let q_true = rng.joints(2.0);
            let target = model.end_effector_position(&mut ws, &q_true);
            // Starts near the solution, far from it, and the singular stretched pose.
            let q_start = match trial % 3 {
                0 => q_true + rng.joints(0.3),
                1 => rng.joints(2.0),
                _ => JointVector::zeros(),
            };
            let q_null = q_start;
            let solution = model
                .solve_position(&mut ws, &target, &q_start, &q_null, &options)
                .unwrap_or_else(|e| panic!("{name} trial {trial}: {e}"));
            let reached = model.end_effector_position(&mut ws, &solution.q);
            assert!(
                (reached - target).norm() <= 1e-10,
                "{name} trial {trial}: {:e}",
                (reached - target).norm()
            );
            assert!(solution.position_error <= 1e-10);
            assert!(
                solution.null_space_residual <= options.null_space_tolerance,
                "{name} trial {trial}: {solution:?}"
            );
            total_iterations += solution.iterations;
            // The null-space objective is reached: the projected gradient of ½|q - q0|²
            // vanishes at the solution.
            let j = model.position_jacobian(&mut ws, &solution.q);
            let exact = rigid_arm::damped_least_squares(&j, 0.0).unwrap();
            let gradient = exact.projector * (q_null - solution.q);
            assert!(
                gradient.amax() < 1e-6,
                "{name} trial {trial}: {:e}",
                gradient.amax()
            );
        }
        assert!(total_iterations < 20 * options.max_iterations);
    }
}

#[test]
fn position_ik_reports_unreachable_targets_and_bad_options() {
    let d = load("lab9");
    let model = RigidArm::new(&d, &PayloadParameters::none()).unwrap();
    let mut ws = Workspace::new();
    let q0 = JointVector::from_element(0.3);
    let far = Vector3::new(5.0, 0.0, 0.0);
    let options = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    match model.solve_position(&mut ws, &far, &q0, &q0, &options) {
        Err(IkError::NotConverged(best)) => {
            // The best pose stretches towards the target: the error is the distance beyond
            // the reach (about 1.49 m from the shoulder at z = 0.09 m).
            assert!(best.position_error > 3.0 && best.position_error < 3.6);
            let msg = IkError::NotConverged(best).to_string();
            assert!(msg.contains("did not converge"), "{msg}");
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
    // Without the null-space objective the restoration alone runs: a pose on the target.
    let near = model.end_effector_position(&mut ws, &JointVector::from_element(0.5));
    let position_only = IkOptions {
        null_space_gain: 0.0,
        ..IkOptions::default()
    };
    let solution = model
        .solve_position(&mut ws, &near, &q0, &q0, &position_only)
        .unwrap();
    assert!(solution.position_error <= 1e-10);
    assert!(solution.iterations < 20, "{solution:?}");
    let bad = IkOptions {
        damping: -1.0,
        ..IkOptions::default()
    };
    match model.solve_position(&mut ws, &far, &q0, &q0, &bad) {
        Err(IkError::InvalidInput(msg)) => assert!(msg.contains("damping"), "{msg}"),
        other => panic!("expected InvalidInput, got {other:?}"),
    }
    let nan = Vector3::new(f64::NAN, 0.0, 0.0);
    match model.solve_position(&mut ws, &nan, &q0, &q0, &options) {
        Err(IkError::InvalidInput(msg)) => assert!(msg.contains("target"), "{msg}"),
        other => panic!("expected InvalidInput, got {other:?}"),
    }
}

#[test]
fn dls_velocity_tracks_the_task_and_keeps_the_null_motion_out_of_it() {
    for (name, model) in models() {
        let mut ws = Workspace::new();
        let mut rng = Rng(11);
        for _ in 0..10 {
            let q = rng.joints(2.0);
            let task = Vector3::new(
                rng.uniform(-0.1, 0.1),
                rng.uniform(-0.1, 0.1),
                rng.uniform(-0.1, 0.1),
            );
            let null = rng.joints(0.5);
            let j = model.position_jacobian(&mut ws, &q);
            let sigma_min = (j * j.transpose()).symmetric_eigenvalues().min().sqrt();
            let damping = 1e-4 * sigma_min;
            let dq = model
                .dls_joint_velocity(&mut ws, &q, &task, &null, damping)
                .unwrap();
            // J q̇ = w up to O(λ²/σ²) (the damped projector leaks the same order of q̇_0).
            let leak = (damping / sigma_min).powi(2);
            let scale = task.amax() + (j * null).amax();
            assert!((j * dq - task).amax() <= 10.0 * leak * scale, "{name}");
            // Without a task the joint velocity is the null motion's projection.
            let only_null = model
                .dls_joint_velocity(&mut ws, &q, &Vector3::zeros(), &null, damping)
                .unwrap();
            assert!(
                (j * only_null).amax() <= 10.0 * leak * (j * null).amax(),
                "{name}"
            );
        }
        let err = model
            .dls_joint_velocity(
                &mut ws,
                &JointVector::zeros(),
                &Vector3::zeros(),
                &JointVector::zeros(),
                0.0,
            )
            .unwrap_err();
        assert!(err.contains("damping"), "{err}");
    }
}

#[test]
fn bad_inputs_are_refused_with_the_parameter_named() {
    let d = load("lab9");
    let mut p = PayloadParameters::from_description(&d, 0.5).unwrap();
    p.mass = f64::NAN;
    let err = RigidArm::new(&d, &p).unwrap_err();
    assert!(err.contains("lab9") && err.contains("payload"), "{err}");
    let err = PayloadParameters::from_description(&d, -1.0).unwrap_err();
    assert!(err.contains("payload mass"), "{err}");
    let mut bad = d.clone();
    bad.bodies[2].drive.gear_ratio = -1.0;
    let err = RigidArm::new(&bad, &PayloadParameters::none()).unwrap_err();
    assert!(err.contains("gear_ratio"), "{err}");
    let mut bad = d.clone();
    bad.bodies.pop();
    let err = RigidArm::new(&bad, &PayloadParameters::none()).unwrap_err();
    assert!(err.contains("bodies"), "{err}");
}

#[test]
fn model_records_its_description() {
    let d = load("orbit9");
    let model = RigidArm::new(&d, &PayloadParameters::none()).unwrap();
    assert_eq!(model.name(), "orbit9");
    assert_eq!(model.description_hash(), d.content_hash());
    assert_eq!(model.base_kind(), arm::BaseKind::FreeFloating);
    for (a, b) in model.armature().iter().zip(&d.bodies) {
        assert_eq!(*a, b.drive.reflected_inertia());
    }
    assert_eq!(
        model.payload_parameters(),
        rigid_arm::DynamicParameters::zeros()
    );
}
