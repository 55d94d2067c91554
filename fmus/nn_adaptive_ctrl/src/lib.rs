//! `nn_adaptive_ctrl`: the outer controller as an FMI 2.0 Co-Simulation FMU (DESIGN.md
//! section 6). Modes `pid` (the distributed PID baseline), `adaptive` (Part B: the
//! passivity-based adaptive law with the switching term) and `nn_adaptive` (Parts A + B:
//! the adaptive law tracking the joint reference of the trained RBF-BP network, with the
//! network's flexible-arm feedforward, see [`network`]). Scenarios `hold`, `track`
//! (internal reference generator) and `external` (the `ee_ref_*` inputs; not with
//! `nn_adaptive`).
//!
//! Timing: `fmi2DoStep(t, h)` computes the torque from the measurements at t and the
//! reference at t (both held over the step), updates the payload estimate over h, and
//! advances the reference to t + h.

use adaptive_control::reference::{ReferenceGenerator, ReferenceParameters, Scenario};
use adaptive_control::{AdaptiveController, AdaptiveGains, JointPid, JointReference, PidGains};
use arm::ArmDescription;
use fmi2::{get, set, DefaultExperiment, Environment, Log, Model, ModelInfo, StepError, Variables};
use nalgebra::Vector3;
use rigid_arm::{DynamicParameters, JointVector, PayloadParameters, PhysicalBounds, RigidArm};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

pub mod network;

pub const JOINTS: usize = 9;

#[derive(Clone, Debug, Serialize, Deserialize)]
enum Law {
    Pid(JointPid),
    Adaptive(AdaptiveController),
    NnAdaptive(network::NnAdaptiveLaw),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NnAdaptiveCtrl {
    arm: String,
    mode: String,
    scenario: String,
    amplitude: f64,
    period: f64,
    null_amplitude: f64,
    ik_gain: f64,
    null_gain: f64,
    ik_damping: f64,
    lambda: [f64; JOINTS],
    e_gain: [f64; JOINTS],
    adaptation_rate: f64,
    rho: f64,
    eta: f64,
    kp: [f64; JOINTS],
    ki: [f64; JOINTS],
    kd: [f64; JOINTS],
    q: [f64; JOINTS],
    dq: [f64; JOINTS],
    ee_pos: [f64; 3],
    ee_ref_pos: [f64; 3],
    ee_ref_vel: [f64; 3],
    tau_ff: [f64; JOINTS],
    q_ref: [f64; JOINTS],
    dq_ref: [f64; JOINTS],
    theta_hat: [f64; 10],
    lyapunov: f64,
    ee_err: [f64; 3],
    joint_compensation: bool,
    anchor_at_measured: bool,
    /// Per joint: the drive's torsional stiffness and the rotor inertia seen at the joint,
    /// from the arm description at initialisation.
    joint_stiffness: [f64; JOINTS],
    reflected_inertia: [f64; JOINTS],
    law: Option<Law>,
    reference: Option<ReferenceGenerator>,
    #[serde(skip)]
    resource_dir: Option<PathBuf>,
    #[serde(skip)]
    model: Option<Arc<RigidArm>>,
}

fn positive(x: &f64) -> Result<(), String> {
    if *x > 0.0 {
        Ok(())
    } else {
        Err("must be positive".into())
    }
}

fn mode_check(s: &str) -> Result<(), String> {
    match s {
        "pid" | "adaptive" | "nn_adaptive" => Ok(()),
        other => Err(format!(
            "'{other}' is not one of: pid, adaptive, nn_adaptive"
        )),
    }
}

impl NnAdaptiveCtrl {
    fn rigid_model(&self) -> Result<(RigidArm, ArmDescription), String> {
        let description = ArmDescription::load(&self.arm, self.resource_dir.as_deref())
            .map_err(|e| format!("parameter 'arm': {e}"))?;
        let payload = PayloadParameters::from_description(&description, description.payload.mass)?;
        Ok((RigidArm::new(&description, &payload)?, description))
    }

