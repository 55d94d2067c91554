//! The flexible quasi-static inverse model against independent references: in the rigid
//! limit (no modes) its torques equal the controller's rigid-body inverse dynamics on the
//! arm's base (`rigid_arm`'s RNEA, or its free-floating inverse dynamics on orbit9's
//! floating base, both checked against Pinocchio), and on the flexible lab9 it finds the gravity sag
//! that the rigid model cannot see. (That the corrected joint path puts the deflected end
//! effector on the path is checked by `train` itself, sample by sample, to 1e-8 m.)

use arm::ArmDescription;
use multibody::ModelOptions;
use rigid_arm::JointVector;
use train::inverse_model::FlexibleInverseModel;
use train::START_POSE;

fn description(name: &str) -> ArmDescription {
    ArmDescription::load(name, arm::shipped_dir().parent()).expect("shipped description")
}

/// A deterministic spread of states (a small LCG, not the code under test).
fn states(count: usize) -> Vec<(JointVector, JointVector, JointVector)> {
    let mut seed: u64 = 12345;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    (0..count)
        .map(|_| {
            let q = JointVector::from_fn(|i, _| START_POSE[i] + 0.5 * next());
            let dq = JointVector::from_fn(|_, _| 0.3 * next());
            let ddq = JointVector::from_fn(|_, _| 0.5 * next());
            (q, dq, ddq)
        })
        .collect()
}

#[test]
fn without_modes_the_torques_equal_the_rigid_inverse_dynamics_on_the_arms_base() {
    // Every shipped arm on a fixed base against the RNEA, and orbit9 on its free-floating
    // base against the free-floating inverse dynamics at zero momentum (`rigid_arm`, run
    // forwards through Pinocchio's ABA in tests/test_rigid_floating.py): the plant's
    // multibody model, with the base at the rigid model's momentum-conserving twist and
    // free to accelerate, needs the same torques.
    let cases = arm::SHIPPED.iter().map(|name| {
        let mut fixed = description(name);
        fixed.base.kind = arm::BaseKind::Fixed;
        (name.to_string(), fixed)
    });
    let floating = std::iter::once(("orbit9 (free-floating)".to_string(), description("orbit9")));
    for (name, arm) in cases.chain(floating) {
        let options = ModelOptions {
            payload_mass: arm.payload.mass,
            modes_per_direction: 0,
            rigid_joints: true,
            friction: false,
            ..ModelOptions::default()
        };
        let model =
            FlexibleInverseModel::with_options(&arm, options, &multibody::beam::CLAMPED_FREE)
                .expect("model");
        assert_eq!(model.modal_count(), 0);
        assert_eq!(
            model.floating.is_some(),
            arm.base.kind == arm::BaseKind::FreeFloating
        );
        let mut ws = model.rigid.workspace();
        for (q, dq, ddq) in states(10) {
            let state = model
                .quasi_static(&q, &dq, &ddq, None, &mut None)
                .expect("solve");
            let rigid = model.rigid_torque(&q, &dq, &ddq);
            let scale = rigid.amax().max(1.0);
            assert!(
                (state.torque - rigid).amax() <= 1e-7 * scale,
                "{name}: flexible-model torque {:?} vs rigid {:?}",
                state.torque.as_slice(),
                rigid.as_slice()
            );
            if model.floating.is_some() {
                // The held base's torques differ: the comparison is not of the same thing.
                let held = model.rigid.rnea(&mut ws, &q, &dq, &ddq);
                assert!((held - rigid).amax() > 1e-2 * scale, "{name}");
            }
            let ee = model.rigid.end_effector_position(&mut ws, &q);
            assert!((state.end_effector - ee).norm() < 1e-9);
        }
    }
}

#[test]
fn the_booms_of_lab9_sag_under_gravity_by_centimetres() {
    let arm = description("lab9");
    let model = FlexibleInverseModel::new(&arm, &multibody::beam::CLAMPED_FREE).expect("model");
    let q = JointVector::from_column_slice(&START_POSE);
    let zero = JointVector::zeros();
    let state = model
        .quasi_static(&q, &zero, &zero, None, &mut None)
        .expect("static solve");
    let mut ws = model.rigid.workspace();
    let rigid_ee = model.rigid.end_effector_position(&mut ws, &q);
    let sag = state.end_effector - rigid_ee;
    // Gravity is along -z: the end effector drops, by centimetres on these thin tubes
    // (boom tip deflection g / ω₁² of about 6 mm, amplified by the boom's end slope over
    // the outer arm), and hardly moves sideways.
    assert!(sag[2] < -0.01 && sag[2] > -0.1, "sag {:?}", sag.as_slice());
    assert!(sag[1].abs() < 1e-6, "sideways sag {:?}", sag.as_slice());
    // The static torques differ from the rigid gravity torques only by what the deflection
    // changes: a few per cent at the shoulder.
    let gravity = model.rigid.generalized_gravity(&mut ws, &q);
    assert!((state.torque[1] - gravity[1]).abs() < 0.05 * gravity[1].abs());
    assert!(state.modal.iter().any(|x| x.abs() > 0.0));
}
