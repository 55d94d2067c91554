"""Step-cost benchmark of the FMUs: one fmi2DoStep plus one fmi2GetReal of the named
outputs, through fmpy (FMU2Slave) and through a Rust loop calling the C API directly
(tools/fmi_host, binary fmi_bench). The two are measured in alternating rounds in one run,
so that machine noise affects both alike; the medians and their ratio are printed. The
controller is measured in each mode (pid, adaptive, nn_adaptive, nn_correction) on lab9's track
scenario from the start pose its networks are trained for, and in modes pid and adaptive on
orbit9's, whose free-floating model the IK and the law use.

The test model is measured in FMI 3.0 too (issue #14), against its FMI 2.0 twin in the
same alternating rounds: one fmi3DoStep plus one fmi3GetFloat64 of the array x (one value
reference, nValues 10) where FMI 2.0 reads the ten scalars x[1]..x[10], through fmpy
(FMU3Slave) and through the Rust loop (fmi_bench --fmi3); the FMI 3.0 / FMI 2.0 ratios of
both paths are printed.

--build and --bin name the folders of the packaged FMUs (build/fmus, build/test-fmus and
their fmi3/ twins) and of fmi_bench, by default this checkout's build/ and target/release."""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

ROOT = Path(__file__).resolve().parent.parent
# every extracted FMU and file of the run goes below it, removed when the run ends
SCRATCH = tempfile.TemporaryDirectory(prefix="flexarm-bench-")
BUILD = ROOT / "build"
BIN = ROOT / "target" / "release"

# The controller's start pose: the task family its networks are trained on (tools/train).
START_POSE = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0]


def controller(mode, arm="lab9"):
    settings = {"arm": arm, "mode": mode, "scenario": "track",
                **{f"q[{i + 1}]": q for i, q in enumerate(START_POSE)}}
    return ("fmus/nn_adaptive_ctrl.fmu", 1e-3, [f"tau_ff[{i}]" for i in range(1, 10)] + ["lyapunov"],
            f"controller, mode {mode}, {arm} track, one 1 ms step", settings)