    fn law(&self, description: &ArmDescription) -> Result<Law, String> {
        match self.mode.as_str() {
            "pid" => Ok(Law::Pid(JointPid::new(PidGains {
                proportional: JointVector::from_column_slice(&self.kp),
                integral: JointVector::from_column_slice(&self.ki),
                derivative: JointVector::from_column_slice(&self.kd),
            })?)),
            "adaptive" | "nn_adaptive" => {
                let gains = AdaptiveGains {
                    lambda: JointVector::from_column_slice(&self.lambda),
                    damping: JointVector::from_column_slice(&self.e_gain),
                    adaptation: DynamicParameters::repeat(self.adaptation_rate),
                    robust_gain: self.rho,
                    boundary_layer: self.eta,
                };
                // The estimate starts from the arm description's payload.
                let initial =
                    PayloadParameters::from_description(description, description.payload.mass)?
                        .dynamic_parameters();
                let adaptive = AdaptiveController::new(gains, initial, PhysicalBounds::default())?;
                if self.mode == "nn_adaptive" {
                    return self
                        .nn_adaptive_law(adaptive, description)
                        .map(Law::NnAdaptive);
                }
                Ok(Law::Adaptive(adaptive))
            }
            other => Err(mode_check(other)
                .err()
                .unwrap_or_else(|| format!("unknown mode '{other}'"))),
        }
    }

    /// The trained network of this arm from the FMU's resources (network::weights_path).
    fn load_network(&self, description: &ArmDescription) -> Result<network::JointNetwork, String> {
        let dir = self
            .resource_dir
            .as_deref()
            .ok_or("the FMU was given no resources folder, where the network's weights are")?;
        network::JointNetwork::load(
            &network::weights_path(dir, &description.name),
            &description.content_hash(),
        )
    }

    fn nn_adaptive_law(
        &self,
        adaptive: AdaptiveController,
        description: &ArmDescription,
    ) -> Result<network::NnAdaptiveLaw, String> {
        let network = self.load_network(description)?;
        let task = network::TaskParameters {
            scenario: Scenario::parse(&self.scenario)?,
            amplitude: self.amplitude,
            null_amplitude: self.null_amplitude,
            period: self.period,
        };
        network.check_task(&task.task(), &JointVector::from_column_slice(&self.q))?;
        Ok(network::NnAdaptiveLaw {
            adaptive,
            network: Some(Arc::new(network)),
            task,
        })
    }

    fn external(&self) -> (Vector3<f64>, Vector3<f64>) {
        (
            Vector3::from(self.ee_ref_pos),
            Vector3::from(self.ee_ref_vel),
        )
    }

    /// The torque for the held measurements and the reference at its current time; with
    /// `dt`, the law's state (PID integral, payload estimate) advances over it.
    fn control(&mut self, dt: Option<f64>) -> Result<(), String> {
        let model = self
            .model
            .clone()
            .ok_or("the controller was not initialized")?;
        let reference = self
            .reference
            .as_ref()
            .ok_or("the controller was not initialized")?;
        let mut ws = model.workspace();
        let q = JointVector::from_column_slice(&self.q);
        let dq = JointVector::from_column_slice(&self.dq);
        let r = JointReference {
            q: reference.q,
            dq: reference.dq,
            ddq: reference.ddq,
        };
        let (p, v) = self.external();
        let (x_d, v_d) = reference.desired(reference.time, (&p, &v));
        // nn_adaptive: the network's joint reference replaces the online IK's, and its
        // flexible-arm torque corrects the rigid feedforward (network::NnAdaptiveLaw).
        let (r, network_torque) = match &self.law {
            Some(Law::NnAdaptive(law)) => {
                law.joint_reference(&model, &mut ws, reference.time, &x_d, &v_d)?
            }
            _ => (r, JointVector::zeros()),
        };
        let torque = match self
            .law
            .as_mut()
            .ok_or("the controller was not initialized")?
        {
            Law::Pid(pid) => {
                let error = r.q - q;
                let error_rate = r.dq - dq;
                let tau = match dt {
                    Some(h) => pid.step(&error, &error_rate, h),
                    None => pid.step(&error, &error_rate, 0.0),
                };
                self.lyapunov = 0.0;
                tau
            }
            Law::Adaptive(ctrl)
            | Law::NnAdaptive(network::NnAdaptiveLaw { adaptive: ctrl, .. }) => {
                let out = ctrl.evaluate(&model, &mut ws, &q, &dq, &r);
                let m = model.crba(&mut ws, &q);
                let reference_theta = model.payload_parameters();
                self.lyapunov = ctrl.tracking_energy(&m, &out)
                    + ctrl.parameter_energy(&ctrl.estimate, &reference_theta);
                if let Some(h) = dt {
                    ctrl.adapt(&out.parameter_rate, h)?;
                }
                for (k, x) in ctrl.estimate.iter().enumerate() {
                    self.theta_hat[k] = *x;
                }
                out.torque + network_torque
            }
        };
        if torque.iter().any(|x| !x.is_finite()) {
            return Err("the control torque is not finite".into());
        }
        for i in 0..JOINTS {
            if self.joint_compensation {
                // The joint servo positions the motor side; the link side lags it by the
                // spring's deflection, which carries the torque less the rotor's own
                // inertia torque (the rigid model's armature).
                let spring_torque = torque[i] - self.reflected_inertia[i] * r.ddq[i];
                self.q_ref[i] = r.q[i] + spring_torque / self.joint_stiffness[i];
            } else {
                self.q_ref[i] = r.q[i];
            }
            self.tau_ff[i] = torque[i];
            self.dq_ref[i] = r.dq[i];
        }
        for k in 0..3 {
            self.ee_err[k] = self.ee_pos[k] - x_d[k];
        }
        Ok(())
    }
}

impl Model for NnAdaptiveCtrl {
    fn info() -> ModelInfo {
        ModelInfo {
            model_identifier: "nn_adaptive_ctrl",
            description: "Outer controller of the flexible arm: passivity-based adaptive control with a switching robust term (or the distributed PID baseline), with the hold/track reference generator",
            version: env!("CARGO_PKG_VERSION"),
            default_experiment: DefaultExperiment::fixed_step(2.0, 1e-3),
            log_categories: &[],
        }
    }

