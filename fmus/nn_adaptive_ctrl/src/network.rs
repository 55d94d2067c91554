//! Part A of the controller (the paper's Fig. 5): the trained RBF-BP network as the
//! controller's inverse model of the FLEXIBLE arm, and the one definition of its input and
//! output layout that the trainer (`tools/train`) and the FMU share.
//!
//! # Inputs ([`INPUTS`] values, [`INPUT_NAMES`])
//!
//! The desired end-effector position x_d and velocity v_d of the reference generator, and
//! the task state that makes the joint-space reference a function of the input: the phase
//! φ = 2π t / T of the reciprocation as (sin φ, cos φ) (continuous across periods), the
//! scenario (0 = `hold`, 1 = `track`), the `track` amplitude (0 in `hold`), the `hold`
//! null-space amplitude (0 in `track`) and the angular frequency ω = 2π / T. In `hold`
//! x_d is constant and v_d zero, so without the phase and the null-space amplitude the
//! null-space reciprocation could not be told apart; ω scales the rates and accelerations
//! (q̇ ∝ ω, q̈ ∝ ω²) and the inertial loads that bend the booms.
//!
//! # Outputs ([`OUTPUTS`] values, [`output_names`])
//!
//! The link-side joint reference q_d, q̇_d, q̈_d that puts the DEFLECTED arm's end
//! effector on the desired path, and the joint torques τ of that motion of the flexible
//! arm (link side, armature included, friction excluded), see `tools/train`. The rates
//! are learnt as derivatives in the phase, dq_d/dφ = q̇_d / ω and d²q_d/dφ² = q̈_d / ω²,
//! and [`NetworkReference::from_outputs`] multiplies ω back in: along a path at constant
//! ω this is exact, and it spares the network from learning the products with ω and ω²
//! (the joint path in the phase depends on ω only through the small inertial sag).
//!
//! # The task family
//!
//! A network is valid only on the family it was trained on: the start pose (the generator
//! starts there, and the reference is a function of the start pose), and the ranges of
//! amplitude, null-space amplitude and period. The trainer stores them as the weights
//! file's `metadata` ([`TaskFamily`]) and [`JointNetwork::check_task`] refuses anything
//! outside, naming the parameter, rather than letting the network extrapolate.

use adaptive_control::reference::Scenario;
use nalgebra::Vector3;
use rbf_bp::{Network, Weights, Workspace};
use rigid_arm::JointVector;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::JOINTS;

/// Number of network inputs.
pub const INPUTS: usize = 12;
/// Number of network outputs: q_d, q̇_d, q̈_d and τ of the nine joints.
pub const OUTPUTS: usize = 4 * JOINTS;

/// The inputs, in order (stored in the weights file and checked on loading).
pub const INPUT_NAMES: [&str; INPUTS] = [
    "x_d[1]",
    "x_d[2]",
    "x_d[3]",
    "v_d[1]",
    "v_d[2]",
    "v_d[3]",
    "sin_phase",
    "cos_phase",
    "scenario_track",
    "amplitude",
    "null_amplitude",
    "angular_frequency",
];

/// Index of the angular frequency ω in the input.
pub const ANGULAR_FREQUENCY_INPUT: usize = 11;

/// The names of the outputs, in order: `q_d[i]`, `dq_d_dphase[i]`, `ddq_d_dphase2[i]`,
/// `tau[i]`.
pub fn output_names() -> Vec<String> {
    ["q_d", "dq_d_dphase", "ddq_d_dphase2", "tau"]
        .iter()
        .flat_map(|name| (1..=JOINTS).map(move |i| format!("{name}[{i}]")))
        .collect()
}

/// Where the FMU looks for the weights of the arm named `arm_name`.
pub fn weights_path(resource_dir: &Path, arm_name: &str) -> PathBuf {
    resource_dir
        .join("weights")
        .join(format!("{arm_name}.json"))
}

/// The task family a network was trained on (the weights file's `metadata`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFamily {
    /// The joint angles the reference starts from, rad.
    pub start_pose: [f64; JOINTS],
    /// Largest accepted difference of the measured start pose from `start_pose`, rad.
    pub start_pose_tolerance: f64,
    /// `[min, max]` of the `track` amplitude, m.
    pub track_amplitude: [f64; 2],
    /// `[min, max]` of the `hold` null-space amplitude, rad.
    pub hold_null_amplitude: [f64; 2],
    /// `[min, max]` of the period, s.
    pub period: [f64; 2],
}

