//! Mode `nn_correction`: Part A of the controller (the paper's Fig. 5) as a fitted network
//! of what the controller's rigid model misses of the FLEXIBLE arm over a domain of
//! states, instead of [`crate::network`]'s network of one task family; and the one
//! definition of its input and output layout and basis that the trainer (`tools/train`,
//! `train_correction`) and the FMU share.
//!
//! The network is a functional-link network ([`functional_link`]; [`basis`], [`Degrees`]),
//! not the RBF-BP network of mode `nn_adaptive`: over this 27-dimensional domain the
//! RBF-BP network of 96 kernels and 80 hidden units stopped at 0.60 % (lab9) and 0.80 %
//! (orbit9) held-out error after 12 minutes of training, and one trained on what the basis
//! leaves learnt nothing of it; the basis in the structure of the quasi-static loads,
//! fitted by least squares, gives 0.165 % and 0.162 % (docs/controller.md).
//!
//! # What the network maps ([`INPUTS`] values, [`input_names`]; [`OUTPUTS`], [`output_names`])
//!
//! From the state of the rigid reference, the joint angles q_r, rates q̇_r and
//! accelerations q̈_r that the controller's closed-loop IK gives for the desired end-effector motion (whatever
//! makes it: `hold`, `track` or an `external` trajectory), to the flexible correction:
//!
//! * the joint offset Δq that puts the DEFLECTED arm's end effector where the rigid model
//!   puts it at q_r (booms bent by gravity and by the inertial loads of the motion q̇_r,
//!   q̈_r; the null space kept at q_r), so that q_d = q_r + Δq;
//! * the torque the rigid model misses there, Δτ = τ_flex − τ_rigid at (q_d, q̇_r, q̈_r)
//!   (link side, armature included, friction excluded).
//!
//! The trainer computes both from the plant's own model (its quasi-static inverse model,
//! `tools/train`). The correction's rates are the derivatives of Δq along the reference
//! ([`NnCorrectionLaw::joint_reference`]), not outputs: the network stays a function of the
//! state, as the paper's Fig. 5 draws it, and a task it never saw is just another path
//! through the same states.
//!
//! # The domain
//!
//! The network is valid only where it was trained: joint angles in the box of the start
//! pose ± the half-width, rates and accelerations within their bounds. The trainer stores both as the
//! weights file's `metadata` ([`Domain`]). A measured start pose or a rigid reference outside
//! the box is refused, naming the variable and the bound ([`CorrectionNetwork::check_pose`]);
//! rates or accelerations beyond their bound (the IK's rates jump when a task starts
//! moving) are scaled down onto it, the motion's direction kept
//! ([`Domain::onto_boundary`]), with a warning.

use adaptive_control::JointReference;
use rigid_arm::JointVector;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::JOINTS;

/// Number of network inputs: q_r, q̇_r and q̈_r of the nine joints.
pub const INPUTS: usize = 3 * JOINTS;
/// Number of network outputs: Δq and Δτ of the nine joints.
pub const OUTPUTS: usize = 2 * JOINTS;

fn names(parts: &[&str]) -> Vec<String> {
    parts
        .iter()
        .flat_map(|name| (1..=JOINTS).map(move |i| format!("{name}[{i}]")))
        .collect()
}

/// The names of the inputs, in order (stored in the weights file and checked on loading):
/// `q_r[i]`, `dq_r[i]`, `ddq_r[i]`.
pub fn input_names() -> Vec<String> {
    names(&["q_r", "dq_r", "ddq_r"])
}

/// The names of the outputs, in order: `q_offset[i]`, `tau_correction[i]`.
pub fn output_names() -> Vec<String> {
    names(&["q_offset", "tau_correction"])
}

/// Where the FMU looks for the correction network of the arm named `arm_name`.
pub fn weights_path(resource_dir: &Path, arm_name: &str) -> PathBuf {
    resource_dir
        .join("weights")
        .join(format!("{arm_name}_correction.json"))
}

