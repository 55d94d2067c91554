//! `nn_adaptive_ctrl`: the outer controller as an FMI 2.0 Co-Simulation FMU (DESIGN.md
//! section 6). Modes `pid` (the distributed PID baseline), `adaptive` (Part B: the
//! passivity-based adaptive law with the switching term) and `nn_adaptive` (Parts A + B:
//! the adaptive law tracking the joint reference of the trained RBF-BP network, with the
//! network's flexible-arm feedforward, see [`network`]) and `nn_correction` (the adaptive
//! law tracking the IK's rigid reference corrected by a network of the flexible arm's
//! correction over a domain of states, for any task and start pose in it, see
//! [`correction`]). Scenarios `hold`, `track` (internal reference generator) and `external`
//! (the `ee_ref_*` inputs; not with `nn_adaptive`, whose network knows only hold and track).
//!
//! Timing: `fmi2DoStep(t, h)` computes the torque from the measurements at t and the
//! reference at t (both held over the step), updates the payload estimate over h, and
//! advances the reference to t + h.
//!
//! Defaults: the start values are the shipped system's configuration (`systems/flexarm.toml`,
//! built in through `system_config`) on lab9, the default arm. The values that depend on the
//! arm (the gains, which the rule scales with M_ii at the start pose, and the `[arms.<arm>]`
//! values rho, period, amplitude, null_amplitude) are derived again at initialisation for the
//! arm in use unless they were set ([`Model::resolve`]): a user who sets only
//! `arm = orbit9` gets orbit9's tuning, and every value that was set explicitly wins.
//!
//! Bounds: the torque is limited to what each joint's drive can give (N K_t i_max of the arm
//! description), with a warning when the limit starts to act; a measured end effector that
//! the measured joint angles cannot explain is not used as the task's anchor.
//!
//! What the FMI layer keeps: the [`Built`] part is what the parameters make (the rigid
//! model, the drives' limits, the laws' designs, the network); the [`State`] is only what
//! evolves or what the inputs fixed at initialisation (the laws' signals, the reference's
//! motion and its start, which joints are being limited), so a restored state is checked
//! against the Built part of its own parameters ([`Model::check_restored`]).

use adaptive_control::reference::{
    ReferenceGenerator, ReferenceMotion, ReferenceParameters, Scenario,
};
use adaptive_control::{
    AdaptiveController, AdaptiveGains, ArmModel, BasePose, FilterState, JointPid, JointReference,
    PathClock, PidGains, VelocityFilter,
};
use arm::limits::{MAX_JOINT_ANGLE, MAX_JOINT_RATE, MAX_POSITION, MAX_SPEED};
use arm::ArmDescription;
use fmi2::{
    get, set, Choice, ChoiceSpec, Data, DefaultExperiment, Environment, Initialize, Model,
    ModelInfo, Start, Step, StepError, Variables,
};
use nalgebra::Vector3;
use rigid_arm::{
    DynamicParameters, FloatingArm, JointVector, PayloadParameters, PhysicalBounds, RigidArm,
};
use serde::{Deserialize, Serialize};
use system_config::SystemConfig;

pub mod correction;
pub mod network;
mod variables;

pub use arm::JOINTS;

/// The control laws, in the order of `mode_code` (1, 2, 3, 4).
pub const MODES: [&str; 4] = ["pid", "adaptive", "nn_adaptive", "nn_correction"];

/// The String parameters `arm`, `mode`, `scenario` and their Integer twins
/// (`fmi2::choice`: OMSimulator sets no String start values).
pub const ARM: ChoiceSpec = ChoiceSpec {
    name: "arm",
    code_name: "arm_code",
    options: &arm::ARM_CODES,
};
pub const MODE: ChoiceSpec = ChoiceSpec {
    name: "mode",
    code_name: "mode_code",
    options: &MODES,
};
pub const SCENARIO: ChoiceSpec = ChoiceSpec {
    name: "scenario",
    code_name: "scenario_code",
    options: &Scenario::NAMES,
};

/// A measured end effector farther than this fraction of the arm's reach from where the
/// rigid model puts it for the measured joint angles is not taken as the task's anchor: no
/// deflection of the booms comes near it (lab9's booms sag 42 mm at rest, 2.7 % of its
/// 1.58 m reach), so the input is not connected to the plant or belongs to another arm.
pub const ANCHOR_TOLERANCE_OF_REACH: f64 = 0.1;

/// The largest rate gain, 1/s (Lambda, ik_gain, null_gain). The laws act once per
/// communication step, 0.5 ms or more in the shipped couplings: no loop they close is faster
/// than 1/h = 2e3 1/s, and five times that leaves room for shorter steps.
pub const MAX_RATE_GAIN: f64 = 1e4;

/// The largest of the other gains (E, Kp, Ki, Kd in their units, rho in N m, and
/// adaptation_rate). The rule gives 1e-1 to 1e3; at 1e9 an error of a microradian already
/// asks for about what the strongest shipped drive gives (1.5 kN m), so no useful gain is
/// refused, and the products with the errors, rates and energies of a running arm stay far
/// from overflow (E = 1e308 made the Lyapunov function infinite).
pub const MAX_GAIN: f64 = 1e9;

/// The smallest rate gain, 1/s, where one must be positive (Lambda, ik_gain, null_gain): a
/// time constant of eleven days, slower than any run; orbit9's rule gives Lambda = 0.2.
pub const MIN_RATE_GAIN: f64 = 1e-6;

/// The smallest of the other gains that must be positive (E in N m s/rad,
/// adaptation_rate): a millionth of the smallest the rule gives (lab9's E[9], 0.86).
pub const MIN_GAIN: f64 = 1e-9;

/// The range of `period`, s: faster than 100 Hz the reciprocation is above every mode the
/// shipped arms have (lab9's gears ring at 75-81 Hz); 1e6 s (eleven days) is beyond any run.
pub const PERIOD_RANGE: (f64, f64) = (1e-2, 1e6);

/// The largest `amplitude`, m: beyond the reach of any space arm (orbit9's 15 m, the
/// station's Canadarm2 17 m).
pub const MAX_AMPLITUDE: f64 = 100.0;

/// The largest `null_amplitude`, rad: half a turn each way.
pub const MAX_NULL_AMPLITUDE: f64 = std::f64::consts::PI;

/// The range of `ik_damping`, m: from a micrometre (below, the damped solve is the
/// undamped one near a singularity) to beyond any arm's reach (damping all motion away).
pub const IK_DAMPING_RANGE: (f64, f64) = (1e-6, 100.0);

/// The range of `eta`, rad/s: a microradian per second to the largest joint rate measured
/// (`arm::limits::MAX_JOINT_RATE`); the shipped 0.05.
pub const ETA_RANGE: (f64, f64) = (1e-6, MAX_JOINT_RATE);

