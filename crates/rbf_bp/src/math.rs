//! Elementary functions with results that are identical on every machine.
//!
//! `f64::exp` calls the platform's C library, whose last-bit rounding differs
//! between implementations and versions. The network evaluates `exp` in the
//! Gaussian kernel (27) and in the sigmoid (28), so training would be
//! reproducible only on one libm. [`exp`] is a transcription of the FreeBSD /
//! musl `exp` (derived from Sun's fdlibm `e_exp.c`), which uses only IEEE 754
//! additions, multiplications and divisions; those are correctly rounded
//! everywhere, and Rust never contracts them into fused multiply-adds, so the
//! result is the same bit pattern on any platform. Its error is below one unit
//! in the last place.

// Constants of fdlibm's e_exp.c, given by their bit patterns (the hex words
// in its comments) so that no decimal-to-binary conversion is involved.
/// High part of ln 2: its trailing 32 bits are zero, so `k × LN2_HIGH` is exact.
const LN2_HIGH: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000); // 6.93147180369123816490e-01
/// ln 2 − LN2_HIGH.
const LN2_LOW: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76); // 1.90821492927058770002e-10
/// 1 / ln 2, as rounded by fdlibm (equal to `std::f64::consts::LOG2_E`).
const INVERSE_LN2: f64 = f64::from_bits(0x3FF7_1547_652B_82FE); // 1.44269504088896338700e+00
/// Above this, e^x overflows.
const OVERFLOW_THRESHOLD: f64 = f64::from_bits(0x4086_2E42_FEFA_39EF); // 7.09782712893383973096e+02
/// Below this, e^x underflows to zero.
const UNDERFLOW_THRESHOLD: f64 = f64::from_bits(0xC087_4910_D52D_3051); // -7.45133219101941108420e+02
                                                                        // Remez coefficients of R(r²) ~ r (e^r + 1) / (e^r − 1) − 2 on |r| <= 0.347.
const P1: f64 = f64::from_bits(0x3FC5_5555_5555_553E); // 1.66666666666666019037e-01
const P2: f64 = f64::from_bits(0xBF66_C16C_16BE_BD93); // -2.77777777770155933842e-03
const P3: f64 = f64::from_bits(0x3F11_566A_AF25_DE2C); // 6.61375632143793436117e-05
const P4: f64 = f64::from_bits(0xBEBB_BD41_C5D2_6BF1); // -1.65339022054652515390e-06
const P5: f64 = f64::from_bits(0x3E66_3769_72BE_A4D0); // 4.13813679705723846039e-08

/// `e^x`, bit-identical on every platform (see the module documentation).
pub fn exp(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    if x > OVERFLOW_THRESHOLD {
        return f64::INFINITY;
    }
    if x < UNDERFLOW_THRESHOLD {
        return 0.0;
    }
    let magnitude = x.abs();
    // Below 2^-28, 1 + x is already the correctly rounded result.
    if magnitude < 3.725_290_298_461_914e-9 {
        return 1.0 + x;
    }
    // Reduce x = k ln2 + r with |r| <= ln2 / 2; k ln2 is split into a high
    // part, exact in f64 for |k| < 2^11, and a low correction.
    let (k, high, low) = if magnitude > 0.5 * std::f64::consts::LN_2 {
        let half = if x < 0.0 { -0.5 } else { 0.5 };
        // |x| <= 746, so the truncated value fits an i32 with room to spare.
        let k = (INVERSE_LN2 * x + half) as i32;
        let k_float = f64::from(k);
        (k, x - k_float * LN2_HIGH, k_float * LN2_LOW)
    } else {
        (0, x, 0.0)
    };
    let r = high - low;
    let r_squared = r * r;
    let c = r - r_squared
        * (P1 + r_squared * (P2 + r_squared * (P3 + r_squared * (P4 + r_squared * P5))));
    let mantissa = 1.0 + (r * c / (2.0 - c) - low + high);
    if k == 0 {
        mantissa
    } else {
        scale_by_power_of_two(mantissa, k)
    }
}

