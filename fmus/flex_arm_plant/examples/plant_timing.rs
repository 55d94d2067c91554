//! The Rust side of the plant FMU benchmark: the plant alone, driven through the layer's
//! instance (fmi2DoStep and fmi2GetReal without the C API and without a Python master),
//! simulating arm motion at 1 ms communication steps.
//! `plant_timing <arm> <seconds> <rtol> <atol> [trajectory.csv]` prints the wall time of
//! the stepping loop and the real-time factor; with a file name it also writes the time,
//! the joint angles q[1..9] and the end-effector position ee_pos[1..3] of every
//! communication point, for comparing tolerances against a tight reference run.
//! The motion is the benchmark's: joints 1 and 4 start at +-0.05 rad/s, joint 2 gets 0.2 A.
//! With `--changing` every joint's current command changes at every step, as a controller's
//! does in the closed loop: 0.2 A sin(2π 2 Hz t + j) on joint j, plus joint 2's 0.2 A.

use flex_arm_plant::driver;
use std::io::Write;
use std::process::ExitCode;

const STEP: f64 = 1e-3;

fn run() -> Result<(), String> {
    let mut args: Vec<String> = std::env::args().collect();
    let changing = args.iter().any(|a| a == "--changing");
    args.retain(|a| a != "--changing");
    let integrator = args
        .iter()
        .find_map(|a| a.strip_prefix("--integrator="))
        .map(str::to_string);
    args.retain(|a| !a.starts_with("--integrator="));
    if !(5..=6).contains(&args.len()) {
        return Err(
            "usage: plant_timing <arm> <seconds> <rtol> <atol> [trajectory.csv] [--changing]"
                .into(),
        );
    }
    let number = |i: usize| -> Result<f64, String> {
        args[i]
            .parse::<f64>()
            .map_err(|e| format!("'{}': {e}", args[i]))
    };
    let (seconds, rtol, atol) = (number(2)?, number(3)?, number(4)?);
    let mut d = driver::with_shipped_arms()?;
    d.set_string("arm", &args[1])?;
    if let Some(integrator) = &integrator {
        d.set_string("integrator", integrator)?;
    }
    d.set_reals(&[
        ("rtol", rtol),
        ("atol", atol),
        ("dq0[1]", 0.05),
        ("dq0[4]", -0.05),
        ("i_cmd[2]", 0.2),
    ])?;
    // From the stretched pose, as the README's figures (q0's default is the system's pose).
    for i in 1..=9 {
        d.set_reals(&[(&format!("q0[{i}]"), 0.0)])?;
    }
    d.initialize()?;
    let names: Vec<String> = (1..=9)
        .map(|i| format!("q[{i}]"))
        .chain((1..=3).map(|i| format!("ee_pos[{i}]")))
        .collect();
    let vrs = names
        .iter()
        .map(|n| d.vr(n))
        .collect::<Result<Vec<_>, _>>()?;
    let steps = (seconds / STEP).round() as usize;
    let mut values = vec![0.0; vrs.len()];
    let mut trajectory = Vec::with_capacity(if args.len() == 6 { steps } else { 0 });
    let start = std::time::Instant::now();
    let commands = (1..=9)
        .map(|i| d.vr(&format!("i_cmd[{i}]")))
        .collect::<Result<Vec<_>, _>>()?;
    let mut command = vec![0.0; 9];
    for k in 0..steps {
        let t = k as f64 * STEP;
        if changing {
            for (j, c) in command.iter_mut().enumerate() {
                let hold = if j == 1 { 0.2 } else { 0.0 };
                *c = hold + 0.2 * (std::f64::consts::TAU * 2.0 * t + j as f64).sin();
            }
            d.set_real_values(&commands, &command)?;
        }
        d.step(t, STEP)?;
        d.get_reals(&vrs, &mut values)?;
        if args.len() == 6 {
            trajectory.push(values.clone());
        }
    }
    let wall = start.elapsed().as_secs_f64();
    println!("{wall:.6} {:.3}", seconds / wall);
    if let Some(path) = args.get(5) {
        let mut out = std::io::BufWriter::new(
            std::fs::File::create(path).map_err(|e| format!("{path}: {e}"))?,
        );
        writeln!(out, "t,{}", names.join(",")).map_err(|e| e.to_string())?;
        for (k, row) in trajectory.iter().enumerate() {
            let row: Vec<String> = row.iter().map(|x| format!("{x:.17e}")).collect();
            writeln!(out, "{:.6},{}", (k + 1) as f64 * STEP, row.join(","))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant_timing: {e}");
            ExitCode::FAILURE
        }
    }
}
