//! The JSON weights file: a saved-and-loaded network is bit-identical, and
//! every kind of bad file is refused with an error naming the file.

mod common;

use std::fs;
use std::path::{Path, PathBuf};

use rbf_bp::{
    sha256_hex, train, Architecture, Error, Network, ParameterGroup, Trained, TrainingConfig,
    Weights, WeightsProblem, Xoshiro256StarStar, FORMAT_VERSION,
};
use serde_json::Value;

/// A fresh directory under Cargo's per-target temporary directory.
fn temporary_directory(test_name: &str) -> PathBuf {
    let directory = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("rbf_bp_weights")
        .join(test_name);
    // A leftover from an earlier run would only be overwritten, but start clean.
    let _ = fs::remove_dir_all(&directory);
    fs::create_dir_all(&directory).expect("temporary directory");
    directory
}

fn arm_hash() -> String {
    sha256_hex(b"{\"name\": \"lab9\"}")
}

fn trained_network() -> Trained {
    let samples = common::random_samples(60, 3);
    let architecture = Architecture {
        inputs: 3,
        rbf_units: 7,
        hidden_units: 5,
        outputs: 2,
    };
    let config = TrainingConfig {
        max_epochs: 30,
        target_sse: 0.0,
        seed: 2024,
        ..TrainingConfig::default()
    };
    train(architecture, &samples, &config, |_, _| {}).expect("training runs")
}

/// The trained network's weights as a JSON value, to be damaged by a test.
fn good_json(trained: &Trained) -> Value {
    serde_json::to_value(Weights::from_network(
        &trained.network,
        &trained.report,
        arm_hash(),
    ))
    .expect("serialisable")
}

/// Writes `text` to `name` in `directory` and returns the load error.
fn load_error(directory: &Path, name: &str, text: &str) -> (PathBuf, Error) {
    let path = directory.join(name);
    fs::write(&path, text).expect("write test file");
    let error = Weights::load(&path, &arm_hash()).expect_err(name);
    match &error {
        Error::WeightsFile { path: reported, .. } => assert_eq!(reported, &path),
        other => panic!("{name}: expected a WeightsFile error, got {other}"),
    }
    assert!(
        error.to_string().contains(&path.display().to_string()),
        "{error}"
    );
    (path, error)
}

fn problem(error: &Error) -> &WeightsProblem {
    match error {
        Error::WeightsFile { problem, .. } => problem,
        other => panic!("not a file error: {other}"),
    }
}

#[test]
fn a_saved_and_loaded_network_gives_bit_identical_outputs() {
    let directory = temporary_directory("round_trip");
    let trained = trained_network();
    let mut weights = Weights::from_network(&trained.network, &trained.report, arm_hash());
    weights.input_names = vec!["x".into(), "y".into(), "z".into()];
    let path = directory.join("network.json");
    weights.save(&path).expect("save");

    let loaded_weights = Weights::load(&path, &arm_hash()).expect("load");
    assert_eq!(loaded_weights, weights);
    assert_eq!(loaded_weights.format_version, FORMAT_VERSION);
    assert_eq!(loaded_weights.training_seed, 2024);
    assert_eq!(
        loaded_weights.final_sse.to_bits(),
        trained.report.final_sse.to_bits()
    );
    let loaded = Network::load(&path, &arm_hash()).expect("load");
    assert_eq!(
        common::parameter_bits(&loaded),
        common::parameter_bits(&trained.network)
    );

    let mut original_workspace = trained.network.workspace();
    let mut loaded_workspace = loaded.workspace();
    let mut rng = Xoshiro256StarStar::from_seed(77);
    for _ in 0..500 {
        // Inside and well outside the training range [-1, 2]^3.
        let input = [
            rng.uniform(-3.0, 4.0),
            rng.uniform(-3.0, 4.0),
            rng.uniform(-3.0, 4.0),
        ];
        let mut original_output = [0.0; 2];
        let mut loaded_output = [0.0; 2];
        trained
            .network
            .forward(&mut original_workspace, &input, &mut original_output)
            .expect("lengths");
        loaded
            .forward(&mut loaded_workspace, &input, &mut loaded_output)
            .expect("lengths");
        assert_eq!(
            original_output.map(f64::to_bits),
            loaded_output.map(f64::to_bits),
            "{input:?}"
        );
    }
    assert!(!directory.join("network.json.tmp").exists());
}