/// The largest `velocity_cutoff`, Hz: half the sampling rate of a 50 us communication step
/// (the shipped ones are 0.5 to 2 ms); the filter refuses a cutoff the step in use cannot
/// sample.
pub const MAX_VELOCITY_CUTOFF: f64 = 1e4;

/// The largest `reference_acceleration`, rad/s^2: a joint rate of `MAX_JOINT_RATE` reached in
/// a millisecond; the rule's bounds on the shipped arms are 0.07 to 80.
pub const MAX_REFERENCE_ACCELERATION: f64 = 1e3 * MAX_JOINT_RATE;

/// A parameter whose default follows the arm in use unless it was set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct ArmDependent<T = f64> {
    value: T,
    /// Set through `fmi2SetReal` (`fmi2SetBoolean`): the value wins over the arm's.
    set: bool,
}

impl<T: Copy> ArmDependent<T> {
    fn default(value: T) -> Self {
        Self { value, set: false }
    }

    fn explicit(value: T) -> Self {
        Self { value, set: true }
    }

    /// Takes the arm's value unless the parameter was set.
    fn follow(&mut self, arm_value: T) {
        if !self.set {
            self.value = arm_value;
        }
    }
}

fn values(parameters: &[ArmDependent; JOINTS]) -> JointVector {
    JointVector::from_fn(|i, _| parameters[i].value)
}

/// Limits each joint's torque to +-`limit` (what its drive can give). `limiting` records
/// which joints are being limited; a warning is returned for each joint whose limiting
/// starts now, so that a saturated joint is reported once, not at every step.
fn limit_torque(
    torque: &JointVector,
    limit: &[f64; JOINTS],
    limiting: &mut [bool; JOINTS],
) -> (JointVector, Vec<String>) {
    let mut warnings = Vec::new();
    let mut limited = *torque;
    for i in 0..JOINTS {
        let over = torque[i].abs() > limit[i];
        if over {
            limited[i] = limit[i].copysign(torque[i]);
            if !limiting[i] {
                // Plain numbers for what a drive could plausibly be asked, exponents beyond.
                let asked = if torque[i].abs() < 1e6 {
                    format!("{:.1}", torque[i])
                } else {
                    format!("{:.3e}", torque[i])
                };
                warnings.push(format!(
                    "tau_ff[{n}]: the control law asks for {asked} N m, more than joint {n}'s drive can give (N K_t i_max = {lim} N m): limited to {given} N m (reported again after it has been within the limit)",
                    n = i + 1,
                    lim = limit[i],
                    given = limited[i],
                ));
            }
        }
        limiting[i] = over;
    }
    (limited, warnings)
}

/// Where the task starts with `anchor_at_measured`: the measured end effector, unless it is
/// farther than `tolerance` from `rigid` (the rigid model's end effector for the measured
/// joint angles); then `rigid`, with the warning that says why.
fn task_anchor(
    measured: &Vector3<f64>,
    rigid: &Vector3<f64>,
    tolerance: f64,
) -> (Vector3<f64>, Option<String>) {
    let distance = (measured - rigid).norm();
    if distance <= tolerance {
        return (*measured, None);
    }
    let show = |p: &Vector3<f64>| format!("({:.4}, {:.4}, {:.4})", p.x, p.y, p.z);
    (
        *rigid,
        Some(format!(
            "input ee_pos = {} m is {distance:.4} m from {}, where the rigid model puts the end effector for the measured q, more than a deflection of the arm explains ({tolerance:.4} m, {:.0} % of its reach): the task starts at the rigid model's end effector instead (connect ee_pos to the plant's ee_pos, or set anchor_at_measured = false)",
            show(measured),
            show(rigid),
            100.0 * ANCHOR_TOLERANCE_OF_REACH
        )),
    )
}

/// Per joint, what the controller takes from the arm's drives (the arm description).
struct DriveLimits {
    /// The drive's torsional stiffness, N m/rad.
    joint_stiffness: [f64; JOINTS],
    /// The rotor's inertia seen at the joint, kg m^2.
    reflected_inertia: [f64; JOINTS],
    /// The largest torque the drive gives, N K_t i_max, N m.
    torque_limit: [f64; JOINTS],
    /// The drives, for their friction (`arm::Drive::friction_torque`).
    drives: [arm::Drive; JOINTS],
}

impl DriveLimits {
    fn of(description: &ArmDescription) -> Self {
        let mut limits = Self {
            joint_stiffness: [0.0; JOINTS],
            reflected_inertia: [0.0; JOINTS],
            torque_limit: [0.0; JOINTS],
            drives: std::array::from_fn(|i| description.bodies[i].drive.clone()),
        };
        for (i, body) in description.bodies.iter().enumerate().take(JOINTS) {
            let drive = &body.drive;
            limits.joint_stiffness[i] = drive.joint_stiffness;
            limits.reflected_inertia[i] = drive.reflected_inertia();
            limits.torque_limit[i] = drive.torque_limit();
        }
        limits
    }
}

/// A unit: the FMI layer owns the model's data (`fmi2::Data<NnAdaptiveCtrl>`), so that it
/// can copy, undo and restore it without the model's help.
pub struct NnAdaptiveCtrl;

/// What the variable table binds of the parameters. The arm-dependent ones remember
/// whether they were set, so that [`Model::resolve`] fills in the others for the arm in use.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameters {
    arm: Choice,
    mode: Choice,
    scenario: Choice,
    amplitude: ArmDependent,
    period: ArmDependent,
    null_amplitude: ArmDependent,
    ik_gain: f64,
    null_gain: f64,
    ik_damping: f64,
    lambda: [ArmDependent; JOINTS],
    e_gain: [ArmDependent; JOINTS],
    adaptation_rate: f64,
    rho: ArmDependent,
    eta: f64,
    kp: [ArmDependent; JOINTS],
    ki: [ArmDependent; JOINTS],
    kd: [ArmDependent; JOINTS],
    velocity_cutoff: [ArmDependent; JOINTS],
    reference_acceleration: [ArmDependent; JOINTS],
    friction_compensation: [ArmDependent<bool>; JOINTS],
    joint_compensation: bool,
    anchor_at_measured: bool,
}

/// The measurements and the external reference.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Inputs {
    q: [f64; JOINTS],
    dq: [f64; JOINTS],
    ee_pos: [f64; 3],
    ee_ref_pos: [f64; 3],
    ee_ref_vel: [f64; 3],
}

/// The law's command and what it shows of itself; changed only by initialisation and steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Outputs {
    tau_ff: [f64; JOINTS],
    q_ref: [f64; JOINTS],
    dq_ref: [f64; JOINTS],
    theta_hat: [f64; 10],
    lyapunov: f64,
    ee_err: [f64; 3],
    /// Where the reference has put the base (free-floating arm; the origin on a fixed one).
    base_ref_pos: [f64; 3],
    base_ref_quat: [f64; 4],
}