/// The states a network was trained on (the weights file's `metadata.domain`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// The centre of the box of joint angles, rad.
    pub start_pose: [f64; JOINTS],
    /// Half the box's width in every joint, rad.
    pub pose_half_width: f64,
    /// Largest joint rate of the samples, rad/s.
    pub rate_bound: f64,
    /// Largest joint acceleration of the samples, rad/s^2.
    pub acceleration_bound: f64,
}

impl Domain {
    /// Refuses a domain that cannot be right (non-finite values, an empty box).
    pub fn validate(&self) -> Result<(), String> {
        if !self.start_pose.iter().all(|x| x.is_finite()) {
            return Err("start_pose must be finite".into());
        }
        for (name, value) in [
            ("pose_half_width", self.pose_half_width),
            ("rate_bound", self.rate_bound),
            ("acceleration_bound", self.acceleration_bound),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(format!("{name} = {value} must be positive"));
            }
        }
        Ok(())
    }

    /// `[low, high]` of joint `i`'s angle (0-based).
    pub fn pose_range(&self, i: usize) -> [f64; 2] {
        [
            self.start_pose[i] - self.pose_half_width,
            self.start_pose[i] + self.pose_half_width,
        ]
    }

    /// `x` (rates with `bound` = `rate_bound`, accelerations with `acceleration_bound`)
    /// scaled down until its largest component is at `bound`, if any is beyond it: the same
    /// motion, slower, on the domain's boundary. Clamping each component instead (the box's
    /// nearest point) would change the motion's shape: every joint beyond the bound at the
    /// bound, whatever its share of the motion.
    pub fn onto_boundary(x: &JointVector, bound: f64) -> JointVector {
        let largest = x.amax();
        if largest > bound {
            x * (bound / largest)
        } else {
            *x
        }
    }

    /// The first joint (0-based) whose angle in `q` is outside the box, if any.
    pub fn joint_outside(&self, q: &JointVector) -> Option<usize> {
        (0..JOINTS).find(|&i| {
            let [low, high] = self.pose_range(i);
            !(q[i] >= low && q[i] <= high)
        })
    }
}

/// What the trainer stores as the weights file's `metadata`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingMetadata {
    /// The states the network may be used on.
    pub domain: Domain,
    /// The basis's degrees ([`basis`] of the domain and these is the file's basis).
    pub degrees: Degrees,
    /// Smallest value of each output over the training set: the ranges the relative errors
    /// are measured against.
    pub target_min: Vec<f64>,
    /// Largest value of each output, as `target_min`.
    pub target_max: Vec<f64>,
}

/// The network's correction at one state of the rigid reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correction {
    /// Δq, rad.
    pub q_offset: JointVector,
    /// Δτ, N m.
    pub torque: JointVector,
}

impl Correction {
    /// The correction from an output vector laid out as [`output_names`].
    pub fn from_outputs(outputs: &[f64; OUTPUTS]) -> Self {
        Self {
            q_offset: JointVector::from_column_slice(&outputs[..JOINTS]),
            torque: JointVector::from_column_slice(&outputs[JOINTS..]),
        }
    }

    /// The inverse of [`Self::from_outputs`] (the trainer's targets).
    pub fn to_outputs(&self) -> [f64; OUTPUTS] {
        let mut outputs = [0.0; OUTPUTS];
        outputs[..JOINTS].copy_from_slice(self.q_offset.as_slice());
        outputs[JOINTS..].copy_from_slice(self.torque.as_slice());
        outputs
    }
}

/// The network's input at the rigid reference's angles `q`, rates `dq` and accelerations
/// `ddq`.
pub fn network_input(q: &JointVector, dq: &JointVector, ddq: &JointVector) -> [f64; INPUTS] {
    let mut input = [0.0; INPUTS];
    for (k, part) in [q, dq, ddq].into_iter().enumerate() {
        input[k * JOINTS..(k + 1) * JOINTS].copy_from_slice(part.as_slice());
    }
    input
}

