//! The outputs' length is fixed when the FMU is built: an arm with more booms than
//! `tip_deflection` (or more modal coordinates than `modal_q`) shows is refused at
//! initialization, naming why, instead of being shown in part.

use flex_arm_plant::driver;

/// lab9 with a third flexible link: the wrist module of joint 8 made a 5 cm beam.
fn three_boom_arm() -> std::path::PathBuf {
    let lab9 = std::fs::read_to_string(arm::shipped_dir().join("lab9.toml")).unwrap();
    let wrist = "inertial = { mass = 0.5, com = [0.0, 0.0, 0.0], inertia = [0.0002625, 0.0002625, 0.000225, 0.0, 0.0, 0.0] }\n";
    assert_eq!(lab9.matches(wrist).count(), 1, "lab9's wrist_yaw changed");
    let beam = "flexible = { length = 0.05, mass_per_length = 1.0, bending_stiffness_y = 100.0, bending_stiffness_z = 100.0 }\n";
    let text = lab9.replace(wrist, &format!("{wrist}{beam}"));
    let path = std::env::temp_dir().join(format!("three_booms_{}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn an_arm_with_more_booms_than_the_outputs_show_is_refused() {
    let path = three_boom_arm();
    let description = arm::ArmDescription::load(path.to_str().unwrap(), None).unwrap();
    let booms = description
        .bodies
        .iter()
        .filter(|b| b.flexible.is_some())
        .count();
    assert_eq!(booms, 3, "the description itself is valid");

    let mut d = driver::with_shipped_arms().unwrap();
    d.set_string("arm", path.to_str().unwrap()).unwrap();
    let err = d.initialize().unwrap_err();
    std::fs::remove_file(&path).unwrap();
    for part in ["3 flexible links", "tip_deflection", "modal_q", "at most 2"] {
        assert!(err.contains(part), "'{part}' not in: {err}");
    }
}

#[test]
fn the_shipped_arms_fit_the_outputs() {
    for arm in arm::SHIPPED {
        let mut d = driver::with_shipped_arms().unwrap();
        d.set_string("arm", arm).unwrap();
        d.initialize().unwrap();
    }
}