/// What evolves, and what the inputs fixed at initialisation (the reference's start).
/// All of it is of fixed size, so the layer's copy before each step allocates nothing.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct State {
    law: Law,
    /// The memory of the filter through which the law takes the measured rates.
    velocity_filter: FilterState,
    reference: ReferenceMotion,
    /// Per joint, whether the torque is being limited to the drive's now: the warning is
    /// given when the limiting starts.
    limiting: [bool; JOINTS],
    /// Whether the correction network is being evaluated at its domain's rate or
    /// acceleration bound (nn_correction): the warning is given when that starts.
    network_at_bound: bool,
    /// Where along the task network's joint path the reference is (nn_adaptive with the
    /// reference's accelerations bounded, `reference_acceleration`): the path starts at
    /// full speed, the drives from rest.
    path_clock: Option<PathClock>,
}

/// The signals of the law of each mode.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
enum Law {
    Pid { integral: JointVector },
    Adaptive { estimate: DynamicParameters },
    NnAdaptive { estimate: DynamicParameters },
    NnCorrection { estimate: DynamicParameters },
}

/// What the parameters make, with the arm description from the resources.
pub struct Built {
    /// The value in effect of `arm` and `mode`, for the log.
    arm: String,
    mode: String,
    rigid: RigidArm,
    /// The same arm on its free-floating base, for an arm whose base floats (orbit9): the
    /// reference and the adaptive laws then know the base's reaction (`adaptive_control::model`).
    floating: Option<FloatingArm>,
    /// How far the measured end effector may be from the rigid model's to be the task's
    /// anchor, m.
    anchor_tolerance: f64,
    drives: DriveLimits,
    law: LawDesign,
    velocity_filter: VelocityFilter,
    reference: ReferenceGenerator,
}

impl Built {
    /// The clock along the task network's path at the start: `nn_adaptive` where the
    /// reference's accelerations are bounded (the IK's reference is bounded by its own
    /// integration, `ReferenceGenerator::advance`), else none.
    fn path_clock(&self) -> Option<PathClock> {
        let bounded = self
            .reference
            .parameters
            .max_acceleration
            .iter()
            .any(|a| *a > 0.0);
        (matches!(self.law, LawDesign::NnAdaptive { .. }) && bounded).then(PathClock::at_rest)
    }

    /// The model the reference and the laws use.
    fn model(&self) -> ArmModel<'_> {
        match &self.floating {
            Some(floating) => ArmModel::FreeFloating(floating),
            None => ArmModel::FixedBase(&self.rigid),
        }
    }
}

/// The law of each mode as the parameters design it, with the estimate it starts from.
enum LawDesign {
    Pid(JointPid),
    Adaptive {
        law: AdaptiveController,
        start: DynamicParameters,
    },
    NnAdaptive {
        /// Boxed: the network is far larger than the other laws.
        law: Box<network::NnAdaptiveLaw>,
        start: DynamicParameters,
    },
    NnCorrection {
        /// Boxed: the network is far larger than the other laws.
        law: Box<correction::NnCorrectionLaw>,
        start: DynamicParameters,
    },
}

impl LawDesign {
    /// The adaptive law of modes `adaptive` and `nn_adaptive`.
    fn adaptive(&self) -> Option<&AdaptiveController> {
        match self {
            LawDesign::Pid(_) => None,
            LawDesign::Adaptive { law, .. } => Some(law),
            LawDesign::NnAdaptive { law, .. } => Some(&law.adaptive),
            LawDesign::NnCorrection { law, .. } => Some(&law.adaptive),
        }
    }

    /// The law's signals at the start.
    fn start(&self) -> Law {
        match self {
            LawDesign::Pid(_) => Law::Pid {
                integral: JointVector::zeros(),
            },
            LawDesign::Adaptive { start, .. } => Law::Adaptive { estimate: *start },
            LawDesign::NnAdaptive { start, .. } => Law::NnAdaptive { estimate: *start },
            LawDesign::NnCorrection { start, .. } => Law::NnCorrection { estimate: *start },
        }
    }
}

/// The step's buffers: the rigid model's, and the network's forward pass in `nn_adaptive`
/// and `nn_correction`.
pub struct Workspace {
    arm: rigid_arm::Workspace,
    network: Option<rbf_bp::Workspace>,
    correction: Option<correction::Workspace>,
}

fn mode_check(s: &str) -> Result<(), String> {
    if MODES.contains(&s) {
        Ok(())
    } else {
        Err(format!("'{s}' is not one of: {}", MODES.join(", ")))
    }
}

/// The controller's rigid model of the arm `arm` (the value of the parameter in effect)
/// and its description, from the resources.
fn rigid_model(arm: &str, env: &Environment) -> Result<(RigidArm, ArmDescription), String> {
    let description = ArmDescription::load(arm, env.resource_dir.as_deref())
        .map_err(|e| format!("parameter 'arm': {e}"))?;
    let model = system_config::rigid_model(&description)?;
    Ok((model, description))
}

/// The values in effect of `arm`, `mode` and `scenario`, or the error naming the parameters
/// that contradict each other.
fn choices(p: &Parameters) -> Result<(String, String, Scenario), String> {
    let arm = p.arm.value(&ARM)?;
    let mode = p.mode.value(&MODE)?;
    let scenario = Scenario::parse(&p.scenario.value(&SCENARIO)?)
        .map_err(|e| format!("parameter 'scenario': {e}"))?;
    Ok((arm, mode, scenario))
}

/// The arm-dependent parameters that were not set, for the arm `arm` whose rigid model is
/// `model`: the gains by systems/flexarm.toml's rule (exactly the values the packager
/// writes into the arm's .ssp file), and the values of its `[arms.<arm>]` section if it
/// is a shipped arm (an arm from a file keeps the start values, lab9's).
fn follow_arm(
    p: &mut Parameters,
    arm: &str,
    model: &RigidArm,
    description: &ArmDescription,
) -> Result<(), String> {
    let config = SystemConfig::shipped()?;
    let inertia = system_config::joint_inertias(model, &config.q0());
    let gains = config.joint_gains(arm, &inertia);
    let acceleration = config.reference_acceleration(arm, description)?;
    // Where the shipped joint layer observes the joint, the friction is the observer's (an
    // arm without a section: observed everywhere, as joint_dob's defaults).
    let compensation = match config.arm(arm) {
        Ok(_) => config.friction_compensation(arm, None)?,
        Err(_) => [false; JOINTS],
    };
    for i in 0..JOINTS {
        p.friction_compensation[i].follow(compensation[i]);
        p.reference_acceleration[i].follow(acceleration[i]);
        p.lambda[i].follow(gains.lambda[i]);
        p.e_gain[i].follow(gains.damping[i]);
        p.kp[i].follow(gains.kp[i]);
        p.ki[i].follow(gains.ki[i]);
        p.kd[i].follow(gains.kd[i]);
        p.velocity_cutoff[i].follow(gains.velocity_cutoff[i]);
    }
    if let Ok(section) = config.arm(arm) {
        p.rho.follow(section.rho);
        p.period.follow(section.period);
        p.amplitude.follow(section.amplitude);
        p.null_amplitude.follow(section.null_amplitude);
    }
    Ok(())
}