/// The degrees of the correction's basis (the weights file's `basis` is made from them
/// and the domain by [`basis`]).
///
/// Why this shape: the trainer's correction is quasi-static, so the booms' deflection is
/// linear in their loads, and the loads are gravity (a function of q), M(q) q̈ (linear in
/// q̈) and the velocity products C(q)[q̇, q̇] (quadratic in q̇); the torque the rigid
/// model misses adds the products of load and deflection (q̈ q̈). In q̇ and q̈ the
/// correction is a polynomial of known degree; only in q is it transcendental, and over
/// the domain's box of ±0.3 rad Legendre polynomials of low degree follow it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Degrees {
    /// Of the part that depends on q alone (gravity, the rest state).
    pub pose: usize,
    /// Of the coefficients of q̈_i.
    pub acceleration: usize,
    /// Of the coefficients of q̇_i q̇_j.
    pub rate_pairs: usize,
    /// Of the coefficients of q̈_i q̈_j.
    pub acceleration_pairs: usize,
}

/// The basis of the correction over `domain`: each input's interval is its box or bound,
/// q the smooth inputs, and the terms of [`Degrees`].
pub fn basis(domain: &Domain, degrees: &Degrees) -> functional_link::Basis {
    let (q, dq, ddq): (Vec<usize>, Vec<usize>, Vec<usize>) = (
        (0..JOINTS).collect(),
        (JOINTS..2 * JOINTS).collect(),
        (2 * JOINTS..3 * JOINTS).collect(),
    );
    let mut input_low = vec![0.0; INPUTS];
    let mut input_high = vec![0.0; INPUTS];
    for i in 0..JOINTS {
        [input_low[i], input_high[i]] = domain.pose_range(i);
        (input_low[JOINTS + i], input_high[JOINTS + i]) = (-domain.rate_bound, domain.rate_bound);
        (input_low[2 * JOINTS + i], input_high[2 * JOINTS + i]) =
            (-domain.acceleration_bound, domain.acceleration_bound);
    }
    let term = |factors: Vec<Vec<usize>>, degree| functional_link::Term { factors, degree };
    functional_link::Basis {
        input_low,
        input_high,
        smooth: q,
        terms: vec![
            term(vec![], degrees.pose),
            term(vec![ddq.clone()], degrees.acceleration),
            term(vec![dq.clone(), dq], degrees.rate_pairs),
            term(vec![ddq.clone(), ddq], degrees.acceleration_pairs),
        ],
    }
}

/// The points one evaluation takes: the reference now and a step ahead and behind.
const POINTS: usize = 3;

/// The buffers of the correction's evaluation.
pub type Workspace = functional_link::Workspace;

/// The fitted correction of mode `nn_correction`: a functional-link network
/// ([`functional_link`]) of [`basis`], read from its file, with the trainer's record.
#[derive(Debug)]
pub struct CorrectionNetwork {
    model: functional_link::Model,
    metadata: TrainingMetadata,
    path: PathBuf,
}

impl CorrectionNetwork {
    /// Reads and checks the weights file `path` for the arm description whose content hash
    /// is `arm_hash`: its layout, its domain, and that its basis is this controller's basis
    /// over that domain. Every refusal names the file and what is wrong.
    pub fn load(path: &Path, arm_hash: &str) -> Result<Self, String> {
        let (stored, model) = functional_link::ModelFile::load(path, arm_hash)
            .map_err(|e| format!("weights file {e}"))?;
        let file = path.display();
        if stored.input_names != input_names() || stored.output_names != output_names() {
            return Err(format!(
                "weights file {file}: the network's inputs or outputs ({:?}, {:?}) are not those of this controller (27 inputs q_r, dq_r, ddq_r; 18 outputs q_offset, tau_correction); retrain it with tools/train's train_correction",
                stored.input_names, stored.output_names
            ));
        }
        let metadata: TrainingMetadata =
            serde_json::from_value(stored.metadata.clone()).map_err(|e| {
                format!(
                    "weights file {file}: metadata is not the training record of tools/train: {e}"
                )
            })?;
        metadata
            .domain
            .validate()
            .map_err(|e| format!("weights file {file}: metadata.domain: {e}"))?;
        if metadata.target_min.len() != OUTPUTS || metadata.target_max.len() != OUTPUTS {
            return Err(format!(
                "weights file {file}: metadata.target_min/max need {OUTPUTS} values"
            ));
        }
        let expected = basis(&metadata.domain, &metadata.degrees);
        if stored.basis != expected {
            return Err(format!(
                "weights file {file}: its basis is not the correction's basis over its domain with degrees {:?}; retrain it with tools/train's train_correction",
                metadata.degrees
            ));
        }
        Ok(Self::new(model, metadata, path.to_path_buf()))
    }

