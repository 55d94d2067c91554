//! The samples and the training of mode `nn_correction`'s network
//! (`nn_adaptive_ctrl::correction`): the flexible arm's correction over a domain of states
//! instead of the task family of [`crate::SampleGenerator`].
//!
//! Over the arm's declared domain ([`domain`]: joint angles in a box around the start
//! pose, rates and accelerations within bounds), seeded and uniform:
//!
//! 1. a rigid reference state: q_r in the box, q̇_r and q̈_r within their bounds;
//! 2. the flexible correction ([`crate::corrected`], the task-family samples' correction):
//!    at q, the plant's model gives the quasi-static deflection of the booms under gravity
//!    and the inertial loads of the motion (centrifugal and Coriolis loads of q̇ included),
//!    and the end effector of the deflected arm; q is corrected by IK onto x_r − (sag), with
//!    the null space drawn to q_r, until the deflected end effector is where the rigid model
//!    puts it at q_r (to 1e-8 m): Δq = q − q_r;
//! 3. the torque the rigid model misses: the quasi-static flexible model's joint torques
//!    at the corrected motion minus the rigid model's inverse dynamics there.
//!
//! The input is `nn_adaptive_ctrl::correction::network_input(q_r, q̇_r, q̈_r)`, the target
//! `Correction { Δq, Δτ }`. The samples come in chunks, each from its own seeded generator,
//! so they are the same whatever the number of threads that compute them.

use crate::inverse_model::{FlexibleInverseModel, Linearization};
use crate::{corrected, START_POSE};
use arm::ArmDescription;
use nn_adaptive_ctrl::correction::{
    basis, input_names, network_input, output_names, Correction, CorrectionNetwork, Degrees,
    Domain, TrainingMetadata, INPUTS, OUTPUTS,
};
use nn_adaptive_ctrl::JOINTS;
use rbf_bp::{Samples, Xoshiro256StarStar};
use rigid_arm::JointVector;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The domain the shipped network of `arm` is trained on: +-0.3 rad around the start pose
/// on both arms; rates up to 0.5 rad/s and accelerations up to 1 rad/s^2 on lab9 (its
/// `hold` at 0.2 rad and 4 s needs 0.3 and 0.5), 0.02 rad/s and 0.02 rad/s^2 on orbit9 (a
/// 15 m arm whose 1500 N m joints move it at periods of 10 s and more; systems/flexarm.toml
/// runs 0.02 rad and 0.2 m at 20 s).
pub fn domain(arm: &str) -> Domain {
    let (rate_bound, acceleration_bound) = match arm {
        "orbit9" => (0.02, 0.02),
        _ => (0.5, 1.0),
    };
    Domain {
        start_pose: START_POSE,
        pose_half_width: 0.3,
        rate_bound,
        acceleration_bound,
    }
}

/// Samples per seeded chunk.
const CHUNK: usize = 100;

/// A chunk's inputs and targets, and how many states were drawn again.
type Chunk = (Vec<[f64; INPUTS]>, Vec<[f64; OUTPUTS]>, usize);

/// The sample generator of one arm's correction network.
pub struct CorrectionSampler {
    pub model: FlexibleInverseModel,
    pub domain: Domain,
}

impl CorrectionSampler {
    pub fn new(description: &ArmDescription, domain: Domain) -> Result<Self, String> {
        domain.validate()?;
        Ok(Self {
            model: FlexibleInverseModel::new(description, &multibody::beam::CLAMPED_FREE)?,
            domain,
        })
    }

    /// The correction at the rigid reference state (`q_r`, `dq_r`, `ddq_r`).
    pub fn correction(
        &self,
        q_r: &JointVector,
        dq_r: &JointVector,
        ddq_r: &JointVector,
        linearization: &mut Option<Linearization>,
    ) -> Result<Correction, String> {
        let model = &self.model;
        let mut ws = model.rigid.workspace();
        let target = model.rigid.end_effector_position(&mut ws, q_r);
        let (q, state) = corrected(model, q_r, &target, q_r, dq_r, ddq_r, linearization)?;
        Ok(Correction {
            q_offset: q - q_r,
            torque: state.torque - model.rigid_torque(&q, dq_r, ddq_r),
        })
    }