# (FMU under --build, communication step, outputs read after each step, what the step does, settings
# applied before initialization)
CASES = [
    ("test-fmus/dahlquist.fmu", 1e-6, [f"x[{i}]" for i in range(1, 11)],
     "test model", {}),
    ("fmus/joint_dob.fmu", 1e-3, [f"i_cmd[{i}]" for i in range(1, 10)] + ["d_hat[1]"],
     "9 DOB channels, one 1 ms sample", {}),
    controller("pid"),
    controller("adaptive"),
    controller("nn_adaptive"),
    controller("nn_correction"),
    # orbit9's free-floating model in the IK (pid) and in the IK and the law (adaptive)
    controller("pid", "orbit9"),
    controller("adaptive", "orbit9"),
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
    folder = Path(extract(str(BUILD / fmu), tempfile.mkdtemp(dir=SCRATCH.name)))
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
    bench_binary = BIN / "fmi_bench"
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


# The FMI 3.0 case: (the FMI 2.0 FMU, its FMI 3.0 twin, step, FMI 2.0 outputs, FMI 3.0
# outputs as (array, number of elements), what it is)
FMI3_CASE = ("test-fmus/dahlquist.fmu", "test-fmus/fmi3/dahlquist.fmu", 1e-6,
             [f"x[{i}]" for i in range(1, 11)], [("x", 10)], "test model")


def rust_round(command):
    out = subprocess.run(command, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({out.returncode}): {out.stderr}")
    return float(out.stdout.split()[0])


def fmpy3_round(slave, vrs, n_values, steps, t0, h):
    t = t0
    start = time.perf_counter_ns()
    for _ in range(steps):
        slave.doStep(t, h)
        t += h
        slave.getFloat64(vrs, n_values)
    return (time.perf_counter_ns() - start) / steps, t


def bench_fmi3(fmu2, fmu3, h, names2, arrays3, steps, rounds):
    """Medians of (Rust FMI 2.0, Rust FMI 3.0, fmpy FMI 2.0, fmpy FMI 3.0), ns per step, the
    four measured in turn in every round."""
    folder2 = Path(extract(str(BUILD / fmu2), tempfile.mkdtemp(dir=SCRATCH.name)))
    folder3 = Path(extract(str(BUILD / fmu3), tempfile.mkdtemp(dir=SCRATCH.name)))
    md2, md3 = read_model_description(folder2), read_model_description(folder3)
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    vr3 = {v.name: v.valueReference for v in md3.modelVariables}
    vrs2 = [vr2[n] for n in names2]
    vrs3 = [vr3[n] for n, _ in arrays3]
    n_values = sum(n for _, n in arrays3)
    s2 = FMU2Slave(guid=md2.guid, unzipDirectory=str(folder2), modelIdentifier=md2.coSimulation.modelIdentifier,
                   instanceName="bench")
    s2.instantiate()
    s2.setupExperiment(startTime=0.0)
    s2.enterInitializationMode()
    s2.exitInitializationMode()
    s3 = FMU3Slave(guid=md3.guid, unzipDirectory=str(folder3), modelIdentifier=md3.coSimulation.modelIdentifier,
                   instanceName="bench")
    s3.instantiate()
    s3.enterInitializationMode(startTime=0.0)
    s3.exitInitializationMode()
    binary = str(BIN / "fmi_bench")
    rust2 = [binary, str(folder2), md2.coSimulation.modelIdentifier, str(steps), "1", repr(h), ",".join(names2)]
    rust3 = [binary, "--fmi3", str(folder3), md3.coSimulation.modelIdentifier, str(steps), "1", repr(h),
             ",".join(f"{n}:{k}" for n, k in arrays3)]
    times = ([], [], [], [])
    t2 = t3 = 0.0
    for _ in range(rounds):
        times[0].append(rust_round(rust2))
        times[1].append(rust_round(rust3))
        ns, t2 = fmpy_round(s2, vrs2, steps, t2, h)
        times[2].append(ns)
        ns, t3 = fmpy3_round(s3, vrs3, n_values, steps, t3, h)
        times[3].append(ns)
    for s in (s2, s3):
        s.terminate()
        s.freeInstance()
    return tuple(statistics.median(x) for x in times)


def main():
    global BUILD, BIN
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20000, help="steps per round")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--build", type=Path, default=BUILD, help="folder of fmus/ and test-fmus/")
    parser.add_argument("--bin", type=Path, default=BIN, help="folder of fmi_bench")
    parser.add_argument("--fmi3-only", action="store_true", help="only the FMI 3.0 against FMI 2.0 case")
    args = parser.parse_args()
    BUILD, BIN = args.build, args.bin
    fmu2, fmu3, h, names2, arrays3, what = FMI3_CASE
    print(f"FMI 3.0 against FMI 2.0, {args.rounds} alternating rounds of {args.steps} steps, medians:")
    r2, r3, p2, p3 = bench_fmi3(fmu2, fmu3, h, names2, arrays3, args.steps, args.rounds)
    print(f"{Path(fmu2).stem} ({what}; FMI 2.0: {len(names2)} fmi2GetReal values, FMI 3.0: one fmi3GetFloat64 of "
          + ", ".join(f"{n} ({k} values)" for n, k in arrays3) + "):")
    print(f"  Rust, fmi2DoStep + fmi2GetReal    : {r2 / 1000:8.3f} us/step")
    print(f"  Rust, fmi3DoStep + fmi3GetFloat64 : {r3 / 1000:8.3f} us/step  FMI 3.0 / FMI 2.0 {r3 / r2:6.3f}")
    print(f"  fmpy, FMU2Slave                   : {p2 / 1000:8.3f} us/step")
    print(f"  fmpy, FMU3Slave                   : {p3 / 1000:8.3f} us/step  FMI 3.0 / FMI 2.0 {p3 / p2:6.3f}")
    if args.fmi3_only:
        return
    print(f"fmi2DoStep + fmi2GetReal, {args.rounds} alternating rounds of {args.steps} steps, medians:")
    for fmu, h, names, what, settings in CASES:
        r, p = bench(fmu, h, names, args.steps, args.rounds, settings)
        print(f"{Path(fmu).stem} ({what}, {len(names)} outputs):")
        print(f"  Rust loop over the C API : {r / 1000:8.3f} us/step  (baseline)")
        print(f"  fmpy FMU2Slave           : {p / 1000:8.3f} us/step  ratio {p / r:6.1f} x baseline")


if __name__ == "__main__":
    sys.exit(main())
