//! `fmu_pack`: builds the release shared libraries of the FMUs and writes each as a `.fmu`
//! (a deflate zip of `modelDescription.xml`, `binaries/linux64/<id>.so`, `resources/` and
//! `documentation/index.html`), once for FMI 2.0 and once for FMI 3.0 (`<out>/fmi3/`): the
//! same shared library exports both APIs. The modelDescription is generated from the model's variable
//! table, with start values read from a freshly instantiated model, so nothing is written
//! twice.
//!
//! Usage: `fmu_pack [--out DIR] [--test-models DIR] [--no-build]`

mod arm_files;
mod documentation;
mod reference;
mod ssp;
mod system_config;

use fmi2::{Environment, Model};
use model_description::ModelDescription;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use zip::write::SimpleFileOptions;

type ExtraDocumentation =
    fn(&Path) -> Result<joint_dob::documentation::DocumentationSection, String>;

type GeneratedResources = fn(&Path) -> Result<String, String>;

/// One FMU this command can write.
struct Package {
    crate_name: &'static str,
    crate_dir: &'static str,
    /// Test models go to the test folder only.
    test_only: bool,
    /// Folders of the source tree copied into `resources/` under the given name, for data
    /// several FMUs share (the arm descriptions).
    shared_resources: &'static [(&'static str, &'static str)],
    /// Model-specific documentation: an HTML section and the files it refers to.
    extra_documentation: Option<ExtraDocumentation>,
    /// Files generated into the staged `resources/` folder; returns the documentation
    /// section that names them.
    generated_resources: Option<GeneratedResources>,
    model_identifier: fn() -> &'static str,
    /// The modelDescription.xml and its typed form, for the FMU with this resources folder.
    description: fn(&Path) -> Result<(String, ModelDescription), String>,
    /// The FMI 3.0 modelDescription.xml of the same model and its typed form.
    description3: fn(&Path) -> Result<(String, model_description::fmi3::ModelDescription), String>,
}

/// Which standard's FMU to write: the shared library exports both APIs, the archives
/// differ in their modelDescription.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Standard {
    Fmi2,
    Fmi3,
}

/// What the models see when their start values are read for a description.
fn environment(resources: &Path) -> Environment {
    Environment {
        instance_name: "fmu_pack".into(),
        resource_dir: Some(resources.to_path_buf()),
    }
}

fn package<M: Model>(
    crate_name: &'static str,
    crate_dir: &'static str,
    test_only: bool,
    shared_resources: &'static [(&'static str, &'static str)],
) -> Package {
    Package {
        crate_name,
        crate_dir,
        test_only,
        shared_resources,
        extra_documentation: None,
        generated_resources: None,
        model_identifier: || M::info().model_identifier,
        description: |resources| {
            let model = fmi2::Data::<M>::at_start(&environment(resources))?;
            let xml = fmi2::model_description_xml::<M>(&model)?;
            let table = fmi2::table::<M>()?;
            Ok((xml, fmi2::describe(&table, Some(&model))))
        },
        description3: |resources| {
            let model = fmi2::Data::<M>::at_start(&environment(resources))?;
            let description = fmi3::describe(&fmi2::table::<M>()?, Some(&model))?;
            Ok((description.to_xml(), description))
        },
    }
}

fn packages() -> Vec<Package> {
    const ARMS: &[(&str, &str)] = &[("crates/arm/arms", "arms")];
    // The controller also ships the trained networks of the shipped arms (tools/train).
    const CONTROLLER: &[(&str, &str)] = &[
        ("crates/arm/arms", "arms"),
        ("fmus/nn_adaptive_ctrl/weights", "weights"),
    ];
    vec![
        Package {
            generated_resources: Some(arm_files::write_plant_arm_files),
            ..package::<flex_arm_plant::FlexArmPlant>(
                "flex_arm_plant",
                "fmus/flex_arm_plant",
                false,
                ARMS,
            )
        },
        Package {
            extra_documentation: Some(joint_dob::documentation::design_documentation),
            ..package::<joint_dob::JointDob>("joint_dob", "fmus/joint_dob", false, ARMS)
        },
        package::<nn_adaptive_ctrl::NnAdaptiveCtrl>(
            "nn_adaptive_ctrl",
            "fmus/nn_adaptive_ctrl",
            false,
            CONTROLLER,
        ),
        package::<dahlquist::Dahlquist>("dahlquist", "fmus/dahlquist", true, &[]),
    ]
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("fmi/fmu_pack is two levels below the workspace root")
        .to_path_buf()
}