    /// A fitted `model` with the trainer's `metadata` (the trainer's own evaluation).
    pub fn new(model: functional_link::Model, metadata: TrainingMetadata, path: PathBuf) -> Self {
        Self {
            model,
            metadata,
            path,
        }
    }

    /// The buffers of [`Self::evaluate`] and [`NnCorrectionLaw::joint_reference`].
    pub fn workspace(&self) -> Workspace {
        self.model.workspace(POINTS)
    }

    /// What training recorded.
    pub fn metadata(&self) -> &TrainingMetadata {
        &self.metadata
    }

    pub fn model(&self) -> &functional_link::Model {
        &self.model
    }

    /// The file the network was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The states the network was trained on.
    pub fn domain(&self) -> &Domain {
        &self.metadata().domain
    }

    /// Refuses joint angles `q` outside the domain's box; `variable(i)` names the variable
    /// that holds joint `i`'s angle (0-based) in the message.
    pub fn check_pose(
        &self,
        q: &JointVector,
        variable: impl Fn(usize) -> String,
    ) -> Result<(), String> {
        let domain = self.domain();
        match domain.joint_outside(q) {
            None => Ok(()),
            Some(i) => {
                let [low, high] = domain.pose_range(i);
                Err(format!(
                    "{} = {} rad is outside the domain the network ({}) was trained on: [{low}, {high}] rad (start pose {} +- {} rad)",
                    variable(i),
                    q[i],
                    self.path().display(),
                    domain.start_pose[i],
                    domain.pose_half_width
                ))
            }
        }
    }

    /// The correction at `now` and the offsets alone at `around` (what the differences
    /// along the reference need), in one pass over the coefficients.
    pub fn evaluate_along(
        &self,
        workspace: &mut Workspace,
        now: (&JointVector, &JointVector, &JointVector),
        around: [(&JointVector, &JointVector, &JointVector); 2],
    ) -> Result<(Correction, JointVector, JointVector), String> {
        let input =
            |(q, dq, ddq): (&JointVector, &JointVector, &JointVector)| network_input(q, dq, ddq);
        let inputs = [input(now), input(around[0]), input(around[1])];
        let mut correction = [0.0; OUTPUTS];
        let mut offsets = [[0.0; JOINTS]; 2];
        {
            let [first, second] = &mut offsets;
            self.model.evaluate(
                workspace,
                &[&inputs[0], &inputs[1], &inputs[2]],
                &mut [&mut correction, first, second],
            )?;
        }
        self.finite(correction.iter().chain(offsets.iter().flatten()))?;
        let offset = |o: &[f64; JOINTS]| JointVector::from_column_slice(o);
        Ok((
            Correction::from_outputs(&correction),
            offset(&offsets[0]),
            offset(&offsets[1]),
        ))
    }

    /// The correction at the angles `q`, rates `dq` and accelerations `ddq` with the buffers
    /// `workspace` (of [`Self::workspace`]); allocates nothing. The caller keeps `dq` and
    /// `ddq` within the domain.
    pub fn evaluate(
        &self,
        workspace: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
    ) -> Result<Correction, String> {
        let mut outputs = [0.0; OUTPUTS];
        self.model.evaluate(
            workspace,
            &[&network_input(q, dq, ddq)],
            &mut [&mut outputs],
        )?;
        self.finite(outputs.iter())?;
        Ok(Correction::from_outputs(&outputs))
    }