    /// One chunk's samples from its own generator; states whose correction does not
    /// converge are drawn again and counted.
    fn chunk(&self, seed: u64, count: usize) -> Result<Chunk, String> {
        let domain = &self.domain;
        let mut rng = Xoshiro256StarStar::from_seed(seed);
        let start = JointVector::from_column_slice(&domain.start_pose);
        let (w, v, a) = (
            domain.pose_half_width,
            domain.rate_bound,
            domain.acceleration_bound,
        );
        let mut linearization = None;
        let (mut inputs, mut targets, mut skipped) = (Vec::new(), Vec::new(), 0);
        while inputs.len() < count {
            let q_r = start + JointVector::from_fn(|_, _| rng.uniform(-w, w));
            let dq_r = JointVector::from_fn(|_, _| rng.uniform(-v, v));
            let ddq_r = JointVector::from_fn(|_, _| rng.uniform(-a, a));
            match self.correction(&q_r, &dq_r, &ddq_r, &mut linearization) {
                Ok(c) => {
                    inputs.push(network_input(&q_r, &dq_r, &ddq_r));
                    targets.push(c.to_outputs());
                }
                Err(_) if skipped < 10 * count => skipped += 1,
                Err(e) => return Err(e),
            }
        }
        Ok((inputs, targets, skipped))
    }

    /// `count` samples of the domain from `seed`, computed on `threads` threads;
    /// `on_progress` is called with the number of samples done. Returns the samples and how
    /// many states were drawn again because their correction did not converge.
    pub fn generate(
        &self,
        count: usize,
        seed: u64,
        threads: usize,
        on_progress: impl Fn(usize) + Sync,
    ) -> Result<(Samples, usize), String> {
        let chunks = count.div_ceil(CHUNK);
        let next = AtomicUsize::new(0);
        let done = AtomicUsize::new(0);
        let results: Mutex<Vec<Option<Result<Chunk, String>>>> =
            Mutex::new((0..chunks).map(|_| None).collect());
        std::thread::scope(|scope| {
            for _ in 0..threads.max(1) {
                scope.spawn(|| loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= chunks {
                        break;
                    }
                    let size = CHUNK.min(count - k * CHUNK);
                    let chunk_seed = seed
                        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                        .wrapping_add(k as u64);
                    let result = self.chunk(chunk_seed, size);
                    on_progress(done.fetch_add(size, Ordering::Relaxed) + size);
                    let mut slots = results.lock().unwrap_or_else(|e| e.into_inner());
                    slots[k] = Some(result);
                });
            }
        });
        let mut samples = empty_samples();
        let mut skipped = 0;
        for slot in results.into_inner().unwrap_or_else(|e| e.into_inner()) {
            let (inputs, targets, s) = slot.ok_or("a sample thread stopped early")??;
            skipped += s;
            for (x, t) in inputs.iter().zip(&targets) {
                samples.push(x, t).map_err(|e| e.to_string())?;
            }
        }
        Ok((samples, skipped))
    }
}

/// The number of threads to generate samples on: the machine's.
pub fn sample_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// An empty sample set of the network's dimensions.
pub fn empty_samples() -> Samples {
    Samples::new(INPUTS, OUTPUTS).expect("non-zero dimensions")
}

/// The smallest and largest value of each output over `samples`.
pub fn target_range(samples: &Samples) -> (Vec<f64>, Vec<f64>) {
    crate::column_ranges(OUTPUTS, samples.iter().map(|(_, target)| target))
}

/// Errors of a network on samples, relative to each output's range over the TRAINING set
/// (`range_min`, `range_max`: [`target_range`] of the training samples, stored in the
/// weights' metadata): the mean over samples and outputs of |y − t| / range, the same for
/// the offsets and the torques, and the largest with its sample and output. Relative to the
/// range, not to the value, since the corrections pass through zero. An output that does
/// not move over the domain (range below 1e-12) has no scale and is left out.
#[derive(Clone, Debug, PartialEq)]
pub struct RelativeError {
    pub mean: f64,
    /// Offsets, torques.
    pub by_group: [f64; 2],
    pub max: f64,
    /// The sample and the output (0-based) of the largest error.
    pub worst: (usize, usize),
}

