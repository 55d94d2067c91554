//! Runs an extracted FMU of the test model through the C API for a given number of steps,
//! exercising instantiate, initialization, set/get, steps, the FMU-state API and free.
//! Used under valgrind: `fmi_run <extracted-fmu-dir> <model-identifier> <steps>`.

use std::path::PathBuf;
use std::process::ExitCode;

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        return Err("usage: fmi_run <extracted-fmu-dir> <model-identifier> <steps>".into());
    }
    let dir = PathBuf::from(&args[1]);
    let steps: usize = args[3].parse().map_err(|e| format!("steps: {e}"))?;
    let md = dir.join("modelDescription.xml");
    let fmu = fmi_host::Fmu::load(&dir.join(format!("binaries/linux64/{}.so", args[2])))?;
    let guid = fmi_host::read_guid(&md)?;
    let uri = format!("file://{}", dir.join("resources").display());
    let inputs = fmi_host::value_references(&md, &["u[1]".to_string()])?;
    let outputs: Vec<String> = (1..=10).map(|i| format!("x[{i}]")).collect();
    let outputs = fmi_host::value_references(&md, &outputs)?;
    for round in 0..3 {
        let mut slave = fmu.instantiate(&format!("run{round}"), &guid, &uri, true)?;
        slave.initialize(0.0, None)?;
        let h = 1e-3;
        let mut y = vec![0.0; outputs.len()];
        for n in 0..steps {
            slave.set_real(&inputs, &[n as f64 * 1e-3])?;
            slave.do_step(n as f64 * h, h)?;
            slave.get_real(&outputs, &mut y)?;
            if n == steps / 2 {
                slave.save_serialize_restore()?;
            }
        }
        slave.terminate()?;
        println!(
            "round {round}: x = {y:?}, {} log messages",
            slave.messages.0.lock().unwrap().len()
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmi_run: {e}");
            ExitCode::FAILURE
        }
    }
}
