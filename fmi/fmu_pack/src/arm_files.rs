//! The plant FMU carries its arms for rigid-body tools (issue 15): for each shipped arm,
//! `resources/urdf/<arm>.urdf` (the rigid-equivalent arm, `arm::urdf::to_urdf` with the
//! description's payload) and `resources/urdf/<arm>.armature.json` (the rotors' armature
//! N^2 J_rotor, which URDF has no field for), written by the same code as the `arm_urdf`
//! command from the descriptions the FMU itself ships, so that a user loads the same arm
//! in Pinocchio, MuJoCo or a viewer without building the project.

use arm::{urdf, ArmDescription, BaseKind, SHIPPED};
use std::path::Path;

/// Writes the URDF and armature files into `resources` (the FMU's staged resources folder,
/// which holds `arms/`) and returns the documentation section that names them.
pub fn write_plant_arm_files(resources: &Path) -> Result<String, String> {
    let folder = resources.join("urdf");
    std::fs::create_dir_all(&folder).map_err(|e| format!("{}: {e}", folder.display()))?;
    let mut rows = String::new();
    for name in SHIPPED {
        let arm = ArmDescription::load(name, Some(resources)).map_err(|e| e.to_string())?;
        urdf::check_names(&arm).map_err(|e| format!("arm '{name}': {e}"))?;
        let files = [
            (
                format!("{name}.urdf"),
                urdf::to_urdf(&arm, arm.payload.mass),
            ),
            (format!("{name}.armature.json"), urdf::armature_json(&arm)),
        ];
        for (file, text) in &files {
            let path = folder.join(file);
            std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
        }
        rows.push_str(&row(name, &arm));
    }
    Ok(section(&rows))
}

fn row(name: &str, arm: &ArmDescription) -> String {
    let base = match arm.base.kind {
        BaseKind::FreeFloating => "free-floating: a free-flyer root joint on <code>base</code>",
        BaseKind::Fixed => "fixed",
    };
    format!(
        "<tr><td><code>{name}</code></td><td><code>resources/urdf/{name}.urdf</code></td>\
         <td><code>resources/urdf/{name}.armature.json</code></td><td>{base}</td>\
         <td>{:?}</td><td>{:?}</td></tr>\n",
        arm.gravity, arm.payload.mass
    )
}

fn section(rows: &str) -> String {
    format!(
        r#"<h2>The arms as URDF</h2>
<p>For each shipped arm the FMU carries its rigid-equivalent arm as URDF and the rotors'
armature beside it (written by the same code as the project's <code>arm_urdf</code> command,
from the descriptions in <code>resources/arms/</code>): every body one rigid link with its
inertial (a flexible boom's includes the beam), joints <code>joint1</code> ... <code>joint9</code>
with the arm's axes and signs, the payload as a fixed link. With
<code>modes_per_direction = 0</code>, <code>rigid_joints = true</code> and
<code>friction = false</code> the plant is this arm plus the armature. URDF carries neither
gravity nor whether the base floats: set them as the table says.</p>
<table>
<tr><th>arm</th><th>URDF</th><th>armature (kg m^2 per joint)</th><th>base</th><th>gravity, m/s^2</th><th>payload, kg</th></tr>
{rows}</table>
<pre>import json, pinocchio as pin
model = pin.buildModelFromUrdf("lab9.urdf")            # orbit9: pin.JointModelFreeFlyer() as 2nd argument
model.gravity.linear[:] = [0.0, 0.0, -9.81]
armature = json.load(open("lab9.armature.json"))
for j in range(1, 10):
    model.armature[model.joints[model.getJointId(f"joint{{j}}")].idx_v] = armature[f"joint{{j}}"]</pre>
"#
    )
}
