//! The Rust side of the step-cost benchmark: the time of one `fmi2DoStep` plus one
//! `fmi2GetReal` of the given outputs, called directly through the C API.
//! `fmi_bench <extracted-fmu-dir> <model-identifier> <steps-per-round> <rounds> <step-size>
//! <output,output,...> [name=value,name=value,...]` prints one line per round: nanoseconds
//! per step. The optional settings are applied before initialization: a value that parses
//! as a number is set with fmi2SetReal, any other with fmi2SetString.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    if !(7..=8).contains(&args.len()) {
        return Err("usage: fmi_bench <extracted-fmu-dir> <model-identifier> <steps> <rounds> <step-size> <outputs> [name=value,...]".into());
    }
    let dir = PathBuf::from(&args[1]);
    let steps: usize = args[3].parse().map_err(|e| format!("steps: {e}"))?;
    let rounds: usize = args[4].parse().map_err(|e| format!("rounds: {e}"))?;
    let md = dir.join("modelDescription.xml");
    let fmu = fmi_host::Fmu::load(&dir.join(format!("binaries/linux64/{}.so", args[2])))?;
    let guid = fmi_host::read_guid(&md)?;
    let uri = format!("file://{}", dir.join("resources").display());
    let h: f64 = args[5].parse().map_err(|e| format!("step size: {e}"))?;
    let outputs: Vec<String> = args[6].split(',').map(str::to_string).collect();
    let outputs = fmi_host::value_references(&md, &outputs)?;
    let mut slave = fmu.instantiate("bench", &guid, &uri, false)?;
    if let Some(settings) = args.get(7) {
        for setting in settings.split(',').filter(|s| !s.is_empty()) {
            let (name, value) = setting
                .split_once('=')
                .ok_or(format!("setting '{setting}' is not name=value"))?;
            let vr = fmi_host::value_references(&md, &[name.to_string()])?;
            match value.parse::<f64>() {
                Ok(x) => slave.set_real(&vr, &[x])?,
                Err(_) => slave.set_string(&vr, &[value])?,
            }
        }
    }
    slave.initialize(0.0, None)?;
    let mut t = 0.0;
    let mut y = vec![0.0; outputs.len()];
    for _ in 0..rounds {
        let start = Instant::now();
        for _ in 0..steps {
            slave.do_step(t, h)?;
            t += h;
            slave.get_real(&outputs, &mut y)?;
        }
        let ns = start.elapsed().as_nanos() as f64 / steps as f64;
        println!("{ns:.1}");
    }
    std::hint::black_box(y);
    Ok(())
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
