//! `joint_dob`: nine independent joint channels, each a discrete disturbance observer in
//! the current loop (the paper's section IV, Fig. 7) and a pole-placement joint servo with
//! integral action (56)-(57), as an FMI 2.0 Co-Simulation FMU. The design and the runtime
//! are the `dob` crate; this crate binds them to the variables of DESIGN.md section 5.
//! The channels' designs are what the parameters make ([`Built`], made again from the
//! parameters of a restored state); an FMU state holds only their signals ([`State`]).
//!
//! Timing: during `fmi2DoStep(t, h)` each channel runs h / T_s samples with the inputs held
//! at their values at t; the outputs hold the last sample's command. A Gauss-Seidel master
//! that steps this FMU before the plant therefore gives the plant the command computed
//! from its measurement at t.

pub mod documentation;
mod variables;

use arm::limits::{MAX_JOINT_ANGLE, MAX_JOINT_RATE, MAX_JOINT_TORQUE};
use arm::ArmDescription;
use clone_from::CloneFrom;
use dob::channel::{ChannelDesign, ChannelInputs, ChannelParams, ChannelState, NominalPlant};
use dob::design::{DEFAULT_CANCELATION_RADIUS, DEFAULT_Q_FILTER_ORDER, MAX_Q_FILTER_ORDER};
use dob::margins::{
    worst_margins, Feedbacks, FlexibleJoint, WorstMargins, REQUIRED_DELAY_MARGIN,
    REQUIRED_MODULUS_MARGIN,
};
use dob::DesignError;
use fmi2::checks::positive;
use fmi2::{
    get, set, Choice, ChoiceSpec, Data, DefaultExperiment, Environment, Initialize, Log, Model,
    ModelInfo, Start, Step, StepError, Variables,
};
use rigid_arm::{joint_inertia_range, JointVector};
use serde::{Deserialize, Serialize};

/// One channel per joint.
pub const CHANNELS: usize = arm::JOINTS;

// The default design, per channel, is the shipped lab9 tuning (systems/flexarm.toml,
// [arms.lab9.joint_layer]; the packager's tests check that the two agree): a servo on the
// rotor's own inertia (the default J_n) whose loops keep a modulus margin above 0.5 and
// at least four samples of delay margin on every lab9 joint over the workspace (seven at
// T_s = 0.5 ms).
pub const DEFAULT_SERVO_BANDWIDTH: [f64; CHANNELS] = [2.0; CHANNELS];
pub const DEFAULT_SERVO_DAMPING: [f64; CHANNELS] = [1.3, 1.3, 0.8, 1.0, 1.0, 0.8, 0.8, 0.8, 0.8];
pub const DEFAULT_OBSERVER_POLE: [f64; CHANNELS] =
    [50.0, 50.0, 50.0, 60.0, 60.0, 50.0, 50.0, 50.0, 50.0];
pub const DEFAULT_QF_CUTOFF: [f64; CHANNELS] = [2.0; CHANNELS];
pub const DEFAULT_WORKSPACE_HALFWIDTH: f64 = 0.6;

/// The String parameter `arm` and its Integer twin `arm_code` (`fmi2::choice`).
pub const ARM: ChoiceSpec = ChoiceSpec {
    name: "arm",
    code_name: "arm_code",
    options: &arm::ARM_CODES,
};

/// Parameters of one channel's nominal model and design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelSettings {
    pub inertia: f64,
    pub viscous: f64,
    pub torque_constant: f64,
    pub gear_ratio: f64,
    pub i_max: f64,
    /// `"num | den"` (coefficients, highest power first); empty: the physical model.
    pub nominal_tf: String,
    pub cancelation_radius: f64,
    pub qf_order: i32,
    pub qf_cutoff: f64,
    pub servo_bandwidth: f64,
    pub servo_damping: f64,
    pub observer_pole: f64,
    /// Whether this channel has a servo and an observer at all (the global `enable_servo`
    /// and `enable_dob` switch what there is): a joint without either is torque
    /// controlled, its current the feed-forward alone.
    pub servo_active: bool,
    pub dob_active: bool,
    /// Which drive values were set explicitly: those override the arm's.
    pub overridden: DriveOverrides,
}