/// The law of `mode` for the parameters `p` (resolved).
fn law_design(
    p: &Parameters,
    mode: &str,
    scenario: Scenario,
    description: &ArmDescription,
    env: &Environment,
) -> Result<LawDesign, String> {
    match mode {
        "pid" => Ok(LawDesign::Pid(JointPid::new(PidGains {
            proportional: values(&p.kp),
            integral: values(&p.ki),
            derivative: values(&p.kd),
        })?)),
        "adaptive" | "nn_adaptive" | "nn_correction" => {
            let gains = AdaptiveGains {
                lambda: values(&p.lambda),
                damping: values(&p.e_gain),
                adaptation: DynamicParameters::repeat(p.adaptation_rate),
                robust_gain: p.rho.value,
                boundary_layer: p.eta,
            };
            // The estimate starts from the arm description's payload.
            let initial =
                PayloadParameters::from_description(description, description.payload.mass)?
                    .dynamic_parameters();
            let law = AdaptiveController::new(gains, PhysicalBounds::default())?;
            let start = law.start_estimate(&initial)?;
            if mode == "nn_adaptive" {
                let law = Box::new(nn_adaptive_law(p, law, scenario, description, env)?);
                return Ok(LawDesign::NnAdaptive { law, start });
            }
            if mode == "nn_correction" {
                let network = correction::CorrectionNetwork::load(
                    &correction::weights_path(resource_dir(env)?, &description.name),
                    &description.content_hash(),
                )?;
                let law = Box::new(correction::NnCorrectionLaw {
                    adaptive: law,
                    network,
                });
                return Ok(LawDesign::NnCorrection { law, start });
            }
            Ok(LawDesign::Adaptive { law, start })
        }
        other => Err(mode_check(other)
            .err()
            .unwrap_or_else(|| format!("unknown mode '{other}'"))),
    }
}

/// The reference generator's parameters (after the arm-dependent ones followed the arm).
fn reference_parameters(p: &Parameters) -> ReferenceParameters {
    ReferenceParameters {
        amplitude: p.amplitude.value,
        period: p.period.value,
        null_amplitude: p.null_amplitude.value,
        ik_gain: p.ik_gain,
        null_gain: p.null_gain,
        damping: p.ik_damping,
        max_acceleration: values(&p.reference_acceleration),
    }
}

/// The FMU's resources folder, where the networks' weights are.
fn resource_dir(env: &Environment) -> Result<&std::path::Path, String> {
    env.resource_dir.as_deref().ok_or_else(|| {
        "the FMU was given no resources folder, where the network's weights are".into()
    })
}

/// The trained network of this arm from the FMU's resources (network::weights_path).
fn load_network(
    env: &Environment,
    description: &ArmDescription,
) -> Result<network::JointNetwork, String> {
    network::JointNetwork::load(
        &network::weights_path(resource_dir(env)?, &description.name),
        &description.content_hash(),
    )
}

/// The `nn_adaptive` law of the task the parameters give, if the network was trained for
/// it (the start pose, an input, is checked at initialisation).
fn nn_adaptive_law(
    p: &Parameters,
    adaptive: AdaptiveController,
    scenario: Scenario,
    description: &ArmDescription,
    env: &Environment,
) -> Result<network::NnAdaptiveLaw, String> {
    let network = load_network(env, description)?;
    let task = network::Task {
        scenario,
        amplitude: p.amplitude.value,
        null_amplitude: p.null_amplitude.value,
        period: p.period.value,
    };
    network.check_task_parameters(&task)?;
    Ok(network::NnAdaptiveLaw {
        adaptive,
        network,
        task,
    })
}

/// The names of the outputs that are not finite.
fn non_finite_outputs(o: &Outputs) -> Vec<String> {
    let arrays: [(&str, &[f64]); 7] = [
        ("tau_ff", &o.tau_ff),
        ("q_ref", &o.q_ref),
        ("dq_ref", &o.dq_ref),
        ("theta_hat", &o.theta_hat),
        ("ee_err", &o.ee_err),
        ("base_ref_pos", &o.base_ref_pos),
        ("base_ref_quat", &o.base_ref_quat),
    ];
    let mut names: Vec<String> = arrays
        .iter()
        .flat_map(|(name, values)| {
            values
                .iter()
                .enumerate()
                .filter(|(_, x)| !x.is_finite())
                .map(move |(i, _)| format!("{name}[{}]", i + 1))
        })
        .collect();
    if !o.lyapunov.is_finite() {
        names.push("lyapunov".into());
    }
    names
}

/// Refuses outputs that are not finite, naming them.
fn check_outputs(o: &Outputs) -> Result<(), String> {
    let names = non_finite_outputs(o);
    if names.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "outputs not finite: {}; the measurements q, dq, ee_pos or the parameters are \
             beyond what the laws compute with",
            names.join(", ")
        ))
    }
}

fn external(inputs: &Inputs) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::from(inputs.ee_ref_pos),
        Vector3::from(inputs.ee_ref_vel),
    )
}