fn within(name: &str, value: f64, range: [f64; 2], unit: &str) -> Result<(), String> {
    if value >= range[0] && value <= range[1] {
        Ok(())
    } else {
        Err(format!(
            "parameter '{name}' = {value} {unit} is outside the network's training range [{}, {}] {unit}",
            range[0], range[1]
        ))
    }
}

impl TaskFamily {
    /// Refuses a family that cannot be right (empty ranges, non-finite values).
    pub fn validate(&self) -> Result<(), String> {
        if !self.start_pose.iter().all(|x| x.is_finite()) {
            return Err("start_pose must be finite".into());
        }
        if !(self.start_pose_tolerance.is_finite() && self.start_pose_tolerance > 0.0) {
            return Err("start_pose_tolerance must be positive".into());
        }
        for (name, [low, high]) in [
            ("track_amplitude", self.track_amplitude),
            ("hold_null_amplitude", self.hold_null_amplitude),
            ("period", self.period),
        ] {
            if !(low.is_finite() && high.is_finite() && low <= high) {
                return Err(format!("{name} = [{low}, {high}] is not a range"));
            }
        }
        if self.period[0] <= 0.0 {
            return Err("period must be positive".into());
        }
        Ok(())
    }
}

/// What the trainer stores as the weights file's `metadata`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingMetadata {
    /// The tasks the network may be used for.
    pub task_family: TaskFamily,
    /// Smallest value of each output in physical units (q_d, q̇_d, q̈_d, τ of
    /// [`NetworkReference::to_outputs`] at ω = 1 after multiplying ω in) over the training
    /// set: the ranges the relative errors are measured against.
    pub physical_target_min: Vec<f64>,
    /// Largest value of each output, as `physical_target_min`.
    pub physical_target_max: Vec<f64>,
}

/// The task parameters the network's input depends on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Task {
    pub scenario: Scenario,
    /// `track` amplitude, m.
    pub amplitude: f64,
    /// `hold` null-space amplitude, rad.
    pub null_amplitude: f64,
    /// Period, s.
    pub period: f64,
}

/// The network's input at time `t` of the reference, with the generator's desired
/// end-effector position and velocity.
pub fn network_input(task: &Task, t: f64, x_d: &Vector3<f64>, v_d: &Vector3<f64>) -> [f64; INPUTS] {
    let angular_frequency = std::f64::consts::TAU / task.period;
    let phase = angular_frequency * t;
    let (track, amplitude, null_amplitude) = match task.scenario {
        Scenario::Track => (1.0, task.amplitude, 0.0),
        _ => (0.0, 0.0, task.null_amplitude),
    };
    [
        x_d[0],
        x_d[1],
        x_d[2],
        v_d[0],
        v_d[1],
        v_d[2],
        phase.sin(),
        phase.cos(),
        track,
        amplitude,
        null_amplitude,
        angular_frequency,
    ]
}

/// What the network gives: the joint reference and the feedforward torque.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NetworkReference {
    pub q: JointVector,
    pub dq: JointVector,
    pub ddq: JointVector,
    pub torque: JointVector,
}

impl NetworkReference {
    /// The reference from an output vector laid out as [`output_names`], at the angular
    /// frequency ω of the input.
    pub fn from_outputs(outputs: &[f64; OUTPUTS], angular_frequency: f64) -> Self {
        let part =
            |k: usize| JointVector::from_column_slice(&outputs[k * JOINTS..(k + 1) * JOINTS]);
        Self {
            q: part(0),
            dq: part(1) * angular_frequency,
            ddq: part(2) * (angular_frequency * angular_frequency),
            torque: part(3),
        }
    }

    /// The inverse of [`Self::from_outputs`] (the trainer's targets).
    pub fn to_outputs(&self, angular_frequency: f64) -> [f64; OUTPUTS] {
        let mut outputs = [0.0; OUTPUTS];
        let dq_dphase = self.dq / angular_frequency;
        let ddq_dphase2 = self.ddq / (angular_frequency * angular_frequency);
        for (k, part) in [&self.q, &dq_dphase, &ddq_dphase2, &self.torque]
            .into_iter()
            .enumerate()
        {
            outputs[k * JOINTS..(k + 1) * JOINTS].copy_from_slice(part.as_slice());
        }
        outputs
    }
}

