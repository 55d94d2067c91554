//! A step of the plant allocates nothing: `fmi2DoStep` (the layer's instance and the model's
//! `do_step`, after initialization) is counted by a counting global allocator, on both
//! shipped arms, compliant and rigid joints, on the KKT path, and so is the constraint
//! projection a step runs when the drift passes its trigger. The null-space path is left
//! out: its SVD allocates (it is the fallback for rank-deficient Jacobians only).

use flex_arm_plant::driver::{self, Driver};
use fmi2::driver::counting::{allocations, Counting};

#[global_allocator]
static COUNTING: Counting = Counting;

/// An initialized plant with the given parameters, moving.
fn plant(arm: &str, solver: &str, rigid_joints: bool) -> Driver {
    let mut d = driver::with_shipped_arms().unwrap();
    d.set_string("arm", arm).unwrap();
    d.set_string("solver", solver).unwrap();
    d.set_boolean("rigid_joints", rigid_joints).unwrap();
    d.set_reals(&[("dq0[1]", 0.05), ("dq0[4]", -0.05), ("q0[2]", 0.3)])
        .unwrap();
    d.initialize().unwrap();
    d
}

#[test]
fn a_step_allocates_nothing() {
    for arm in ["orbit9", "lab9"] {
        for (solver, rigid_joints) in [("kkt", false), ("auto", false), ("kkt", true)] {
            let mut d = plant(arm, solver, rigid_joints);
            let counted = d
                .allocations_of_steps(20, 1e-3, |d, step| {
                    // A new current command keeps the integrator's first stage (its lag
                    // rates are recomputed); a new wrench makes it evaluate the first stage
                    // again.
                    let value = 0.1 * step as f64;
                    d.set_reals(&[("i_cmd[2]", value)])?;
                    if step % 5 == 0 {
                        d.set_reals(&[("F_ee[3]", -value)])?;
                    }
                    Ok(())
                })
                .unwrap();
            assert_eq!(
                counted, 0,
                "{arm}, solver {solver}, rigid_joints {rigid_joints}: 20 steps allocated {counted} times"
            );
            let violation = d.vr("constraint_violation").unwrap();
            let mut value = [f64::NAN];
            d.get_reals(&[violation], &mut value).unwrap();
            assert!(value[0] < 1e-9, "{arm}: constraint violation {}", value[0]);
        }
    }
}

/// The projection onto the constraint manifold, which a step runs when the drift passes its
/// trigger (rarely, so the steps above may not meet it): from a state pushed off the
/// manifold, with the buffers of the dynamics.
#[test]
fn the_projection_allocates_nothing() {
    use multibody::kinematics::Placement;
    use multibody::{ArmModel, ModelOptions};
    for arm in ["orbit9", "lab9"] {
        let description =
            arm::ArmDescription::load(arm, Some(&arm::shipped_dir().join(".."))).unwrap();
        let model = ArmModel::new(
            &description,
            ModelOptions::default(),
            &multibody::beam::CLAMPED_FREE,
        )
        .unwrap();
        let placement = Placement {
            joint_angle: vec![0.3, 0.5, -0.2, 0.4, 0.1, 0.7, -0.5, 0.2, 0.9],
            joint_rate: vec![0.2; 9],
            ..Placement::default()
        };
        let mut c = model.place(&placement).unwrap();
        for (k, x) in c.position.iter_mut().enumerate() {
            *x += 1e-7 * ((k % 7) as f64 - 3.0);
        }
        for (k, v) in c.velocity.iter_mut().enumerate() {
            *v += 1e-5 * ((k % 5) as f64 - 2.0);
        }
        let mut ws = model.workspace();
        let before = allocations();
        let residual = model
            .project_with(&mut ws, &mut c, &placement.joint_angle, 1e-12)
            .unwrap();
        let counted = allocations() - before;
        assert_eq!(
            counted, 0,
            "{arm}: the projection allocated {counted} times"
        );
        assert!(residual <= 1e-12, "{arm}: residual {residual:e}");
    }
}

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![1.0f64; 10]);
    assert_eq!(allocations() - before, 1);
    drop(v);
}