/// The torque for the held measurements and the reference at its current time; with
/// `dt`, the law's signals (PID integral, payload estimate, rate filter) advance over it.
/// Returns the warnings to log (joints whose torque limit starts to act).
fn control(
    built: &Built,
    p: &Parameters,
    inputs: &Inputs,
    state: &mut State,
    outputs: &mut Outputs,
    ws: &mut Workspace,
    dt: Option<f64>,
) -> Result<Vec<String>, String> {
    let model = &built.rigid;
    let q = JointVector::from_column_slice(&inputs.q);
    let measured_rate = JointVector::from_column_slice(&inputs.dq);
    let filter = &built.velocity_filter;
    let dq = match dt {
        Some(h) => filter
            .step(&mut state.velocity_filter, &measured_rate, h)
            .map_err(|e| format!("velocity_cutoff[{}]: {}", e.joint, e.reason))?,
        None => filter.settle(&mut state.velocity_filter, &measured_rate),
    };
    let reference = &state.reference;
    let r = JointReference {
        q: reference.q,
        dq: reference.dq,
        ddq: reference.ddq,
    };
    let (ext_p, ext_v) = external(inputs);
    let (x_d, v_d) = built
        .reference
        .desired(reference, reference.time, (&ext_p, &ext_v));
    let mut warnings = Vec::new();
    // nn_adaptive: the network's joint reference replaces the online IK's, and its
    // flexible-arm torque corrects the rigid feedforward (network::NnAdaptiveLaw).
    let (r, network_torque) = match &built.law {
        LawDesign::NnAdaptive { law, .. } => {
            let network_ws = ws
                .network
                .as_mut()
                .ok_or("the workspace has no buffers for the network")?;
            match state.path_clock.as_mut() {
                None => law.joint_reference(
                    built.model(),
                    &reference.base,
                    &mut ws.arm,
                    network_ws,
                    reference.time,
                    &x_d,
                    &v_d,
                )?,
                Some(clock) => {
                    // The path at the clock's time, its rates those of the task's pace;
                    // the torque correction is the network's along that pace, what it
                    // learnt.
                    let (x_path, v_path) =
                        built
                            .reference
                            .desired(reference, clock.time, (&ext_p, &ext_v));
                    let (path, correction) = law.joint_reference(
                        built.model(),
                        &reference.base,
                        &mut ws.arm,
                        network_ws,
                        clock.time,
                        &x_path,
                        &v_path,
                    )?;
                    let parameters = &built.reference.parameters;
                    let r = clock.reference(
                        reference.time,
                        parameters.ik_gain,
                        &path.q,
                        &path.dq,
                        &parameters.max_acceleration,
                        dt,
                    );
                    (r, correction)
                }
            }
        }
        // nn_correction: the network corrects the IK's rigid reference for the flexible
        // arm and adds the torque the rigid model misses (correction::NnCorrectionLaw).
        LawDesign::NnCorrection { law, .. } => {
            let corrected = law.joint_reference(correction_workspace(ws)?, &r)?;
            if let (Some(beyond), false) = (&corrected.beyond_bound, state.network_at_bound) {
                warnings.push(beyond.message(reference.time));
            }
            state.network_at_bound = corrected.beyond_bound.is_some();
            (corrected.reference, corrected.torque)
        }
        _ => (r, JointVector::zeros()),
    };
    let torque = match (&built.law, &mut state.law, built.law.adaptive()) {
        (LawDesign::Pid(pid), Law::Pid { integral }, _) => {
            let error = r.q - q;
            let error_rate = r.dq - dq;
            let tau = pid.step(integral, &error, &error_rate, dt.unwrap_or(0.0));
            outputs.lyapunov = 0.0;
            tau
        }
        (LawDesign::Adaptive { .. }, Law::Adaptive { estimate }, Some(ctrl))
        | (LawDesign::NnAdaptive { .. }, Law::NnAdaptive { estimate }, Some(ctrl))
        | (LawDesign::NnCorrection { .. }, Law::NnCorrection { estimate }, Some(ctrl)) => {
            let out = ctrl.evaluate(
                built.model(),
                &reference.base,
                &mut ws.arm,
                &q,
                &dq,
                &r,
                estimate,
            );
            let m = built.model().joint_inertia(&mut ws.arm, &q);
            let reference_theta = model.payload_parameters();
            outputs.lyapunov =
                ctrl.tracking_energy(&m, &out) + ctrl.parameter_energy(estimate, &reference_theta);
            if let Some(h) = dt {
                ctrl.adapt(estimate, &out.parameter_rate, h)?;
            }
            for (k, x) in estimate.iter().enumerate() {
                outputs.theta_hat[k] = *x;
            }
            // The drives' friction at the reference rate (not the measured one, whose sign
            // flips with every ripple of a slow joint).
            let friction = JointVector::from_fn(|i, _| {
                if p.friction_compensation[i].value {
                    built.drives.drives[i].friction_torque(r.dq[i])
                } else {
                    0.0
                }
            });
            out.torque + network_torque + friction
        }
        _ => return Err(format!("the law's state is not the {} law's", built.mode)),
    };
    if torque.iter().any(|x| !x.is_finite()) {
        return Err("the control torque is not finite".into());
    }
    // What the law asks beyond the drives' limits cannot be delivered: the command and
    // the spring wind-up below are those of the torque the drives can give.
    let drives = &built.drives;
    let (torque, limit_warnings) = limit_torque(&torque, &drives.torque_limit, &mut state.limiting);
    warnings.extend(limit_warnings);
    for i in 0..JOINTS {
        if p.joint_compensation {
            // The joint servo positions the motor side; the link side lags it by the
            // spring's deflection, which carries the torque less the rotor's own
            // inertia torque (the rigid model's armature).
            let spring_torque = torque[i] - drives.reflected_inertia[i] * r.ddq[i];
            outputs.q_ref[i] = r.q[i] + spring_torque / drives.joint_stiffness[i];
        } else {
            outputs.q_ref[i] = r.q[i];
        }
        outputs.tau_ff[i] = torque[i];
        outputs.dq_ref[i] = r.dq[i];
    }
    for k in 0..3 {
        outputs.ee_err[k] = inputs.ee_pos[k] - x_d[k];
        outputs.base_ref_pos[k] = reference.base.position[k];
    }
    let attitude = reference.base.orientation.quaternion();
    outputs.base_ref_quat = [attitude.w, attitude.i, attitude.j, attitude.k];
    Ok(warnings)
}

/// The buffers of the correction's evaluation (mode `nn_correction`).
fn correction_workspace(ws: &mut Workspace) -> Result<&mut correction::Workspace, String> {
    ws.correction
        .as_mut()
        .ok_or_else(|| "the workspace has no buffers for the correction".into())
}

/// That the reference's start is one initialisation makes of the parameters: the start
/// joints a measurement the input `q` accepts, the start position where the rigid model
/// puts the end effector there, or (with `anchor_at_measured`) a measured position within
/// the tolerance of it.
fn check_reference_start(
    p: &Parameters,
    built: &Built,
    motion: &ReferenceMotion,
) -> Result<(), String> {
    if let Some(i) = motion
        .start_joints
        .iter()
        .position(|x| x.abs() > MAX_JOINT_ANGLE)
    {
        return Err(format!(
            "field 'state.reference.start_joints[{i}]' = {} rad is beyond the range of input 'q[{}]' (+-{MAX_JOINT_ANGLE} rad)",
            motion.start_joints[i],
            i + 1
        ));
    }
    let rigid = built
        .rigid
        .end_effector_position(&mut built.rigid.workspace(), &motion.start_joints);
    let distance = (motion.start_position - rigid).norm();
    let start = || {
        format!(
            "field 'state.reference.start_position' = {:?} m is {distance:.3e} m from where the rigid model puts the end effector for start_joints",
            motion.start_position.as_slice()
        )
    };
    if p.anchor_at_measured && built.reference.scenario != Scenario::External {
        if distance > built.anchor_tolerance {
            return Err(format!(
                "{}: more than a deflection of the arm explains ({:.4} m), so no anchor at the measured end effector",
                start(),
                built.anchor_tolerance
            ));
        }
    } else if distance != 0.0 {
        return Err(format!(
            "{}: without anchor_at_measured (or in scenario external) the task starts exactly there",
            start()
        ));
    }
    Ok(())
}

/// That the reference's base pose is one the model makes: a pose on a free-floating base,
/// the inertial origin on a fixed one.
fn check_reference_base(built: &Built, motion: &ReferenceMotion) -> Result<(), String> {
    if built.floating.is_some() {
        motion
            .base
            .check()
            .map_err(|e| format!("field 'state.reference.base': {e}"))
    } else if motion.base != BasePose::default() {
        Err(format!(
            "field 'state.reference.base' = {:?} m, {:?}: the base of arm '{}' is fixed, so the reference keeps it at the origin",
            motion.base.position.as_slice(),
            motion.base.orientation.coords.as_slice(),
            built.arm
        ))
    } else {
        Ok(())
    }
}

