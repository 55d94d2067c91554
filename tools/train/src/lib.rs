//! `train`: the training samples of the `nn_adaptive_ctrl` network and its training.
//!
//! # The samples
//!
//! Along the task family of the controller's own reference generator
//! (`adaptive_control::reference`: `hold`, the end effector still while the joints
//! reciprocate in the null space; `track`, the end effector along x), for a grid of
//! amplitudes, null-space amplitudes, periods and phases ([`TaskGrid`]):
//!
//! 1. the generator's desired end-effector position x_d(t) and velocity v_d(t), and its
//!    null-space target q_0(t) (`ReferenceGenerator::desired`, `null_space_target`);
//! 2. the rigid joint path: the position-level IK of the redundant arm
//!    (`rigid_arm::RigidArm::solve_position`: x(q) = x_d, min ½|q − q_0(t)|² on the
//!    self-motion manifold, warm-started along the phase), the exact solution that the
//!    generator's closed-loop IK approximates with a lag; q̇ and q̈ by central differences
//!    in the phase (step 0.01 rad, truncation error about 1e-5 relative). On a
//!    free-floating arm (orbit9) the path is marched in the phase from the start, each
//!    point the IK at the base pose that the joints' motion there has given the base
//!    (momentum conservation from rest, `rigid_arm::FloatingArm`), solved with it as one
//!    fixed point; the flexible correction below is then posed in that base's coordinates.
//!    The path depends on the phase alone (the reaction is geometric) but need not close
//!    (a closed loop of the joints turns a free base by an amount of second order in its
//!    size): the network, a function of the phase's sine and cosine, gives the first
//!    period's;
//! 3. the flexible correction ([`inverse_model`]): at q, the plant's model gives the
//!    quasi-static deflection of the booms under gravity and the inertial loads of the
//!    motion, and the end effector of the deflected arm; q is corrected by IK onto
//!    x_d − (sag), with the same null-space objective, until the deflected end effector is
//!    on x_d (to 1e-8 m); the correction's rates and accelerations come from periodic
//!    differences along the phase grid (the correction is small and smooth);
//! 4. the joint torques of the corrected motion from the quasi-static flexible model.
//!
//! The input is `nn_adaptive_ctrl::network::network_input` of the task and time, the
//! target the corrected q_d, q̇_d, q̈_d and τ.

pub mod cli;
pub mod correction;
pub mod inverse_model;

use adaptive_control::reference::{ReferenceGenerator, ReferenceParameters, Scenario};
use adaptive_control::BasePose;
use arm::{ArmDescription, BaseKind, JOINTS};
use inverse_model::{FlexibleInverseModel, Linearization, QuasiStatic};
use nalgebra::Vector3;
use nn_adaptive_ctrl::network::{
    network_input, NetworkReference, Task, TaskFamily, ANGULAR_FREQUENCY_INPUT, INPUTS, OUTPUTS,
};
use rbf_bp::{Network, Samples};
use rigid_arm::{FloatingArm, IkOptions, JointVector};

/// The start pose of the task family: the project's standard pose (systems/flexarm.toml,
/// the system tests), elbow and wrist bent so that the arm is away from the stretched
/// singularity.
pub const START_POSE: [f64; 9] = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0];

/// The task family the shipped network of `arm` is trained on: lab9 at the bench's pace;
/// orbit9 at the pace its 1500 N m joints allow on a 15 m arm (systems/flexarm.toml runs
/// 0.02 rad and 0.2 m at 20 s), slower and with smaller joint motions.
pub fn task_family(arm: &str) -> TaskFamily {
    let (track_amplitude, hold_null_amplitude, period) = match arm {
        "orbit9" => ([0.05, 0.4], [0.005, 0.05], [10.0, 40.0]),
        // (0.1 m along x from the sagging end effector leaves lab9's workspace)
        _ => ([0.01, 0.08], [0.05, 0.3], [2.0, 8.0]),
    };
    TaskFamily {
        start_pose: START_POSE,
        start_pose_tolerance: 1e-3,
        track_amplitude,
        hold_null_amplitude,
        period,
    }
}

/// The grid of tasks and phases samples are taken on.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskGrid {
    pub track_amplitudes: Vec<f64>,
    pub hold_null_amplitudes: Vec<f64>,
    pub periods: Vec<f64>,
    /// Phases per period, equally spaced.
    pub phases: usize,
    /// Phase of the first sample, rad.
    pub phase_offset: f64,
}

