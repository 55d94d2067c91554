//! Exact zero-order-hold discretisation of continuous transfer functions:
//! the nominal joint model `G_n = B_n / A_n` of (46) and (55).

use nalgebra::{Complex, DMatrix};

use crate::error::{require_all_finite, require_positive, DesignError};
use crate::poly::Poly;
use crate::roots::polynomial_roots;

/// A continuous transfer function `num(s) / den(s)`, coefficients highest
/// power of `s` first (scipy's convention).
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousTf {
    /// Numerator coefficients, highest power first.
    pub num: Vec<f64>,
    /// Denominator coefficients, highest power first.
    pub den: Vec<f64>,
}

impl ContinuousTf {
    /// Checks that the coefficients are finite, `den` is not zero and the
    /// transfer function is strictly proper with a non-zero numerator.
    pub fn new(num: Vec<f64>, den: Vec<f64>) -> Result<Self, DesignError> {
        let tf = Self { num, den };
        tf.validate()?;
        Ok(tf)
    }

    fn validate(&self) -> Result<(), DesignError> {
        require_all_finite("num", &self.num)?;
        require_all_finite("den", &self.den)?;
        let den_degree = match self.den.iter().position(|&c| c != 0.0) {
            Some(first) => self.den.len() - 1 - first,
            None => return Err(DesignError::invalid("den", "must not be identically zero")),
        };
        let num_degree = match self.num.iter().position(|&c| c != 0.0) {
            Some(first) => self.num.len() - 1 - first,
            None => return Err(DesignError::invalid("num", "must not be identically zero")),
        };
        if num_degree >= den_degree {
            return Err(DesignError::invalid(
                "num",
                format!(
                    "the transfer function must be strictly proper (numerator degree \
                     {num_degree} must be below the denominator degree {den_degree})"
                ),
            ));
        }
        Ok(())
    }
}

/// The joint module from motor current to joint angle,
/// `K_t N / (s (J s + b))`: the nominal model `J_n s^2 + b_n s` driven by the
/// joint torque `K_t N i` (DESIGN.md section 5, the plant of (46)).
///
/// `inertia` (kg m^2, joint side) must be > 0, `viscous` (N m s/rad) >= 0,
/// `torque_constant` (N m/A) and `gear_ratio` > 0.
pub fn joint_module(
    inertia: f64,
    viscous: f64,
    torque_constant: f64,
    gear_ratio: f64,
) -> Result<ContinuousTf, DesignError> {
    require_positive("inertia", inertia)?;
    if !(viscous.is_finite() && viscous >= 0.0) {
        return Err(DesignError::invalid(
            "viscous",
            format!("must be finite and >= 0, got {viscous}"),
        ));
    }
    require_positive("torque_constant", torque_constant)?;
    require_positive("gear_ratio", gear_ratio)?;
    let gain = torque_constant * gear_ratio;
    require_positive("torque_constant * gear_ratio", gain)?;
    ContinuousTf::new(vec![gain], vec![inertia, viscous, 0.0])
}

/// A discrete plant `B(z^-1) / A(z^-1)` with `A` monic, and the roots of `A`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscretePlant {
    /// Numerator `B` (for a ZOH model `B[0] = 0`: one sample of delay).
    pub num: Poly,
    /// Monic denominator `A`.
    pub den: Poly,
    /// Roots of `A` in `z` (for a ZOH model exactly `exp(p Ts)` of the
    /// continuous poles `p`, so an integrator gives exactly `z = 1`).
    pub poles: Vec<Complex<f64>>,
    /// Sample time in seconds.
    pub sample_time: f64,
}