    /// A non-finite output is an error naming the file.
    fn finite<'a>(&self, mut values: impl Iterator<Item = &'a f64>) -> Result<(), String> {
        if values.any(|x| !x.is_finite()) {
            return Err(format!(
                "the network ({}) gave a non-finite output",
                self.path.display()
            ));
        }
        Ok(())
    }
}

/// The time step of the differences along the reference that give the correction's
/// rates, s: the correction changes on the scale of the task's period (seconds), so the
/// truncation error is about (0.01 / period)^2 of the rate, and the network is smooth
/// enough that rounding does not show at this step.
const DIFFERENCE_STEP: f64 = 1e-2;

/// Iterations of the start's fixed point q_r + Δq(q_r) = q_0; Δq changes by about a
/// hundredth of itself per change of q_r, so each iteration gains two digits.
const START_ITERATIONS: usize = 20;
/// Largest change of q_r, rad, at which the start's fixed point counts as reached.
const START_TOLERANCE: f64 = 1e-14;

/// The `nn_correction` law: Part B (the adaptive law with its payload estimate) tracking the
/// rigid reference corrected by the network, plus the network's torque correction.
///
/// With the IK's rigid reference (q_r, q̇_r, q̈_r) and the network's Δq, Δτ:
///
/// q_d = q_r + Δq,  q̇_d = q̇_r + dΔq/dt,  q̈_d = q̈_r + d²Δq/dt²
///
/// u = [M̂ a + Ĉ v + ĝ − E ξ + ε](q, q̇; q_d, q̇_d, q̈_d)  +  Δτ
///
/// The first bracket is the adaptive law (36), (44) exactly as in mode `adaptive`, at the
/// measured state, with the adapting payload estimate θ̂. Δτ is what the flexible arm needs
/// beyond the rigid model's inverse dynamics along the same motion; adding the flexible
/// torque whole would count the rigid-body torque twice.
///
/// This is the law's design, made from the parameters: the payload estimate θ̂ it adapts
/// is the caller's (the FMU's state).
#[derive(Debug)]
pub struct NnCorrectionLaw {
    pub adaptive: adaptive_control::AdaptiveController,
    pub network: CorrectionNetwork,
}

/// The corrected reference, the torque correction, and what of the reference was beyond
/// the domain's bounds (evaluated on the boundary, [`Domain::onto_boundary`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CorrectedReference {
    pub reference: JointReference,
    pub torque: JointVector,
    /// The first rate, else the first acceleration, of the rigid reference beyond its bound.
    pub beyond_bound: Option<BeyondBound>,
}

/// A rate or acceleration of the rigid reference beyond the domain's bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeyondBound {
    /// "rate" or "acceleration".
    pub what: &'static str,
    /// 0-based.
    pub joint: usize,
    pub value: f64,
    pub bound: f64,
    pub unit: &'static str,
}

impl BeyondBound {
    /// The warning at the reference's time `time`.
    pub fn message(&self, time: f64) -> String {
        let Self {
            what,
            value,
            bound,
            unit,
            ..
        } = self;
        format!(
            "t = {time} s: the reference's {what} of joint {} ({value:.4} {unit}) is beyond the correction network's domain (+-{bound} {unit}); the correction is that of the same motion scaled down onto the bound until the reference is back inside",
            self.joint + 1
        )
    }
}

