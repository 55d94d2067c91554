//! The start values of the three FMUs for one arm of the shipped system, from its
//! configuration (`systems/flexarm.toml`, read and interpreted by the `system_config`
//! crate, whose tuning rule the controller FMU also applies to its defaults). The gains
//! scale with each joint's inertia M_ii at the start pose, from the controller's own rigid
//! model (`rigid_arm`'s CRBA, checked against Pinocchio by the tests); the joint layer's
//! parameters are the arm's `[arms.<arm>.joint_layer]`, and at another step than `[run]
//! step` ([`StepVariant`]) the DOB samples at the variant's T_s with its joint layer.
//!
//! Each String selector is written with its Integer twin (`arm_code`, `mode_code`,
//! `scenario_code`; `fmi2::choice`): OMSimulator applies no String start values, and with
//! the Integer it still runs the configuration.

use arm::ArmDescription;
use fmi2::ChoiceSpec;
use std::collections::BTreeMap;

use system_config::JointValue;
pub use system_config::{StepVariant, SystemConfig};

pub use arm::JOINTS;

/// A start value as the SSP parameter set writes it.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

/// Start values of one element (FMU) of the system, in order.
pub type Parameters = Vec<(String, Value)>;

/// The String value and its Integer twin.
fn choice(spec: &ChoiceSpec, value: &str) -> Result<[(String, Value); 2], String> {
    let code = spec.code_of(value).ok_or_else(|| {
        format!(
            "'{value}' has no code of parameter '{}' (codes for: {})",
            spec.code_name,
            spec.options.join(", ")
        )
    })?;
    Ok([
        (spec.name.to_string(), Value::String(value.to_string())),
        (spec.code_name.to_string(), Value::Integer(code)),
    ])
}

/// The start values of the plant, the DOB and the controller for `arm` with the arm's
/// system controller and the system's scenario, at `[run] step` or at the step of `variant`.
pub fn parameters(
    config: &SystemConfig,
    arm: &str,
    variant: Option<&StepVariant>,
) -> Result<BTreeMap<&'static str, Parameters>, String> {
    let section = config.arm(arm)?;
    let (_, controller) = config.system_controller_of(arm)?;
    let description =
        ArmDescription::load(arm, arm::shipped_dir().parent()).map_err(|e| e.to_string())?;
    let model = system_config::rigid_model(&description)?;
    let inertia = system_config::joint_inertias(&model, &config.q0());
    let gains = config.joint_gains(arm, &inertia);
    let per_joint = |name: &str, values: &[f64; JOINTS]| -> Parameters {
        (0..JOINTS)
            .map(|i| (format!("{name}[{}]", i + 1), Value::Real(values[i])))
            .collect()
    };

    let mut plant: Parameters = choice(&flex_arm_plant::ARM, arm)?.into();
    plant.extend(per_joint("q0", &config.run.q0));

    let mut dob: Parameters = choice(&joint_dob::ARM, arm)?.into();
    dob.push((
        "enable_dob".to_string(),
        Value::Boolean(controller.enable_dob),
    ));
    if let Some(v) = variant {
        dob.push(("T_s".to_string(), Value::Real(v.dob_sample_time)));
    }
    for (name, value) in &config.joint_layer(arm, variant)? {
        dob.extend((0..JOINTS).map(|i| {
            let value = match value.of(i) {
                JointValue::Real(x) => Value::Real(x),
                JointValue::Boolean(x) => Value::Boolean(x),
            };
            (format!("{name}[{}]", i + 1), value)
        }));
    }

    let mut law: Parameters = choice(&nn_adaptive_ctrl::ARM, arm)?.into();
    law.extend(choice(&nn_adaptive_ctrl::MODE, &controller.mode)?);
    law.extend(choice(
        &nn_adaptive_ctrl::SCENARIO,
        &config.system_scenario,
    )?);
    let g = &config.gains_for(arm);
    for (name, value) in [
        ("amplitude", section.amplitude),
        ("period", section.period),
        ("null_amplitude", section.null_amplitude),
        ("null_gain", g.null_gain),
        ("adaptation_rate", g.adaptation_rate),
        ("rho", section.rho),
        ("eta", g.eta),
    ] {
        law.push((name.to_string(), Value::Real(value)));
    }
    law.extend(per_joint("Lambda", &gains.lambda));
    law.extend(per_joint("E", &gains.damping));
    law.extend(per_joint("Kp", &gains.kp));
    law.extend(per_joint("Kd", &gains.kd));
    law.extend(per_joint("Ki", &gains.ki));
    law.extend(per_joint("velocity_cutoff", &gains.velocity_cutoff));
    law.extend(
        config
            .friction_compensation(arm, variant)?
            .iter()
            .enumerate()
            .map(|(i, c)| {
                (
                    format!("friction_compensation[{}]", i + 1),
                    Value::Boolean(*c),
                )
            }),
    );
    law.extend(per_joint(
        "reference_acceleration",
        &config.reference_acceleration(arm, &description)?,
    ));

    Ok(BTreeMap::from([
        ("plant", plant),
        ("dob", dob),
        ("controller", law),
    ]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// joint_dob's defaults are the shipped lab9 tuning, so that an FMU wired by hand with
    /// its defaults gets the joint layer the experiments use.
    #[test]
    fn joint_dob_defaults_are_the_lab9_tuning() {
        let config = SystemConfig::shipped().unwrap();
        let layer = &config.arm("lab9").unwrap().joint_layer;
        let expected = [
            ("servo_bandwidth", joint_dob::DEFAULT_SERVO_BANDWIDTH),
            ("servo_damping", joint_dob::DEFAULT_SERVO_DAMPING),
            ("observer_pole", joint_dob::DEFAULT_OBSERVER_POLE),
            ("qf_cutoff", joint_dob::DEFAULT_QF_CUTOFF),
        ];
        assert_eq!(layer.len(), expected.len(), "{:?}", layer.keys());
        for (name, default) in expected {
            for (joint, value) in default.iter().enumerate() {
                assert_eq!(
                    layer[name].of(joint),
                    JointValue::Real(*value),
                    "{name}[{}]",
                    joint + 1
                );
            }
        }
    }
}