/// The drive values of one channel that were set through their parameters.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriveOverrides {
    pub inertia: bool,
    pub viscous: bool,
    pub torque_constant: bool,
    pub gear_ratio: bool,
    pub i_max: bool,
}

/// The model: nine channels, each designed from its [`ChannelSettings`] and the arm's drive.
pub struct JointDob;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameters {
    arm: Choice,
    sample_time: f64,
    /// Tunable: read at each sample, not built in.
    enable_dob: bool,
    /// Tunable: read at each sample, not built in.
    enable_servo: bool,
    settings: Vec<ChannelSettings>,
    /// The servos must keep their margins over the inertias of this box of poses around
    /// the start (rad, every joint) ...
    workspace_halfwidth: f64,
    /// ... with any payload from 0 to this (kg); the arm description's payload unless set
    /// explicitly (then `max_payload_set`), filled in by `resolve`.
    max_payload: f64,
    max_payload_set: bool,
    /// Refuse a design that misses the margins (false: report them only).
    enforce_margins: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Inputs {
    q_ref: [f64; CHANNELS],
    dq_ref: [f64; CHANNELS],
    tau_ff: [f64; CHANNELS],
    q_meas: [f64; CHANNELS],
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Outputs {
    i_cmd: [f64; CHANNELS],
    d_hat: [f64; CHANNELS],
    servo_u: [f64; CHANNELS],
    /// Each channel's worst margins on the arm's flexible joint, and the range of link-side
    /// inertia (M_ii less the rotor's) they were checked over: set at initialisation, since
    /// they depend on the start pose (the measured angles).
    modulus_margin: [f64; CHANNELS],
    delay_margin: [i32; CHANNELS],
    link_inertia_min: [f64; CHANNELS],
    link_inertia_max: [f64; CHANNELS],
}

/// What the channels' designs run on: their signals, one [`ChannelState`] per channel.
#[derive(Debug, CloneFrom, Serialize, Deserialize)]
pub struct State {
    channels: Vec<ChannelState>,
}

/// What the parameters make: the arm description they name and the channels designed on
/// its drives.
pub struct Built {
    /// The margins at initialisation are computed on its drives and inertias.
    arm: ArmDescription,
    /// The settings in effect: the parameters, with J_n, b_n, K_t, N and i_max taken from
    /// the arm's drives unless they were set explicitly.
    effective_settings: Vec<ChannelSettings>,
    designs: Vec<ChannelDesign>,
    /// K_t N of each channel, from the effective settings.
    torque_per_current: [f64; CHANNELS],
    /// b_n of each channel, from the effective settings.
    nominal_viscous: [f64; CHANNELS],
    /// Each servo's reference lag, s: q_ref is advanced by it along dq_ref.
    reference_lag: [f64; CHANNELS],
}

/// What is reported once per instance (not part of the FMU state).
pub struct Workspace {
    /// A step of several samples was reported.
    multirate_reported: bool,
    /// Per channel: a tau_ff beyond the drive's N K_t i_max was reported.
    saturation_reported: [bool; CHANNELS],
}

fn parse_tf(text: &str) -> Result<(Vec<f64>, Vec<f64>), String> {
    let (num, den) = text
        .split_once('|')
        .ok_or("expected 'numerator coefficients | denominator coefficients'")?;
    let parse = |part: &str, what: &str| -> Result<Vec<f64>, String> {
        let v: Result<Vec<f64>, _> = part.split_whitespace().map(str::parse::<f64>).collect();
        let v = v.map_err(|e| format!("{what}: {e}"))?;
        if v.is_empty() {
            return Err(format!("{what} has no coefficients"));
        }
        Ok(v)
    };
    Ok((parse(num, "numerator")?, parse(den, "denominator")?))
}

/// The FMI name of the parameter a design error points to.
fn parameter_name(design_name: &str, channel: usize) -> String {
    let base = match design_name {
        "q_filter_cutoff_hz" | "cutoff_hz" => "qf_cutoff",
        "q_filter_order" | "order" => "qf_order",
        "servo_bandwidth_hz" | "bandwidth_hz" => "servo_bandwidth",
        "servo_damping" | "damping" => "servo_damping",
        "observer_pole_hz" => "observer_pole",
        "cancelation_radius" | "radius" => "cancelation_radius",
        "sample_time" => return "T_s".to_string(),
        "inertia" => "J_n",
        "viscous" => "b_n",
        "torque_constant" => "K_t",
        "gear_ratio" => "N",
        "i_max" => "i_max",
        "num" | "den" | "b" | "a" => "nominal_tf",
        other => other,
    };
    format!("{base}[{}]", channel + 1)
}

/// Link inertias at which each channel's margins are computed, log-spaced over its range:
/// the margins are not monotonic in the inertia (the anti-resonance moves through the
/// servo's band), so the ends alone do not bound them.
const LINK_INERTIAS_CHECKED: usize = 5;

/// The range of T_s, s. Below: the observer acts through the current amplifiers, which lag
/// by 0.2 ms (lab9) to 1 ms (orbit9) and whose digital current loops run at 8 to 32 kHz;
/// 10 us is a twentieth of the fastest lag and a third of the fastest current loop's
/// period, so a faster sample changes nothing the motor gets. Above: the Q-filter's cut-off
/// must be below a quarter of the sampling rate, at 1 s below 0.25 Hz, an eighth of the
/// default servo's 2 Hz: no design at that rate holds a joint.
pub const SAMPLE_TIME_RANGE: (f64, f64) = (1e-5, 1.0);

/// The most samples one communication step runs. A sample of the nine channels takes about
/// a microsecond, so this bounds a step to about a second of computation; a longer step
/// holds the measurement over more than a million samples, which no master of a closed loop
/// means (at the smallest T_s it is still 10 s).
pub const MAX_SAMPLES_PER_STEP: f64 = 1e6;

/// The range of J_n, kg m2: from a tenth of the smallest micro-motor's rotor (1 g cm2)
/// without a gear to a hundred times the largest joint inertia of the shipped arms (orbit9's
/// shoulder with its 200 kg payload on 15 m, about 1e5 kg m2), for a servo tuned on M_ii.
pub const NOMINAL_INERTIA_RANGE: (f64, f64) = (1e-8, 1e7);

/// The largest b_n, N m s/rad: ten thousand times orbit9's N^2 b_motor (100 N m s/rad).
pub const MAX_NOMINAL_VISCOUS: f64 = 1e6;

/// The range of K_t, N m/A: from micro motors (a few mN m/A) to the largest frameless torque
/// motors (tens of N m/A); the shipped drives have 0.03 to 0.3.
pub const TORQUE_CONSTANT_RANGE: (f64, f64) = (1e-4, 1e2);

/// The range of N: a direct drive (1) to multi-stage gears (1e4); the shipped drives have
/// 100 to 1000.
pub const GEAR_RATIO_RANGE: (f64, f64) = (1.0, 1e4);

/// The range of i_max, A: a milliampere (below, no motor of a joint moves) to the largest
/// current any amplifier gives (`arm::limits::MAX_CURRENT`); the shipped drives have 3 to 6.
pub const CURRENT_LIMIT_RANGE: (f64, f64) = (1e-3, arm::limits::MAX_CURRENT);

/// The range of qf_cutoff, servo_bandwidth and observer_pole, Hz: from a time constant of
/// about three minutes (slower, nothing is observed or servoed within a run) to the Nyquist
/// frequency of the shortest T_s (10 us); the design refuses what the T_s in use cannot
/// sample (the Q-filter below a quarter of its rate).
pub const FREQUENCY_RANGE: (f64, f64) = (1e-3, 5e4);

/// The range of servo_damping: below 0.01 the servo's poles ring for tens of periods, above
/// 10 one of them is 400 times slower than the bandwidth says (the shipped 0.8 to 1.3).
pub const SERVO_DAMPING_RANGE: (f64, f64) = (1e-2, 10.0);

/// The largest workspace_halfwidth, rad: +-pi covers every angle of a revolute joint.
pub const MAX_WORKSPACE_HALFWIDTH: f64 = std::f64::consts::PI;

fn settings_from(arm: &ArmDescription) -> Vec<ChannelSettings> {
    arm.bodies
        .iter()
        .enumerate()
        .map(|(i, b)| ChannelSettings {
            inertia: b.drive.reflected_inertia(),
            viscous: b.drive.reflected_viscous_friction(),
            torque_constant: b.drive.torque_constant,
            gear_ratio: b.drive.gear_ratio,
            i_max: b.drive.max_current,
            nominal_tf: String::new(),
            cancelation_radius: DEFAULT_CANCELATION_RADIUS,
            qf_order: DEFAULT_Q_FILTER_ORDER as i32,
            qf_cutoff: DEFAULT_QF_CUTOFF[i],
            servo_bandwidth: DEFAULT_SERVO_BANDWIDTH[i],
            servo_damping: DEFAULT_SERVO_DAMPING[i],
            observer_pole: DEFAULT_OBSERVER_POLE[i],
            servo_active: true,
            dob_active: true,
            overridden: DriveOverrides::default(),
        })
        .collect()
}

impl Parameters {
    /// The arm description of the parameter `arm` (or `arm_code`).
    fn load_arm(&self, env: &Environment) -> Result<ArmDescription, String> {
        ArmDescription::load(&self.arm.value(&ARM)?, env.resource_dir.as_deref())
            .map_err(|e| format!("parameter 'arm': {e}"))
    }

    /// The settings in effect: the parameters, with J_n, b_n, K_t, N and i_max taken from
    /// the arm's drives unless they were set explicitly (DESIGN.md section 5: the nominal
    /// models default to the arm's drives, explicit parameters override them). They are not
    /// written back into the parameters: J_n[n] and the others show what was set, or
    /// their start values.
    fn effective_settings(&self, arm: &ArmDescription) -> Vec<ChannelSettings> {
        let mut effective = self.settings.clone();
        for (u, from_arm) in effective.iter_mut().zip(settings_from(arm)) {
            let o = &u.overridden;
            if !o.inertia {
                u.inertia = from_arm.inertia;
            }
            if !o.viscous {
                u.viscous = from_arm.viscous;
            }
            if !o.torque_constant {
                u.torque_constant = from_arm.torque_constant;
            }
            if !o.gear_ratio {
                u.gear_ratio = from_arm.gear_ratio;
            }
            if !o.i_max {
                u.i_max = from_arm.i_max;
            }
        }
        effective
    }

    /// The channels designed with the settings in effect, or an error naming the channel
    /// and the parameter.
    fn design(&self, effective: &[ChannelSettings]) -> Result<Vec<ChannelDesign>, String> {
        let mut designs = Vec::with_capacity(CHANNELS);
        for (i, s) in effective.iter().enumerate() {
            let plant = if s.nominal_tf.trim().is_empty() {
                NominalPlant::Joint {
                    inertia: s.inertia,
                    viscous: s.viscous,
                    torque_constant: s.torque_constant,
                    gear_ratio: s.gear_ratio,
                }
            } else {
                let (num, den) = parse_tf(&s.nominal_tf).map_err(|e| {
                    format!("channel {}: parameter nominal_tf[{}]: {e}", i + 1, i + 1)
                })?;
                NominalPlant::Continuous { num, den }
            };
            let params = ChannelParams {
                plant,
                sample_time: self.sample_time,
                cancelation_radius: s.cancelation_radius,
                q_filter_order: s.qf_order.max(0) as usize,
                q_filter_cutoff_hz: s.qf_cutoff,
                servo_bandwidth_hz: s.servo_bandwidth,
                servo_damping: s.servo_damping,
                observer_pole_hz: s.observer_pole,
                i_max: s.i_max,
            };
            let design = ChannelDesign::new(params).map_err(|e| match &e {
                DesignError::InvalidParameter { name, .. } => format!(
                    "channel {}: parameter {}: {e}",
                    i + 1,
                    parameter_name(name, i)
                ),
                _ => format!("channel {}: {e}", i + 1),
            })?;
            designs.push(design);
        }
        Ok(designs)
    }

    /// Each channel's worst margins on the joint it really drives: the arm's drive (rotor,
    /// compliant gear, current amplifier) carrying a link whose inertia spans what the arm
    /// presents over the workspace box around the start pose (the measured angles) and the
    /// payloads from none to `max_payload` (resolved: the arm's unless set).
    /// Returns them with the link-inertia range of each channel.
    fn robustness(
        &self,
        arm: &ArmDescription,
        designs: &[ChannelDesign],
        q_meas: &[f64; CHANNELS],
    ) -> Result<Vec<(WorstMargins, f64, f64)>, String> {
        let centre = JointVector::from_fn(|i, _| q_meas[i]);
        let range = joint_inertia_range(arm, &centre, self.workspace_halfwidth, self.max_payload)
            .map_err(|e| format!("parameters workspace_halfwidth, max_payload: {e}"))?;
        let mut out = Vec::with_capacity(CHANNELS);
        for (i, design) in designs.iter().enumerate() {
            let drive = &arm.bodies[i].drive;
            let rotor = drive.reflected_inertia();
            // M_ii includes the rotor; what hangs behind the gear is the rest (never
            // exactly nothing, which the two-inertia model cannot represent).
            let floor = 1e-6 * rotor;
            let (low, high) = (
                (range.min[i] - rotor).max(floor),
                (range.max[i] - rotor).max(floor),
            );
            let joints: Vec<FlexibleJoint> = (0..LINK_INERTIAS_CHECKED)
                .map(|k| {
                    let fraction = k as f64 / (LINK_INERTIAS_CHECKED - 1) as f64;
                    FlexibleJoint {
                        rotor_inertia: rotor,
                        rotor_viscous: drive.reflected_viscous_friction(),
                        stiffness: drive.joint_stiffness,
                        damping: drive.joint_damping,
                        link_inertia: low * (high / low).powf(fraction),
                        torque_per_current: drive.gear_ratio * drive.torque_constant,
                        current_lag: drive.current_lag,
                    }
                })
                .collect();
            let settings = &self.settings[i];
            let feedbacks = Feedbacks::available(settings.servo_active, settings.dob_active);
            let worst = worst_margins(design, &joints, &feedbacks)
                .map_err(|e| format!("channel {}: the margins: {e}", i + 1))?;
            out.push((worst, low, high));
        }
        Ok(out)
    }
}

/// The command before the first sample: the feed-forward alone, scaled and limited with
/// the drive values of `settings`.
fn feed_forward_only(settings: &[ChannelSettings], inputs: &Inputs, outputs: &mut Outputs) {
    for (i, s) in settings.iter().enumerate() {
        let limit = s.i_max;
        outputs.i_cmd[i] =
            (inputs.tau_ff[i] / (s.torque_constant * s.gear_ratio)).clamp(-limit, limit);
        outputs.d_hat[i] = 0.0;
        outputs.servo_u[i] = 0.0;
    }
}

/// Warns, once per channel, of a feed-forward beyond what the drive gives (N K_t i_max):
/// the channel's current saturates at i_max whatever the rest of the loop asks.
fn report_saturation(inputs: &Inputs, built: &Built, workspace: &mut Workspace, log: &Log) {
    for (i, design) in built.designs.iter().enumerate() {
        let i_max = design.params().i_max;
        let limit = built.torque_per_current[i] * i_max;
        if inputs.tau_ff[i].abs() > limit && !workspace.saturation_reported[i] {
            log.warning(&format!(
                "tau_ff[{n}] = {} N m is beyond joint {n}'s drive (N K_t i_max = {limit} N m): its current saturates at i_max[{n}] = {} A (reported once)",
                inputs.tau_ff[i],
                i_max,
                n = i + 1
            ));
            workspace.saturation_reported[i] = true;
        }
    }
}

/// One sample of every channel with the held inputs.
fn sample(
    parameters: &Parameters,
    inputs: &Inputs,
    built: &Built,
    state: &mut State,
    outputs: &mut Outputs,
) {
    let channels = built.designs.iter().zip(&mut state.channels);
    for (i, (design, channel)) in channels.enumerate() {
        let enable_servo = parameters.enable_servo && parameters.settings[i].servo_active;
        let enable_dob = parameters.enable_dob && parameters.settings[i].dob_active;
        let viscous_feedforward = if enable_servo {
            built.nominal_viscous[i] * inputs.dq_ref[i]
        } else {
            0.0
        };
        // The servo follows its reference with the lag of its closed loop (72 ms at
        // 4 Hz); dq_ref advances the reference by it, so that a moving q_ref is met.
        let lead = if enable_servo {
            built.reference_lag[i] * inputs.dq_ref[i]
        } else {
            0.0
        };
        let out = design.step(
            channel,
            &ChannelInputs {
                q_ref: inputs.q_ref[i] + lead,
                q_meas: inputs.q_meas[i],
                i_ff: (inputs.tau_ff[i] + viscous_feedforward) / built.torque_per_current[i],
                enable_dob,
                enable_servo,
            },
        );
        outputs.i_cmd[i] = out.i_cmd;
        outputs.d_hat[i] = out.d_hat * built.torque_per_current[i];
        outputs.servo_u[i] = out.servo_u;
    }
}

impl Model for JointDob {
    type Parameters = Parameters;
    type Inputs = Inputs;
    type Outputs = Outputs;
    type State = State;
    type Built = Built;
    type Workspace = Workspace;

    fn info() -> ModelInfo {
        ModelInfo {
            model_identifier: "joint_dob",
            description: "Nine joint channels: discrete disturbance observer in the current loop (Q-filter design with cancelable/non-cancelable zero factorisation) and a pole-placement RST servo with integral action and anti-windup",
            version: env!("CARGO_PKG_VERSION"),
            default_experiment: DefaultExperiment::fixed_step(1.0, 1e-3),
            log_categories: &[],
        }
    }

    fn declare(v: &mut Variables<Data<Self>>) {
        Self::declare_variables(v);
    }

    fn start(env: &Environment) -> Result<Start<Self>, String> {
        let arm = "lab9";
        let description = ArmDescription::load(arm, env.resource_dir.as_deref())
            .map_err(|e| format!("the default arm: {e}"))?;
        let zero = [0.0; CHANNELS];
        Ok(Start {
            parameters: Parameters {
                arm: Choice::new(arm),
                sample_time: 1e-3,
                enable_dob: true,
                enable_servo: true,
                settings: settings_from(&description),
                workspace_halfwidth: DEFAULT_WORKSPACE_HALFWIDTH,
                max_payload: description.payload.mass,
                max_payload_set: false,
                enforce_margins: true,
            },
            inputs: Inputs {
                q_ref: zero,
                dq_ref: zero,
                tau_ff: zero,
                q_meas: zero,
            },
            outputs: Outputs {
                i_cmd: zero,
                d_hat: zero,
                servo_u: zero,
                modulus_margin: zero,
                delay_margin: [0; CHANNELS],
                link_inertia_min: zero,
                link_inertia_max: zero,
            },
        })
    }

    fn resolve(parameters: &mut Parameters, env: &Environment) -> Result<(), String> {
        // max_payload shows the payload the margins were checked for; the drive values are
        // not filled in (see `effective_settings`).
        if !parameters.max_payload_set {
            parameters.max_payload = parameters.load_arm(env)?.payload.mass;
        }
        Ok(())
    }

    fn initial_outputs(
        parameters: &Parameters,
        inputs: &Inputs,
        outputs: &mut Outputs,
        env: &Environment,
    ) -> Option<Result<(), String>> {
        // Before the first sample the command is the feed-forward alone, scaled and limited
        // with the drive values in effect (the arm's, unless set explicitly): no design and
        // no margins are needed for it. An arm that cannot be loaded is reported by
        // fmi2ExitInitializationMode; until then the parameters stand in.
        let settings = parameters
            .load_arm(env)
            .map(|arm| parameters.effective_settings(&arm))
            .unwrap_or_else(|_| parameters.settings.clone());
        feed_forward_only(&settings, inputs, outputs);
        Some(Ok(()))
    }

    fn build(parameters: &Parameters, env: &Environment) -> Result<Built, String> {
        let arm = parameters.load_arm(env)?;
        let effective_settings = parameters.effective_settings(&arm);
        let designs = parameters.design(&effective_settings)?;
        let mut torque_per_current = [0.0; CHANNELS];
        let mut nominal_viscous = [0.0; CHANNELS];
        let mut reference_lag = [0.0; CHANNELS];
        for (i, (u, design)) in effective_settings.iter().zip(&designs).enumerate() {
            torque_per_current[i] = u.torque_constant * u.gear_ratio;
            nominal_viscous[i] = u.viscous;
            reference_lag[i] = design.reference_lag();
        }
        Ok(Built {
            arm,
            effective_settings,
            designs,
            torque_per_current,
            nominal_viscous,
            reference_lag,
        })
    }

    fn workspace(_built: &Built) -> Workspace {
        Workspace {
            multirate_reported: false,
            saturation_reported: [false; CHANNELS],
        }
    }

    fn initialize(init: Initialize<'_, Self>) -> Result<State, String> {
        let (built, log) = (init.built, init.log);
        let robustness =
            init.parameters
                .robustness(&built.arm, &built.designs, &init.inputs.q_meas)?;
        for (i, (worst, low, high)) in robustness.iter().enumerate() {
            let n = i + 1;
            if init.parameters.enforce_margins && !worst.are_sufficient() {
                let observer = |feedbacks: Feedbacks| match feedbacks {
                    Feedbacks::Servo => "servo alone",
                    Feedbacks::ServoAndObserver => "servo and observer",
                    Feedbacks::Observer => "observer alone",
                };
                return Err(format!(
                    "channel {n}: the design misses the robustness margins on joint {n}'s \
                     flexible drive (link inertia {low:.4} to {high:.4} kg m2): modulus margin \
                     {:.3} (at {:.4} kg m2, {}; needs >= {REQUIRED_MODULUS_MARGIN}), \
                     delay margin {} samples (at {:.4} kg m2, {}; needs >= \
                     {REQUIRED_DELAY_MARGIN}); change servo_bandwidth[{n}] (or \
                     observer_pole[{n}], servo_damping[{n}], qf_cutoff[{n}], J_n[{n}]), or set \
                     enforce_margins = false to run it anyway",
                    worst.modulus_margin,
                    worst.modulus_margin_at.0,
                    observer(worst.modulus_margin_at.1),
                    worst.delay_margin,
                    worst.delay_margin_at.0,
                    observer(worst.delay_margin_at.1),
                ));
            }
        }
        for (i, (worst, low, high)) in robustness.iter().enumerate() {
            init.outputs.modulus_margin[i] = worst.modulus_margin;
            init.outputs.delay_margin[i] = worst.delay_margin.min(i32::MAX as usize) as i32;
            init.outputs.link_inertia_min[i] = *low;
            init.outputs.link_inertia_max[i] = *high;
            if !worst.are_sufficient() {
                log.warning(&format!(
                    "channel {}: modulus margin {:.3}, delay margin {} samples: below the \
                     required {REQUIRED_MODULUS_MARGIN} and {REQUIRED_DELAY_MARGIN} \
                     (enforce_margins = false)",
                    i + 1,
                    worst.modulus_margin,
                    worst.delay_margin
                ));
            }
        }
        let channels = built
            .designs
            .iter()
            .zip(&init.inputs.q_meas)
            .map(|(design, &q_meas)| {
                let mut channel = design.rest();
                design.reset_at(&mut channel, q_meas);
                channel
            })
            .collect();
        log.info(
            "logEvents",
            &format!(
                "designed {CHANNELS} channels at T_s = {} s (Q-filter cut-off of channel 1: {} Hz)",
                init.parameters.sample_time, built.effective_settings[0].qf_cutoff
            ),
        );
        feed_forward_only(&built.effective_settings, init.inputs, init.outputs);
        Ok(State { channels })
    }

    fn do_step(s: Step<'_, Self>) -> Result<(), StepError> {
        let (step, sample_time) = (s.step, s.parameters.sample_time);
        // Steps are whole numbers of samples up to the rounding of the master's time
        // arithmetic; a step that is all rounding (the last one of a master accumulating
        // its time) runs no sample, like the layer's rounding-sized steps.
        let rounding = fmi2::ROUNDING_STEP_FRACTION;
        if step <= rounding * sample_time {
            return Ok(());
        }
        let samples = step / sample_time;
        if samples > MAX_SAMPLES_PER_STEP {
            return Err(StepError::Error(format!(
                "communication step {step:e} s is {samples:.3e} samples of T_s = {sample_time} s, more than \
                 the {MAX_SAMPLES_PER_STEP:.0e} samples one step runs; make shorter steps"
            )));
        }
        let whole = samples.round();
        if whole < 1.0 || (samples - whole).abs() > rounding * whole {
            return Err(StepError::Error(format!(
                "communication step {step} s is not a multiple of T_s = {sample_time} s"
            )));
        }
        if whole > 1.0 && !s.workspace.multirate_reported {
            // Within the step the measurement is held and only the last sample's current
            // reaches the plant, while each channel's observer and servo take every
            // sample's current as applied: on lab9 under a 2 ms Jacobi master with 1 ms
            // samples this loses the arm where 2 ms samples keep it.
            s.log.warning(&format!(
                "T_s: the communication step {step} s is {whole} samples of T_s = {sample_time} s; within it q_meas is held and the plant gets only the last i_cmd, so the loop is not the one whose margins were computed (set T_s to the communication step)"
            ));
            s.workspace.multirate_reported = true;
        }
        report_saturation(s.inputs, s.built, s.workspace, s.log);
        for _ in 0..whole as usize {
            sample(s.parameters, s.inputs, s.built, s.state, s.outputs);
        }
        Ok(())
    }

    fn check_shape(data: &Data<Self>) -> Result<(), String> {
        let len = data.parameters.settings.len();
        if len != CHANNELS {
            return Err(format!(
                "field 'parameters.settings' has {len} channels, the FMU has {CHANNELS}"
            ));
        }
        Ok(())
    }

    fn check_restored(_data: &Data<Self>, state: &State, built: &Built) -> Result<(), String> {
        let len = state.channels.len();
        if len != CHANNELS {
            return Err(format!(
                "field 'state.channels' has {len} channels, the FMU has {CHANNELS}"
            ));
        }
        for (i, (channel, design)) in state.channels.iter().zip(&built.designs).enumerate() {
            design
                .check_state(channel)
                .map_err(|e| e.within(&format!("state.channels[{i}]")).to_string())?;
        }
        Ok(())
    }
}