impl NnCorrectionLaw {
    /// The network's correction of the rigid reference `rigid` (see the type's
    /// documentation). Refuses a reference outside the domain's box, naming it.
    pub fn joint_reference(
        &self,
        network_ws: &mut Workspace,
        rigid: &JointReference,
    ) -> Result<CorrectedReference, String> {
        self.network.check_pose(&rigid.q, |i| {
            format!(
                "the rigid reference of joint {} (from the task or ee_ref_pos)",
                i + 1
            )
        })?;
        let domain = self.network.domain();
        let beyond = |x: &JointVector, bound: f64, what, unit| {
            (0..JOINTS)
                .find(|&i| x[i].abs() > bound)
                .map(|joint| BeyondBound {
                    what,
                    joint,
                    value: x[joint],
                    bound,
                    unit,
                })
        };
        let beyond_bound = beyond(&rigid.dq, domain.rate_bound, "rate", "rad/s").or_else(|| {
            beyond(
                &rigid.ddq,
                domain.acceleration_bound,
                "acceleration",
                "rad/s^2",
            )
        });
        let dq = Domain::onto_boundary(&rigid.dq, domain.rate_bound);
        let ddq = Domain::onto_boundary(&rigid.ddq, domain.acceleration_bound);
        // Along the reference: q(t + dt), q̇(t + dt) to second order, q̈ held.
        let h = DIFFERENCE_STEP;
        let along = |dt: f64| {
            (
                rigid.q + dq * dt + ddq * (0.5 * dt * dt),
                Domain::onto_boundary(&(dq + ddq * dt), domain.rate_bound),
            )
        };
        let ((q_ahead, dq_ahead), (q_behind, dq_behind)) = (along(h), along(-h));
        let (now, ahead, behind) = self.network.evaluate_along(
            network_ws,
            (&rigid.q, &dq, &ddq),
            [(&q_ahead, &dq_ahead, &ddq), (&q_behind, &dq_behind, &ddq)],
        )?;
        Ok(CorrectedReference {
            reference: JointReference {
                q: rigid.q + now.q_offset,
                dq: rigid.dq + (ahead - behind) / (2.0 * h),
                ddq: rigid.ddq + (ahead - 2.0 * now.q_offset + behind) / (h * h),
            },
            torque: now.torque,
            beyond_bound,
        })
    }

