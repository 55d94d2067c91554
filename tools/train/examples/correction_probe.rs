//! How well the RBF-BP network learns the flexible arm's correction as a function of the
//! rigid reference state, the design issue 12 asks for in place of the task family:
//! `correction_probe <arm> <training samples> <epochs> <pose half-width rad> <q̈ bound rad/s²>
//! [<RBF units> <hidden units>]` (48 and 40 by default, the shipped network's).
//!
//! Samples: q_r uniform in the box of the start pose ± the half-width, q̈ uniform within
//! the bound, q̇ = 0. Targets, from the trainer's quasi-static inverse model
//! (`SampleGenerator::corrected`, the correction of the shipped network's samples): the joint
//! offset Δq that puts the deflected arm's end effector where the rigid model puts it at
//! q_r (the null space kept at q_r), and the torque the rigid model misses there, τ_flex −
//! τ_rigid at the corrected motion. Prints the sampling and training times and the mean
//! relative error (by each output's range) on the training set and on a quarter as many
//! held-out samples.
use arm::ArmDescription;
use rbf_bp::{Samples, Xoshiro256StarStar};
use rigid_arm::JointVector;
use std::time::Instant;
use train::SampleGenerator;

const JOINTS: usize = 9;

fn argument<T: std::str::FromStr>(k: usize, default: T) -> T {
    std::env::args()
        .nth(k)
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// `count` samples; the ones whose correction does not converge are skipped and counted.
fn samples(
    generator: &SampleGenerator,
    count: usize,
    half_width: f64,
    acceleration: f64,
    rng: &mut Xoshiro256StarStar,
) -> Result<(Samples, usize), String> {
    let model = &generator.model;
    let start = JointVector::from_column_slice(&train::START_POSE);
    let rest = JointVector::zeros();
    let mut out = Samples::new(2 * JOINTS, 2 * JOINTS).map_err(|e| e.to_string())?;
    let mut ws = model.rigid.workspace();
    let mut linearization = None;
    let mut skipped = 0;
    while out.len() < count {
        let q_r = start + JointVector::from_fn(|_, _| rng.uniform(-half_width, half_width));
        let ddq = JointVector::from_fn(|_, _| rng.uniform(-acceleration, acceleration));
        let target = model.rigid.end_effector_position(&mut ws, &q_r);
        let Ok((q, state)) =
            generator.corrected(&q_r, &target, &q_r, &rest, &ddq, &mut linearization)
        else {
            skipped += 1;
            continue;
        };
        let torque = state.torque - model.rigid.rnea(&mut ws, &q, &rest, &ddq);
        let input: Vec<f64> = q_r.iter().chain(ddq.iter()).copied().collect();
        let target: Vec<f64> = (q - q_r).iter().chain(torque.iter()).copied().collect();
        out.push(&input, &target).map_err(|e| e.to_string())?;
    }
    Ok((out, skipped))
}

fn main() -> Result<(), String> {
    let arm: String = argument(1, "lab9".to_string());
    let count: usize = argument(2, 2000);
    let epochs: usize = argument(3, 500);
    let half_width: f64 = argument(4, 0.3);
    let acceleration: f64 = argument(5, 1.0);
    let rbf_units: usize = argument(6, 48);
    let hidden_units: usize = argument(7, 40);
    let description =
        ArmDescription::load(&arm, arm::shipped_dir().parent()).map_err(|e| e.to_string())?;
    let generator = SampleGenerator::new(&description, train::task_family(&arm))?;
    let mut rng = Xoshiro256StarStar::from_seed(7);
    let started = Instant::now();
    let (training, skipped) = samples(&generator, count, half_width, acceleration, &mut rng)?;
    let (held_out, skipped_held_out) =
        samples(&generator, count / 4, half_width, acceleration, &mut rng)?;
    println!(
        "{arm}: {} + {} samples in {:.1} s; {} skipped, their correction not converging",
        training.len(),
        held_out.len(),
        started.elapsed().as_secs_f64(),
        skipped + skipped_held_out
    );
    let mut low = [f64::INFINITY; 2 * JOINTS];
    let mut high = [f64::NEG_INFINITY; 2 * JOINTS];
    for (_, y) in training.iter() {
        for (m, value) in y.iter().enumerate() {
            low[m] = low[m].min(*value);
            high[m] = high[m].max(*value);
        }
    }
    let ranges: Vec<String> = low
        .iter()
        .zip(&high)
        .map(|(l, h)| format!("{:.2e}", h - l))
        .collect();
    println!("ranges of the offsets (rad) and torques (N m): {ranges:?}");
    let architecture = rbf_bp::Architecture {
        inputs: 2 * JOINTS,
        rbf_units,
        hidden_units,
        outputs: 2 * JOINTS,
    };
    let config = rbf_bp::TrainingConfig {
        seed: 1,
        max_epochs: epochs,
        target_sse: 1e-6,
        learning_rate: 0.5,
        final_learning_rate_fraction: 0.05,
        momentum: 0.9,
        batch_size: Some(16),
        ..rbf_bp::TrainingConfig::default()
    };
    let started = Instant::now();
    let trained =
        rbf_bp::train(architecture, &training, &config, |_, _| {}).map_err(|e| e.to_string())?;
    println!("trained in {:.1} s", started.elapsed().as_secs_f64());
    let mut ws = trained.network.workspace();
    let mut y = [0.0; 2 * JOINTS];
    for (name, set) in [("training", &training), ("held-out", &held_out)] {
        let (mut sum, mut by_group, mut largest) = (0.0, [0.0; 2], 0.0f64);
        let mut counted = [0usize; 2];
        for (x, t) in set.iter() {
            trained
                .network
                .forward(&mut ws, x, &mut y)
                .map_err(|e| e.to_string())?;
            for m in 0..2 * JOINTS {
                let range = high[m] - low[m];
                // an output that does not move (the last joint's offset) has no scale
                if range <= 1e-12 {
                    continue;
                }
                let error = (y[m] - t[m]).abs() / range;
                sum += error;
                by_group[m / JOINTS] += error;
                counted[m / JOINTS] += 1;
                largest = largest.max(error);
            }
        }
        let n = (counted[0] + counted[1]) as f64;
        println!(
            "{name}: mean relative error {:.3} % (offsets {:.3} %, torques {:.3} %), largest {:.2} %",
            100.0 * sum / n,
            100.0 * by_group[0] / counted[0] as f64,
            100.0 * by_group[1] / counted[1] as f64,
            100.0 * largest
        );
    }
    Ok(())
}