fn spaced(range: [f64; 2], count: usize) -> Vec<f64> {
    (0..count)
        .map(|k| range[0] + (range[1] - range[0]) * k as f64 / (count - 1) as f64)
        .collect()
}

fn midpoints(values: &[f64]) -> Vec<f64> {
    values.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
}

impl TaskGrid {
    /// The training grid over `family`: the ends of every range included.
    pub fn training(family: &TaskFamily) -> Self {
        Self {
            track_amplitudes: spaced(family.track_amplitude, 6),
            hold_null_amplitudes: spaced(family.hold_null_amplitude, 6),
            periods: spaced(family.period, 5),
            phases: 32,
            phase_offset: 0.0,
        }
    }

    /// Held-out tasks: every amplitude, null-space amplitude and period halfway between
    /// training values, and phases halfway between the training phases; no sample is in
    /// the training set.
    pub fn held_out(family: &TaskFamily) -> Self {
        let training = Self::training(family);
        Self {
            track_amplitudes: midpoints(&training.track_amplitudes),
            hold_null_amplitudes: midpoints(&training.hold_null_amplitudes),
            periods: midpoints(&training.periods),
            phases: training.phases,
            phase_offset: std::f64::consts::PI / training.phases as f64,
        }
    }

    /// Every (scenario, amplitude) of the grid.
    fn shapes(&self) -> Vec<(Scenario, f64)> {
        let hold = self
            .hold_null_amplitudes
            .iter()
            .map(|&a| (Scenario::Hold, a));
        let track = self.track_amplitudes.iter().map(|&a| (Scenario::Track, a));
        hold.chain(track).collect()
    }

    /// Number of samples of the grid.
    pub fn len(&self) -> usize {
        self.shapes().len() * self.periods.len() * self.phases
    }