/// The input and output names a controller's network must have, and what to say of a file
/// that has others.
pub(crate) struct Layout {
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    /// The layout in words, for the message.
    pub described: &'static str,
    /// The command that trains the network.
    pub trainer: &'static str,
    /// What the metadata records, for the message when it is missing.
    pub metadata: &'static str,
}

/// A trained network loaded for one arm with its trainer's record `M` (the weights file's
/// `metadata`) and the file it came from: what both networks of the controller are. The
/// buffers of its forward pass are the caller's ([`Self::workspace`], one per FMU instance),
/// so that the network is shared by the FMU states of the instance and evaluated without
/// allocating or locking.
#[derive(Debug)]
pub struct TrainedNetwork<M> {
    network: Network,
    metadata: M,
    path: PathBuf,
}

impl<M: serde::de::DeserializeOwned> TrainedNetwork<M> {
    /// Reads the weights file `path` for the arm description whose content hash is
    /// `arm_hash`, checks its layout against `layout` and its metadata as the trainer's
    /// record `M`. Every refusal names the file and what is wrong.
    pub(crate) fn read(path: &Path, arm_hash: &str, layout: &Layout) -> Result<Self, String> {
        let weights = Weights::load(path, arm_hash).map_err(|e| e.to_string())?;
        let file = path.display();
        if weights.input_names != layout.inputs
            || weights.output_names != layout.outputs
            || weights.dimensions.inputs != layout.inputs.len()
            || weights.dimensions.outputs != layout.outputs.len()
        {
            return Err(format!(
                "weights file {file}: the network's inputs or outputs ({} inputs {:?}, {} outputs {:?}) are not those of this controller ({}); retrain it with {}",
                weights.dimensions.inputs,
                weights.input_names,
                weights.dimensions.outputs,
                weights.output_names,
                layout.described,
                layout.trainer
            ));
        }
        let metadata = weights
            .metadata
            .clone()
            .ok_or_else(|| format!("weights file {file}: no metadata ({})", layout.metadata))?;
        let metadata: M = serde_json::from_value(metadata).map_err(|e| {
            format!("weights file {file}: metadata is not the training record of tools/train: {e}")
        })?;
        let network = weights
            .to_network()
            .map_err(|e| format!("weights file {file}: {e}"))?;
        Ok(Self {
            network,
            metadata,
            path: path.to_path_buf(),
        })
    }
}

impl<M> TrainedNetwork<M> {
    /// The buffers of the forward pass.
    pub fn workspace(&self) -> Workspace {
        self.network.workspace()
    }

    /// What training recorded.
    pub fn metadata(&self) -> &M {
        &self.metadata
    }

    /// The network itself.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// The file the network was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The forward pass at `input` into `outputs` with the buffers `workspace` (of
    /// [`Self::workspace`]); allocates nothing; a non-finite output is an error.
    pub(crate) fn forward_finite(
        &self,
        workspace: &mut Workspace,
        input: &[f64],
        outputs: &mut [f64],
    ) -> Result<(), String> {
        self.network
            .forward(workspace, input, outputs)
            .map_err(|e| e.to_string())?;
        if outputs.iter().any(|x| !x.is_finite()) {
            return Err(format!(
                "the network ({}) gave a non-finite output",
                self.path.display()
            ));
        }
        Ok(())
    }
}

/// The network of the task family (mode `nn_adaptive`).
pub type JointNetwork = TrainedNetwork<TrainingMetadata>;

impl JointNetwork {
    /// Reads and checks the weights file `path` for the arm description whose content hash
    /// is `arm_hash`. Every refusal names the file and what is wrong.
    pub fn load(path: &Path, arm_hash: &str) -> Result<Self, String> {
        let layout = Layout {
            inputs: INPUT_NAMES.iter().map(|s| s.to_string()).collect(),
            outputs: output_names(),
            described: "12 inputs x_d, v_d, phase, scenario, amplitudes, angular frequency; 36 outputs q_d, dq_d_dphase, ddq_d_dphase2, tau",
            trainer: "tools/train's train",
            metadata: "the task family the network was trained on",
        };
        let loaded = Self::read(path, arm_hash, &layout)?;
        let (metadata, file) = (&loaded.metadata, path.display());
        metadata
            .task_family
            .validate()
            .map_err(|e| format!("weights file {file}: metadata.task_family: {e}"))?;
        if metadata.physical_target_min.len() != OUTPUTS
            || metadata.physical_target_max.len() != OUTPUTS
        {
            return Err(format!(
                "weights file {file}: metadata.physical_target_min/max need {OUTPUTS} values"
            ));
        }
        Ok(loaded)
    }