    /// The rigid reference's angles at rest whose corrected reference is the measured
    /// start pose `q0`: q_r with q_r + Δq(q_r) = q_0, so that the reference starts where
    /// the arm is instead of a deflection away.
    pub fn rigid_start(
        &self,
        network_ws: &mut Workspace,
        q0: &JointVector,
    ) -> Result<JointVector, String> {
        let rest = JointVector::zeros();
        let mut q_r = *q0;
        for _ in 0..START_ITERATIONS {
            let offset = self
                .network
                .evaluate(network_ws, &q_r, &rest, &rest)?
                .q_offset;
            let next = q0 - offset;
            let change = (next - q_r).amax();
            q_r = next;
            if change <= START_TOLERANCE {
                return Ok(q_r);
            }
        }
        Err(format!(
            "the rigid reference's start q_r + dq(q_r) = q[..] did not converge in {START_ITERATIONS} iterations (the network {} is not a small correction there)",
            self.network.path().display()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(arm: &str) -> (PathBuf, String) {
        let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let description = arm::ArmDescription::load(arm, Some(&arm::shipped_dir().join("..")))
            .expect("shipped description");
        (weights_path(crate_dir, arm), description.content_hash())
    }

    #[test]
    fn the_layout_is_nine_angles_rates_and_accelerations_to_nine_offsets_and_torques() {
        let correction = Correction {
            q_offset: JointVector::from_fn(|i, _| i as f64),
            torque: JointVector::from_fn(|i, _| 10.0 + i as f64),
        };
        let outputs = correction.to_outputs();
        assert_eq!(outputs[JOINTS + 2], 12.0);
        assert_eq!(Correction::from_outputs(&outputs), correction);
        let q = JointVector::from_fn(|i, _| i as f64);
        let input = network_input(&q, &(q * 2.0), &(q * 3.0));
        assert_eq!(
            (input[3], input[JOINTS + 3], input[2 * JOINTS + 3]),
            (3.0, 6.0, 9.0)
        );
        assert_eq!(input_names()[2 * JOINTS], "ddq_r[1]");
        assert_eq!(output_names()[OUTPUTS - 1], "tau_correction[9]");
    }

    #[test]
    fn the_shipped_weights_load_and_a_foreign_layout_is_refused_naming_the_file() {
        let (path, hash) = shipped("lab9");
        let network = CorrectionNetwork::load(&path, &hash).expect("shipped weights");
        let domain = network.domain().clone();
        let mut q = JointVector::from_column_slice(&domain.start_pose);
        network.check_pose(&q, |i| format!("q[{}]", i + 1)).unwrap();
        q[4] += 1.01 * domain.pose_half_width;
        let error = network
            .check_pose(&q, |i| format!("input 'q[{}]'", i + 1))
            .unwrap_err();
        assert!(
            error.contains("input 'q[5]'") && error.contains(&path.display().to_string()),
            "{error}"
        );

        let (stored, _) = functional_link::ModelFile::load(&path, &hash).expect("shipped weights");
        let copy =
            std::env::temp_dir().join(format!("nn_correction_layout_{}.json", std::process::id()));
        let refused = |file: &functional_link::ModelFile| {
            file.save(&copy).expect("save");
            let error = CorrectionNetwork::load(&copy, &hash).unwrap_err();
            let _ = std::fs::remove_file(&copy);
            error
        };
        let mut swapped = stored.clone();
        swapped.input_names.swap(0, 1);
        let error = refused(&swapped);
        assert!(
            error.contains(&copy.display().to_string()) && error.contains("retrain"),
            "{error}"
        );
        // A basis over another box than the domain it claims is not this controller's.
        let mut moved = stored;
        moved.basis.input_high[3] += 0.1;
        let error = refused(&moved);
        assert!(
            error.contains("basis") && error.contains("retrain"),
            "{error}"
        );
    }

    #[test]
    fn beyond_the_domain_the_correction_is_that_of_the_same_motion_on_the_boundary() {
        let (path, hash) = shipped("lab9");
        let network = CorrectionNetwork::load(&path, &hash).expect("shipped weights");
        let domain = network.domain().clone();
        let gains = adaptive_control::AdaptiveGains {
            lambda: JointVector::repeat(1.0),
            damping: JointVector::repeat(1.0),
            adaptation: rigid_arm::spatial::DynamicParameters::repeat(1.0),
            robust_gain: 0.0,
            boundary_layer: 0.01,
        };
        let law = NnCorrectionLaw {
            adaptive: adaptive_control::AdaptiveController::new(gains, Default::default()).unwrap(),
            network,
        };
        let mut ws = law.network.workspace();
        // An acceleration with uneven shares, its largest component at the bound.
        let shares = [1.0, -0.3, 0.6, 0.1, -0.8, 0.45, -0.2, 0.05, 0.7];
        let on_boundary = JointVector::from_column_slice(&shares) * domain.acceleration_bound;
        let q = JointVector::from_column_slice(&domain.start_pose);
        let dq = JointVector::from_fn(|i, _| 0.1 * domain.rate_bound * shares[8 - i]);
        let mut corrected = |ddq: JointVector| {
            let rigid = JointReference { q, dq, ddq };
            let c = law.joint_reference(&mut ws, &rigid).unwrap();
            (c, rigid)
        };
        let (at, _) = corrected(on_boundary);
        assert_eq!(at.beyond_bound, None);
        let (beyond, rigid) = corrected(on_boundary * 3.0);
        let bound = beyond.beyond_bound.expect("beyond the bound");
        assert_eq!((bound.what, bound.joint), ("acceleration", 0));
        let close =
            |a: &JointVector, b: &JointVector| (a - b).amax() <= 1e-12 * b.amax().max(1e-12);
        assert!(
            close(&beyond.torque, &at.torque),
            "{} {}",
            beyond.torque,
            at.torque
        );
        assert!(close(&(beyond.reference.q - q), &(at.reference.q - q)));
        assert!(close(
            &(beyond.reference.ddq - rigid.ddq),
            &(at.reference.ddq - on_boundary)
        ));
        // Each component clamped to the bound, the box's nearest point, is another motion
        // and another correction: the test tells the two apart.
        let clamped = (on_boundary * 3.0)
            .map(|a| a.clamp(-domain.acceleration_bound, domain.acceleration_bound));
        let other = law.network.evaluate(&mut ws, &q, &dq, &clamped).unwrap();
        assert!((other.torque - at.torque).amax() > 1e-3 * at.torque.amax());
    }
}