/// That the limiting flags and the torque command agree with the drives' limits.
fn check_limiting(outputs: &Outputs, state: &State, drives: &DriveLimits) -> Result<(), String> {
    for i in 0..JOINTS {
        let (tau, limit) = (outputs.tau_ff[i], drives.torque_limit[i]);
        if tau.abs() > limit {
            return Err(format!(
                "field 'outputs.tau_ff[{i}]' = {tau} N m is beyond joint {}'s drive limit, {limit} N m",
                i + 1
            ));
        }
        if state.limiting[i] && tau.abs() != limit {
            return Err(format!(
                "field 'state.limiting[{i}]' is true, but tau_ff[{}] = {tau} N m is not at the drive's limit, {limit} N m",
                i + 1
            ));
        }
    }
    Ok(())
}

impl Model for NnAdaptiveCtrl {
    type Parameters = Parameters;
    type Inputs = Inputs;
    type Outputs = Outputs;
    type State = State;
    type Built = Built;
    type Workspace = Workspace;

    fn info() -> ModelInfo {
        ModelInfo {
            model_identifier: "nn_adaptive_ctrl",
            description: "Outer controller of the flexible arm: passivity-based adaptive control with a switching robust term (or the distributed PID baseline), with the hold/track reference generator",
            version: env!("CARGO_PKG_VERSION"),
            default_experiment: DefaultExperiment::fixed_step(2.0, 1e-3),
            log_categories: &[],
        }
    }

    fn declare(v: &mut Variables<Data<Self>>) {
        Self::declare_variables(v);
    }

    fn start(env: &Environment) -> Result<Start<Self>, String> {
        // The start values are the shipped system's configuration on the default arm.
        let config = SystemConfig::shipped()?;
        let default_arm = "lab9";
        let section = config.arm(default_arm)?;
        let q0 = config.q0();
        let mut parameters = Parameters {
            arm: Choice::new(default_arm),
            mode: Choice::new(&config.system_controller_of(default_arm)?.1.mode),
            scenario: Choice::new(&config.system_scenario),
            amplitude: ArmDependent::default(section.amplitude),
            period: ArmDependent::default(section.period),
            null_amplitude: ArmDependent::default(section.null_amplitude),
            ik_gain: 20.0,
            null_gain: config.gains.null_gain,
            ik_damping: 1e-2,
            // The gains are the rule's for the default arm: follow_arm below.
            lambda: [ArmDependent::default(0.0); JOINTS],
            e_gain: [ArmDependent::default(0.0); JOINTS],
            adaptation_rate: config.gains.adaptation_rate,
            rho: ArmDependent::default(section.rho),
            eta: config.gains.eta,
            kp: [ArmDependent::default(0.0); JOINTS],
            ki: [ArmDependent::default(0.0); JOINTS],
            kd: [ArmDependent::default(0.0); JOINTS],
            velocity_cutoff: [ArmDependent::default(0.0); JOINTS],
            reference_acceleration: [ArmDependent::default(0.0); JOINTS],
            // The system's for the default arm: follow_arm below.
            friction_compensation: [ArmDependent::default(true); JOINTS],
            joint_compensation: true,
            anchor_at_measured: true,
        };
        let (rigid, description) =
            rigid_model(default_arm, env).map_err(|e| format!("the default arm: {e}"))?;
        follow_arm(&mut parameters, default_arm, &rigid, &description)?;
        // Unconnected, the measured end effector is where the controller's own model puts it
        // at the start pose, consistent with the measured joint angles' start values.
        let ee = rigid.end_effector_position(&mut rigid.workspace(), &q0);
        Ok(Start {
            parameters,
            inputs: Inputs {
                q: config.run.q0,
                dq: [0.0; JOINTS],
                ee_pos: [ee.x, ee.y, ee.z],
                ee_ref_pos: [0.0; 3],
                ee_ref_vel: [0.0; 3],
            },
            outputs: Outputs {
                tau_ff: [0.0; JOINTS],
                q_ref: [0.0; JOINTS],
                dq_ref: [0.0; JOINTS],
                theta_hat: [0.0; 10],
                lyapunov: 0.0,
                ee_err: [0.0; 3],
                base_ref_pos: [0.0; 3],
                base_ref_quat: [1.0, 0.0, 0.0, 0.0],
            },
        })
    }

    /// The arm-dependent parameters that were not set follow the arm in use. All three
    /// choices are read first, so that a contradiction among them is reported before the
    /// arm is loaded, as initialisation always reported it.
    fn resolve(p: &mut Parameters, env: &Environment) -> Result<(), String> {
        let (arm, _, _) = choices(p)?;
        let (model, description) = rigid_model(&arm, env)?;
        follow_arm(p, &arm, &model, &description)
    }

    /// The outputs are the law's, first evaluated at `fmi2ExitInitializationMode`: in
    /// initialization mode they keep their start values whatever is set (their initial
    /// dependencies are none).
    fn initial_outputs(
        _parameters: &Parameters,
        _inputs: &Inputs,
        _outputs: &mut Outputs,
        _env: &Environment,
    ) -> Option<Result<(), String>> {
        Some(Ok(()))
    }

    fn build(p: &Parameters, env: &Environment) -> Result<Built, String> {
        let (arm, mode, scenario) = choices(p)?;
        let (rigid, description) = rigid_model(&arm, env)?;
        let floating = match description.base.kind {
            arm::BaseKind::FreeFloating => Some(FloatingArm::new(&description, rigid.payload())?),
            arm::BaseKind::Fixed => None,
        };
        let law = law_design(p, &mode, scenario, &description, env)
            .map_err(|e| format!("mode {mode}: {e}"))?;
        let reference = ReferenceGenerator::new(scenario, reference_parameters(p))?;
        let velocity_filter = VelocityFilter::new(values(&p.velocity_cutoff).into())
            .map_err(|e| format!("velocity_cutoff[{}]: {}", e.joint, e.reason))?;
        Ok(Built {
            arm,
            mode,
            anchor_tolerance: ANCHOR_TOLERANCE_OF_REACH * rigid.reach(),
            rigid,
            floating,
            drives: DriveLimits::of(&description),
            law,
            velocity_filter,
            reference,
        })
    }

    fn workspace(built: &Built) -> Workspace {
        Workspace {
            arm: built.rigid.workspace(),
            network: match &built.law {
                LawDesign::NnAdaptive { law, .. } => Some(law.network.workspace()),
                _ => None,
            },
            correction: match &built.law {
                LawDesign::NnCorrection { law, .. } => Some(law.network.workspace()),
                _ => None,
            },
        }
    }