    /// Whether the grid has no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The CLIK settings of the generator (only its desired motion and null-space target
/// are used here; they do not depend on these gains).
fn generator_parameters(task: &Task) -> ReferenceParameters {
    ReferenceParameters {
        amplitude: task.amplitude,
        period: task.period,
        null_amplitude: task.null_amplitude,
        ik_gain: 20.0,
        null_gain: 2.0,
        damping: 1e-2,
        max_acceleration: JointVector::zeros(),
    }
}

fn ik_options() -> IkOptions {
    IkOptions {
        null_space_tolerance: 1e-11,
        max_iterations: 20_000,
        ..IkOptions::default()
    }
}

/// How close the deflected arm's end effector is put to the desired point, m. The
/// correction converges linearly, by a factor of about 30 per iteration on lab9 (whose
/// booms sag by 42 mm at the end effector).
const END_EFFECTOR_TOLERANCE: f64 = 1e-8;
const CORRECTION_ITERATIONS: usize = 12;

/// Phase step of the differences of the rigid path, rad.
const PHASE_STEP: f64 = 0.01;

/// The position-level IK of the rigid model onto `target` from `start`, the null space
/// drawn to `null_target`.
fn solve_ik(
    model: &FlexibleInverseModel,
    target: &Vector3<f64>,
    start: &JointVector,
    null_target: &JointVector,
) -> Result<JointVector, String> {
    let mut ws = model.rigid.workspace();
    model
        .rigid
        .solve_position(&mut ws, target, start, null_target, &ik_options())
        .map(|s| s.q)
        .map_err(|e| e.to_string())
}

/// The link angles, from `q` on, that put the deflected arm's end effector at `x_d` in the
/// motion (q̇, q̈) = (`dq`, `ddq`) (the rigid IK's null space drawn to `null_target`), with
/// the quasi-static state there.
pub fn corrected(
    model: &FlexibleInverseModel,
    q: &JointVector,
    x_d: &Vector3<f64>,
    null_target: &JointVector,
    dq: &JointVector,
    ddq: &JointVector,
    linearization: &mut Option<Linearization>,
) -> Result<(JointVector, QuasiStatic), String> {
    let mut ws = model.rigid.workspace();
    let mut q = *q;
    let mut state: Option<QuasiStatic> = None;
    for _ in 0..CORRECTION_ITERATIONS {
        let s = model.quasi_static(&q, dq, ddq, state.as_ref(), linearization)?;
        if (s.end_effector - x_d).norm() <= END_EFFECTOR_TOLERANCE {
            return Ok((q, s));
        }
        let sag = s.end_effector - model.rigid.end_effector_position(&mut ws, &q);
        q = solve_ik(model, &(x_d - sag), &q, null_target)?;
        state = Some(s);
    }
    Err(format!(
        "the flexible correction did not put the end effector on {:?} in {CORRECTION_ITERATIONS} iterations",
        x_d.as_slice()
    ))
}

/// One point of the rigid path: q and its first and second derivatives in the phase.
struct RigidPoint {
    x_d: Vector3<f64>,
    /// x_d in the coordinates of the base where the path has put it (x_d on a fixed base):
    /// the flexible correction, which is computed on the base, puts the end effector there.
    target: Vector3<f64>,
    v_d_per_frequency: Vector3<f64>,
    null_target: JointVector,
    q: JointVector,
    q_phase: JointVector,
    q_phase_phase: JointVector,
}

/// The joint angles of the rigid path and where they have put the base.
#[derive(Clone, Copy, Debug)]
struct PathPoint {
    q: JointVector,
    base: BasePose,
}

/// The largest phase step of the march along a free-floating arm's path, rad.
const MAX_MARCH_STEP: f64 = std::f64::consts::TAU / 64.0;

/// How close the joint angles of a free-floating arm's path point are to the fixed point
/// of IK and base motion, rad: the position IK's own precision (1e-10 m on a 15 m arm).
const FLOATING_TOLERANCE: f64 = 1e-10;
const FLOATING_ITERATIONS: usize = 100;
/// Memory of the Anderson acceleration.
const ANDERSON_MEMORY: usize = 4;

/// The fixed point `x = g(x)` from `start` by Anderson acceleration (Walker and Ni, "Anderson
/// acceleration for fixed-point iterations", SIAM J. Numer. Anal. 49(4), 2011, with memory
/// [`ANDERSON_MEMORY`]): returns g(x) at the first x with |g(x) - x|_inf <= `tolerance`.
fn anderson_fixed_point(
    mut g: impl FnMut(&JointVector) -> Result<JointVector, String>,
    start: JointVector,
    tolerance: f64,
) -> Result<JointVector, String> {
    let mut x = start;
    let mut gx = g(&x)?;
    let mut f = gx - x;
    let mut history: std::collections::VecDeque<(JointVector, JointVector)> =
        std::collections::VecDeque::new();
    for _ in 0..FLOATING_ITERATIONS {
        if f.amax() <= tolerance {
            return Ok(gx);
        }
        let next = if history.is_empty() {
            gx
        } else {
            // γ = argmin |f - ΔF γ|; x+ = g(x) - ΔG γ with ΔG = ΔX + ΔF.
            let m = history.len();
            let delta_f = nalgebra::DMatrix::from_fn(JOINTS, m, |i, k| history[k].1[i]);
            let gamma = delta_f
                .svd(true, true)
                .solve(&nalgebra::DVector::from_column_slice(f.as_slice()), 1e-14)?;
            let mut next = gx;
            for (k, (dx, df)) in history.iter().enumerate() {
                next -= (dx + df) * gamma[k];
            }
            next
        };
        let g_next = g(&next)?;
        let f_next = g_next - next;
        history.push_back((next - x, f_next - f));
        if history.len() > ANDERSON_MEMORY {
            history.pop_front();
        }
        (x, gx, f) = (next, g_next, f_next);
    }
    Err(format!(
        "the free-floating path point did not converge in {FLOATING_ITERATIONS} iterations (|g(q) - q| = {:.2e} rad)",
        f.amax()
    ))
}

/// The sample generator of one arm.
pub struct SampleGenerator {
    pub model: FlexibleInverseModel,
    pub family: TaskFamily,
    /// The rigid model on its free-floating base, for an arm whose base floats: its path
    /// carries the base's reaction (see [`SampleGenerator::generate`]).
    floating: Option<FloatingArm>,
}

impl SampleGenerator {
    pub fn new(description: &ArmDescription, family: TaskFamily) -> Result<Self, String> {
        family.validate()?;
        let model = FlexibleInverseModel::new(description, &multibody::beam::CLAMPED_FREE)?;
        let floating = match description.base.kind {
            BaseKind::FreeFloating => Some(FloatingArm::new(description, model.rigid.payload())?),
            BaseKind::Fixed => None,
        };
        Ok(Self {
            model,
            family,
            floating,
        })
    }

    fn solve_ik(
        &self,
        target: &Vector3<f64>,
        start: &JointVector,
        null_target: &JointVector,
    ) -> Result<JointVector, String> {
        solve_ik(&self.model, target, start, null_target)
    }