/// `value * 2^exponent` by exact multiplications with powers of two
/// (musl's `scalbn`), staged so that no intermediate over- or underflows and
/// subnormal results are rounded only once.
fn scale_by_power_of_two(value: f64, exponent: i32) -> f64 {
    const TWO_POW_1023: f64 = f64::from_bits((1023 + 1023) << 52);
    // 2^-1022 * 2^53: keeps the final multiplication's result at least 53
    // binades below the normal range, where it is rounded exactly once.
    const TWO_POW_MINUS_969: f64 = f64::from_bits((1023 - 969) << 52);
    let mut scaled = value;
    let mut remaining = exponent;
    if remaining > 1023 {
        scaled *= TWO_POW_1023;
        remaining -= 1023;
        if remaining > 1023 {
            scaled *= TWO_POW_1023;
            remaining -= 1023;
            remaining = remaining.min(1023);
        }
    } else if remaining < -1022 {
        scaled *= TWO_POW_MINUS_969;
        remaining += 1022 - 53;
        if remaining < -1022 {
            scaled *= TWO_POW_MINUS_969;
            remaining += 1022 - 53;
            remaining = remaining.max(-1022);
        }
    }
    // -1022 <= remaining <= 1023 here, so the biased exponent is in 1..=2046.
    let biased_exponent = u64::try_from(1023 + remaining).unwrap_or(1023);
    scaled * f64::from_bits(biased_exponent << 52)
}

/// The logistic sigmoid F(Y) = 1 / (1 + e^-Y) of (28).
///
/// For very negative `y`, `e^-y` overflows to infinity and the quotient is an
/// exact 0, so the function never returns NaN for a non-NaN argument.
pub fn sigmoid(y: f64) -> f64 {
    1.0 / (1.0 + exp(-y))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two finite positive f64.
    fn ulps_apart(a: f64, b: f64) -> u64 {
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn exp_agrees_with_the_platform_libm_to_one_ulp() {
        // The platform exp is an independent implementation; both claim < 1
        // ulp error, so they may differ by at most one ulp.
        let mut worst = 0;
        let mut x = -745.0;
        while x < 709.7 {
            let ours = exp(x);
            let reference = x.exp();
            if reference > 0.0 && reference.is_normal() {
                worst = worst.max(ulps_apart(ours, reference));
            }
            x += 0.012_345_678_9;
        }
        for &x in &[
            1e-10, -1e-10, 0.3, -0.3, 0.35, 0.5, 1.0, -1.0, 2.5, 10.0, -20.0,
        ] {
            worst = worst.max(ulps_apart(exp(x), x.exp()));
        }
        assert!(worst <= 1, "worst difference {worst} ulp");
    }

    #[test]
    fn exp_special_values() {
        assert_eq!(exp(0.0), 1.0);
        // fdlibm's e^1 is one ulp above the correctly rounded constant.
        assert!(ulps_apart(exp(1.0), std::f64::consts::E) <= 1);
        assert_eq!(exp(f64::INFINITY), f64::INFINITY);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp(710.0), f64::INFINITY);
        assert_eq!(exp(-746.0), 0.0);
        assert!(exp(f64::NAN).is_nan());
        // Subnormal results (e^-740 ~ 4.2e-322) go through the staged scaling.
        for &x in &[-709.0, -720.0, -740.0, -745.0] {
            let ours = exp(x);
            assert!(ours > 0.0);
            assert!(ulps_apart(ours, x.exp()) <= 1, "x = {x}");
        }
        assert!(!exp(-740.0).is_normal());
    }

    #[test]
    fn sigmoid_is_symmetric_and_saturates_without_nan() {
        assert_eq!(sigmoid(0.0), 0.5);
        for &y in &[0.1, 1.0, 3.0, 10.0] {
            assert!((sigmoid(y) + sigmoid(-y) - 1.0).abs() < 1e-15);
        }
        assert_eq!(sigmoid(-1000.0), 0.0);
        assert_eq!(sigmoid(1000.0), 1.0);
    }
}
