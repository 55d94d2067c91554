//! The reference generator on a free-floating arm (orbit9): the base pose it carries obeys
//! momentum conservation, the end effector it plans is on the task, and its acceleration
//! bound holds.

use adaptive_control::reference::{
    ReferenceGenerator, ReferenceMotion, ReferenceParameters, Scenario,
};
use adaptive_control::{ArmModel, BasePose};
use arm::ArmDescription;
use nalgebra::Vector3;
use rigid_arm::{FloatingArm, JointVector, PayloadParameters, Workspace};

const START_POSE: [f64; 9] = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0];
const STEP: f64 = 1e-3;

fn orbit9() -> FloatingArm {
    let description = ArmDescription::load("orbit9", Some(&arm::shipped_dir().join(".."))).unwrap();
    let payload =
        PayloadParameters::from_description(&description, description.payload.mass).unwrap();
    FloatingArm::new(&description, &payload).unwrap()
}

fn generator(scenario: Scenario, max_acceleration: JointVector) -> ReferenceGenerator {
    ReferenceGenerator::new(
        scenario,
        ReferenceParameters {
            amplitude: 0.2,
            period: 20.0,
            null_amplitude: 0.02,
            ik_gain: 20.0,
            null_gain: 20.0,
            damping: 1e-2,
            max_acceleration,
        },
    )
    .unwrap()
}

/// One step of `generator`'s reference on orbit9's free-floating base; how far the end
/// effector it plans is from the task then.
fn step(
    generator: &ReferenceGenerator,
    motion: &mut ReferenceMotion,
    floating: &FloatingArm,
    ws: &mut Workspace,
) -> f64 {
    let none = Vector3::zeros();
    generator
        .advance(
            motion,
            ArmModel::FreeFloating(floating),
            ws,
            STEP,
            (&none, &none),
        )
        .unwrap();
    let config = motion.base.configuration(&motion.q);
    let x = floating
        .end_effector_placement(ws, &config)
        .translation
        .vector;
    let (x_d, _) = generator.desired(motion, motion.time, (&none, &none));
    (x - x_d).norm()
}

/// What 20 s of `scenario` on orbit9 shows: the largest drift of the system's centre of
/// mass under the carried base pose, the largest motion of the centre of mass had the base
/// stayed put, and the largest distance of the planned end effector from the task.
fn run(scenario: Scenario) -> (f64, f64, f64) {
    let floating = orbit9();
    let mut ws = floating.arm().workspace();
    let generator = generator(scenario, JointVector::zeros());
    let q0 = JointVector::from_column_slice(&START_POSE);
    let mut motion = generator.start(floating.arm(), &mut ws, &q0);
    let com0 = floating.centre_of_mass(&mut ws, &motion.base.configuration(&q0));
    let (mut drift, mut fixed_motion, mut off_task) = (0.0_f64, 0.0_f64, 0.0_f64);
    for _ in 0..20_000 {
        off_task = off_task.max(step(&generator, &mut motion, &floating, &mut ws));
        let config = motion.base.configuration(&motion.q);
        drift = drift.max((floating.centre_of_mass(&mut ws, &config) - com0).norm());
        let still = BasePose::default().configuration(&motion.q);
        fixed_motion = fixed_motion.max((floating.centre_of_mass(&mut ws, &still) - com0).norm());
    }
    (drift, fixed_motion, off_task)
}

#[test]
fn the_carried_base_keeps_the_centre_of_mass_and_the_end_effector_stays_on_the_task() {
    for scenario in [Scenario::Track, Scenario::Hold] {
        let (drift, fixed_motion, off_task) = run(scenario);
        println!(
            "orbit9 {scenario:?}: centre of mass drift {drift:.2e} m (base held still: it would move {fixed_motion:.2e} m), end effector off the task by {off_task:.2e} m"
        );
        // Nothing acts on the system, so its centre of mass stays where it was: the base's
        // translation carries the arm's reaction. The explicit steps leave an error of the
        // order of the step (first order), far below what holding the base still would move.
        assert!(
            drift < 1e-3 * fixed_motion,
            "{scenario:?}: the centre of mass drifts by {drift:.2e} m ({fixed_motion:.2e} m with the base still)"
        );
        // The closed-loop IK on the generalized Jacobian: the planned end effector (where the
        // joints put it on the base they have moved) follows the task to within the damped
        // least squares' bias, not the base reaction's tens of millimetres.
        assert!(
            off_task < 1e-4,
            "{scenario:?}: {off_task:.2e} m off the task"
        );
    }
}

#[test]
fn the_reference_accelerates_within_its_bound_and_catches_up_with_the_task() {
    let floating = orbit9();
    let mut ws = floating.arm().workspace();
    let bound = JointVector::from_column_slice(&[0.09, 0.066, 0.3, 0.12, 0.16, 3.3, 1.6, 2.3, 3.8]);
    let q0 = JointVector::from_column_slice(&START_POSE);
    let mut first_step = [0.0; 2];
    let mut caught_up = 0.0_f64;
    for (k, max_acceleration) in [JointVector::zeros(), bound].into_iter().enumerate() {
        let generator = generator(Scenario::Track, max_acceleration);
        let mut motion = generator.start(floating.arm(), &mut ws, &q0);
        for n in 0..10_000 {
            let off_task = step(&generator, &mut motion, &floating, &mut ws);
            let share = motion.ddq.component_div(&bound).amax();
            if n == 0 {
                first_step[k] = share;
            }
            if k == 1 {
                assert!(
                    share <= 1.0 + 1e-12,
                    "step {n}: an acceleration {share} times its bound"
                );
                if motion.time >= 5.0 {
                    caught_up = caught_up.max(off_task);
                }
            }
        }
    }
    println!(
        "first step's acceleration: {:.1} times the bound unbounded, {:.3} bounded; after 5 s the bounded reference is {caught_up:.2e} m off the task",
        first_step[0], first_step[1]
    );
    // The task starts at full speed from rest: unbounded, the IK asks for the whole rate
    // in one step.
    assert!(first_step[0] > 100.0, "{first_step:?}");
    assert!(caught_up < 1e-4, "{caught_up:.2e} m off the task after 5 s");
}

#[test]
fn a_base_pose_that_is_not_one_is_refused() {
    let mut pose = BasePose::default();
    assert!(pose.check().is_ok());
    pose.orientation = nalgebra::Unit::new_unchecked(nalgebra::Quaternion::new(2.0, 0.0, 0.0, 0.0));
    assert!(pose.check().unwrap_err().contains("norm 2"));
    pose = BasePose::default();
    pose.position.x = f64::NAN;
    assert!(pose.check().unwrap_err().contains("not finite"));
}
