//! The variable table of the controller: every variable bound once to a field of the model's
//! `fmi2::Data`, with its causality, unit, range, description and dependencies. The
//! modelDescription, docs/variables.md and the C API's dispatch all come from it.

use super::*;

impl NnAdaptiveCtrl {
    pub(crate) fn declare_variables(v: &mut Variables<Data<Self>>) {
        v.choice(&ARM, |m| &m.parameters.arm, |m| &mut m.parameters.arm).description(
            "Arm description of the controller's rigid model: orbit9 | lab9 | path of a TOML file (or set arm_code); the gains and the reference's pace not set explicitly follow it",
        );
        v.choice(&MODE, |m| &m.parameters.mode, |m| &mut m.parameters.mode)
            .check(|s: &String| mode_check(s))
            .description("Control law: pid | adaptive | nn_adaptive (the adaptive law on the joint reference and flexible-arm feedforward of the network trained on the hold/track task family; needs resources/weights/<arm>.json, scenario hold or track and the trained start pose) | nn_correction (the adaptive law on the IK's reference corrected by the network of the flexible arm's correction over its domain: any scenario, any start pose within +-0.3 rad of the nominal one; needs resources/weights/<arm>_correction.json) (or set mode_code); default: lab9's shipped system's, nn_adaptive (orbit9's system files set nn_correction)");
        v.choice(&SCENARIO, |m| &m.parameters.scenario, |m| &mut m.parameters.scenario)
            .check(|s: &String| Scenario::parse(s).map(|_| ()))
            .description("Reference: hold (end effector still, null-space reciprocation) | track (end effector along x) | external (ee_ref inputs) (or set scenario_code); default: the shipped system's, track");
        // The reference's pace and the switching term's bound: systems/flexarm.toml's
        // [arms.<arm>] values for the arm in use unless set.
        type Get = fn(&Data<NnAdaptiveCtrl>) -> f64;
        type Put = fn(&mut Data<NnAdaptiveCtrl>) -> &mut ArmDependent;
        for (name, unit, doc, get, field) in [
            (
                "amplitude",
                "m",
                "Amplitude of the end effector's reciprocation along x (track)",
                (|m| m.parameters.amplitude.value) as Get,
                (|m| &mut m.parameters.amplitude) as Put,
            ),
            (
                "null_amplitude",
                "rad",
                "Amplitude of the null-space reciprocation (hold)",
                |m| m.parameters.null_amplitude.value,
                |m| &mut m.parameters.null_amplitude,
            ),
            (
                "period",
                "s",
                "Period of the reciprocation",
                |m| m.parameters.period.value,
                |m| &mut m.parameters.period,
            ),
            (
                "rho",
                "N.m",
                "Bound of the switching robust term (0: off)",
                |m| m.parameters.rho.value,
                |m| &mut m.parameters.rho,
            ),
        ] {
            let mut b = v.real(name, get);
            b.parameter(move |m: &mut Data<Self>, x| *field(m) = ArmDependent::explicit(x))
                .unit(unit)
                .description(format!("{doc}; unless set, systems/flexarm.toml's [arms.<arm>] value of the arm in use at initialisation (start value: lab9's)"));
            match name {
                "period" => b.min(PERIOD_RANGE.0).max(PERIOD_RANGE.1),
                "rho" => b.min(0.0).max(MAX_GAIN),
                "amplitude" => b.min(0.0).max(MAX_AMPLITUDE),
                _ => b.min(0.0).max(MAX_NULL_AMPLITUDE),
            };
        }
        for (name, unit, doc, get, set, (min, max)) in [
            (
                "ik_gain",
                "1/s",
                "Gain of the closed-loop inverse kinematics on the end-effector error",
                (|m: &Data<Self>| m.parameters.ik_gain) as fn(&Data<Self>) -> f64,
                (|m: &mut Data<Self>, x| m.parameters.ik_gain = x) as fn(&mut Data<Self>, f64),
                (MIN_RATE_GAIN, MAX_RATE_GAIN),
            ),
            (
                "null_gain",
                "1/s",
                "Gain towards the null-space target",
                |m: &Data<Self>| m.parameters.null_gain,
                |m: &mut Data<Self>, x| m.parameters.null_gain = x,
                (MIN_RATE_GAIN, MAX_RATE_GAIN),
            ),
            (
                "ik_damping",
                "m",
                "Damping of the least-squares inverse kinematics",
                |m: &Data<Self>| m.parameters.ik_damping,
                |m: &mut Data<Self>, x| m.parameters.ik_damping = x,
                IK_DAMPING_RANGE,
            ),
            (
                "adaptation_rate",
                "1",
                "Gamma^-1: adaptation rate of the ten payload parameters",
                |m: &Data<Self>| m.parameters.adaptation_rate,
                |m: &mut Data<Self>, x| m.parameters.adaptation_rate = x,
                (MIN_GAIN, MAX_GAIN),
            ),
            (
                "eta",
                "rad/s",
                "Boundary layer of the switching term",
                |m: &Data<Self>| m.parameters.eta,
                |m: &mut Data<Self>, x| m.parameters.eta = x,
                ETA_RANGE,
            ),
        ] {
            let mut b = v.real(name, get);
            b.parameter(set).min(min).max(max).description(doc);
            if unit != "1" {
                b.unit(unit);
            }
        }
        v.boolean("anchor_at_measured", get!(parameters.anchor_at_measured))
            .parameter(set!(parameters.anchor_at_measured))
            .description("hold and track start at the measured end-effector position ee_pos at initialisation (on: where a flexible arm at rest really is; off: where the rigid model puts it for the measured joint angles). A measured position farther than 10 % of the arm's reach from the rigid model's is not used (warning): no deflection explains it");
        v.boolean("joint_compensation", get!(parameters.joint_compensation))
            .parameter(set!(parameters.joint_compensation))
            .description("Flexible-joint compensation of the joint interface: q_ref is the motor-side position that deflects the joint spring by the commanded torque (q_d + tau/k), less the rotor's inertia torque; off for a plant with rigid joints");
        // The per-joint gains: systems/flexarm.toml's rule for the arm in use unless set.
        let rule = "unless set, systems/flexarm.toml's rule for the arm in use at initialisation (start value: lab9's)";
        for i in 0..JOINTS {
            let n = i + 1;
            v.real(format!("Lambda[{n}]"), get!(parameters.lambda[i].value))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.lambda[i] = ArmDependent::explicit(x)
                })
                .unit("1/s")
                .min(MIN_RATE_GAIN)
                .max(MAX_RATE_GAIN)
                .description(format!(
                    "Sliding-surface bandwidth of joint {n}; {rule}: lambda"
                ));
            v.real(format!("E[{n}]"), get!(parameters.e_gain[i].value))
                .parameter(move |m: &mut Data<Self>, x| m.parameters.e_gain[i] = ArmDependent::explicit(x))
                .unit("N.m.s/rad")
                .min(MIN_GAIN)
                .max(MAX_GAIN)
                .description(format!(
                    "Damping gain on the sliding variable of joint {n}; {rule}: damping_rate M_ii(q0)"
                ));
            v.real(format!("Kp[{n}]"), get!(parameters.kp[i].value))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.kp[i] = ArmDependent::explicit(x)
                })
                .unit("N.m/rad")
                .min(0.0)
                .max(MAX_GAIN)
                .description(format!(
                    "PID proportional gain of joint {n}; {rule}: lambda damping_rate M_ii(q0)"
                ));
            v.real(format!("Ki[{n}]"), get!(parameters.ki[i].value))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.ki[i] = ArmDependent::explicit(x)
                })
                .min(0.0)
                .max(MAX_GAIN)
                .description(format!(
                    "PID integral gain of joint {n}, N m/(rad s); {rule}: integral_rate Kp"
                ));
            v.real(format!("Kd[{n}]"), get!(parameters.kd[i].value))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.kd[i] = ArmDependent::explicit(x)
                })
                .unit("N.m.s/rad")
                .min(0.0)
                .max(MAX_GAIN)
                .description(format!(
                    "PID derivative gain of joint {n}; {rule}: damping_rate M_ii(q0)"
                ));
            v.real(format!("velocity_cutoff[{n}]"), get!(parameters.velocity_cutoff[i].value))
                .parameter(move |m: &mut Data<Self>, x| m.parameters.velocity_cutoff[i] = ArmDependent::explicit(x))
                .unit("Hz")
                .min(0.0)
                .max(MAX_VELOCITY_CUTOFF)
                .description(format!(
                    "Cutoff of the second-order Butterworth low-pass through which every law takes joint {n}'s measured rate dq (0: unfiltered); below half the sampling rate of the communication step; {rule}: velocity_cutoff"
                ));
            v.boolean(format!("friction_compensation[{n}]"), get!(parameters.friction_compensation[i].value))
                .parameter(move |m: &mut Data<Self>, x| m.parameters.friction_compensation[i] = ArmDependent::explicit(x))
                .description(format!(
                    "The model-based laws (adaptive, nn_adaptive, nn_correction) add joint {n}'s drive friction at the reference rate dq_ref (the arm description's viscous and smooth Coulomb friction, motor side, seen at the joint), for a joint on which no disturbance observer acts; unless set, on where the shipped joint layer of the arm in use has no observer on joint {n} (dob_active, systems/flexarm.toml; orbit9: every joint), at initialisation (start value: lab9's, off)"
                ));
            v.real(format!("reference_acceleration[{n}]"), get!(parameters.reference_acceleration[i].value))
                .parameter(move |m: &mut Data<Self>, x| m.parameters.reference_acceleration[i] = ArmDependent::explicit(x))
                .unit("rad/s2")
                .min(0.0)
                .max(MAX_REFERENCE_ACCELERATION)
                .description(format!(
                    "Largest acceleration of joint {n}'s reference (0: no bound): where the online IK's rates (pid, adaptive, nn_correction) would change faster, the change of all of them is scaled down and the IK's end-effector feedback takes up the lag; nn_adaptive, where any joint is bounded, reads its network's joint path at a clock that starts at rest and speeds up, and catches up with the task's time, only as fast as the bounds allow; {rule}: reference_torque_share tau_max / H_ii(q0), H the joint-space inertia on the arm's own base (the generalized inertia on a free-floating one)"
                ));
        }
        for i in 0..JOINTS {
            let n = i + 1;
            v.real(format!("q[{n}]"), get!(inputs.q[i]))
                .input(set!(inputs.q[i]))
                .unit("rad")
                .min(-MAX_JOINT_ANGLE)
                .max(MAX_JOINT_ANGLE)
                .description(format!("Measured link-side angle of joint {n} (start value: the shipped system's start pose, for which the network was trained)"));
            v.real(format!("dq[{n}]"), get!(inputs.dq[i]))
                .input(set!(inputs.dq[i]))
                .unit("rad/s")
                .min(-MAX_JOINT_RATE)
                .max(MAX_JOINT_RATE)
                .description(format!("Measured link-side rate of joint {n}"));
        }
        for i in 0..3 {
            let n = i + 1;
            v.real(format!("ee_pos[{n}]"), get!(inputs.ee_pos[i]))
                .input(set!(inputs.ee_pos[i]))
                .unit("m")
                .min(-MAX_POSITION)
                .max(MAX_POSITION)
                .description(format!("Measured end-effector position, component {n} (start value: where lab9's rigid model puts it at the start pose)"));
            v.real(format!("ee_ref_pos[{n}]"), get!(inputs.ee_ref_pos[i]))
                .input(set!(inputs.ee_ref_pos[i]))
                .unit("m")
                .min(-MAX_POSITION)
                .max(MAX_POSITION)
                .description(format!(
                    "External end-effector reference position (scenario external), component {n}"
                ));
            v.real(format!("ee_ref_vel[{n}]"), get!(inputs.ee_ref_vel[i]))
                .input(set!(inputs.ee_ref_vel[i]))
                .unit("m/s")
                .min(-MAX_SPEED)
                .max(MAX_SPEED)
                .description(format!(
                    "External end-effector reference velocity (scenario external), component {n}"
                ));
        }
        // The outputs change only in fmi2DoStep and fmi2ExitInitializationMode (where the
        // law is built and first evaluated): no input reaches them at a communication point,
        // and in initialization mode they keep their start values whatever is set.
        for i in 0..JOINTS {
            let n = i + 1;
            v.real(format!("tau_ff[{n}]"), get!(outputs.tau_ff[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("N.m")
                .description(format!("Torque command of joint {n}, limited to what its drive gives (N K_t i_max of the arm description; a warning when the limit starts to act)"));
            v.real(format!("q_ref[{n}]"), get!(outputs.q_ref[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("rad")
                .description(format!("Joint reference angle of joint {n}"));
            v.real(format!("dq_ref[{n}]"), get!(outputs.dq_ref[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("rad/s")
                .description(format!("Joint reference rate of joint {n}"));
        }
        for k in 0..10 {
            v.real(format!("theta_hat[{}]", k + 1), get!(outputs.theta_hat[k])).output().discrete().depends_on(&[]).initially_depends_on::<&str>(&[]).description(format!("Payload parameter estimate {} (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz in the end-effector frame, SI units)", k + 1));
        }
        v.real("lyapunov", get!(outputs.lyapunov)).output().discrete().depends_on(&[]).initially_depends_on::<&str>(&[]).unit("J").description("Lyapunov function (39) of the adaptive law, with the arm description's payload as the reference parameters (0 in pid mode)");
        for i in 0..3 {
            v.real(format!("ee_err[{}]", i + 1), get!(outputs.ee_err[i]))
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
        // Where the reference puts the base: 3 components of its origin, 4 of its attitude.
        for (quaternion, count, what) in [
            (false, 3, "origin"),
            (true, 4, "attitude quaternion (w, x, y, z)"),
        ] {
            let name = if quaternion {
                "base_ref_quat"
            } else {
                "base_ref_pos"
            };
            for k in 0..count {
                let mut b = v.real(format!("{name}[{}]", k + 1), move |m: &Data<Self>| {
                    if quaternion {
                        m.outputs.base_ref_quat[k]
                    } else {
                        m.outputs.base_ref_pos[k]
                    }
                });
                b.output()
                    .discrete()
                    .depends_on(&[])
                    .initially_depends_on::<&str>(&[])
                    .description(format!("Where the reference puts the base: its {what}, component {} (inertial frame, from the start; on a free-floating arm the reaction to the reference's joint motion by momentum conservation, on a fixed base the origin and the identity)", k + 1));
                if !quaternion {
                    b.unit("m");
                }
            }
        }
    }
}
