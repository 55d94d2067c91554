//! The variable table of the joint layer: every variable bound once to a field of the model's
//! `fmi2::Data`, with its causality, unit, range, description and dependencies. The
//! modelDescription, docs/variables.md and the C API's dispatch all come from it.

use super::*;

impl JointDob {
    pub(crate) fn declare_variables(v: &mut Variables<Data<Self>>) {
        v.choice(&ARM, |m| &m.parameters.arm, |m| &mut m.parameters.arm)
            .description("Arm description whose joint drives give the nominal models: orbit9 | lab9 | path of a TOML file (or set arm_code)");
        v.real("T_s", get!(parameters.sample_time))
            .parameter(set!(parameters.sample_time))
            .unit("s")
            .min(SAMPLE_TIME_RANGE.0)
            .max(SAMPLE_TIME_RANGE.1)
            .description("Sample time of the observers and servos; communication steps must be multiples of it, and should equal it: within a longer step the measurement is held and the plant gets only the step's last current, which is not the loop whose margins were computed (a warning says so)");
        v.boolean("enable_dob", get!(parameters.enable_dob))
            .tunable_parameter(set!(parameters.enable_dob))
            .description("Subtract the disturbance estimate from the current command");
        v.boolean("enable_servo", get!(parameters.enable_servo))
            .tunable_parameter(set!(parameters.enable_servo))
            .description("Close the joint servo; false passes tau_ff through as current");
        v.real("workspace_halfwidth", get!(parameters.workspace_halfwidth))
            .parameter(set!(parameters.workspace_halfwidth))
            .unit("rad")
            .min(0.0)
            .max(MAX_WORKSPACE_HALFWIDTH)
            .description("The servos' margins are checked over the link inertias of the box of poses within this angle of the start pose, every joint");
        v.real("max_payload", get!(parameters.max_payload))
            .parameter(|m: &mut Data<Self>, x| {
                m.parameters.max_payload = x;
                m.parameters.max_payload_set = true;
            })
            .unit("kg")
            .min(0.0)
            .max(arm::limits::MAX_PAYLOAD_MASS)
            .description("The servos' margins are checked for payloads from 0 to this; default: the arm description's payload, a value set here overrides it");
        v.boolean("enforce_margins", get!(parameters.enforce_margins))
            .parameter(set!(parameters.enforce_margins))
            .description("Refuse (at fmi2ExitInitializationMode) a channel whose modulus margin is below 0.5 or whose delay margin is below 3 samples on the arm's flexible joint; false: only report them");
        for i in 0..CHANNELS {
            let n = i + 1;
            v.real(format!("J_n[{n}]"), get!(parameters.settings[i].inertia))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.settings[i].inertia = x;
                    m.parameters.settings[i].overridden.inertia = true;
                })
                .unit("kg.m2")
                .min(NOMINAL_INERTIA_RANGE.0)
                .max(NOMINAL_INERTIA_RANGE.1)
                .description(format!(
                    "Nominal inertia seen at joint {n} (motor side, reflected)"
                ));
            v.real(format!("b_n[{n}]"), get!(parameters.settings[i].viscous))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.settings[i].viscous = x;
                    m.parameters.settings[i].overridden.viscous = true;
                })
                .unit("N.m.s/rad")
                .min(0.0)
                .max(MAX_NOMINAL_VISCOUS)
                .description(format!("Nominal viscous coefficient at joint {n}; default: the arm drive's N^2 b_motor, a value set here overrides it"));
            v.real(format!("K_t[{n}]"), get!(parameters.settings[i].torque_constant))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.settings[i].torque_constant = x;
                    m.parameters.settings[i].overridden.torque_constant = true;
                })
                .unit("N.m/A")
                .min(TORQUE_CONSTANT_RANGE.0)
                .max(TORQUE_CONSTANT_RANGE.1)
                .description(format!("Motor torque constant of joint {n}; default: the arm drive's, a value set here overrides it"));
            v.real(format!("N[{n}]"), get!(parameters.settings[i].gear_ratio))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.settings[i].gear_ratio = x;
                    m.parameters.settings[i].overridden.gear_ratio = true;
                })
                .min(GEAR_RATIO_RANGE.0)
                .max(GEAR_RATIO_RANGE.1)
                .description(format!("Gear ratio of joint {n}; default: the arm drive's, a value set here overrides it"));
            v.real(format!("i_max[{n}]"), get!(parameters.settings[i].i_max))
                .parameter(move |m: &mut Data<Self>, x| {
                    m.parameters.settings[i].i_max = x;
                    m.parameters.settings[i].overridden.i_max = true;
                })
                .unit("A")
                .min(CURRENT_LIMIT_RANGE.0)
                .max(CURRENT_LIMIT_RANGE.1)
                .description(format!("Current limit of channel {n} (the servo's integrator does not wind up beyond it); default: the arm drive's, a value set here overrides it"));
            v.string(format!("nominal_tf[{n}]"), get!(parameters.settings[i].nominal_tf))
                .parameter(set!(parameters.settings[i].nominal_tf))
                .description(format!("General nominal model of channel {n}, current to angle, as 'num | den' (coefficients, highest power first); empty: K_t N / (s (J_n s + b_n))"));
            v.real(format!("cancelation_radius[{n}]"), get!(parameters.settings[i].cancelation_radius))
                .parameter(set!(parameters.settings[i].cancelation_radius))
                // (0, 1]: any positive radius is a design (a tiny one cancels nothing)
                .min(0.0)
                .check(positive)
                .max(1.0)
                .description(format!("Zeros of channel {n}'s nominal model inside this radius (and away from the negative real axis) are cancelled by the Q-filter"));
            v.integer(
                format!("qf_order[{n}]"),
                get!(parameters.settings[i].qf_order),
            )
            .parameter(set!(parameters.settings[i].qf_order))
            .min(1)
            .max(MAX_Q_FILTER_ORDER as i32)
            .description(format!("Order of channel {n}'s Q-filter low-pass"));
            v.real(format!("qf_cutoff[{n}]"), get!(parameters.settings[i].qf_cutoff))
                .parameter(set!(parameters.settings[i].qf_cutoff))
                .unit("Hz")
                .min(FREQUENCY_RANGE.0)
                .max(FREQUENCY_RANGE.1)
                .description(format!("Cut-off frequency of channel {n}'s Q-filter (below a quarter of the sampling rate)"));
            v.real(
                format!("servo_bandwidth[{n}]"),
                get!(parameters.settings[i].servo_bandwidth),
            )
            .parameter(set!(parameters.settings[i].servo_bandwidth))
            .unit("Hz")
            .min(FREQUENCY_RANGE.0)
            .max(FREQUENCY_RANGE.1)
            .description(format!(
                "Natural frequency of channel {n}'s dominant closed-loop poles A_c"
            ));
            v.real(
                format!("servo_damping[{n}]"),
                get!(parameters.settings[i].servo_damping),
            )
            .parameter(set!(parameters.settings[i].servo_damping))
            .min(SERVO_DAMPING_RANGE.0)
            .max(SERVO_DAMPING_RANGE.1)
            .description(format!(
                "Damping ratio of channel {n}'s dominant closed-loop poles A_c"
            ));
            v.real(
                format!("observer_pole[{n}]"),
                get!(parameters.settings[i].observer_pole),
            )
            .parameter(set!(parameters.settings[i].observer_pole))
            .unit("Hz")
            .min(FREQUENCY_RANGE.0)
            .max(FREQUENCY_RANGE.1)
            .description(format!(
                "Frequency of channel {n}'s fast real observer poles A_o"
            ));
            v.boolean(format!("servo_active[{n}]"), get!(parameters.settings[i].servo_active))
                .parameter(set!(parameters.settings[i].servo_active))
                .description(format!("Channel {n} has a servo (switched by enable_servo); false: joint {n} is not position-servoed, its margins are not checked for loops through the servo"));
            v.boolean(format!("dob_active[{n}]"), get!(parameters.settings[i].dob_active))
                .parameter(set!(parameters.settings[i].dob_active))
                .description(format!("Channel {n} has a disturbance observer (switched by enable_dob); false with servo_active[{n}] false: joint {n} is torque controlled, its current the feed-forward alone"));
        }
        for i in 0..CHANNELS {
            let n = i + 1;
            v.real(format!("q_ref[{n}]"), get!(inputs.q_ref[i]))
                .input(set!(inputs.q_ref[i]))
                .unit("rad")
                .min(-MAX_JOINT_ANGLE)
                .max(MAX_JOINT_ANGLE)
                .description(format!("Reference angle of joint {n}"));
            v.real(format!("dq_ref[{n}]"), get!(inputs.dq_ref[i]))
                .input(set!(inputs.dq_ref[i]))
                .unit("rad/s")
                .min(-MAX_JOINT_RATE)
                .max(MAX_JOINT_RATE)
                .description(format!("Reference rate of joint {n} (while the servo is on: advances q_ref by the servo's lag along it, and feeds forward the nominal viscous torque b_n dq_ref)"));
            v.real(format!("tau_ff[{n}]"), get!(inputs.tau_ff[i]))
                .input(set!(inputs.tau_ff[i]))
                .unit("N.m")
                .min(-MAX_JOINT_TORQUE)
                .max(MAX_JOINT_TORQUE)
                .description(format!(
                    "Feed-forward torque of joint {n} from the outer controller: its model of the joint's load, so the observer estimates only the rest (beyond the drive's N K_t i_max the current saturates, with a warning the first time)"
                ));
            v.real(format!("q_meas[{n}]"), get!(inputs.q_meas[i]))
                .input(set!(inputs.q_meas[i]))
                .unit("rad")
                .min(-MAX_JOINT_ANGLE)
                .max(MAX_JOINT_ANGLE)
                .description(format!(
                    "Measured motor-side angle of joint {n} (divided by N)"
                ));
        }
        for i in 0..CHANNELS {
            let n = i + 1;
            // The outputs change only in fmi2DoStep: no input reaches them at a communication
            // point. In initialization mode the command is the feed-forward alone, scaled and
            // limited by the drive (initial_outputs).
            v.real(format!("i_cmd[{n}]"), get!(outputs.i_cmd[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on(&[
                    "arm".to_string(),
                    "arm_code".to_string(),
                    format!("K_t[{n}]"),
                    format!("N[{n}]"),
                    format!("i_max[{n}]"),
                    format!("tau_ff[{n}]"),
                ])
                .unit("A")
                .description(format!("Current command of joint {n}, saturated at i_max"));
            v.real(format!("d_hat[{n}]"), get!(outputs.d_hat[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("N.m")
                .description(format!(
                    "Estimate of the disturbance torque of joint {n} that tau_ff does not account for (bounded)"
                ));
            v.real(format!("servo_u[{n}]"), get!(outputs.servo_u[i]))
                .output()
                .discrete()
                .depends_on(&[])
                .initially_depends_on::<&str>(&[])
                .unit("A")
                .description(format!("Servo share of the current command of joint {n}"));
        }
        for i in 0..CHANNELS {
            let n = i + 1;
            v.real(format!("modulus_margin[{n}]"), get!(outputs.modulus_margin[i]))
                .output()
                .discrete()
                .depends_on(&[])
                // computed when initialization mode ends, from the parameters and the start
                // pose; inside it they are 0
                .initially_depends_on::<&str>(&[])
                .description(format!("Channel {n}'s smallest modulus margin min|1 + L| on the arm's flexible joint over the checked link inertias, observer on and off (0: a loop that does not settle); set at initialization"));
            v.integer(format!("delay_margin[{n}]"), get!(outputs.delay_margin[i]))
                .output()
                .discrete()
                .depends_on(&[])
                // computed when initialization mode ends, from the parameters and the start
                // pose; inside it they are 0
                .initially_depends_on::<&str>(&[])
                .description(format!("Channel {n}'s smallest delay margin: extra samples of loop delay at which its loop no longer settles (a Jacobi master adds one); set at initialization"));
            v.real(format!("link_inertia_min[{n}]"), get!(outputs.link_inertia_min[i]))
                .output()
                .discrete()
                .depends_on(&[])
                // computed when initialization mode ends, from the parameters and the start
                // pose; inside it they are 0
                .initially_depends_on::<&str>(&[])
                .unit("kg.m2")
                .description(format!("Smallest link-side inertia behind joint {n}'s gear over which its margins were checked"));
            v.real(format!("link_inertia_max[{n}]"), get!(outputs.link_inertia_max[i]))
                .output()
                .discrete()
                .depends_on(&[])
                // computed when initialization mode ends, from the parameters and the start
                // pose; inside it they are 0
                .initially_depends_on::<&str>(&[])
                .unit("kg.m2")
                .description(format!("Largest link-side inertia behind joint {n}'s gear over which its margins were checked"));
        }
    }
}