    fn initialize(init: Initialize<'_, Self>) -> Result<State, String> {
        let Initialize {
            parameters: p,
            inputs,
            outputs,
            built,
            workspace: ws,
            log,
            ..
        } = init;
        let q0 = JointVector::from_column_slice(&inputs.q);
        if let LawDesign::NnAdaptive { law, .. } = &built.law {
            law.network
                .check_start_pose(&q0)
                .map_err(|e| format!("mode {}: {e}", built.mode))?;
        }
        let scenario = built.reference.scenario;
        // nn_correction: the rigid reference starts where its correction is the measured
        // pose, and its null space is drawn there, not a deflection away.
        let start = match &built.law {
            LawDesign::NnCorrection { law, .. } => {
                law.network
                    .check_pose(&q0, |i| format!("input 'q[{}]'", i + 1))
                    .map_err(|e| format!("mode {}: {e}", built.mode))?;
                law.rigid_start(correction_workspace(ws)?, &q0)
                    .map_err(|e| format!("mode {}: {e}", built.mode))?
            }
            _ => q0,
        };
        let mut reference = built.reference.start(&built.rigid, &mut ws.arm, &start);
        let mut warnings = Vec::new();
        if p.anchor_at_measured && scenario != Scenario::External {
            // A flexible arm at rest is not where the rigid model puts it (lab9's booms sag
            // by about 40 mm): the task starts where the end effector is, if the measured
            // position is one a deflection of this arm can explain.
            let (anchor, warning) = task_anchor(
                &Vector3::from(inputs.ee_pos),
                &reference.start_position,
                built.anchor_tolerance,
            );
            reference.start_position = anchor;
            warnings.extend(warning);
        }
        if let LawDesign::NnCorrection { .. } = &built.law {
            // The network's start leaves the rigid end effector off the task's start by its
            // error (a few tenths of a millimetre on lab9), which the IK would take up in
            // one step, a rate jump that its acceleration turns into a torque kick: the
            // rigid reference starts on the task instead.
            let options = rigid_arm::IkOptions {
                null_space_gain: 0.0,
                ..rigid_arm::IkOptions::default()
            };
            let on_task = built
                .rigid
                .solve_position(
                    &mut ws.arm,
                    &reference.start_position,
                    &reference.q,
                    &reference.q,
                    &options,
                )
                .map_err(|e| format!("mode {}: the rigid reference's start: {e}", built.mode))?
                .q;
            reference.q = on_task;
            reference.start_joints = on_task;
        }
        let mut state = State {
            law: built.law.start(),
            velocity_filter: built.velocity_filter.at_rest(),
            reference,
            limiting: [false; JOINTS],
            network_at_bound: false,
            path_clock: built.path_clock(),
        };
        warnings.extend(control(built, p, inputs, &mut state, outputs, ws, None)?);
        check_outputs(outputs)?;
        log.info(
            "logEvents",
            &format!(
                "{} control, scenario {}, arm {}",
                built.mode,
                Scenario::NAMES[scenario as usize],
                built.arm
            ),
        );
        for w in &warnings {
            log.warning(w);
        }
        Ok(state)
    }

    fn do_step(s: Step<'_, Self>) -> Result<(), StepError> {
        let Step {
            step,
            parameters,
            inputs,
            state,
            outputs,
            built,
            workspace,
            log,
            ..
        } = s;
        let warnings = control(
            built,
            parameters,
            inputs,
            state,
            outputs,
            workspace,
            Some(step),
        )
        .map_err(StepError::Error)?;
        let (p, v) = external(inputs);
        built
            .reference
            .advance(
                &mut state.reference,
                built.model(),
                &mut workspace.arm,
                step,
                (&p, &v),
            )
            .map_err(StepError::Discard)?;
        if let Some(clock) = state.path_clock.as_mut() {
            clock.advance(step);
        }
        check_outputs(outputs).map_err(StepError::Error)?;
        for w in &warnings {
            log.warning(w);
        }
        Ok(())
    }