    /// The rigid path of (scenario, amplitude) at the phases of `grid`, parametrised by the
    /// phase (it does not depend on the period: x_d and q_0 are functions of ω t).
    fn rigid_path(
        &self,
        scenario: Scenario,
        amplitude: f64,
        grid: &TaskGrid,
    ) -> Result<Vec<RigidPoint>, String> {
        // With the period 2π, ω = 1: the generator's functions of ω t take the phase.
        let unit = Task {
            scenario,
            amplitude,
            null_amplitude: amplitude,
            period: std::f64::consts::TAU,
        };
        let mut ws = self.model.rigid.workspace();
        let q0 = JointVector::from_column_slice(&self.family.start_pose);
        let generator = ReferenceGenerator::new(scenario, generator_parameters(&unit))?;
        let mut motion = generator.start(&self.model.rigid, &mut ws, &q0);
        // The task starts where the plant's end effector is at rest in the start pose (the
        // plant starts in static equilibrium, and the controller anchors the task at the
        // measured end effector): the deflected arm's, not the rigid model's.
        let rest = JointVector::zeros();
        motion.start_position = self
            .model
            .quasi_static(&q0, &rest, &rest, None, &mut None)?
            .end_effector;
        let none = Vector3::zeros();
        let at = |phase: f64| {
            let (x, v) = generator.desired(&motion, phase, (&none, &none));
            (x, v, generator.null_space_target(&motion, phase))
        };
        // The path point at `phase`, reached from `from`.
        let solve = |from: &PathPoint, phase: f64| -> Result<PathPoint, String> {
            let (x_d, _, null_target) = at(phase);
            match &self.floating {
                None => Ok(PathPoint {
                    q: self.solve_ik(&x_d, &from.q, &null_target)?,
                    base: from.base,
                }),
                Some(floating) => self.floating_point(floating, from, &x_d, &null_target),
            }
        };
        let mut from = PathPoint {
            q: q0,
            base: BasePose::default(),
        };
        let mut from_phase = 0.0;
        let mut path = Vec::with_capacity(grid.phases);
        for k in 0..grid.phases {
            let phase = grid.phase_offset + std::f64::consts::TAU * k as f64 / grid.phases as f64;
            if self.floating.is_some() {
                // The base's pose is the integral of the joints' motion from the start.
                while phase - from_phase > MAX_MARCH_STEP {
                    from_phase += MAX_MARCH_STEP;
                    from = solve(&from, from_phase)?;
                }
            }
            let (x_d, v_d, null_target) = at(phase);
            let point = solve(&from, phase)?;
            let q = point.q;
            let q_plus = solve(&point, phase + PHASE_STEP)?.q;
            let q_minus = solve(&point, phase - PHASE_STEP)?.q;
            path.push(RigidPoint {
                x_d,
                target: point.base.to_base(&x_d),
                v_d_per_frequency: v_d,
                null_target,
                q,
                q_phase: (q_plus - q_minus) / (2.0 * PHASE_STEP),
                q_phase_phase: (q_plus - 2.0 * q + q_minus) / (PHASE_STEP * PHASE_STEP),
            });
            (from, from_phase) = (point, phase);
        }
        Ok(path)
    }

    /// The point of a free-floating arm's path where the end effector is at `x_d` (inertial)
    /// after the joints have moved there from `from`: the position IK at the base pose that
    /// the motion from `from` gives the base (momentum conservation from rest: the base
    /// turns and shifts by the momentum-conserving twist of the joint increment, taken at
    /// the increment's midpoint), which itself depends on the joint angles, so the two are
    /// solved together as a fixed point.
    fn floating_point(
        &self,
        floating: &FloatingArm,
        from: &PathPoint,
        x_d: &Vector3<f64>,
        null_target: &JointVector,
    ) -> Result<PathPoint, String> {
        let mut ws = floating.arm().workspace();
        let mut base_at = |q: &JointVector| {
            let midpoint = (from.q + q) * 0.5;
            let twist = floating.momentum_conserving_base_twist(&mut ws, &midpoint, &(q - from.q));
            from.base.moved(&twist, 1.0)
        };
        let q = anderson_fixed_point(
            |q| self.solve_ik(&base_at(q).to_base(x_d), q, null_target),
            from.q,
            FLOATING_TOLERANCE,
        )?;
        Ok(PathPoint {
            q,
            base: base_at(&q),
        })
    }