fn add_dir(
    zip: &mut zip::ZipWriter<File>,
    dir: &Path,
    prefix: &str,
    options: SimpleFileOptions,
) -> Result<(), String> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{}: {e}", dir.display()))?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let path = entry.path();
        let name = format!("{prefix}{}", entry.file_name().to_string_lossy());
        if path.is_dir() {
            add_dir(zip, &path, &format!("{name}/"), options)?;
        } else {
            let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            zip.start_file(name, options).map_err(|e| e.to_string())?;
            zip.write_all(&bytes).map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// Copies `dir` into `target` (a folder), recursively.
fn copy_dir(dir: &Path, target: &Path) -> Result<(), String> {
    std::fs::create_dir_all(target).map_err(|e| format!("{}: {e}", target.display()))?;
    for entry in std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))? {
        let entry = entry.map_err(|e| format!("{}: {e}", dir.display()))?;
        let to = target.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &to)?;
        } else {
            std::fs::copy(entry.path(), &to)
                .map_err(|e| format!("{}: {e}", entry.path().display()))?;
        }
    }
    Ok(())
}

/// The FMU's `resources/` folder staged under `target` exactly as it ships, and the
/// documentation section of its generated resources.
fn stage(root: &Path, target: &Path, p: &Package) -> Result<(PathBuf, String), String> {
    let id = (p.model_identifier)();
    let crate_dir = root.join(p.crate_dir);
    // The resources folder exactly as it ships, so that the start values written into the
    // modelDescription come from the same files the FMU reads.
    let staging = target.join("fmu-staging").join(id).join("resources");
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| format!("{}: {e}", staging.display()))?;
    }
    std::fs::create_dir_all(&staging).map_err(|e| format!("{}: {e}", staging.display()))?;
    let own = crate_dir.join("resources");
    if own.is_dir() {
        copy_dir(&own, &staging)?;
    }
    for (source, name) in p.shared_resources {
        copy_dir(&root.join(source), &staging.join(name))?;
    }
    let generated = match p.generated_resources {
        Some(generate) => generate(&staging)?,
        None => String::new(),
    };
    Ok((staging, generated))
}

fn write_fmu(
    root: &Path,
    target: &Path,
    p: &Package,
    out_dir: &Path,
    standard: Standard,
) -> Result<PathBuf, String> {
    let id = (p.model_identifier)();
    let crate_dir = root.join(p.crate_dir);
    let (staging, generated) = stage(root, target, p)?;
    let (xml, description) = (p.description)(&staging)?;
    let (xml, index) = match standard {
        Standard::Fmi2 => (xml, documentation::index_html(&description)),
        Standard::Fmi3 => {
            let (xml, description) = (p.description3)(&staging)?;
            (xml, documentation::index_html3(&description))
        }
    };
    let mut index = index.replace("</body>", &format!("{generated}</body>"));
    let mut doc_files = Vec::new();
    if let Some(extra) = p.extra_documentation {
        let section = extra(&staging)?;
        index = index.replace("</body>", &format!("{}</body>", section.html));
        doc_files = section.files;
    }
    let library = target.join(format!("lib{}_fmu.so", p.crate_name));
    let binary = std::fs::read(&library).map_err(|e| format!("{}: {e}", library.display()))?;

    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let path = out_dir.join(format!("{id}.fmu"));
    let file = File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        // A fixed timestamp keeps the archive reproducible.
        .last_modified_time(zip::DateTime::default());
    let mut put = |name: &str, bytes: &[u8]| -> Result<(), String> {
        zip.start_file(name, options).map_err(|e| e.to_string())?;
        zip.write_all(bytes).map_err(|e| e.to_string())
    };
    put("modelDescription.xml", xml.as_bytes())?;
    // The platform folder: FMI 2.0's name, or FMI 3.0's platform tuple (2.5.1.4).
    let platform = match standard {
        Standard::Fmi2 => "linux64",
        Standard::Fmi3 => "x86_64-linux",
    };
    put(&format!("binaries/{platform}/{id}.so"), &binary)?;
    put("documentation/index.html", index.as_bytes())?;
    for (name, bytes) in &doc_files {
        put(&format!("documentation/{name}"), bytes)?;
    }
    add_dir(&mut zip, &staging, "resources/", options)?;
    let extra_docs = crate_dir.join("documentation");
    if extra_docs.is_dir() {
        add_dir(&mut zip, &extra_docs, "documentation/", options)?;
    }
    zip.finish().map_err(|e| e.to_string())?;
    Ok(path)
}