pub fn relative_error(
    network: &CorrectionNetwork,
    samples: &Samples,
    range_min: &[f64],
    range_max: &[f64],
) -> Result<RelativeError, String> {
    let mut workspace = network.workspace();
    let (mut sum, mut by_group, mut counted) = (0.0, [0.0; 2], [0usize; 2]);
    let (mut max, mut worst) = (0.0f64, (0, 0));
    for (k, (input, target)) in samples.iter().enumerate() {
        let part = |p: usize| JointVector::from_column_slice(&input[p * JOINTS..(p + 1) * JOINTS]);
        let output = network
            .evaluate(&mut workspace, &part(0), &part(1), &part(2))?
            .to_outputs();
        for m in 0..OUTPUTS {
            let range = range_max[m] - range_min[m];
            if range <= 1e-12 {
                continue;
            }
            let error = (output[m] - target[m]).abs() / range;
            sum += error;
            by_group[m / JOINTS] += error;
            counted[m / JOINTS] += 1;
            if error > max {
                (max, worst) = (error, (k, m));
            }
        }
    }
    Ok(RelativeError {
        mean: sum / (counted[0] + counted[1]).max(1) as f64,
        by_group: [0, 1].map(|g| by_group[g] / counted[g].max(1) as f64),
        max,
        worst,
    })
}

/// The degrees of the shipped correction of `arm` (measured on held-out samples,
/// docs/controller.md): lab9's rates need coefficients of degree 2 in q (the centrifugal
/// loads of its 0.5 rad/s), orbit9's slow joints do with degree 1; without gravity
/// orbit9's torque correction is led by the products of its accelerations (an inertial load
/// times the deflection it makes), whose coefficients need degree 2 (0.73 % held-out
/// error of the torques with degree 1, 0.26 % with 2).
pub fn degrees(arm: &str) -> Degrees {
    match arm {
        "orbit9" => Degrees {
            pose: 4,
            acceleration: 3,
            rate_pairs: 1,
            acceleration_pairs: 2,
        },
        _ => Degrees {
            pose: 4,
            acceleration: 3,
            rate_pairs: 2,
            acceleration_pairs: 1,
        },
    }
}

/// The basis, sample counts and fit of the shipped correction networks.
#[derive(Clone, Debug, PartialEq)]
pub struct CorrectionSettings {
    /// `None`: the arm's [`degrees`].
    pub degrees: Option<Degrees>,
    pub training_samples: usize,
    pub held_out_samples: usize,
    /// Seed of the samples.
    pub sample_seed: u64,
    pub fit: functional_link::FitOptions,
}

/// The seed of the held-out samples, never that of training samples.
pub fn held_out_seed(sample_seed: u64) -> u64 {
    sample_seed ^ 0x5EED_0F0D_DBA5_E000
}

impl Default for CorrectionSettings {
    fn default() -> Self {
        Self {
            degrees: None,
            training_samples: 64000,
            held_out_samples: 4000,
            sample_seed: 7,
            fit: functional_link::FitOptions::default(),
        }
    }
}

/// Fits the correction to `samples` over `domain` for `description`, with `settings`'
/// degrees or else the arm's ([`degrees`]): the weights file (with
/// the description's content hash, the layout's names, the domain, the degrees and the
/// targets' ranges) and the network it holds. `on_progress` gets the samples summed so far.
pub fn train_arm(
    description: &ArmDescription,
    domain: &Domain,
    samples: &Samples,
    settings: &CorrectionSettings,
    on_progress: impl Fn(usize) + Sync,
) -> Result<(functional_link::ModelFile, CorrectionNetwork), String> {
    let degrees = settings
        .degrees
        .unwrap_or_else(|| self::degrees(&description.name));
    let (target_min, target_max) = target_range(samples);
    let metadata = TrainingMetadata {
        domain: domain.clone(),
        degrees,
        target_min,
        target_max,
    };
    let model = functional_link::fit(
        basis(domain, &degrees),
        samples.inputs(),
        samples.targets(),
        OUTPUTS,
        &settings.fit,
        on_progress,
    )?;
    let file = functional_link::ModelFile::of(
        &model,
        description.content_hash(),
        (input_names(), output_names()),
        samples.len(),
        settings.fit.ridge,
        serde_json::to_value(&metadata).map_err(|e| e.to_string())?,
    );
    Ok((
        file,
        // Not yet in a file: the network's messages name what it is instead.
        CorrectionNetwork::new(
            model,
            metadata,
            PathBuf::from(format!(
                "{} correction network in training",
                description.name
            )),
        ),
    ))
}