    /// The task family the network was trained on.
    pub fn task_family(&self) -> &TaskFamily {
        &self.metadata.task_family
    }

    /// Refuses a task outside the network's family, naming the parameter or the input.
    pub fn check_task(&self, task: &Task, start_pose: &JointVector) -> Result<(), String> {
        self.check_task_parameters(task)?;
        self.check_start_pose(start_pose)
    }

    /// Refuses task parameters outside the network's family, naming the parameter.
    pub fn check_task_parameters(&self, task: &Task) -> Result<(), String> {
        let family = self.task_family();
        match task.scenario {
            Scenario::Hold => within(
                "null_amplitude",
                task.null_amplitude,
                family.hold_null_amplitude,
                "rad",
            )?,
            Scenario::Track => within("amplitude", task.amplitude, family.track_amplitude, "m")?,
            Scenario::External => {
                return Err("scenario 'external' has no phase, which the network needs as an input; nn_adaptive runs hold or track".into())
            }
        }
        within("period", task.period, family.period, "s")
    }

    /// Refuses a start pose (the measured joint angles at initialisation) that the network
    /// was not trained for, naming the input.
    pub fn check_start_pose(&self, start_pose: &JointVector) -> Result<(), String> {
        let family = self.task_family();
        let file = self.path.display();
        for (i, (measured, trained)) in start_pose.iter().zip(&family.start_pose).enumerate() {
            if (measured - trained).abs() > family.start_pose_tolerance {
                return Err(format!(
                    "input 'q[{}]' = {measured} rad at initialization differs from the start pose the network ({file}) was trained for ({trained} rad, tolerance {} rad)",
                    i + 1,
                    family.start_pose_tolerance
                ));
            }
        }
        Ok(())
    }

    /// The forward pass at `input` with the buffers `workspace` (of [`Self::workspace`]);
    /// allocates nothing.
    pub fn evaluate(
        &self,
        workspace: &mut Workspace,
        input: &[f64; INPUTS],
    ) -> Result<NetworkReference, String> {
        let mut outputs = [0.0; OUTPUTS];
        self.forward_finite(workspace, input, &mut outputs)?;
        Ok(NetworkReference::from_outputs(
            &outputs,
            input[ANGULAR_FREQUENCY_INPUT],
        ))
    }
}

/// The `nn_adaptive` law: Part B (the adaptive law with its payload estimate) tracking the
/// network's joint reference, plus the part of the network's feedforward torque that the
/// rigid model of Part B does not contain.
///
/// With the network's q_d, q̇_d, q̈_d and τ_nn at the reference's time:
///
/// u = [M̂ a + Ĉ v + ĝ − E ξ + ε](q, q̇; q_d, q̇_d, q̈_d)  +  (τ_nn − τ_rigid(q_d, q̇_d, q̈_d))
///
/// The first bracket is the adaptive law (36), (44) exactly as in mode `adaptive`, at the
/// measured state, with the adapting payload estimate θ̂. The second term is the
/// flexibility correction of the feedforward: the flexible arm's inverse-model torque from
/// the network minus the controller's rigid-model inverse dynamics (RNEA with the arm
/// description's payload, the payload the network was trained with) along the same
/// reference. Adding τ_nn whole would count the rigid-body torque twice.
///
/// This is the law's design, made from the parameters: the payload estimate θ̂ it adapts
/// is the caller's (the FMU's state).
#[derive(Debug)]
pub struct NnAdaptiveLaw {
    pub adaptive: adaptive_control::AdaptiveController,
    pub network: JointNetwork,
    pub task: Task,
}