fn run() -> Result<(), String> {
    let root = workspace_root();
    let mut out_dir = root.join("build/fmus");
    let mut test_dir: Option<PathBuf> = None;
    let mut build = true;
    let mut docs: Option<(PathBuf, bool)> = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out_dir = PathBuf::from(args.next().ok_or("--out needs a folder")?),
            "--test-models" => {
                test_dir = Some(PathBuf::from(
                    args.next().ok_or("--test-models needs a folder")?,
                ))
            }
            "--no-build" => build = false,
            "--docs" => {
                docs = Some((
                    PathBuf::from(args.next().ok_or("--docs needs a file")?),
                    false,
                ))
            }
            "--check-docs" => {
                docs = Some((
                    PathBuf::from(args.next().ok_or("--check-docs needs a file")?),
                    true,
                ))
            }
            "-h" | "--help" => {
                println!("usage: fmu_pack [--out DIR] [--test-models DIR] [--no-build]\n       fmu_pack --docs FILE | --check-docs FILE   (the variables' reference, docs/variables.md)");
                return Ok(());
            }
            other => return Err(format!("unknown argument '{other}' (try --help)")),
        }
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
        .join("release");
    if let Some((file, check)) = docs {
        return variables_reference(&root, &target, &file, check);
    }
    let selected: Vec<Package> = packages()
        .into_iter()
        .filter(|p| !p.test_only || test_dir.is_some())
        .collect();
    if build && !selected.is_empty() {
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(&root).args(["build", "--release", "--lib"]);
        for p in &selected {
            cmd.args(["-p", &format!("{}_fmu", p.crate_name)]);
        }
        let status = cmd.status().map_err(|e| format!("cannot run cargo: {e}"))?;
        if !status.success() {
            return Err("cargo build failed".into());
        }
    }
    for p in &selected {
        let dir = if p.test_only {
            test_dir
                .as_deref()
                .expect("selected only with a test folder")
        } else {
            out_dir.as_path()
        };
        // The FMI 3.0 twins beside, in a folder of their own, so that the FMI 2.0 paths
        // the SSP files and the users' scripts name stay as they were.
        for (standard, dir) in [
            (Standard::Fmi2, dir.to_path_buf()),
            (Standard::Fmi3, dir.join("fmi3")),
        ] {
            let path = write_fmu(&root, &target, p, &dir, standard)
                .map_err(|e| format!("{}: {e}", p.crate_name))?;
            println!("wrote {}", path.display());
        }
    }
    // The system of the three FMUs, one SSP file per arm and communication step.
    if selected.iter().filter(|p| !p.test_only).count() == 3 {
        let systems = out_dir.parent().unwrap_or(&out_dir).join("systems");
        // The configuration built into the FMUs, so that their defaults and the parameter
        // sets come from the same file.
        let config = system_config::SystemConfig::shipped()?;
        let variants = config.step_variants()?;
        for arm in arm::SHIPPED {
            for variant in std::iter::once(None).chain(variants.iter().map(Some)) {
                let path = ssp::write_ssp(arm, &config, variant, &out_dir, &systems)?;
                println!("wrote {}", path.display());
            }
        }
    }
    Ok(())
}

/// Writes the variables' reference of the shipped FMUs to `file`, or with `check` compares
/// it with what is there and fails if they differ.
fn variables_reference(root: &Path, target: &Path, file: &Path, check: bool) -> Result<(), String> {
    let mut descriptions = Vec::new();
    for p in packages().iter().filter(|p| !p.test_only) {
        let (staging, _) = stage(root, target, p)?;
        descriptions.push((p.description)(&staging)?.1);
    }
    let text = reference::variables_markdown(&descriptions);
    if check {
        let there = std::fs::read_to_string(file).unwrap_or_default();
        if there != text {
            return Err(format!(
                "{} is not what the FMUs' variable tables give: run scripts/package --docs and commit it",
                file.display()
            ));
        }
        println!("{} is current", file.display());
    } else {
        std::fs::write(file, text).map_err(|e| format!("{}: {e}", file.display()))?;
        println!("wrote {}", file.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmu_pack: {e}");
            ExitCode::FAILURE
        }
    }
}