impl DiscretePlant {
    /// A plant from its polynomials; `den` must be monic, the poles are
    /// computed from it.
    pub fn from_polys(num: Poly, den: Poly, sample_time: f64) -> Result<Self, DesignError> {
        require_positive("sample_time", sample_time)?;
        if !num.is_finite() || num.is_zero() {
            return Err(DesignError::invalid(
                "num",
                "must be finite and not identically zero",
            ));
        }
        if !den.is_finite() || den.coeff(0) != 1.0 {
            return Err(DesignError::invalid(
                "den",
                "must be finite and monic (den[0] = 1)",
            ));
        }
        let poles = den.roots()?;
        Ok(Self {
            num,
            den,
            poles,
            sample_time,
        })
    }
}

/// `theta_13` of Higham (2005), table 2.3: the largest 1-norm for which the
/// [13/13] Pade approximant of `exp` is accurate to double precision.
const PADE13_THETA: f64 = 5.371_920_351_148_152;

/// Coefficients of the [13/13] Pade approximant (Higham 2005, eq. 2.2).
const PADE13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// Squarings beyond this mean `||M||_1 > 2^60 theta_13`, far outside any
/// sensible `A Ts` (the exponential would over- or underflow anyway).
const MAX_SQUARINGS: i32 = 60;

/// The matrix exponential by scaling and squaring with the [13/13] Pade
/// approximant (Higham 2005, "The scaling and squaring method for the matrix
/// exponential revisited", algorithm 2.3 without the lower-degree shortcuts:
/// degree 13 is accurate for every norm up to theta_13, only slower, and these
/// matrices are tiny).
pub fn expm(matrix: &DMatrix<f64>) -> Result<DMatrix<f64>, DesignError> {
    if !matrix.is_square() {
        return Err(DesignError::invalid("matrix", "must be square"));
    }
    if matrix.iter().any(|v| !v.is_finite()) {
        return Err(DesignError::invalid("matrix", "must have finite entries"));
    }
    let n = matrix.nrows();
    let norm = (0..n)
        .map(|j| matrix.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let squarings = if norm > PADE13_THETA {
        (norm / PADE13_THETA).log2().ceil() as i32
    } else {
        0
    };
    if squarings > MAX_SQUARINGS {
        return Err(DesignError::invalid(
            "matrix",
            format!("1-norm {norm:e} is too large for a matrix exponential"),
        ));
    }
    let a = matrix * 2f64.powi(-squarings);
    let identity = DMatrix::<f64>::identity(n, n);
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = &PADE13;
    let u_inner = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9])
        + &a6 * b[7]
        + &a4 * b[5]
        + &a2 * b[3]
        + &identity * b[1];
    let u = &a * u_inner;
    let v = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8])
        + &a6 * b[6]
        + &a4 * b[4]
        + &a2 * b[2]
        + &identity * b[0];
    let numerator = &v + &u;
    let denominator = v - u;
    let mut result = denominator.lu().solve(&numerator).ok_or_else(|| {
        DesignError::numerical("matrix exponential", "the Pade denominator is singular")
    })?;
    for _ in 0..squarings {
        result = &result * &result;
    }
    if result.iter().any(|v| !v.is_finite()) {
        return Err(DesignError::numerical(
            "matrix exponential",
            "the result overflowed",
        ));
    }
    Ok(result)
}