impl NnAdaptiveLaw {
    /// The network's joint reference at time `t` of the reference generator, where it
    /// wants the end effector at `x_d` moving with `v_d`, and the feedforward correction
    /// τ_nn − τ_rigid (see the type's documentation), τ_rigid on the base `model` has, where
    /// the reference puts it.
    #[allow(clippy::too_many_arguments)]
    pub fn joint_reference(
        &self,
        model: adaptive_control::ArmModel<'_>,
        base: &adaptive_control::BasePose,
        ws: &mut rigid_arm::Workspace,
        network_ws: &mut Workspace,
        t: f64,
        x_d: &Vector3<f64>,
        v_d: &Vector3<f64>,
    ) -> Result<(adaptive_control::JointReference, JointVector), String> {
        let input = network_input(&self.task, t, x_d, v_d);
        let out = self.network.evaluate(network_ws, &input)?;
        // The rigid model's torque on the arm's own base: the flexible model the network
        // learnt is the plant's, free-floating where the plant's base floats.
        let rigid = model.inverse_dynamics(ws, base, &out.q, &out.dq, &out.ddq);
        Ok((
            adaptive_control::JointReference {
                q: out.q,
                dq: out.dq,
                ddq: out.ddq,
            },
            out.torque - rigid,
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
    fn outputs_carry_the_rates_per_phase_and_the_angular_frequency_is_multiplied_back() {
        let reference = NetworkReference {
            q: JointVector::from_fn(|i, _| i as f64),
            dq: JointVector::from_fn(|i, _| 0.5 * i as f64),
            ddq: JointVector::from_fn(|i, _| -0.25 * i as f64),
            torque: JointVector::from_fn(|i, _| 10.0 + i as f64),
        };
        let w = 2.0;
        let outputs = reference.to_outputs(w);
        assert_eq!(outputs[JOINTS + 2], 0.5 * 2.0 / w);
        assert_eq!(outputs[2 * JOINTS + 2], -0.25 * 2.0 / (w * w));
        assert_eq!(NetworkReference::from_outputs(&outputs, w), reference);
        assert_eq!(output_names().len(), OUTPUTS);
        assert_eq!(INPUT_NAMES[ANGULAR_FREQUENCY_INPUT], "angular_frequency");
    }

    #[test]
    fn the_input_has_the_phase_and_only_the_scenarios_own_amplitude() {
        let x = Vector3::new(1.0, 2.0, 3.0);
        let v = Vector3::new(0.1, 0.0, 0.0);
        let hold = Task {
            scenario: Scenario::Hold,
            amplitude: 0.05,
            null_amplitude: 0.2,
            period: 4.0,
        };
        let input = network_input(&hold, 1.0, &x, &v);
        // A quarter period: phase π/2.
        assert!((input[6] - 1.0).abs() < 1e-15 && input[7].abs() < 1e-15);
        assert_eq!(&input[8..], &[0.0, 0.0, 0.2, std::f64::consts::TAU / 4.0]);
        let track = Task {
            scenario: Scenario::Track,
            ..hold
        };
        assert_eq!(
            &network_input(&track, 1.0, &x, &v)[8..11],
            &[1.0, 0.05, 0.0]
        );
        assert_eq!(&input[..6], &[1.0, 2.0, 3.0, 0.1, 0.0, 0.0]);
    }

    #[test]
    fn the_shipped_weights_load_and_a_foreign_layout_is_refused_naming_the_file() {
        let (path, hash) = shipped("lab9");
        let network = JointNetwork::load(&path, &hash).expect("shipped weights");
        let start = JointVector::from_column_slice(&network.task_family().start_pose);
        let task = Task {
            scenario: Scenario::Track,
            amplitude: 0.05,
            null_amplitude: 0.2,
            period: 4.0,
        };
        network
            .check_task(&task, &start)
            .expect("the FMU's defaults are in the family");
        let too_fast = Task {
            period: 1.0,
            ..task
        };
        let error = network.check_task(&too_fast, &start).unwrap_err();
        assert!(error.contains("'period' = 1"), "{error}");

        let mut weights = Weights::load(&path, &hash).expect("shipped weights");
        weights.input_names.swap(0, 1);
        let copy =
            std::env::temp_dir().join(format!("nn_joint_layout_{}.json", std::process::id()));
        weights.save(&copy).expect("save");
        let error = JointNetwork::load(&copy, &hash).unwrap_err();
        let _ = std::fs::remove_file(&copy);
        assert!(
            error.contains(&copy.display().to_string()) && error.contains("retrain"),
            "{error}"
        );
    }
}
