//! The rigid-equivalent arm as URDF, for rigid-body tools (Pinocchio, MuJoCo, ...).
//!
//! [`to_urdf`] writes the arm with no flexibility: every body is one rigid link with its
//! `inertial` (for a flexible body that inertial already includes the beam), every joint is
//! rigid (motor and link side locked). With `modes_per_direction = 0`, `rigid_joints = true`
//! and `friction = false` the plant is this arm, plus the rotors' armature that URDF has no
//! field for: [`armature_json`] writes it beside the URDF as `{"joint1": N^2 J_rotor, ...}`.
//!
//! The tree:
//!
//! ```text
//! base --joint1--> bodies[0] --joint2--> ... --joint9--> bodies[8]
//!      --end_effector_joint (fixed)--> end_effector --payload_joint (fixed)--> payload
//! ```
//!
//! * Link `base` carries the base inertial; links named after the bodies carry the bodies'
//!   inertials (origin = `com`, axes = body axes); link `end_effector` has no inertial; link
//!   `payload` (only if `payload_mass > 0`) is the solid cylinder of [`crate::Payload`]; its
//!   frame (fixed joint `payload_joint`) is at `payload.com` in the end-effector frame, with
//!   the end effector's axes, and its inertial at the frame origin.
//! * URDF joint `joint{i}` is the arm's joint i with the same axis and sign: its `<origin>`
//!   is `joint.origin`/`joint.rpy` in the parent link's frame (URDF's rpy convention is the
//!   description's), its `<axis>` is `joint.axis`. The joints are `revolute` with wide limits
//!   (±10π rad), not `continuous`: Pinocchio models a `continuous` joint by (cos, sin)
//!   (nq = 2), which would break the one-angle-per-joint mapping. `effort` is the peak
//!   joint torque N K_t i_max; `velocity` is a large placeholder (no limit is modelled).
//! * Numbers are written with `{:?}`, which round-trips every `f64` exactly.
//! * URDF does not say whether the base floats: a free-floating arm (`orbit9`) is loaded with
//!   a free-flyer root joint on `base` (Pinocchio: `buildModelFromUrdf(path,
//!   JointModelFreeFlyer())`), a fixed one (`lab9`) without (the `base` link is then fixed
//!   to the world, and Pinocchio does not count its mass in `computeTotalMass`). Gravity is
//!   not in URDF either: set the tool's gravity to the description's `gravity`.

use crate::{ArmDescription, Inertial};
use std::fmt::Write;

/// Joint position limit written for every revolute joint, rad (wide: no limit is modelled).
pub const JOINT_LIMIT: f64 = 10.0 * std::f64::consts::PI;

/// Joint velocity limit written for every revolute joint, rad/s (a placeholder).
pub const VELOCITY_LIMIT: f64 = 1.0e3;

/// Link names the export uses besides the bodies'.
pub const RESERVED_LINKS: [&str; 3] = ["base", "end_effector", "payload"];

/// The URDF joint name of the arm's joint `i` (1-based).
pub fn joint_name(i: usize) -> String {
    format!("joint{i}")
}

/// Checks that the body names make a well-formed URDF: non-empty, unique, none of
/// [`RESERVED_LINKS`]. (Other characters are escaped by [`to_urdf`].)
pub fn check_names(arm: &ArmDescription) -> Result<(), String> {
    for (i, b) in arm.bodies.iter().enumerate() {
        if b.name.is_empty() {
            return Err(format!("body {}: the name is empty", i + 1));
        }
        if RESERVED_LINKS.contains(&b.name.as_str()) {
            return Err(format!(
                "body {} is named '{}', a link name the URDF export uses itself",
                i + 1,
                b.name
            ));
        }
        if let Some(j) = arm.bodies[..i].iter().position(|o| o.name == b.name) {
            return Err(format!(
                "bodies {} and {} are both named '{}'",
                j + 1,
                i + 1,
                b.name
            ));
        }
    }
    Ok(())
}

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