    /// The link angles, from `q` on, that put the deflected arm's end effector at `x_d` in
    /// the motion (q̇, q̈) = (`dq`, `ddq`) (the rigid IK's null space drawn to `null_target`),
    /// with the quasi-static state there ([`corrected`]).
    pub fn corrected(
        &self,
        q: &JointVector,
        x_d: &Vector3<f64>,
        null_target: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
        linearization: &mut Option<Linearization>,
    ) -> Result<(JointVector, QuasiStatic), String> {
        corrected(&self.model, q, x_d, null_target, dq, ddq, linearization)
    }

    /// The samples of `grid`, appended to `samples`; `on_trajectory` is called after each
    /// (scenario, amplitude, period) with the number of samples done.
    pub fn generate(
        &self,
        grid: &TaskGrid,
        samples: &mut Samples,
        mut on_trajectory: impl FnMut(usize),
    ) -> Result<(), String> {
        let n = grid.phases;
        let phase_step = std::f64::consts::TAU / n as f64;
        for (scenario, amplitude) in grid.shapes() {
            let path = self.rigid_path(scenario, amplitude, grid)?;
            for &period in &grid.periods {
                let task = Task {
                    scenario,
                    amplitude,
                    null_amplitude: amplitude,
                    period,
                };
                let w = std::f64::consts::TAU / period;
                let mut linearization = None;
                let mut corrections = Vec::with_capacity(n);
                for point in &path {
                    let dq = point.q_phase * w;
                    let ddq = point.q_phase_phase * (w * w);
                    let (q, state) = self.corrected(
                        &point.q,
                        &point.target,
                        &point.null_target,
                        &dq,
                        &ddq,
                        &mut linearization,
                    )?;
                    corrections.push((q - point.q, state));
                }
                for (k, point) in path.iter().enumerate() {
                    let (next, previous) =
                        (&corrections[(k + 1) % n].0, &corrections[(k + n - 1) % n].0);
                    let (delta, state) = &corrections[k];
                    let dq = point.q_phase * w + (next - previous) * (w / (2.0 * phase_step));
                    let ddq = point.q_phase_phase * (w * w)
                        + (next - 2.0 * delta + previous) * (w * w / (phase_step * phase_step));
                    let q = point.q + delta;
                    let final_state =
                        self.model
                            .quasi_static(&q, &dq, &ddq, Some(state), &mut linearization)?;
                    let phase = grid.phase_offset + phase_step * k as f64;
                    let t = phase / w;
                    let v_d = point.v_d_per_frequency * w;
                    let input = network_input(&task, t, &point.x_d, &v_d);
                    let target = NetworkReference {
                        q,
                        dq,
                        ddq,
                        torque: final_state.torque,
                    }
                    .to_outputs(w);
                    samples.push(&input, &target).map_err(|e| e.to_string())?;
                }
                on_trajectory(samples.len());
            }
        }
        Ok(())
    }
}

/// An empty sample set of the network's dimensions.
pub fn empty_samples() -> Samples {
    Samples::new(INPUTS, OUTPUTS).expect("non-zero dimensions")
}

/// The outputs of a sample in physical units (q_d, q̇_d, q̈_d, τ: ω multiplied back into
/// the rates as the FMU does).
fn physical(values: &[f64], input: &[f64]) -> [f64; OUTPUTS] {
    let mut array = [0.0; OUTPUTS];
    array.copy_from_slice(values);
    NetworkReference::from_outputs(&array, input[ANGULAR_FREQUENCY_INPUT]).to_outputs(1.0)
}

/// The smallest and largest value of each of `width` columns over `rows`: the output
/// ranges the relative errors are measured against.
pub fn column_ranges<R: AsRef<[f64]>>(
    width: usize,
    rows: impl IntoIterator<Item = R>,
) -> (Vec<f64>, Vec<f64>) {
    let mut low = vec![f64::INFINITY; width];
    let mut high = vec![f64::NEG_INFINITY; width];
    for row in rows {
        for (m, value) in row.as_ref().iter().enumerate() {
            low[m] = low[m].min(*value);
            high[m] = high[m].max(*value);
        }
    }
    (low, high)
}

/// The smallest and largest value of each output over `samples`, in physical units.
pub fn physical_target_range(samples: &Samples) -> (Vec<f64>, Vec<f64>) {
    column_ranges(
        OUTPUTS,
        samples
            .iter()
            .map(|(input, target)| physical(target, input)),
    )
}

/// Errors of a network on samples in physical units, relative to each output's range over
/// the TRAINING set (`range_min`, `range_max`: [`physical_target_range`] of the training
/// samples, stored in the weights' metadata): the mean over samples and outputs of
/// |y − t| / range, the same per group (q_d, q̇_d, q̈_d, τ) and the largest. Relative to the
/// range, not to the value, since rates and torques pass through zero.
#[derive(Clone, Debug, PartialEq)]
pub struct RelativeError {
    pub mean: f64,
    pub by_group: [f64; 4],
    pub max: f64,
}

pub fn relative_error(
    network: &Network,
    samples: &Samples,
    range_min: &[f64],
    range_max: &[f64],
) -> Result<RelativeError, String> {
    let mut workspace = network.workspace();
    let mut output = [0.0; OUTPUTS];
    let mut sum = 0.0;
    let mut by_group = [0.0; 4];
    let mut max: f64 = 0.0;
    for (input, target) in samples.iter() {
        network
            .forward(&mut workspace, input, &mut output)
            .map_err(|e| e.to_string())?;
        let (y, t) = (physical(&output, input), physical(target, input));
        for m in 0..OUTPUTS {
            let range = range_max[m] - range_min[m];
            let error = if range > 0.0 {
                (y[m] - t[m]).abs() / range
            } else {
                (y[m] - t[m]).abs()
            };
            sum += error;
            by_group[m / 9] += error;
            max = max.max(error);
        }
    }
    let count = (samples.len() * OUTPUTS) as f64;
    Ok(RelativeError {
        mean: sum / count,
        by_group: by_group.map(|s| s * 4.0 / count),
        max,
    })
}

/// Architecture and hyper-parameters of the shipped networks.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingSettings {
    pub rbf_units: usize,
    pub hidden_units: usize,
    pub config: rbf_bp::TrainingConfig,
}

