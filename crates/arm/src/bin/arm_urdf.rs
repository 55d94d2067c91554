//! `arm_urdf <arm> <out.urdf> [payload_mass]`: writes the rigid-equivalent arm as URDF and the
//! rotors' armature beside it (`<stem>.armature.json`, stem = the URDF file name without
//! `.urdf`). `arm` is a shipped arm's name (`orbit9`, `lab9`, read from this source tree's
//! `arms/` folder) or the path of a description file; `payload_mass` (kg) defaults to the
//! description's `payload.mass`. See `arm::urdf` for the conventions.

use arm::{shipped_dir, urdf, ArmDescription, SHIPPED};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const USAGE: &str = "usage: arm_urdf <arm: orbit9 | lab9 | path.toml> <out.urdf> [payload_mass]";

/// The armature file that goes with `urdf_path`: `<stem>.armature.json` in the same folder.
fn armature_path(urdf_path: &Path) -> PathBuf {
    let name = urdf_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name.strip_suffix(".urdf").unwrap_or(&name);
    urdf_path.with_file_name(format!("{stem}.armature.json"))
}

fn run(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "-h" || a == "--help") {
        println!("{USAGE}");
        return Ok(());
    }
    if !(2..=3).contains(&args.len()) {
        return Err(format!(
            "expected 2 or 3 arguments, got {}\n{USAGE}",
            args.len()
        ));
    }
    let (arm_arg, out) = (&args[0], PathBuf::from(&args[1]));
    if out.file_name().is_none() || args[1].ends_with('/') {
        return Err(format!("output '{}' is not a file path\n{USAGE}", args[1]));
    }
    let arm = if SHIPPED.contains(&arm_arg.as_str()) {
        ArmDescription::load(arm_arg, shipped_dir().parent())
    } else {
        ArmDescription::load(arm_arg, None)
    }
    .map_err(|e| e.to_string())?;
    urdf::check_names(&arm).map_err(|e| format!("arm '{arm_arg}': {e}"))?;
    let payload_mass = match args.get(2) {
        None => arm.payload.mass,
        Some(s) => {
            let m: f64 = s
                .parse()
                .map_err(|_| format!("payload_mass '{s}' is not a number\n{USAGE}"))?;
            if !(m.is_finite() && m >= 0.0) {
                return Err(format!("payload_mass {m} must be zero or positive"));
            }
            m
        }
    };
    let armature = armature_path(&out);
    std::fs::write(&out, urdf::to_urdf(&arm, payload_mass))
        .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    std::fs::write(&armature, urdf::armature_json(&arm))
        .map_err(|e| format!("cannot write {}: {e}", armature.display()))?;
    eprintln!(
        "arm_urdf: wrote {} and {} (arm '{}', payload {payload_mass} kg)",
        out.display(),
        armature.display(),
        arm.name
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("arm_urdf: error: {e}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn armature_file_sits_beside_the_urdf() {
        assert_eq!(
            armature_path(Path::new("/tmp/x/lab9.urdf")),
            PathBuf::from("/tmp/x/lab9.armature.json")
        );
        assert_eq!(
            armature_path(Path::new("out.xml")),
            PathBuf::from("out.xml.armature.json")
        );
    }
}
