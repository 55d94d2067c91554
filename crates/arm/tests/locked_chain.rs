//! Issue 11, item 4: modes that converge where a boom carries the next link. A planar chain
//! of two uniform beams (L1 = 1 m, L2 = 0.8 m, ρA = 0.3 kg/m, EI = 30 N m²), clamped at
//! the root, joint 2 locked straight: the Ritz model of its bending in one plane, built
//! from the links' modal integrals as the plant gets them (`LinkModes`), against a
//! finite-element model of Euler-Bernoulli beam elements the test assembles itself, and
//! against the exact frequencies (the locked straight chain is one clamped-free beam of
//! 1.8 m). The clamped-free basis carries no moment or shear at boom 1's tip and comes out
//! high; the tip-corrected basis, with the same number of functions, within 1 %.

use arm::modes::{beta_l, LinkModes, ModeBasis};
use arm::Flexible;

const L1: f64 = 1.0;
const L2: f64 = 0.8;
const RHO_A: f64 = 0.3;
const EI: f64 = 30.0;

mod common;

fn beam(length: f64) -> Flexible {
    Flexible {
        length,
        mass_per_length: RHO_A,
        bending_stiffness_y: EI,
        bending_stiffness_z: EI,
    }
}

/// The chain's Ritz model with `m` functions of `basis` per link: link 1 deflects by
/// w1 = S1 q1; link 2, carried by link 1's tip and turned by its slope, by
/// w2(s) = w1(L1) + s w1'(L1) + S2(s) q2.
fn ritz(m: usize, basis: ModeBasis) -> Vec<f64> {
    let first = LinkModes::with_basis(&beam(L1), m, basis).unwrap();
    let second = LinkModes::with_basis(&beam(L2), m, basis).unwrap();
    common::ritz(&first, 1, common::TipBody::default(), Some(&second))
}

/// The locked straight chain in `elements` Hermite beam elements.
fn finite_elements(elements: usize) -> Vec<f64> {
    common::finite_elements(L1 + L2, RHO_A, EI, common::TipBody::default(), elements)
}

#[test]
fn the_finite_elements_converge_to_the_exact_beam() {
    let fe = finite_elements(180);
    let length = L1 + L2;
    for (n, w) in fe.iter().take(3).enumerate() {
        let exact = beta_l(n + 1).unwrap().powi(2) * (EI / (RHO_A * length.powi(4))).sqrt();
        assert!(
            ((w - exact) / exact).abs() < 1e-7,
            "mode {}: finite elements {w}, exact {exact}",
            n + 1
        );
    }
}

#[test]
fn with_three_functions_per_link_the_tip_corrected_basis_is_within_1_percent() {
    let fe = finite_elements(180);
    for m in [2, 3, 5] {
        let clamped = ritz(m, ModeBasis::ClampedFree);
        let corrected = ritz(m, ModeBasis::TipCorrected);
        let error = |w: &[f64], k: usize| (w[k] - fe[k]) / fe[k];
        println!(
            "{m} per link: clamped-free {:+.2} % / {:+.2} %, tip-corrected {:+.3} % / {:+.3} % (first / second, finite elements {:.4} / {:.4} rad/s)",
            100.0 * error(&clamped, 0),
            100.0 * error(&clamped, 1),
            100.0 * error(&corrected, 0),
            100.0 * error(&corrected, 1),
            fe[0],
            fe[1]
        );
        for k in 0..2 {
            // A Ritz model converges from above.
            assert!(error(&clamped, k) > -1e-9 && error(&corrected, k) > -1e-9);
        }
        if m >= 3 {
            for k in 0..2 {
                assert!(
                    error(&corrected, k) < 0.01,
                    "{m} per link, mode {}: tip-corrected {:+.3} %",
                    k + 1,
                    100.0 * error(&corrected, k)
                );
            }
        }
        assert!(error(&corrected, 0) < error(&clamped, 0));
    }
}