fn triple(v: &[f64; 3]) -> String {
    format!("{:?} {:?} {:?}", v[0], v[1], v[2])
}

fn write_inertial(out: &mut String, i: &Inertial) {
    let [ixx, iyy, izz, ixy, ixz, iyz] = i.inertia;
    let _ = writeln!(out, "    <inertial>");
    let _ = writeln!(
        out,
        "      <origin xyz=\"{}\" rpy=\"0.0 0.0 0.0\"/>",
        triple(&i.com)
    );
    let _ = writeln!(out, "      <mass value=\"{:?}\"/>", i.mass);
    let _ = writeln!(
        out,
        "      <inertia ixx=\"{ixx:?}\" ixy=\"{ixy:?}\" ixz=\"{ixz:?}\" iyy=\"{iyy:?}\" iyz=\"{iyz:?}\" izz=\"{izz:?}\"/>"
    );
    let _ = writeln!(out, "    </inertial>");
}

fn write_link(out: &mut String, name: &str, inertial: Option<&Inertial>) {
    match inertial {
        Some(i) => {
            let _ = writeln!(out, "  <link name=\"{}\">", escape(name));
            write_inertial(out, i);
            let _ = writeln!(out, "  </link>");
        }
        None => {
            let _ = writeln!(out, "  <link name=\"{}\"/>", escape(name));
        }
    }
}

fn write_fixed_joint(
    out: &mut String,
    name: &str,
    parent: &str,
    child: &str,
    xyz: &[f64; 3],
    rpy: &[f64; 3],
) {
    let _ = writeln!(out, "  <joint name=\"{name}\" type=\"fixed\">");
    let _ = writeln!(out, "    <parent link=\"{}\"/>", escape(parent));
    let _ = writeln!(out, "    <child link=\"{}\"/>", escape(child));
    let _ = writeln!(
        out,
        "    <origin xyz=\"{}\" rpy=\"{}\"/>",
        triple(xyz),
        triple(rpy)
    );
    let _ = writeln!(out, "  </joint>");
}

/// The rigid-equivalent arm as URDF text, with a payload of `payload_mass` kg at the end
/// effector (no payload link if `payload_mass` is 0). See the module documentation for the
/// tree, the names and the conventions. Body names are expected to pass [`check_names`].
pub fn to_urdf(arm: &ArmDescription, payload_mass: f64) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        out,
        "<!-- Rigid-equivalent arm '{}' written by arm::urdf (no flexible links, rigid joints). \
         Base: {}; gravity {} m/s^2; payload {:?} kg. The rotors' armature N^2 J_rotor is in the \
         .armature.json file beside this one. -->",
        escape(&arm.name).replace("--", "- -"),
        match arm.base.kind {
            crate::BaseKind::FreeFloating => "free-floating (load with a free-flyer root joint)",
            crate::BaseKind::Fixed => "fixed (load without a root joint)",
        },
        triple(&arm.gravity),
        payload_mass
    );
    let _ = writeln!(out, "<robot name=\"{}\">", escape(&arm.name));
    write_link(&mut out, "base", Some(&arm.base.inertial));
    let mut parent = "base";
    for (k, body) in arm.bodies.iter().enumerate() {
        let j = &body.joint;
        let d = &body.drive;
        let effort = d.torque_limit();
        let _ = writeln!(
            out,
            "  <joint name=\"{}\" type=\"revolute\">",
            joint_name(k + 1)
        );
        let _ = writeln!(out, "    <parent link=\"{}\"/>", escape(parent));
        let _ = writeln!(out, "    <child link=\"{}\"/>", escape(&body.name));
        let _ = writeln!(
            out,
            "    <origin xyz=\"{}\" rpy=\"{}\"/>",
            triple(&j.origin),
            triple(&j.rpy)
        );
        let _ = writeln!(out, "    <axis xyz=\"{}\"/>", triple(&j.axis));
        let _ = writeln!(
            out,
            "    <limit lower=\"{:?}\" upper=\"{:?}\" effort=\"{effort:?}\" velocity=\"{VELOCITY_LIMIT:?}\"/>",
            -JOINT_LIMIT, JOINT_LIMIT
        );
        let _ = writeln!(out, "  </joint>");
        write_link(&mut out, &body.name, Some(&body.inertial));
        parent = &body.name;
    }
    let ee = &arm.end_effector;
    write_fixed_joint(
        &mut out,
        "end_effector_joint",
        parent,
        "end_effector",
        &ee.origin,
        &ee.rpy,
    );
    write_link(&mut out, "end_effector", None);
    if payload_mass > 0.0 {
        let p = &arm.payload;
        write_fixed_joint(
            &mut out,
            "payload_joint",
            "end_effector",
            "payload",
            &p.com,
            &[0.0; 3],
        );
        let inertial = Inertial {
            mass: payload_mass,
            com: [0.0; 3],
            inertia: p.inertia(payload_mass),
        };
        write_link(&mut out, "payload", Some(&inertial));
    }
    let _ = writeln!(out, "</robot>");
    out
}

