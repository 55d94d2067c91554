"""Step-cost benchmark of the FMUs: one fmi2DoStep plus one fmi2GetReal of the named
outputs, through fmpy (FMU2Slave) and through a Rust loop calling the C API directly
(tools/fmi_host, binary fmi_bench). The two are measured in alternating rounds in one run,
so that machine noise affects both alike; the medians and their ratio are printed."""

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

# (FMU, communication step, outputs read after each step, what the step does)
CASES = [
    ("build/test-fmus/dahlquist.fmu", 1e-6, [f"x[{i}]" for i in range(1, 11)],
     "test model"),
    ("build/fmus/joint_dob.fmu", 1e-3, [f"i_cmd[{i}]" for i in range(1, 10)] + ["d_hat[1]"],
     "9 DOB channels, one 1 ms sample"),
]


def fmpy_round(slave, vrs, steps, t0, h):
    t = t0
    start = time.perf_counter_ns()
    for _ in range(steps):
        slave.doStep(t, h)
        t += h
        slave.getReal(vrs)
    return (time.perf_counter_ns() - start) / steps, t


def bench(fmu, h, names, steps, rounds):
    folder = Path(extract(str(ROOT / fmu), tempfile.mkdtemp()))
    md = read_model_description(folder)
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    vrs = [by_name[n] for n in names]
    identifier = md.coSimulation.modelIdentifier
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(folder), modelIdentifier=identifier,
                      instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    bench_binary = ROOT / "target/release/fmi_bench"
    rust, python = [], []
    t = 0.0
    for _ in range(rounds):
        out = subprocess.run([str(bench_binary), str(folder), identifier, str(steps), "1", repr(h),
                              ",".join(names)], capture_output=True, text=True, check=True)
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
    for fmu, h, names, what in CASES:
        r, p = bench(fmu, h, names, args.steps, args.rounds)
        print(f"{Path(fmu).stem} ({what}, {len(names)} outputs):")
        print(f"  Rust loop over the C API : {r / 1000:8.3f} us/step  (baseline)")
        print(f"  fmpy FMU2Slave           : {p / 1000:8.3f} us/step  ratio {p / r:6.1f} x baseline")


if __name__ == "__main__":
    sys.exit(main())
