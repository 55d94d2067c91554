"""Step-cost benchmark of the FMI layer: one fmi2DoStep plus one fmi2GetReal of the ten
outputs of the test model, through fmpy (FMU2Slave) and through a Rust loop calling the C
API directly (tools/fmi_host, binary fmi_bench). The two are measured in alternating rounds
in one run, so that machine noise affects both alike; the medians and their ratio are
printed."""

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


def fmpy_round(slave, vrs, steps, t0, h):
    t = t0
    start = time.perf_counter_ns()
    for _ in range(steps):
        slave.doStep(t, h)
        t += h
        slave.getReal(vrs)
    return (time.perf_counter_ns() - start) / steps, t


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--fmu", default=str(ROOT / "build/test-fmus/dahlquist.fmu"))
    parser.add_argument("--steps", type=int, default=20000, help="steps per round")
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()

    folder = Path(extract(args.fmu, tempfile.mkdtemp()))
    md = read_model_description(folder)
    vrs = [v.valueReference for v in md.modelVariables if v.name.startswith("x[")]
    assert len(vrs) == 10
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()

    bench = ROOT / "target/release/fmi_bench"
    rust, python = [], []
    t, h = 0.0, 1e-6
    for _ in range(args.rounds):
        out = subprocess.run([str(bench), str(folder), md.coSimulation.modelIdentifier,
                              str(args.steps), "1"], capture_output=True, text=True, check=True)
        rust.append(float(out.stdout.split()[0]))
        ns, t = fmpy_round(slave, vrs, args.steps, t, h)
        python.append(ns)
    slave.terminate()
    slave.freeInstance()

    r, p = statistics.median(rust), statistics.median(python)
    print(f"fmi2DoStep + fmi2GetReal(10 outputs) on the dahlquist test FMU, "
          f"{args.rounds} alternating rounds of {args.steps} steps, medians:")
    print(f"  Rust loop over the C API : {r / 1000:8.3f} us/step  (baseline)")
    print(f"  fmpy FMU2Slave           : {p / 1000:8.3f} us/step  ratio {p / r:6.1f} x baseline")
    print(f"  so the layer itself costs {r / p * 100:.1f} % of a step as seen from fmpy")


if __name__ == "__main__":
    sys.exit(main())
