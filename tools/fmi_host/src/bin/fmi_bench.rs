//! The Rust side of the step-cost benchmark: the time of one `fmi2DoStep` plus one
//! `fmi2GetReal` of the given outputs, called directly through the C API.
//! `fmi_bench [--fmi3] <extracted-fmu-dir> <model-identifier> <steps-per-round> <rounds>
//! <step-size> <output,output,...> [name=value,name=value,...]` prints one line per round:
//! nanoseconds per step. The optional settings are applied before initialization: a value
//! that parses as a number is set with fmi2SetReal, any other with fmi2SetString.
//!
//! With `--fmi3` the FMU is an FMI 3.0 one: each step is one `fmi3DoStep` plus one
//! `fmi3GetFloat64` of all the outputs, an output written `name:n` being an array of n
//! elements (`x:10`: one value reference, nValues 10); settings go through
//! fmi3SetFloat64 / fmi3SetString (scalars).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

struct Args {
    dir: PathBuf,
    identifier: String,
    steps: usize,
    rounds: usize,
    h: f64,
    outputs: Vec<String>,
    settings: Vec<(String, String)>,
}

fn parse(args: &[String]) -> Result<Args, String> {
    if !(6..=7).contains(&args.len()) {
        return Err("usage: fmi_bench [--fmi3] <extracted-fmu-dir> <model-identifier> <steps> <rounds> <step-size> <outputs> [name=value,...]".into());
    }
    let settings = match args.get(6) {
        None => Vec::new(),
        Some(s) => s
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|setting| {
                setting
                    .split_once('=')
                    .map(|(n, v)| (n.to_string(), v.to_string()))
                    .ok_or(format!("setting '{setting}' is not name=value"))
            })
            .collect::<Result<_, _>>()?,
    };
    Ok(Args {
        dir: PathBuf::from(&args[0]),
        identifier: args[1].clone(),
        steps: args[2].parse().map_err(|e| format!("steps: {e}"))?,
        rounds: args[3].parse().map_err(|e| format!("rounds: {e}"))?,
        h: args[4].parse().map_err(|e| format!("step size: {e}"))?,
        outputs: args[5].split(',').map(str::to_string).collect(),
        settings,
    })
}

fn report(steps: usize, start: Instant) {
    let ns = start.elapsed().as_nanos() as f64 / steps as f64;
    println!("{ns:.1}");
}

fn bench_fmi2(a: &Args, md: &Path) -> Result<(), String> {
    let fmu = fmi_host::Fmu::load(&a.dir.join(format!("binaries/linux64/{}.so", a.identifier)))?;
    let guid = fmi_host::read_guid(md)?;
    let uri = format!("file://{}", a.dir.join("resources").display());
    let outputs = fmi_host::value_references(md, &a.outputs)?;
    let mut slave = fmu.instantiate("bench", &guid, &uri, false)?;
    for (name, value) in &a.settings {
        let vr = fmi_host::value_references(md, std::slice::from_ref(name))?;
        match value.parse::<f64>() {
            Ok(x) => slave.set_real(&vr, &[x])?,
            Err(_) => slave.set_string(&vr, &[value])?,
        }
    }
    slave.initialize(0.0, None)?;
    let mut t = 0.0;
    let mut y = vec![0.0; outputs.len()];
    for _ in 0..a.rounds {
        let start = Instant::now();
        for _ in 0..a.steps {
            slave.do_step(t, a.h)?;
            t += a.h;
            slave.get_real(&outputs, &mut y)?;
        }
        report(a.steps, start);
    }
    std::hint::black_box(y);
    Ok(())
}

fn bench_fmi3(a: &Args, md: &Path) -> Result<(), String> {
    use fmi_host::fmi3;
    let fmu = fmi3::Fmu::load(
        &a.dir
            .join(format!("binaries/x86_64-linux/{}.so", a.identifier)),
    )?;
    let token = fmi3::read_instantiation_token(md)?;
    let resources = format!("{}/", a.dir.join("resources").display());
    let mut names = Vec::new();
    let mut n_values = 0;
    for output in &a.outputs {
        let (name, n) = match output.split_once(':') {
            Some((name, n)) => (name, n.parse().map_err(|e| format!("'{output}': {e}"))?),
            None => (output.as_str(), 1usize),
        };
        names.push(name.to_string());
        n_values += n;
    }
    let outputs = fmi_host::value_references(md, &names)?;
    let mut slave = fmu.instantiate("bench", &token, &resources, false)?;
    for (name, value) in &a.settings {
        let vr = fmi_host::value_references(md, std::slice::from_ref(name))?;
        match value.parse::<f64>() {
            Ok(x) => slave.set_float64(&vr, &[x])?,
            Err(_) => slave.set_string(&vr, &[value])?,
        }
    }
    slave.initialize(0.0, None)?;
    let mut t = 0.0;
    let mut y = vec![0.0; n_values];
    for _ in 0..a.rounds {
        let start = Instant::now();
        for _ in 0..a.steps {
            slave.do_step(t, a.h)?;
            t += a.h;
            slave.get_float64(&outputs, &mut y)?;
        }
        report(a.steps, start);
    }
    std::hint::black_box(y);
    Ok(())
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let fmi3 = args.first().is_some_and(|a| a == "--fmi3");
    let a = parse(&args[fmi3 as usize..])?;
    let md = a.dir.join("modelDescription.xml");
    if fmi3 {
        bench_fmi3(&a, &md)
    } else {
        bench_fmi2(&a, &md)
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmi_bench: {e}");
            ExitCode::FAILURE
        }
    }
}