/// Exact zero-order-hold discretisation of a strictly proper `num(s)/den(s)`
/// at sample time `sample_time` (s), giving `B(z^-1)/A(z^-1)` of (46).
///
/// Method: controllable canonical state space `(A, B, C)` (as scipy's
/// `tf2ss`); `[[Phi, Gamma], [0, 1]] = exp([[A, B], [0, 0]] Ts)`. The
/// denominator is `prod(1 - exp(p_i Ts) z^-1)` over the continuous poles
/// `p_i` (the eigenvalues of `Phi` are exactly `exp(p_i Ts)`; mapping them
/// keeps integrators exactly at `z = 1`). The numerator follows from the
/// Markov parameters `h_k = C Phi^(k-1) Gamma`: `b_k = sum_j a_j h_(k-j)`.
/// This is the same transfer function as scipy's
/// `cont2discrete((num, den), Ts, method='zoh')`, but scipy's numerator,
/// `poly(eig(Phi - Gamma C)) - poly(eig(Phi))`, carries an absolute error of
/// ~1e-16 (relative to the denominator), which is 1e-7 relative to the
/// numerator of `1/s^3` at 1 ms; the Markov form is accurate relative to the
/// numerator itself (see the tests).
pub fn zoh(plant: &ContinuousTf, sample_time: f64) -> Result<DiscretePlant, DesignError> {
    plant.validate()?;
    require_positive("sample_time", sample_time)?;

    let first = plant.den.iter().position(|&c| c != 0.0).unwrap_or(0);
    let den = &plant.den[first..];
    let order = den.len() - 1;
    let lead = den[0];
    let monic: Vec<f64> = den.iter().map(|c| c / lead).collect();
    // Numerator padded to `order` coefficients (s^(order-1) .. s^0).
    let mut output = vec![0.0; order];
    let num_first = plant.num.iter().position(|&c| c != 0.0).unwrap_or(0);
    let num = &plant.num[num_first..];
    for (k, c) in num.iter().enumerate() {
        output[order - num.len() + k] = c / lead;
    }

    let mut augmented = DMatrix::<f64>::zeros(order + 1, order + 1);
    for j in 0..order {
        augmented[(0, j)] = -monic[j + 1] * sample_time;
    }
    for i in 1..order {
        augmented[(i, i - 1)] = sample_time;
    }
    augmented[(0, order)] = sample_time;
    let exponential = expm(&augmented).map_err(|e| match e {
        DesignError::InvalidParameter { reason, .. } => DesignError::invalid(
            "sample_time",
            format!("too large for the plant's dynamics: {reason}"),
        ),
        other => other,
    })?;
    let phi = exponential.view((0, 0), (order, order)).into_owned();
    let gamma = exponential.view((0, order), (order, 1)).into_owned();

    let continuous_poles = polynomial_roots(&monic)?;
    let poles: Vec<Complex<f64>> = continuous_poles
        .iter()
        .map(|p| (p * sample_time).exp())
        .collect();
    let den_z = Poly::from_roots(&poles)?;

    let mut markov = Vec::with_capacity(order);
    let mut state = gamma;
    for _ in 0..order {
        let h: f64 = output.iter().zip(state.iter()).map(|(c, x)| c * x).sum();
        markov.push(h);
        state = &phi * state;
    }
    let mut num_z = vec![0.0; order + 1];
    for k in 1..=order {
        num_z[k] = (0..k).map(|j| den_z.coeffs[j] * markov[k - 1 - j]).sum();
    }
    let num_z = Poly::new(num_z);
    if !num_z.is_finite() || !den_z.is_finite() {
        return Err(DesignError::numerical(
            "zero-order hold",
            "the discrete coefficients are not finite",
        ));
    }
    Ok(DiscretePlant {
        num: num_z,
        den: den_z,
        poles,
        sample_time,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_close(found: &[f64], expected: &[f64], scale: f64, tolerance: f64, what: &str) {
        assert_eq!(
            found.len(),
            expected.len(),
            "{what}: {found:?} vs {expected:?}"
        );
        for (f, e) in found.iter().zip(expected) {
            assert!(
                (f - e).abs() <= tolerance * scale,
                "{what}: {found:?} vs {expected:?} (diff {:e}, allowed {:e})",
                (f - e).abs(),
                tolerance * scale
            );
        }
    }

    fn max_abs(values: &[f64]) -> f64 {
        values.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// One reference case: continuous num/den, Ts, and the discrete
    /// coefficients from scipy and from a 50-digit mpmath evaluation.
    struct Reference {
        name: &'static str,
        num: &'static [f64],
        den: &'static [f64],
        sample_time: f64,
        scipy_num: &'static [f64],
        scipy_den: &'static [f64],
        exact_num: &'static [f64],
        exact_den: &'static [f64],
    }

    // Generated with `.venv/bin/python crates/dob/scripts/zoh_reference.py` run
    // from the workspace root (scipy 1.17.1, mpmath 1.4.1): the scipy values
    // are `scipy.signal.cont2discrete((num, den), ts, method='zoh')`, printed
    // with repr; the exact ones are the same discretisation in 50-digit
    // arithmetic, rounded to double.
    const REFERENCES: &[Reference] = &[
        Reference {
            name: "joint K_t N / (s (J s + b)), J=0.05 b=0.02 K_t N=10",
            num: &[10.0],
            den: &[0.05, 0.02, 0.0],
            sample_time: 0.001,
            scipy_num: &[0.0, 9.998666799981848e-05, 9.99733373329148e-05],
            scipy_den: &[1.0, -1.9996000799893343, 0.9996000799893344],
            exact_num: &[0.0, 9.998666799989334e-05, 9.997333733290671e-05],
            exact_den: &[1.0, -1.9996000799893343, 0.9996000799893344],
        },
        Reference {
            name: "joint at 10 ms",
            num: &[10.0],
            den: &[0.05, 0.02, 0.0],
            sample_time: 0.01,
            scipy_num: &[0.0, 0.009986679989340663, 0.009973373290701915],
            scipy_den: &[1.0, -1.9960079893439915, 0.9960079893439915],
            exact_num: &[0.0, 0.009986679989340441, 0.009973373290702199],
            exact_den: &[1.0, -1.9960079893439915, 0.9960079893439915],
        },
        Reference {
            name: "K / (s (0.01 s + 0.1)), K = 2.5",
            num: &[2.5],
            den: &[0.01, 0.1, 0.0],
            sample_time: 0.001,
            scipy_num: &[0.0, 0.00012458437292006685, 0.00012416978335072493],
            scipy_den: &[1.0, -1.990049833749168, 0.9900498337491681],
            exact_num: &[0.0, 0.00012458437292013394, 0.00012416978335066473],
            exact_den: &[1.0, -1.990049833749168, 0.9900498337491681],
        },
        Reference {
            name: "K / (s (0.01 s + 0.1)) at 10 ms",
            num: &[2.5],
            den: &[0.01, 0.1, 0.0],
            sample_time: 0.01,
            scipy_num: &[0.0, 0.012093545089899127, 0.011697100401111049],
            scipy_den: &[1.0, -1.9048374180359595, 0.9048374180359595],
            exact_num: &[0.0, 0.012093545089898933, 0.011697100401111174],
            exact_den: &[1.0, -1.9048374180359595, 0.9048374180359595],
        },
        Reference {
            name: "1 / s^2",
            num: &[1.0],
            den: &[1.0, 0.0, 0.0],
            sample_time: 0.001,
            scipy_num: &[0.0, 5.00000000069889e-07, 4.999999998478444e-07],
            scipy_den: &[1.0, -2.0, 1.0],
            exact_num: &[0.0, 5e-07, 5e-07],
            exact_den: &[1.0, -2.0, 1.0],
        },
        Reference {
            name: "1 / s^2 at 10 ms",
            num: &[1.0],
            den: &[1.0, 0.0, 0.0],
            sample_time: 0.01,
            scipy_num: &[0.0, 4.999999999988347e-05, 5.0000000000105516e-05],
            scipy_den: &[1.0, -2.0, 1.0],
            exact_num: &[0.0, 5e-05, 5e-05],
            exact_den: &[1.0, -2.0, 1.0],
        },
        Reference {
            name: "1 / s^3",
            num: &[1.0],
            den: &[1.0, 0.0, 0.0, 0.0],
            sample_time: 0.001,
            scipy_num: &[
                0.0,
                1.666666804567285e-10,
                6.66666721826914e-10,
                1.6666656943442604e-10,
            ],
            scipy_den: &[1.0, -3.0, 3.0, -1.0],
            exact_num: &[
                0.0,
                1.6666666666666669e-10,
                6.666666666666667e-10,
                1.6666666666666669e-10,
            ],
            exact_den: &[1.0, -3.0, 3.0, -1.0],
        },
        Reference {
            name: "1 / s^3 at 10 ms",
            num: &[1.0],
            den: &[1.0, 0.0, 0.0, 0.0],
            sample_time: 0.01,
            scipy_num: &[
                0.0,
                1.66666666689963e-07,
                6.66666666759852e-07,
                1.66666666689963e-07,
            ],
            scipy_den: &[1.0, -3.0, 3.0, -1.0],
            exact_num: &[
                0.0,
                1.6666666666666668e-07,
                6.666666666666667e-07,
                1.6666666666666668e-07,
            ],
            exact_den: &[1.0, -3.0, 3.0, -1.0],
        },
        Reference {
            name: "(s + 2) / (s^3 + 3 s^2 + 4 s + 1)",
            num: &[1.0, 2.0],
            den: &[1.0, 3.0, 4.0, 1.0],
            sample_time: 0.001,
            scipy_num: &[
                0.0,
                4.998332938654926e-07,
                8.320792943550259e-10,
                -4.986683710406226e-07,
            ],
            scipy_den: &[
                1.0,
                -2.997000500999211,
                2.9940049975010874,
                -0.9970044955033754,
            ],
            exact_num: &[
                0.0,
                4.998332917166487e-07,
                8.320841913167575e-10,
                -4.986683735758815e-07,
            ],
            exact_den: &[
                1.0,
                -2.9970005009992087,
                2.994004997501083,
                -0.997004495503373,
            ],
        },
        Reference {
            name: "(s + 2) / (s^3 + 3 s^2 + 4 s + 1) at 10 ms",
            num: &[1.0, 2.0],
            den: &[1.0, 3.0, 4.0, 1.0],
            sample_time: 0.01,
            scipy_num: &[
                0.0,
                4.983292164961739e-05,
                8.209188155916536e-07,
                -4.868360837673169e-05,
            ],
            scipy_den: &[
                1.0,
                -2.9700509921099636,
                2.940497510774516,
                -0.970445533548508,
            ],
            exact_num: &[
                0.0,
                4.9832921648642855e-05,
                8.209188175739545e-07,
                -4.868360837759744e-05,
            ],
            exact_den: &[
                1.0,
                -2.970050992109964,
                2.940497510774516,
                -0.9704455335485082,
            ],
        },
        Reference {
            name: "1 / (s + 1)^3 (triple pole)",
            num: &[1.0],
            den: &[1.0, 3.0, 3.0, 1.0],
            sample_time: 0.001,
            scipy_num: &[
                0.0,
                1.6654722045927883e-10,
                6.65656862963715e-10,
                1.662973092564357e-10,
            ],
            scipy_den: &[
                1.0,
                -2.9970014995001284,
                2.994005996002006,
                -0.9970044955033761,
            ],
            exact_num: &[
                0.0,
                1.6654171665278076e-10,
                6.656674412543357e-10,
                1.662920913432418e-10,
            ],
            exact_den: &[
                1.0,
                -2.997001499500125,
                2.994005996001999,
                -0.997004495503373,
            ],
        },
        Reference {
            name: "1 / (s + 1)^3 at 10 ms",
            num: &[1.0],
            den: &[1.0, 3.0, 3.0, 1.0],
            sample_time: 0.01,
            scipy_num: &[
                0.0,
                1.6542165282018573e-07,
                6.567437558224754e-07,
                1.6295884497363744e-07,
            ],
            scipy_den: &[
                1.0,
                -2.9701495012475068,
                2.940596019920271,
                -0.9704455335485106,
            ],
            exact_num: &[
                0.0,
                1.654216528074877e-07,
                6.567437558514894e-07,
                1.629588449100312e-07,
            ],
            exact_den: &[
                1.0,
                -2.970149501247504,
                2.940596019920266,
                -0.9704455335485082,
            ],
        },
    ];

    #[test]
    fn matches_scipy_cont2discrete() {
        for case in REFERENCES {
            let tf = ContinuousTf::new(case.num.to_vec(), case.den.to_vec()).unwrap();
            let plant = zoh(&tf, case.sample_time).unwrap();
            // scipy's numerator is poly(eig(Phi - Gamma C)) - den, so its
            // error scale is the largest coefficient of the whole TF.
            let scale = max_abs(case.scipy_num).max(max_abs(case.scipy_den));
            assert_close(&plant.num.coeffs, case.scipy_num, scale, 1e-12, case.name);
            assert_close(&plant.den.coeffs, case.scipy_den, scale, 1e-12, case.name);
        }
    }

    #[test]
    fn matches_high_precision_reference_relative_to_each_polynomial() {
        for case in REFERENCES {
            let tf = ContinuousTf::new(case.num.to_vec(), case.den.to_vec()).unwrap();
            let plant = zoh(&tf, case.sample_time).unwrap();
            let num_scale = max_abs(case.exact_num);
            let den_scale = max_abs(case.exact_den);
            assert_close(
                &plant.num.coeffs,
                case.exact_num,
                num_scale,
                1e-12,
                case.name,
            );
            assert_close(
                &plant.den.coeffs,
                case.exact_den,
                den_scale,
                1e-14,
                case.name,
            );
        }
    }

    #[test]
    fn closed_forms() {
        // 1/s^2 -> Ts^2/2 (z^-1 + z^-2) / (1 - z^-1)^2, exactly.
        let ts = 1e-3;
        let plant = zoh(
            &ContinuousTf::new(vec![1.0], vec![1.0, 0.0, 0.0]).unwrap(),
            ts,
        )
        .unwrap();
        assert_eq!(plant.den.coeffs, vec![1.0, -2.0, 1.0]);
        let half = ts * ts / 2.0;
        assert_close(&plant.num.coeffs, &[0.0, half, half], half, 1e-13, "1/s^2");
        // 1/s^3: zeros at -2 +- sqrt(3) (about -3.732 and -0.268).
        let plant = zoh(
            &ContinuousTf::new(vec![1.0], vec![1.0, 0.0, 0.0, 0.0]).unwrap(),
            ts,
        )
        .unwrap();
        let mut zeros: Vec<f64> = plant.num.roots().unwrap().iter().map(|z| z.re).collect();
        zeros.sort_by(f64::total_cmp);
        let s3 = 3f64.sqrt();
        assert!((zeros[0] - (-2.0 - s3)).abs() < 1e-12, "{zeros:?}");
        assert!((zeros[1] - (-2.0 + s3)).abs() < 1e-12, "{zeros:?}");
    }

    #[test]
    fn joint_module_is_k_over_s_js_plus_b() {
        let tf = joint_module(0.05, 0.02, 0.1, 100.0).unwrap();
        assert_eq!(tf.num, vec![10.0]);
        assert_eq!(tf.den, vec![0.05, 0.02, 0.0]);
        let plant = zoh(&tf, 1e-3).unwrap();
        // the integrator stays exactly at z = 1 (A(1) is then round-off only)
        assert!(plant.poles.contains(&Complex::new(1.0, 0.0)));
        assert!(plant.den.dc_gain().abs() < 1e-15);
        // B[0] = 0: one sample of delay
        assert_eq!(plant.num.coeffs[0], 0.0);
    }

    #[test]
    fn bad_parameters_are_named() {
        let name = |r: Result<ContinuousTf, DesignError>| r.unwrap_err().parameter();
        assert_eq!(name(joint_module(0.0, 0.02, 0.1, 100.0)), Some("inertia"));
        assert_eq!(name(joint_module(0.05, -1.0, 0.1, 100.0)), Some("viscous"));
        assert_eq!(
            name(joint_module(0.05, 0.02, f64::NAN, 100.0)),
            Some("torque_constant")
        );
        assert_eq!(name(joint_module(0.05, 0.02, 0.1, 0.0)), Some("gear_ratio"));
        assert_eq!(
            name(ContinuousTf::new(vec![1.0, 0.0], vec![1.0, 2.0])),
            Some("num")
        );
        assert_eq!(
            name(ContinuousTf::new(vec![0.0], vec![1.0, 2.0])),
            Some("num")
        );
        assert_eq!(name(ContinuousTf::new(vec![1.0], vec![0.0])), Some("den"));
        assert_eq!(
            name(ContinuousTf::new(vec![1.0], vec![1.0, f64::INFINITY])),
            Some("den")
        );
        let tf = joint_module(0.05, 0.02, 0.1, 100.0).unwrap();
        for ts in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
            assert_eq!(zoh(&tf, ts).unwrap_err().parameter(), Some("sample_time"));
        }
        assert_eq!(
            zoh(&tf, 1e300).unwrap_err().parameter(),
            Some("sample_time")
        );
        // fields are public: zoh re-validates a struct built by hand
        let bad = ContinuousTf {
            num: vec![1.0, 1.0],
            den: vec![1.0, 1.0],
        };
        assert_eq!(zoh(&bad, 1e-3).unwrap_err().parameter(), Some("num"));
    }

    fn assert_matrix_close(found: &DMatrix<f64>, expected: &DMatrix<f64>, tolerance: f64) {
        let scale = expected.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let error = (found - expected)
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            error <= tolerance * scale,
            "{found} vs {expected}: {error:e}"
        );
    }

    #[test]
    fn expm_closed_forms() {
        // nilpotent: exp([[0, t], [0, 0]]) = [[1, t], [0, 1]]
        let m = DMatrix::from_row_slice(2, 2, &[0.0, 0.7, 0.0, 0.0]);
        assert_matrix_close(
            &expm(&m).unwrap(),
            &DMatrix::from_row_slice(2, 2, &[1.0, 0.7, 0.0, 1.0]),
            1e-15,
        );
        // rotation, below and above theta_13 (the scaling path)
        for angle in [0.3, 3.0, 40.0] {
            let m = DMatrix::from_row_slice(2, 2, &[0.0, angle, -angle, 0.0]);
            let (s, c) = f64::sin_cos(angle);
            assert_matrix_close(
                &expm(&m).unwrap(),
                &DMatrix::from_row_slice(2, 2, &[c, s, -s, c]),
                1e-13,
            );
        }
        // Moler & Van Loan's example: A = V diag(-1, -17) V^-1, V = [[1, 3], [2, 4]]
        let m = DMatrix::from_row_slice(2, 2, &[-49.0, 24.0, -64.0, 31.0]);
        let v = DMatrix::from_row_slice(2, 2, &[1.0, 3.0, 2.0, 4.0]);
        let v_inverse = DMatrix::from_row_slice(2, 2, &[-2.0, 1.5, 1.0, -0.5]);
        let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
            (-1f64).exp(),
            (-17f64).exp(),
        ]));
        assert_matrix_close(&expm(&m).unwrap(), &(v * d * v_inverse), 1e-13);
        // agrees with nalgebra's own expm on a generic matrix
        let m = DMatrix::from_row_slice(3, 3, &[-0.4, 0.1, 2.0, 1.0, -3.0, 0.5, 0.0, 0.2, -0.1]);
        assert_matrix_close(&expm(&m).unwrap(), &m.exp(), 1e-14);
    }

    #[test]
    fn expm_rejects_bad_input() {
        assert!(expm(&DMatrix::from_row_slice(1, 2, &[1.0, 2.0])).is_err());
        assert!(expm(&DMatrix::from_row_slice(1, 1, &[f64::NAN])).is_err());
        assert!(expm(&DMatrix::from_row_slice(1, 1, &[1e300])).is_err());
        assert!(expm(&DMatrix::from_row_slice(1, 1, &[1e3])).is_err());
    }
}