    fn declare(v: &mut Variables<Self>) {
        v.string("arm", get!(arm)).parameter(set!(arm)).description(
            "Arm description of the controller's rigid model: orbit9 | lab9 | path of a TOML file",
        );
        v.string("mode", get!(mode))
            .parameter(set!(mode))
            .check(|s: &String| mode_check(s))
            .description("Control law: pid | adaptive | nn_adaptive (the adaptive law on the trained network's joint reference and flexible-arm feedforward; needs resources/weights/<arm>.json and scenario hold or track)");
        v.string("scenario", get!(scenario))
            .parameter(set!(scenario))
            .check(|s: &String| Scenario::parse(s).map(|_| ()))
            .description("Reference: hold (end effector still, null-space reciprocation) | track (end effector along x) | external (ee_ref inputs)");
        for (name, unit, doc, get, set) in [
            (
                "amplitude",
                "m",
                "Amplitude of the end effector's reciprocation along x (track)",
                (|m: &Self| m.amplitude) as fn(&Self) -> f64,
                (|m: &mut Self, x| m.amplitude = x) as fn(&mut Self, f64),
            ),
            (
                "null_amplitude",
                "rad",
                "Amplitude of the null-space reciprocation (hold)",
                |m: &Self| m.null_amplitude,
                |m: &mut Self, x| m.null_amplitude = x,
            ),
        ] {
            v.real(name, get)
                .parameter(set)
                .unit(unit)
                .min(0.0)
                .description(doc);
        }
        for (name, unit, doc, get, set) in [
            (
                "period",
                "s",
                "Period of the reciprocation",
                (|m: &Self| m.period) as fn(&Self) -> f64,
                (|m: &mut Self, x| m.period = x) as fn(&mut Self, f64),
            ),
            (
                "ik_gain",
                "1/s",
                "Gain of the closed-loop inverse kinematics on the end-effector error",
                |m: &Self| m.ik_gain,
                |m: &mut Self, x| m.ik_gain = x,
            ),
            (
                "null_gain",
                "1/s",
                "Gain towards the null-space target",
                |m: &Self| m.null_gain,
                |m: &mut Self, x| m.null_gain = x,
            ),
            (
                "ik_damping",
                "m",
                "Damping of the least-squares inverse kinematics",
                |m: &Self| m.ik_damping,
                |m: &mut Self, x| m.ik_damping = x,
            ),
            (
                "adaptation_rate",
                "1",
                "Gamma^-1: adaptation rate of the ten payload parameters",
                |m: &Self| m.adaptation_rate,
                |m: &mut Self, x| m.adaptation_rate = x,
            ),
            (
                "eta",
                "rad/s",
                "Boundary layer of the switching term",
                |m: &Self| m.eta,
                |m: &mut Self, x| m.eta = x,
            ),
        ] {
            let mut b = v.real(name, get);
            b.parameter(set).check(positive).description(doc);
            if unit != "1" {
                b.unit(unit);
            }
        }
        v.boolean("anchor_at_measured", get!(anchor_at_measured))
            .parameter(set!(anchor_at_measured))
            .description("hold and track start at the measured end-effector position ee_pos at initialisation (on: where a flexible arm at rest really is; off: where the rigid model puts it for the measured joint angles)");
        v.boolean("joint_compensation", get!(joint_compensation))
            .parameter(set!(joint_compensation))
            .description("Flexible-joint compensation of the joint interface: q_ref is the motor-side position that deflects the joint spring by the commanded torque (q_d + tau/k), less the rotor's inertia torque; off for a plant with rigid joints");
        v.real("rho", get!(rho))
            .parameter(set!(rho))
            .unit("N.m")
            .min(0.0)
            .description("Bound of the switching robust term (0: off)");
        for i in 0..JOINTS {
            let n = i + 1;
            v.real(format!("Lambda[{n}]"), get!(lambda[i]))
                .parameter(set!(lambda[i]))
                .unit("1/s")
                .check(positive)
                .description(format!("Sliding-surface bandwidth of joint {n}"));
            v.real(format!("E[{n}]"), get!(e_gain[i]))
                .parameter(set!(e_gain[i]))
                .unit("N.m.s/rad")
                .check(positive)
                .description(format!("Damping gain on the sliding variable of joint {n}"));
            v.real(format!("Kp[{n}]"), get!(kp[i]))
                .parameter(set!(kp[i]))
                .unit("N.m/rad")
                .min(0.0)
                .description(format!("PID proportional gain of joint {n}"));
            v.real(format!("Ki[{n}]"), get!(ki[i]))
                .parameter(set!(ki[i]))
                .min(0.0)
                .description(format!("PID integral gain of joint {n}, N m/(rad s)"));
            v.real(format!("Kd[{n}]"), get!(kd[i]))
                .parameter(set!(kd[i]))
                .unit("N.m.s/rad")
                .min(0.0)
                .description(format!("PID derivative gain of joint {n}"));
        }
        for i in 0..JOINTS {
            let n = i + 1;
            v.real(format!("q[{n}]"), get!(q[i]))
                .input(set!(q[i]))
                .unit("rad")
                .description(format!("Measured link-side angle of joint {n}"));
            v.real(format!("dq[{n}]"), get!(dq[i]))
                .input(set!(dq[i]))
                .unit("rad/s")
                .description(format!("Measured link-side rate of joint {n}"));
        }
        for i in 0..3 {
            let n = i + 1;
            v.real(format!("ee_pos[{n}]"), get!(ee_pos[i]))
                .input(set!(ee_pos[i]))
                .unit("m")
                .description(format!("Measured end-effector position, component {n}"));
            v.real(format!("ee_ref_pos[{n}]"), get!(ee_ref_pos[i]))
                .input(set!(ee_ref_pos[i]))
                .unit("m")
                .description(format!(
                    "External end-effector reference position (scenario external), component {n}"
                ));
            v.real(format!("ee_ref_vel[{n}]"), get!(ee_ref_vel[i]))
                .input(set!(ee_ref_vel[i]))
                .unit("m/s")
                .description(format!(
                    "External end-effector reference velocity (scenario external), component {n}"
                ));
        }
        // The outputs change only in fmi2DoStep and fmi2ExitInitializationMode (where the
        // law is built and first evaluated): no input reaches them at a communication point,
        // and in initialization mode they keep their start values whatever is set.
        for i in 0..JOINTS {
            let n = i + 1;
            v.real(format!("tau_ff[{n}]"), get!(tau_ff[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("N.m")
                .description(format!("Torque command of joint {n}"));
            v.real(format!("q_ref[{n}]"), get!(q_ref[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("rad")
                .description(format!("Joint reference angle of joint {n}"));
            v.real(format!("dq_ref[{n}]"), get!(dq_ref[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("rad/s")
                .description(format!("Joint reference rate of joint {n}"));
        }
        for k in 0..10 {
            v.real(format!("theta_hat[{}]", k + 1), get!(theta_hat[k])).output().discrete().depends_on(&[]).initially_depends_on::<&str>(&[]).description(format!("Payload parameter estimate {} (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz in the end-effector frame, SI units)", k + 1));
        }
        v.real("lyapunov", get!(lyapunov)).output().discrete().depends_on(&[]).initially_depends_on::<&str>(&[]).unit("J").description("Lyapunov function (39) of the adaptive law, with the arm description's payload as the reference parameters (0 in pid mode)");
        for i in 0..3 {
            v.real(format!("ee_err[{}]", i + 1), get!(ee_err[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("m")
                .description(format!(
                    "End-effector error (measured minus desired), component {}",
                    i + 1
                ));
        }
    }

    fn new(env: &Environment) -> Result<Self, String> {
        Ok(Self {
            arm: "lab9".into(),
            mode: "adaptive".into(),
            scenario: "hold".into(),
            amplitude: 0.05,
            period: 4.0,
            null_amplitude: 0.2,
            ik_gain: 20.0,
            null_gain: 2.0,
            ik_damping: 1e-2,
            lambda: [5.0; JOINTS],
            e_gain: [20.0; JOINTS],
            adaptation_rate: 0.5,
            rho: 0.5,
            eta: 0.05,
            kp: [400.0; JOINTS],
            ki: [100.0; JOINTS],
            kd: [40.0; JOINTS],
            q: [0.0; JOINTS],
            dq: [0.0; JOINTS],
            ee_pos: [0.0; 3],
            ee_ref_pos: [0.0; 3],
            ee_ref_vel: [0.0; 3],
            tau_ff: [0.0; JOINTS],
            q_ref: [0.0; JOINTS],
            dq_ref: [0.0; JOINTS],
            theta_hat: [0.0; 10],
            lyapunov: 0.0,
            ee_err: [0.0; 3],
            joint_compensation: true,
            anchor_at_measured: true,
            joint_stiffness: [f64::INFINITY; JOINTS],
            reflected_inertia: [0.0; JOINTS],
            law: None,
            reference: None,
            resource_dir: env.resource_dir.clone(),
            model: None,
        })
    }

    fn exit_initialization(&mut self, log: &Log) -> Result<(), String> {
        let (model, description) = self.rigid_model()?;
        let scenario =
            Scenario::parse(&self.scenario).map_err(|e| format!("parameter 'scenario': {e}"))?;
        let law = self
            .law(&description)
            .map_err(|e| format!("mode {}: {e}", self.mode))?;
        let mut ws = model.workspace();
        let q0 = JointVector::from_column_slice(&self.q);
        let mut reference = ReferenceGenerator::new(
            &model,
            &mut ws,
            scenario,
            ReferenceParameters {
                amplitude: self.amplitude,
                period: self.period,
                null_amplitude: self.null_amplitude,
                ik_gain: self.ik_gain,
                null_gain: self.null_gain,
                damping: self.ik_damping,
            },
            &q0,
        )?;
        if self.anchor_at_measured && scenario != Scenario::External {
            // A flexible arm at rest is not where the rigid model puts it (lab9's booms sag
            // by about 40 mm): the task starts where the end effector is.
            reference.start_position = Vector3::from(self.ee_pos);
        }
        let mut next = self.clone();
        for (i, body) in description.bodies.iter().enumerate().take(JOINTS) {
            next.joint_stiffness[i] = body.drive.joint_stiffness;
            next.reflected_inertia[i] = body.drive.reflected_inertia();
        }
        next.model = Some(Arc::new(model));
        next.law = Some(law);
        next.reference = Some(reference);
        next.control(None)?;
        log.info(
            "logEvents",
            &format!(
                "{} control, scenario {}, arm {}",
                self.mode, self.scenario, self.arm
            ),
        );
        *self = next;
        Ok(())
    }

    fn do_step(&mut self, _time: f64, step: f64, _log: &Log) -> Result<(), StepError> {
        let mut next = self.clone();
        next.control(Some(step)).map_err(StepError::Error)?;
        let model = next
            .model
            .clone()
            .ok_or_else(|| StepError::Error("not initialized".into()))?;
        let external = next.external();
        let mut ws = model.workspace();
        next.reference
            .as_mut()
            .ok_or_else(|| StepError::Error("not initialized".into()))?
            .advance(&model, &mut ws, step, (&external.0, &external.1))
            .map_err(StepError::Discard)?;
        *self = next;
        Ok(())
    }

    fn after_restore(&mut self, current: &Self) -> Result<(), String> {
        self.resource_dir = current.resource_dir.clone();
        if self.reference.is_some() {
            let (model, description) = self.rigid_model()?;
            self.model = Some(Arc::new(model));
            if matches!(self.law, Some(Law::NnAdaptive(_))) {
                let network = Arc::new(self.load_network(&description)?);
                if let Some(Law::NnAdaptive(law)) = &mut self.law {
                    law.network = Some(network);
                }
            }
        }
        Ok(())
    }
}