#[test]
fn caller_metadata_round_trips_and_files_without_it_still_load() {
    let directory = temporary_directory("metadata");
    let trained = trained_network();
    let mut weights = Weights::from_network(&trained.network, &trained.report, arm_hash());
    let path = directory.join("plain.json");
    weights.save(&path).expect("save");
    // No metadata: the field is not written at all (files of before the field load alike).
    assert!(!std::fs::read_to_string(&path).unwrap().contains("metadata"));
    assert_eq!(
        Weights::load(&path, &arm_hash()).expect("load").metadata,
        None
    );

    // Metadata is the caller's: kept as written, a null in it is not a non-finite weight.
    weights.metadata =
        Some(serde_json::json!({"task": "hold", "period": [2.0, 8.0], "note": null}));
    let path = directory.join("with_metadata.json");
    weights.save(&path).expect("save");
    let loaded = Weights::load(&path, &arm_hash()).expect("load");
    assert_eq!(loaded.metadata, weights.metadata);
    assert_eq!(loaded, weights);
}

#[test]
fn load_refuses_a_missing_file() {
    let directory = temporary_directory("missing");
    let path = directory.join("absent.json");
    let error = Weights::load(&path, &arm_hash()).expect_err("missing file");
    assert!(
        matches!(problem(&error), WeightsProblem::Io(source) if source.kind() == std::io::ErrorKind::NotFound)
    );
    assert!(error.to_string().contains("absent.json"), "{error}");
}

#[test]
fn load_refuses_a_fifo_a_device_and_a_folder_without_opening_them() {
    let directory = temporary_directory("not_regular");
    let fifo = directory.join("weights.json");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo runs");
    assert!(made.success());
    for (path, what) in [
        (fifo.as_path(), "a FIFO (named pipe)"),
        (Path::new("/dev/zero"), "a character device"),
        (Path::new("/dev/urandom"), "a character device"),
        (directory.as_path(), "a folder"),
    ] {
        let error = Weights::load(path, &arm_hash()).expect_err("not a regular file");
        assert!(matches!(problem(&error), WeightsProblem::Io(_)), "{error}");
        let message = error.to_string();
        assert!(
            message.contains(&format!("weights file {}", path.display()))
                && message.contains(&format!("{what}, not a regular file")),
            "{message}"
        );
    }
    // Network::load reads through Weights::load.
    let error = Network::load(&fifo, &arm_hash()).expect_err("a FIFO");
    assert!(error.to_string().contains("a FIFO"), "{error}");
}

#[test]
fn load_refuses_malformed_json() {
    let directory = temporary_directory("malformed");
    let trained = trained_network();
    let text = serde_json::to_string(&good_json(&trained)).expect("serialisable");
    let (_, error) = load_error(&directory, "truncated.json", &text[..text.len() / 2]);
    assert!(
        matches!(problem(&error), WeightsProblem::MalformedJson(_)),
        "{error}"
    );
    let (_, error) = load_error(&directory, "not_json.json", "centres = [1, 2]");
    assert!(
        matches!(problem(&error), WeightsProblem::MalformedJson(_)),
        "{error}"
    );

    let mut missing_field = good_json(&trained);
    missing_field
        .as_object_mut()
        .expect("object")
        .remove("widths");
    let (_, error) = load_error(&directory, "missing_field.json", &missing_field.to_string());
    assert!(
        matches!(problem(&error), WeightsProblem::MalformedJson(detail) if detail.contains("widths")),
        "{error}"
    );

    let mut unknown_field = good_json(&trained);
    unknown_field["learning_rat"] = Value::from(0.5);
    let (_, error) = load_error(&directory, "unknown_field.json", &unknown_field.to_string());
    assert!(
        matches!(problem(&error), WeightsProblem::MalformedJson(detail) if detail.contains("learning_rat")),
        "{error}"
    );
}

#[test]
fn load_refuses_another_format_version() {
    let directory = temporary_directory("version");
    let trained = trained_network();
    let mut future = good_json(&trained);
    future["format_version"] = Value::from(FORMAT_VERSION + 1);
    let (_, error) = load_error(&directory, "future.json", &future.to_string());
    assert!(
        matches!(problem(&error), WeightsProblem::UnsupportedVersion { found: Some(found), .. } if *found == u64::from(FORMAT_VERSION + 1)),
        "{error}"
    );
    let mut unversioned = good_json(&trained);
    unversioned
        .as_object_mut()
        .expect("object")
        .remove("format_version");
    let (_, error) = load_error(&directory, "unversioned.json", &unversioned.to_string());
    assert!(
        matches!(
            problem(&error),
            WeightsProblem::UnsupportedVersion { found: None, .. }
        ),
        "{error}"
    );
}

/// A change to a good weights file, applied by a test.
type Damage = fn(&mut Value);

