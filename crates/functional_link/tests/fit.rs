//! The fit against exact solutions: a target in the basis's span is recovered exactly,
//! whatever the thread count; the file round-trips bit for bit, holds the values' IEEE 754
//! bytes, and refuses another arm or a damaged row.

use functional_link::{fit, Basis, FitOptions, ModelFile, Term};

/// SplitMix64 (Steele, Lea and Flood 2014) as uniform numbers in [low, high).
struct Uniform(u64);
impl Uniform {
    fn next(&mut self, low: f64, high: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        low + (high - low) * (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The coefficients' bits, output by output.
fn bits(model: &functional_link::Model) -> Vec<u64> {
    model
        .coefficient_rows()
        .flat_map(|row| row.iter().map(|c| c.to_bits()))
        .collect()
}

/// Three angle-like inputs in [0.2, 0.8], two rates in [-2, 2]: a static part of degree 3,
/// terms linear and quadratic in the rates.
fn basis() -> Basis {
    Basis {
        input_low: vec![0.2, 0.2, 0.2, -2.0, -2.0],
        input_high: vec![0.8, 0.8, 0.8, 2.0, 2.0],
        smooth: vec![0, 1, 2],
        terms: vec![
            Term {
                factors: vec![],
                degree: 3,
            },
            Term {
                factors: vec![vec![3, 4]],
                degree: 2,
            },
            Term {
                factors: vec![vec![3, 4], vec![3, 4]],
                degree: 1,
            },
        ],
    }
}

fn samples(count: usize, seed: u64) -> Vec<f64> {
    let b = basis();
    let mut u = Uniform(seed);
    (0..count)
        .flat_map(|_| {
            (0..5)
                .map(|i| u.next(b.input_low[i], b.input_high[i]))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// A function in the span, written out by hand in the physical inputs (not through the
/// basis): a cubic in the angles, rates times quadratics, rate products times linears.
fn in_span(x: &[f64]) -> [f64; 2] {
    let (a, b, c, v, w) = (x[0], x[1], x[2], x[3], x[4]);
    [
        1.0 + a * b * c - 2.0 * a * a
            + 0.5 * c
            + v * (a * a - b)
            + 3.0 * w * b * c
            + v * w * (1.0 + a)
            - w * w * c,
        -0.3 + b * b * b + v * 2.0 + v * v * b,
    ]
}

#[test]
fn a_target_in_the_span_is_recovered_exactly_on_any_number_of_threads() {
    let inputs = samples(600, 1);
    let targets: Vec<f64> = inputs.chunks(5).flat_map(in_span).collect();
    let options = |threads| FitOptions {
        ridge: 0.0,
        threads,
    };
    let one = fit(basis(), &inputs, &targets, 2, &options(1), |_| {}).unwrap();
    let two = fit(basis(), &inputs, &targets, 2, &options(2), |_| {}).unwrap();
    assert_eq!(bits(&one), bits(&two), "thread count changed the fit");
    let mut ws = one.workspace(3);
    let fresh = samples(3, 99);
    let points: Vec<&[f64]> = fresh.chunks(5).collect();
    let mut outputs = [[0.0; 2]; 3];
    {
        let mut views: Vec<&mut [f64]> = outputs.iter_mut().map(|o| &mut o[..]).collect();
        one.evaluate(&mut ws, &points, &mut views).unwrap();
    }
    for (x, y) in points.iter().zip(&outputs) {
        let want = in_span(x);
        for m in 0..2 {
            assert!(
                (y[m] - want[m]).abs() < 1e-11,
                "output {m}: {} against {}",
                y[m],
                want[m]
            );
        }
    }
}

#[test]
fn a_target_outside_the_span_gets_its_least_squares_projection() {
    // The residual of a least-squares fit is orthogonal to every feature: F^T (T - F W) = 0.
    let inputs = samples(400, 3);
    let targets: Vec<f64> = inputs
        .chunks(5)
        .map(|x| (3.0 * x[0]).sin() * x[3].cos())
        .collect();
    let model = fit(
        basis(),
        &inputs,
        &targets,
        1,
        &FitOptions {
            ridge: 0.0,
            threads: 1,
        },
        |_| {},
    )
    .unwrap();
    let mut ws = model.workspace(1);
    let n = model.feature_count();
    let mut features = vec![0.0; n];
    let mut orthogonality = vec![0.0; n];
    let mut scale = 0.0f64;
    for (x, t) in inputs.chunks(5).zip(&targets) {
        model.features(&mut ws, x, &mut features);
        let y: f64 = model
            .coefficient_rows()
            .next()
            .unwrap()
            .iter()
            .zip(&features)
            .map(|(c, f)| c * f)
            .sum();
        for (o, f) in orthogonality.iter_mut().zip(&features) {
            *o += f * (t - y);
            scale = scale.max((f * t).abs());
        }
    }
    let worst = orthogonality.iter().fold(0.0f64, |a, o| a.max(o.abs()));
    assert!(
        worst < 1e-9 * scale * 400.0,
        "residual not orthogonal to the features: {worst}"
    );
}

#[test]
fn the_file_round_trips_bit_for_bit_and_refuses_another_arm() {
    let inputs = samples(300, 5);
    let targets: Vec<f64> = inputs.chunks(5).flat_map(in_span).collect();
    let model = fit(
        basis(),
        &inputs,
        &targets,
        2,
        &FitOptions::default(),
        |_| {},
    )
    .unwrap();
    let file = ModelFile::of(
        &model,
        "hash-a".into(),
        (
            vec!["a".into(), "b".into(), "c".into(), "v".into(), "w".into()],
            vec!["y".into(), "z".into()],
        ),
        300,
        1e-10,
        serde_json::json!({"what": "test"}),
    );
    let dir = std::env::temp_dir().join(format!("functional_link_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.json");
    file.save(&path).unwrap();
    let (read, loaded) = ModelFile::load(&path, "hash-a").unwrap();
    assert_eq!(read, file);
    assert_eq!(bits(&loaded), bits(&model));
    let refused = ModelFile::load(&path, "hash-b").unwrap_err();
    assert!(
        refused.contains("another arm description") && refused.contains("model.json"),
        "{refused}"
    );
    // A coefficient row of the wrong length is named.
    let mut broken = file.clone();
    broken.coefficients[1].pop();
    broken.save(&path).unwrap();
    let refused = ModelFile::load(&path, "hash-a").unwrap_err();
    assert!(refused.contains("coefficients[1]"), "{refused}");
    // So is one whose bytes are not whole values, or not base64 at all.
    let text = std::fs::read_to_string(&path).unwrap();
    let mut stored: serde_json::Value = serde_json::from_str(&text).unwrap();
    let refusal_of = |stored: &serde_json::Value| {
        std::fs::write(&path, stored.to_string()).unwrap();
        ModelFile::load(&path, "hash-a").unwrap_err()
    };
    let good_row = stored["coefficients_f64le_base64"][0].clone();
    stored["coefficients_f64le_base64"][0] = "AAAAAAAA8D8AAAA=".into();
    let refused = refusal_of(&stored);
    assert!(
        refused.contains("coefficients[0]") && refused.contains("11 bytes"),
        "{refused}"
    );
    stored["coefficients_f64le_base64"][0] = good_row;
    stored["coefficients_f64le_base64"][1] = "not base64!".into();
    let refused = refusal_of(&stored);
    assert!(
        refused.contains("coefficients[1]") && refused.contains("not base64"),
        "{refused}"
    );
    // The previous version's decimal rows are named as such, not read as garbage.
    stored["format_version"] = 1.into();
    let refused = refusal_of(&stored);
    assert!(refused.contains("version Some(1)"), "{refused}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_coefficients_are_stored_as_the_little_endian_bytes_of_the_values() {
    // 1.0 is 0x3FF0000000000000: bytes 00 00 00 00 00 00 F0 3F, base64 "AAAAAAAA8D8=";
    // -2.0 is 0xC000000000000000: "AAAAAAAAAMA=".
    let basis = Basis {
        input_low: vec![-1.0],
        input_high: vec![1.0],
        smooth: vec![0],
        terms: vec![Term {
            factors: vec![],
            degree: 1,
        }],
    };
    let model =
        functional_link::Model::new(basis, nalgebra::DMatrix::from_row_slice(1, 2, &[1.0, -2.0]))
            .unwrap();
    let file = ModelFile::of(
        &model,
        "h".into(),
        (vec!["x".into()], vec!["y".into()]),
        2,
        0.0,
        serde_json::Value::Null,
    );
    let text = serde_json::to_value(&file).unwrap();
    assert_eq!(
        text["coefficients_f64le_base64"],
        serde_json::json!(["AAAAAAAA8D8AAAAAAAAAwA=="])
    );
}