impl Default for TrainingSettings {
    fn default() -> Self {
        Self {
            rbf_units: 48,
            hidden_units: 40,
            config: rbf_bp::TrainingConfig {
                seed: 1,
                max_epochs: 3000,
                target_sse: 1e-3,
                learning_rate: 0.5,
                final_learning_rate_fraction: 0.05,
                momentum: 0.9,
                batch_size: Some(16),
                ..rbf_bp::TrainingConfig::default()
            },
        }
    }
}

/// Trains a network of `architecture` on `samples` and returns its weights with the content
/// hash of `description`, the input and output names and the trainer's `metadata`: what every
/// network of the controller's resources carries.
pub fn trained_weights(
    description: &ArmDescription,
    architecture: rbf_bp::Architecture,
    samples: &Samples,
    config: &rbf_bp::TrainingConfig,
    names: (Vec<String>, Vec<String>),
    metadata: &impl serde::Serialize,
    on_progress: impl FnMut(usize, f64),
) -> Result<rbf_bp::Weights, String> {
    let trained =
        rbf_bp::train(architecture, samples, config, on_progress).map_err(|e| e.to_string())?;
    let mut weights = rbf_bp::Weights::from_network(
        &trained.network,
        &trained.report,
        description.content_hash(),
    );
    (weights.input_names, weights.output_names) = names;
    weights.metadata = Some(serde_json::to_value(metadata).map_err(|e| e.to_string())?);
    Ok(weights)
}

/// Trains the network on `samples` for `description` and returns its weights with the
/// description's content hash, the input and output names and the task family.
pub fn train_arm(
    description: &ArmDescription,
    family: &TaskFamily,
    samples: &Samples,
    settings: &TrainingSettings,
    on_progress: impl FnMut(usize, f64),
) -> Result<rbf_bp::Weights, String> {
    let architecture = rbf_bp::Architecture {
        inputs: INPUTS,
        rbf_units: settings.rbf_units,
        hidden_units: settings.hidden_units,
        outputs: OUTPUTS,
    };
    let (physical_target_min, physical_target_max) = physical_target_range(samples);
    let metadata = nn_adaptive_ctrl::network::TrainingMetadata {
        task_family: family.clone(),
        physical_target_min,
        physical_target_max,
    };
    let names = (
        nn_adaptive_ctrl::network::INPUT_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect(),
        nn_adaptive_ctrl::network::output_names(),
    );
    trained_weights(
        description,
        architecture,
        samples,
        &settings.config,
        names,
        &metadata,
        on_progress,
    )
}
