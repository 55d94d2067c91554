//! Issue 11, item 4: each shipped arm's booms in the stretched pose with the joints locked,
//! each a clamped beam carrying everything outboard of it (the next modules, the next boom
//! as a rigid body, the end effector's payload) as a rigid body at its tip, bending along y
//! and along z: its first frequency with the plant's modal integrals (`LinkModes`, both
//! bases) against finite elements of the same idealisation. `cargo test --release -p arm
//! --test boom_frequencies -- --nocapture` prints the table the README quotes.

mod common;

use arm::modes::{LinkModes, ModeBasis};
use arm::ArmDescription;
use common::TipBody;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// A rigid mass: its mass, its centre in the boom's frame and its inertia about that centre
/// in the boom's axes.
struct Mass {
    mass: f64,
    centre: Vector3<f64>,
    inertia: Matrix3<f64>,
}

fn inertia_matrix(i: [f64; 6]) -> Matrix3<f64> {
    // [ixx, iyy, izz, ixy, ixz, iyz]
    Matrix3::new(i[0], i[3], i[4], i[3], i[1], i[5], i[4], i[5], i[2])
}

fn rotation(rpy: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

/// Everything outboard of body `boom` (joints at zero), in the boom's frame.
fn outboard(d: &ArmDescription, boom: usize) -> Vec<Mass> {
    let (mut origin, mut axes) = (Vector3::zeros(), Rotation3::identity());
    let mut masses = Vec::new();
    for body in &d.bodies[boom + 1..] {
        origin += axes * Vector3::from(body.joint.origin);
        axes *= rotation(body.joint.rpy);
        let r = axes.matrix();
        masses.push(Mass {
            mass: body.inertial.mass,
            centre: origin + axes * Vector3::from(body.inertial.com),
            inertia: r * inertia_matrix(body.inertial.inertia) * r.transpose(),
        });
    }
    let ee_origin = origin + axes * Vector3::from(d.end_effector.origin);
    let ee_axes = axes * rotation(d.end_effector.rpy);
    let r = ee_axes.matrix();
    masses.push(Mass {
        mass: d.payload.mass,
        centre: ee_origin + ee_axes * Vector3::from(d.payload.com),
        inertia: r * inertia_matrix(d.payload.inertia(d.payload.mass)) * r.transpose(),
    });
    masses
}

/// The outboard masses as one rigid body at the tip, for bending along y (`direction` 1:
/// the tip turns about z) or z (2: about y).
fn tip_body(masses: &[Mass], length: f64, direction: usize) -> TipBody {
    let mut tip = TipBody::default();
    for m in masses {
        let d = m.centre - Vector3::new(length, 0.0, 0.0);
        let (axis, across) = if direction == 1 { (2, d.y) } else { (1, d.z) };
        tip.mass += m.mass;
        tip.moment += m.mass * d.x;
        tip.inertia += m.inertia[(axis, axis)] + m.mass * (d.x * d.x + across * across);
    }
    tip
}

#[test]
fn the_shipped_booms_first_frequencies_against_finite_elements() {
    println!("| arm, boom, bending | finite elements, Hz | clamped-free, 2 / 3 per direction | tip-corrected, 2 / 3 (relative) |");
    println!("| --- | --- | --- | --- |");
    for name in arm::ARM_CODES {
        let d = ArmDescription::load(name, Some(&arm::shipped_dir().join(".."))).unwrap();
        let booms: Vec<usize> = (0..d.bodies.len())
            .filter(|&i| d.bodies[i].flexible.is_some())
            .collect();
        for (k, &boom) in booms.iter().enumerate() {
            let flexible = d.bodies[boom].flexible.as_ref().unwrap();
            let masses = outboard(&d, boom);
            for direction in [1, 2] {
                let tip = tip_body(&masses, flexible.length, direction);
                let ei = if direction == 1 {
                    flexible.bending_stiffness_y
                } else {
                    flexible.bending_stiffness_z
                };
                let fe = common::finite_elements(
                    flexible.length,
                    flexible.mass_per_length,
                    ei,
                    tip,
                    120,
                )[0];
                let error = |basis: ModeBasis, m: usize| {
                    let link = LinkModes::with_basis(flexible, m, basis).unwrap();
                    (common::ritz(&link, direction, tip, None)[0] - fe) / fe
                };
                let (c2, c3) = (
                    error(ModeBasis::ClampedFree, 2),
                    error(ModeBasis::ClampedFree, 3),
                );
                let (t2, t3) = (
                    error(ModeBasis::TipCorrected, 2),
                    error(ModeBasis::TipCorrected, 3),
                );
                println!(
                    "| {name}, boom {}, along {} | {:.3} | {:+.2} % / {:+.2} % | {:+.1e} / {:+.1e} |",
                    k + 1,
                    if direction == 1 { "y" } else { "z" },
                    fe / std::f64::consts::TAU,
                    100.0 * c2,
                    100.0 * c3,
                    t2,
                    t3
                );
                // A Ritz model is an upper bound; the finite elements are exact to about
                // 1e-9 here, where the tip-corrected basis is within rounding of them.
                for e in [c2, c3, t2, t3] {
                    assert!(
                        e > -1e-8,
                        "{name} boom {}: a Ritz model {e:e} below the finite elements",
                        k + 1
                    );
                }
                assert!(
                    t3 < 0.01 && t3 <= c3,
                    "{name} boom {}: tip-corrected {t3:e}",
                    k + 1
                );
            }
        }
    }
}
