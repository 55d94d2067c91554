"""Step-cost benchmark of the FMUs: one fmi2DoStep plus one fmi2GetReal of the named
outputs, through fmpy (FMU2Slave) and through a Rust loop calling the C API directly
(tools/fmi_host, binary fmi_bench). The two are measured in alternating rounds in one run,
so that machine noise affects both alike; the medians and their ratio are printed. The
controller is measured in each mode (pid, adaptive, nn_adaptive) on lab9's track
scenario from the start pose its networks are trained for."""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parent.parent

# The controller's start pose: the task family its networks are trained on (tools/train).
START_POSE = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0]


def controller(mode):
    settings = {"arm": "lab9", "mode": mode, "scenario": "track",
                **{f"q[{i + 1}]": q for i, q in enumerate(START_POSE)}}
    return ("build/fmus/nn_adaptive_ctrl.fmu", 1e-3, [f"tau_ff[{i}]" for i in range(1, 10)] + ["lyapunov"],
            f"controller, mode {mode}, lab9 track, one 1 ms step", settings)


# (FMU, communication step, outputs read after each step, what the step does, settings
# applied before initialization)
CASES = [
    ("build/test-fmus/dahlquist.fmu", 1e-6, [f"x[{i}]" for i in range(1, 11)],
     "test model", {}),
    ("build/fmus/joint_dob.fmu", 1e-3, [f"i_cmd[{i}]" for i in range(1, 10)] + ["d_hat[1]"],
     "9 DOB channels, one 1 ms sample", {}),
    controller("pid"),
    controller("adaptive"),
    controller("nn_adaptive"),
]


def fmpy_round(slave, vrs, steps, t0, h):
    t = t0
    start = time.perf_counter_ns()
    for _ in range(steps):
        slave.doStep(t, h)
        t += h
        slave.getReal(vrs)
    return (time.perf_counter_ns() - start) / steps, t


def bench(fmu, h, names, steps, rounds, settings):
    folder = Path(extract(str(ROOT / fmu), tempfile.mkdtemp()))
    md = read_model_description(folder)
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    vrs = [by_name[n] for n in names]
    identifier = md.coSimulation.modelIdentifier
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(folder), modelIdentifier=identifier,
                      instanceName="bench")
    slave.instantiate()
    for name, value in settings.items():
        if isinstance(value, str):
            slave.setString([by_name[name]], [value])
        else:
            slave.setReal([by_name[name]], [value])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    bench_binary = ROOT / "target/release/fmi_bench"
    rust, python = [], []
    t = 0.0
    for _ in range(rounds):
        out = subprocess.run([str(bench_binary), str(folder), identifier, str(steps), "1", repr(h),
                              ",".join(names), ",".join(f"{k}={v}" for k, v in settings.items())],
                             capture_output=True, text=True, check=True)
        rust.append(float(out.stdout.split()[0]))
        ns, t = fmpy_round(slave, vrs, steps, t, h)
        python.append(ns)
    slave.terminate()
    slave.freeInstance()
    return statistics.median(rust), statistics.median(python)


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000, help="steps per round")
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()
    print(f"fmi2DoStep + fmi2GetReal, {args.rounds} alternating rounds of {args.steps} steps, medians:")
    for fmu, h, names, what, settings in CASES:
        r, p = bench(fmu, h, names, args.steps, args.rounds, settings)
        print(f"{Path(fmu).stem} ({what}, {len(names)} outputs):")
        print(f"  Rust loop over the C API : {r / 1000:8.3f} us/step  (baseline)")
        print(f"  fmpy FMU2Slave           : {p / 1000:8.3f} us/step  ratio {p / r:6.1f} x baseline")


if __name__ == "__main__":
    sys.exit(main())