/// The rotors' reflected inertias as JSON, `{"joint1": N^2 J_rotor, ...}` in kg m^2 (see
/// [`crate::Drive::reflected_inertia`]): the form Pinocchio's `model.armature` and MuJoCo's
/// `armature` take, keyed by the URDF joint names of [`to_urdf`].
pub fn armature_json(arm: &ArmDescription) -> String {
    let entries: Vec<String> = arm
        .bodies
        .iter()
        .enumerate()
        .map(|(k, b)| {
            format!(
                "  \"{}\": {:?}",
                joint_name(k + 1),
                b.drive.reflected_inertia()
            )
        })
        .collect();
    format!("{{\n{}\n}}\n", entries.join(",\n"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{shipped_dir, SHIPPED};
    use quick_xml::events::{BytesStart, Event};
    use quick_xml::Reader;
    use std::collections::HashMap;

    fn load(name: &str) -> ArmDescription {
        ArmDescription::load(name, shipped_dir().parent()).unwrap()
    }

    #[derive(Debug, Default)]
    struct JointInfo {
        name: String,
        kind: String,
        parent: String,
        child: String,
        origin_xyz: String,
        origin_rpy: String,
        axis: String,
        lower: String,
        upper: String,
        effort: String,
    }

    #[derive(Debug, Default)]
    struct Parsed {
        robot: String,
        links: Vec<String>,
        masses: HashMap<String, f64>,
        inertial_origin: HashMap<String, String>,
        inertia: HashMap<String, [f64; 6]>,
        joints: Vec<JointInfo>,
    }

    fn attr(e: &BytesStart, key: &str) -> String {
        e.try_get_attribute(key)
            .unwrap()
            .unwrap_or_else(|| panic!("attribute {key} missing"))
            .unescape_value()
            .unwrap()
            .into_owned()
    }

    fn num(s: &str) -> f64 {
        s.parse().unwrap_or_else(|_| panic!("not a number: {s}"))
    }

    fn nums(s: &str) -> [f64; 3] {
        let v: Vec<f64> = s.split_whitespace().map(num).collect();
        assert_eq!(v.len(), 3, "{s}");
        [v[0], v[1], v[2]]
    }

    /// Parses the URDF with quick-xml, checking that it is well-formed XML.
    fn parse(text: &str) -> Parsed {
        let mut reader = Reader::from_str(text);
        let mut p = Parsed::default();
        let mut stack: Vec<String> = Vec::new();
        let mut link = String::new();
        loop {
            let event = reader.read_event().expect("well-formed XML");
            let (e, empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(_) => {
                    stack.pop();
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            let tag = String::from_utf8(e.name().as_ref().to_vec()).unwrap();
            let parent = stack.last().cloned().unwrap_or_default();
            match (parent.as_str(), tag.as_str()) {
                ("", "robot") => p.robot = attr(e, "name"),
                ("robot", "link") => {
                    link = attr(e, "name");
                    p.links.push(link.clone());
                }
                ("robot", "joint") => p.joints.push(JointInfo {
                    name: attr(e, "name"),
                    kind: attr(e, "type"),
                    ..Default::default()
                }),
                ("inertial", "mass") => {
                    assert!(p
                        .masses
                        .insert(link.clone(), num(&attr(e, "value")))
                        .is_none())
                }
                ("inertial", "origin") => {
                    assert_eq!(attr(e, "rpy"), "0.0 0.0 0.0");
                    p.inertial_origin.insert(link.clone(), attr(e, "xyz"));
                }
                ("inertial", "inertia") => {
                    let v = ["ixx", "iyy", "izz", "ixy", "ixz", "iyz"].map(|k| num(&attr(e, k)));
                    p.inertia.insert(link.clone(), v);
                }
                ("joint", t) => {
                    let j = p.joints.last_mut().unwrap();
                    match t {
                        "parent" => j.parent = attr(e, "link"),
                        "child" => j.child = attr(e, "link"),
                        "origin" => {
                            j.origin_xyz = attr(e, "xyz");
                            j.origin_rpy = attr(e, "rpy");
                        }
                        "axis" => j.axis = attr(e, "xyz"),
                        "limit" => {
                            j.lower = attr(e, "lower");
                            j.upper = attr(e, "upper");
                            j.effort = attr(e, "effort");
                            assert!(num(&attr(e, "velocity")) > 0.0);
                        }
                        other => panic!("unexpected <{other}> in a joint"),
                    }
                }
                ("link", "inertial") => {}
                (parent, tag) => panic!("unexpected <{tag}> in <{parent}>"),
            }
            if !empty {
                stack.push(tag);
            }
        }
        assert!(stack.is_empty());
        p
    }

    #[test]
    fn urdf_is_well_formed_with_the_right_chain() {
        for name in SHIPPED {
            let arm = load(name);
            check_names(&arm).unwrap();
            let p = parse(&to_urdf(&arm, arm.payload.mass));
            assert_eq!(p.robot, name);
            let mut links = vec!["base".to_string()];
            links.extend(arm.bodies.iter().map(|b| b.name.clone()));
            links.extend(["end_effector".to_string(), "payload".to_string()]);
            assert_eq!(p.links, links);

            assert_eq!(p.joints.len(), 11);
            let revolute: Vec<&JointInfo> =
                p.joints.iter().filter(|j| j.kind == "revolute").collect();
            let fixed: Vec<&JointInfo> = p.joints.iter().filter(|j| j.kind == "fixed").collect();
            assert_eq!(revolute.len(), 9);
            assert_eq!(fixed.len(), 2);
            for (k, (j, body)) in revolute.iter().zip(&arm.bodies).enumerate() {
                assert_eq!(j.name, format!("joint{}", k + 1));
                assert_eq!(j.parent, links[k]);
                assert_eq!(j.child, body.name);
                // {:?} round-trips: the numbers are the description's, bit for bit.
                assert_eq!(nums(&j.origin_xyz), body.joint.origin);
                assert_eq!(nums(&j.origin_rpy), body.joint.rpy);
                assert_eq!(nums(&j.axis), body.joint.axis);
                assert_eq!(num(&j.lower), -JOINT_LIMIT);
                assert_eq!(num(&j.upper), JOINT_LIMIT);
                let d = &body.drive;
                assert_eq!(
                    num(&j.effort),
                    d.gear_ratio * d.torque_constant * d.max_current
                );
            }
            assert_eq!(fixed[0].name, "end_effector_joint");
            assert_eq!(fixed[0].parent, arm.bodies[8].name);
            assert_eq!(fixed[0].child, "end_effector");
            assert_eq!(nums(&fixed[0].origin_xyz), arm.end_effector.origin);
            assert_eq!(nums(&fixed[0].origin_rpy), arm.end_effector.rpy);
            assert_eq!(fixed[1].name, "payload_joint");
            assert_eq!(fixed[1].parent, "end_effector");
            assert_eq!(fixed[1].child, "payload");
            assert_eq!(nums(&fixed[1].origin_xyz), arm.payload.com);
            assert_eq!(nums(&fixed[1].origin_rpy), [0.0; 3]);

            // Every link but the end effector carries the description's inertial.
            assert!(!p.masses.contains_key("end_effector"));
            assert_eq!(p.masses["base"], arm.base.inertial.mass);
            for b in &arm.bodies {
                assert_eq!(p.masses[&b.name], b.inertial.mass);
                assert_eq!(nums(&p.inertial_origin[&b.name]), b.inertial.com);
                assert_eq!(p.inertia[&b.name], b.inertial.inertia);
            }
            assert_eq!(nums(&p.inertial_origin["payload"]), [0.0; 3]);
            assert_eq!(p.inertia["payload"], arm.payload.inertia(arm.payload.mass));
        }
    }

    #[test]
    fn masses_sum_to_the_description_total() {
        for name in SHIPPED {
            let arm = load(name);
            let bodies: f64 = arm.bodies.iter().map(|b| b.inertial.mass).sum();
            for payload in [arm.payload.mass, 3.25, 0.0] {
                let p = parse(&to_urdf(&arm, payload));
                let total: f64 = p.masses.values().sum();
                let expected = arm.base.inertial.mass + bodies + payload;
                assert!(
                    (total - expected).abs() <= 1e-12 * expected,
                    "{name}: {total} vs {expected}"
                );
                assert_eq!(p.masses.contains_key("payload"), payload > 0.0);
                assert_eq!(p.links.len(), if payload > 0.0 { 12 } else { 11 });
                let fixed = p.joints.iter().filter(|j| j.kind == "fixed").count();
                assert_eq!(fixed, if payload > 0.0 { 2 } else { 1 });
            }
        }
    }

    #[test]
    fn armature_is_the_reflected_rotor_inertia() {
        let arm = load("lab9");
        let text = armature_json(&arm);
        let body = text.trim().trim_start_matches('{').trim_end_matches('}');
        let entries: Vec<(String, f64)> = body
            .split(',')
            .map(|e| {
                let (k, v) = e.split_once(':').unwrap();
                (k.trim().trim_matches('"').to_string(), num(v.trim()))
            })
            .collect();
        assert_eq!(entries.len(), 9);
        for (k, ((name, value), b)) in entries.iter().zip(&arm.bodies).enumerate() {
            assert_eq!(name, &format!("joint{}", k + 1));
            assert_eq!(*value, b.drive.gear_ratio.powi(2) * b.drive.rotor_inertia);
        }
        // 160^2 * 3.3e-5
        assert!((entries[0].1 - 0.8448).abs() < 1e-12);
    }

    #[test]
    fn names_are_checked_and_escaped() {
        let mut arm = load("lab9");
        arm.bodies[3].name = "boom1".into();
        assert!(check_names(&arm)
            .unwrap_err()
            .contains("both named 'boom1'"));
        arm.bodies[3].name = "payload".into();
        assert!(check_names(&arm).unwrap_err().contains("'payload'"));
        arm.bodies[3].name = String::new();
        assert!(check_names(&arm).unwrap_err().contains("body 4"));
        arm.bodies[3].name = "a<&>\"b'".into();
        arm.name = "x--y".into();
        check_names(&arm).unwrap();
        let p = parse(&to_urdf(&arm, 1.0));
        assert_eq!(p.links[4], "a<&>\"b'");
        assert_eq!(p.joints[3].child, "a<&>\"b'");
        assert_eq!(p.joints[4].parent, "a<&>\"b'");
    }
}
