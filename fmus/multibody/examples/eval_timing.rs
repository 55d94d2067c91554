//! Times one evaluation of the dynamics (a quick look while optimising; the benchmark
//! proper is scripts/bench).
use arm::ArmDescription;
use multibody::integrate::STABILIZATION;
use multibody::kinematics::Placement;
use multibody::{ArmModel, Loads, ModelOptions, Solver};
fn main() {
    for (name, rigid) in [("orbit9", false), ("lab9", false), ("lab9", true)] {
        let d = ArmDescription::load(name, Some(&arm::shipped_dir().join(".."))).unwrap();
        let model = ArmModel::new(
            &d,
            ModelOptions {
                payload_mass: 1.0,
                rigid_joints: rigid,
                ..ModelOptions::default()
            },
            &multibody::beam::BeamModes,
        )
        .unwrap();
        let p = Placement {
            joint_angle: vec![0.3, 0.5, -0.2, 0.4, 0.1, 0.7, -0.5, 0.2, 0.9],
            joint_rate: vec![0.2; 9],
            ..Placement::default()
        };
        let c = model.place(&p).unwrap();
        let loads = Loads {
            motor_current: vec![0.5; 9],
            ..Loads::default()
        };
        let n = 2000;
        let t = std::time::Instant::now();
        for _ in 0..n {
            std::hint::black_box(
                model
                    .evaluate(&c, &loads, &p.joint_angle, Solver::Kkt, STABILIZATION)
                    .unwrap(),
            );
        }
        println!(
            "{name} rigid_joints={rigid}: {:.1} us per evaluation",
            t.elapsed().as_secs_f64() / n as f64 * 1e6
        );
    }
}