    fn check_restored(data: &Data<Self>, state: &State, built: &Built) -> Result<(), String> {
        // Only the signals come from the bytes: they must be those of the law, the filter
        // and the reference that the restored parameters make.
        match (&built.law, &state.law) {
            (LawDesign::Pid(_), Law::Pid { .. }) => {}
            (LawDesign::Adaptive { law, .. }, Law::Adaptive { estimate }) => law
                .check_estimate(estimate)
                .map_err(|e| format!("field 'state.law.Adaptive.estimate': {e}"))?,
            (LawDesign::NnAdaptive { law, .. }, Law::NnAdaptive { estimate }) => {
                law.adaptive
                    .check_estimate(estimate)
                    .map_err(|e| format!("field 'state.law.NnAdaptive.estimate': {e}"))?;
                law.network
                    .check_start_pose(&state.reference.start_joints)
                    .map_err(|e| format!("field 'state.reference.start_joints': {e}"))?;
            }
            (LawDesign::NnCorrection { law, .. }, Law::NnCorrection { estimate }) => {
                law.adaptive
                    .check_estimate(estimate)
                    .map_err(|e| format!("field 'state.law.NnCorrection.estimate': {e}"))?;
                law.network.check_pose(&state.reference.start_joints, |i| {
                    format!("field 'state.reference.start_joints[{i}]'")
                })?;
            }
            (_, given) => {
                let variant = match given {
                    Law::Pid { .. } => "Pid",
                    Law::Adaptive { .. } => "Adaptive",
                    Law::NnAdaptive { .. } => "NnAdaptive",
                    Law::NnCorrection { .. } => "NnCorrection",
                };
                return Err(format!(
                    "field 'state.law' holds the signals of law {variant}, not those of the {} law of parameter 'mode'",
                    built.mode
                ));
            }
        }
        built
            .velocity_filter
            .check_state(&state.velocity_filter)
            .map_err(|e| format!("field 'state.velocity_filter': {e}"))?;
        check_reference_start(&data.parameters, built, &state.reference)?;
        check_reference_base(built, &state.reference)?;
        match (built.path_clock(), &state.path_clock) {
            (Some(_), Some(clock)) => clock
                .check()
                .map_err(|e| format!("field 'state.path_clock': {e}"))?,
            (None, None) => {}
            (expected, _) => {
                return Err(format!(
                "field 'state.path_clock' is {} where the parameters' law and reference have {}",
                if expected.is_some() { "empty" } else { "set" },
                if expected.is_some() { "one" } else { "none" }
            ))
            }
        }
        check_limiting(&data.outputs, state, &built.drives)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// An environment whose resources folder is laid out as the FMU's (arms/, weights/) with
    /// links into the source tree; one folder per test (`name`), as tests run in parallel.
    fn environment(name: &str) -> Environment {
        let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = std::env::temp_dir().join(format!("nn_ctrl_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::os::unix::fs::symlink(arm::shipped_dir(), dir.join("arms")).unwrap();
        std::os::unix::fs::symlink(crate_dir.join("weights"), dir.join("weights")).unwrap();
        Environment {
            instance_name: name.into(),
            resource_dir: Some(dir),
        }
    }

    fn remove(env: Environment) {
        if let Some(dir) = env.resource_dir {
            let _ = std::fs::remove_dir_all(dir);
        }
    }

    #[test]
    fn a_torque_within_the_limits_passes_and_one_beyond_is_limited_and_reported_once() {
        let limit = [96.0, 96.0, 96.0, 36.0, 36.0, 36.0, 9.0, 9.0, 9.0];
        let mut limiting = [false; JOINTS];
        let within =
            JointVector::from_fn(|i, _| 0.5 * limit[i] * if i % 2 == 0 { 1.0 } else { -1.0 });
        let (out, warnings) = limit_torque(&within, &limit, &mut limiting);
        assert_eq!(out, within);
        assert!(warnings.is_empty());

        let mut over = within;
        over[1] = -2.9e11;
        over[6] = 9.5;
        let (out, warnings) = limit_torque(&over, &limit, &mut limiting);
        assert_eq!(out[1], -96.0);
        assert_eq!(out[6], 9.0);
        assert_eq!(out[0], within[0]);
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(warnings[0].starts_with("tau_ff[2]") && warnings[0].contains("-2.900e11"));
        assert!(warnings[1].starts_with("tau_ff[7]") && warnings[1].contains("9.5 N m"));
        // Still beyond: no new warning; back within and beyond again: reported again.
        assert!(limit_torque(&over, &limit, &mut limiting).1.is_empty());
        assert!(limit_torque(&within, &limit, &mut limiting).1.is_empty());
        assert_eq!(limit_torque(&over, &limit, &mut limiting).1.len(), 2);
    }

    #[test]
    fn a_measured_end_effector_no_deflection_explains_is_not_the_anchor() {
        let rigid = Vector3::new(1.2, 0.0, 0.5);
        let tolerance = 0.15;
        // lab9's booms sag 42 mm: that is where the task starts.
        let sagging = rigid - Vector3::new(0.0, 0.0, 0.042);
        assert_eq!(task_anchor(&sagging, &rigid, tolerance), (sagging, None));
        // An unconnected input (0, 0, 0): the rigid model's end effector, with a warning.
        let (anchor, warning) = task_anchor(&Vector3::zeros(), &rigid, tolerance);
        assert_eq!(anchor, rigid);
        let warning = warning.unwrap();
        assert!(
            warning.contains("ee_pos") && warning.contains("1.3000 m"),
            "{warning}"
        );
    }

    #[test]
    fn the_start_values_are_the_shipped_configuration_on_lab9() {
        let config = SystemConfig::shipped().unwrap();
        let env = environment("start_values");
        let start = NnAdaptiveCtrl::start(&env).unwrap();
        let c = &start.parameters;
        assert_eq!(
            c.mode.value(&MODE).unwrap(),
            config.system_controller_of("lab9").unwrap().1.mode
        );
        assert_eq!(c.scenario.value(&SCENARIO).unwrap(), config.system_scenario);
        assert_eq!(start.inputs.q, config.run.q0);
        let lab9 = config.arm("lab9").unwrap();
        assert_eq!(
            [
                c.rho.value,
                c.period.value,
                c.amplitude.value,
                c.null_amplitude.value
            ],
            [lab9.rho, lab9.period, lab9.amplitude, lab9.null_amplitude]
        );
        assert_eq!(c.null_gain, config.gains.null_gain);
        assert_eq!(c.eta, config.gains.eta);
        assert_eq!(c.adaptation_rate, config.gains.adaptation_rate);
        // E = damping_rate M_ii with M_ii from the rigid model at the start pose.
        let (model, _) = rigid_model("lab9", &env).unwrap();
        let m = model.crba(&mut model.workspace(), &config.q0());
        for i in 0..JOINTS {
            assert_eq!(c.e_gain[i].value, config.gains.damping_rate * m[(i, i)]);
            assert_eq!(c.kp[i].value, config.gains.lambda * c.e_gain[i].value);
            assert!(!c.kp[i].set);
            assert_eq!(
                c.velocity_cutoff[i].value,
                config.gains_for("lab9").velocity_cutoff.values()[i]
            );
        }
        // The start pose is the one the shipped networks were trained for.
        for arm in arm::SHIPPED {
            let (_, description) = rigid_model(arm, &env).unwrap();
            let network = load_network(&env, &description).unwrap();
            assert_eq!(network.task_family().start_pose, config.run.q0, "{arm}");
            let path = correction::weights_path(&env.resource_dir.clone().unwrap(), arm);
            let correction =
                correction::CorrectionNetwork::load(&path, &description.content_hash()).unwrap();
            assert_eq!(correction.domain().start_pose, config.run.q0, "{arm}");
        }
        remove(env);
    }

    #[test]
    fn the_arm_in_use_sets_what_was_not_set_and_a_set_value_wins() {
        let config = SystemConfig::shipped().unwrap();
        let env = environment("follow_arm");
        let mut c = NnAdaptiveCtrl::start(&env).unwrap().parameters;
        let lab9_kp = c.kp;
        c.arm.set_code(2);
        c.kp[2] = ArmDependent::explicit(123.0);
        c.period = ArmDependent::explicit(30.0);
        NnAdaptiveCtrl::resolve(&mut c, &env).unwrap();
        // Resolving is idempotent: the layer checks a restored state's parameters by it.
        let mut again = c.clone();
        NnAdaptiveCtrl::resolve(&mut again, &env).unwrap();
        assert_eq!(again, c);
        let (model, _) = rigid_model("orbit9", &env).unwrap();
        let gains = config.joint_gains(
            "orbit9",
            &system_config::joint_inertias(&model, &config.q0()),
        );
        assert_eq!(c.kp[2].value, 123.0);
        assert_eq!(c.period.value, 30.0);
        assert_eq!(c.rho.value, config.arm("orbit9").unwrap().rho);
        for i in [0, 1, 3, 8] {
            assert_eq!(c.kp[i].value, gains.kp[i]);
            assert_eq!(c.e_gain[i].value, gains.damping[i]);
            assert_eq!(c.ki[i].value, gains.ki[i]);
            // orbit9's own inertias and rates, not lab9's start values
            assert_ne!(c.kp[i].value, lab9_kp[i].value, "joint {}", i + 1);
        }
        // orbit9's joint layer has no observer and its reference a bound; lab9's start
        // values are the opposite.
        let start = NnAdaptiveCtrl::start(&env).unwrap().parameters;
        let (_, description) = rigid_model("orbit9", &env).unwrap();
        let bound = config
            .reference_acceleration("orbit9", &description)
            .unwrap();
        for (i, bound) in bound.iter().enumerate() {
            assert!(c.friction_compensation[i].value && !start.friction_compensation[i].value);
            assert_eq!(c.reference_acceleration[i].value, *bound);
            assert!(*bound > 0.0 && start.reference_acceleration[i].value == 0.0);
        }
        remove(env);
    }
}