#[test]
fn load_refuses_inconsistent_dimensions() {
    let directory = temporary_directory("dimensions");
    let trained = trained_network();
    let damages: [(&str, Damage); 6] = [
        ("short_centre_row.json", |json| {
            json["centres"][2].as_array_mut().expect("row").pop();
        }),
        ("missing_centre.json", |json| {
            json["centres"].as_array_mut().expect("rows").pop();
        }),
        ("declared_hidden_units.json", |json| {
            json["dimensions"]["hidden_units"] = Value::from(6)
        }),
        ("extra_output_bias.json", |json| {
            json["output_biases"]
                .as_array_mut()
                .expect("biases")
                .push(Value::from(0.0));
        }),
        ("scaling_dimension.json", |json| {
            json["input_scaling"]["physical_min"]
                .as_array_mut()
                .expect("minima")
                .pop();
        }),
        ("zero_outputs.json", |json| {
            json["dimensions"]["outputs"] = Value::from(0)
        }),
    ];
    for (name, damage) in damages {
        let mut json = good_json(&trained);
        damage(&mut json);
        let (_, error) = load_error(&directory, name, &json.to_string());
        assert!(
            matches!(problem(&error), WeightsProblem::Inconsistent(_)),
            "{name}: {error}"
        );
    }
    let mut negative_width = good_json(&trained);
    negative_width["widths"][0] = Value::from(-0.5);
    let (_, error) = load_error(
        &directory,
        "negative_width.json",
        &negative_width.to_string(),
    );
    assert!(
        matches!(problem(&error), WeightsProblem::Inconsistent(detail) if detail.contains("widths[0]")),
        "{error}"
    );
}

#[test]
fn load_refuses_non_finite_numbers() {
    let directory = temporary_directory("non_finite");
    let trained = trained_network();
    // serde_json writes NaN and infinities as null.
    let mut with_null = good_json(&trained);
    with_null["output_weights"][1][3] = Value::Null;
    let (_, error) = load_error(&directory, "null_weight.json", &with_null.to_string());
    assert!(
        matches!(problem(&error), WeightsProblem::NonFinite { field } if field == "output_weights[1][3]"),
        "{error}"
    );
    // A literal beyond f64's range would parse as infinity.
    let mut marked = good_json(&trained);
    marked["final_sse"] = Value::from(12_345.5);
    let text = marked.to_string().replace("12345.5", "1e999");
    let (_, error) = load_error(&directory, "overflow.json", &text);
    assert!(
        matches!(problem(&error), WeightsProblem::NonFinite { .. }),
        "{error}"
    );
}

#[test]
fn load_refuses_a_network_trained_for_another_arm() {
    let directory = temporary_directory("arm_hash");
    let trained = trained_network();
    let path = directory.join("other_arm.json");
    Weights::from_network(&trained.network, &trained.report, sha256_hex(b"orbit9"))
        .save(&path)
        .expect("save");
    let error = Weights::load(&path, &arm_hash()).expect_err("hash mismatch");
    assert!(
        matches!(problem(&error), WeightsProblem::ArmHashMismatch { found, expected } if *found == sha256_hex(b"orbit9") && *expected == arm_hash()),
        "{error}"
    );
    assert!(error.to_string().contains("other_arm.json"), "{error}");
    assert!(Network::load(&path, &sha256_hex(b"orbit9")).is_ok());
}

#[test]
fn save_refuses_non_finite_or_inconsistent_weights() {
    let directory = temporary_directory("save");
    let mut trained = trained_network();
    trained
        .network
        .parameters_mut(ParameterGroup::HiddenWeights)[4] = f64::NAN;
    let path = directory.join("nan.json");
    let error = Weights::from_network(&trained.network, &trained.report, arm_hash())
        .save(&path)
        .expect_err("NaN weight");
    assert!(
        matches!(problem(&error), WeightsProblem::NonFinite { field } if field == "hidden_weights[0][4]"),
        "{error}"
    );
    assert!(!path.exists());

    let mut weights =
        Weights::from_network(&trained_network().network, &trained.report, arm_hash());
    weights.output_names = vec!["only one".into()];
    assert!(matches!(
        weights.save(directory.join("names.json")),
        Err(Error::WeightsFile {
            problem: WeightsProblem::Inconsistent(_),
            ..
        })
    ));
    assert!(matches!(
        weights.to_network(),
        Err(Error::InvalidWeights(WeightsProblem::Inconsistent(_)))
    ));

    let unwritable = directory.join("no_such_directory").join("weights.json");
    weights.output_names.clear();
    assert!(matches!(
        weights.save(&unwritable),
        Err(Error::WeightsFile {
            problem: WeightsProblem::Io(_),
            ..
        })
    ));
}
