"""Plant benchmark, printed as a table.

1. One evaluation of the plant's dynamics (accelerations from state and inputs, orbit9 with
   the default two modes per direction and compliant joints; Rust, `eval_timing`) against
   Pinocchio's ABA on the rigid-equivalent URDF with a free-flyer root (from Python, as a
   user would call it), measured in alternating rounds; medians and their ratio.
2. The plant FMU alone simulating arm motion at a 1 ms communication step at the default
   tolerances, against real time: through the layer's instance from Rust (`plant_timing`,
   the FMU's own cost) and through fmpy's `simulate_fmu` (what a Python user sees).
   With the commands changing at every step (`plant_timing --changing`), as in the closed loop.
   Each with the default integrator (bs3) and with dopri5, alternating, 3 rounds: medians and
   their ratio.
3. The accuracy those tolerances give with each integrator: the largest joint-angle and
   end-effector-position differences over the run against a dopri5 run at rtol 1e-10,
   atol 1e-12."""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from fmpy import simulate_fmu

ROOT = Path(__file__).resolve().parent.parent
# every extracted FMU and file of the run goes below it, removed when the run ends
SCRATCH = tempfile.TemporaryDirectory(prefix="flexarm-bench-")
BIN = ROOT / "target" / "release"
DEFAULT_TOLERANCES = (1e-6, 1e-8)  # the FMU's start values of rtol, atol
INTEGRATORS = ["bs3", "dopri5"]  # the FMU's default first, then the baseline
REFERENCE_TOLERANCES = (1e-10, 1e-12)
# The motion (as in plant_timing): from the stretched pose (q0's default is the shipped
# system's start pose; the README's figures are from this one), joints 1 and 4 start at
# +-0.05 rad/s, joint 2 gets 0.2 A.
MOTION = {**{f"q0[{i}]": 0.0 for i in range(1, 10)}, "dq0[1]": 0.05, "dq0[4]": -0.05, "i_cmd[2]": 0.2}


def pinocchio_round(model, data, q, v, tau, calls):
    start = time.perf_counter()
    for _ in range(calls):
        pin.aba(model, data, q, v, tau)
    return (time.perf_counter() - start) / calls * 1e6


def evaluation_costs(rounds):
    folder = Path(tempfile.mkdtemp(dir=SCRATCH.name))
    urdf = folder / "orbit9.urdf"
    subprocess.run([str(BIN / "arm_urdf"), "orbit9", str(urdf)], check=True, capture_output=True)
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    model.gravity.linear = np.zeros(3)
    armature = json.loads((folder / "orbit9.armature.json").read_text())
    for j in range(1, 10):
        model.armature[model.joints[model.getJointId(f"joint{j}")].idx_v] = armature[f"joint{j}"]
    data = model.createData()
    rng = np.random.default_rng(1)
    q = pin.randomConfiguration(model, -np.ones(model.nq) * 3, np.ones(model.nq) * 3)
    v = rng.uniform(-0.2, 0.2, model.nv)
    tau = rng.uniform(-10, 10, model.nv)
    pinocchio_round(model, data, q, v, tau, 2000)  # warm-up, as eval_timing does its own
    plant, rigid = [], []
    for _ in range(rounds):
        out = subprocess.run([str(BIN / "examples" / "eval_timing"), "orbit9", "2000", "1"],
                             capture_output=True, text=True, check=True)
        plant.append(float(out.stdout.split()[0]))
        rigid.append(pinocchio_round(model, data, q, v, tau, 20000))
    return statistics.median(plant), statistics.median(rigid)


def plant_timing(arm, seconds, tolerances, trajectory=None, changing=False, integrator="bs3"):
    args = [str(BIN / "examples" / "plant_timing"), arm, repr(seconds), *map(repr, tolerances),
            f"--integrator={integrator}"]
    if trajectory is not None:
        args.append(str(trajectory))
    if changing:
        # every joint's current command new at every step, as a controller's in the closed loop
        args.append("--changing")
    out = subprocess.run(args, capture_output=True, text=True, check=True)
    return float(out.stdout.split()[0])


def fmpy_timing(arm, seconds, integrator):
    start = time.perf_counter()
    result = simulate_fmu(str(ROOT / "build/fmus/flex_arm_plant.fmu"), fmi_type="CoSimulation",
                          stop_time=seconds, output_interval=1e-3,
                          start_values={"arm": arm, "integrator": integrator, **MOTION},
                          output=["constraint_violation"])
    return time.perf_counter() - start, float(result["constraint_violation"].max())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated time per run")
    parser.add_argument("--rounds", type=int, default=9, help="alternating rounds of item 1")
    args = parser.parse_args()

    p, r = evaluation_costs(args.rounds)
    rows = [("one evaluation of the dynamics, orbit9 (Rust)", f"{p:.1f} us",
             f"Pinocchio ABA, rigid, free flyer (Python): {r:.1f} us", f"{p / r:.2f}", "<= 3 (issue 11)")]
    accuracy = []
    folder = Path(tempfile.mkdtemp(dir=SCRATCH.name))
    default, baseline = INTEGRATORS
    for arm in ["orbit9", "lab9"]:
        for changing in [False, True]:
            name = "-changing" if changing else ""
            walls = {m: [] for m in INTEGRATORS}
            for k in range(3):
                for m in INTEGRATORS:
                    walls[m].append(plant_timing(arm, args.seconds, DEFAULT_TOLERANCES,
                                                 folder / f"{arm}{name}-{m}.csv" if k == 0 else None,
                                                 changing=changing, integrator=m))
            wall = {m: statistics.median(w) for m, w in walls.items()}
            what = "the commands changing every step" if changing else "the commands held"
            rows.append((f"FMU alone, {arm}, {args.seconds:g} s at 1 ms (Rust, layer's instance), {what}",
                         f"{default} {wall[default]:.2f} s wall, {args.seconds / wall[default]:.1f} x real time",
                         f"{baseline} {wall[baseline]:.2f} s, {args.seconds / wall[baseline]:.1f} x",
                         f"{wall[baseline] / wall[default]:.2f}", ">= 100 x real time"))
            plant_timing(arm, args.seconds, REFERENCE_TOLERANCES, folder / f"{arm}{name}-reference.csv",
                         changing=changing, integrator="dopri5")
            reference = np.loadtxt(folder / f"{arm}{name}-reference.csv", delimiter=",", skiprows=1)
            for m in INTEGRATORS:
                run = np.loadtxt(folder / f"{arm}{name}-{m}.csv", delimiter=",", skiprows=1)
                dq = np.abs(run[:, 1:10] - reference[:, 1:10]).max()
                dee = np.linalg.norm(run[:, 10:13] - reference[:, 10:13], axis=1).max()
                accuracy.append((f"{arm}, {m}" + (", commands changing" if changing else ""), dq, dee,
                                 np.ptp(reference[:, 1:10], axis=0).max()))
        fmpy_walls = {m: [] for m in INTEGRATORS}
        violations = []
        for _ in range(2):
            for m in INTEGRATORS:
                wall_m, violation = fmpy_timing(arm, args.seconds, m)
                fmpy_walls[m].append(wall_m)
                violations.append(violation)
        fw = {m: statistics.median(w) for m, w in fmpy_walls.items()}
        rows.append(("same through fmpy simulate_fmu, the commands held",
                     f"{default} {fw[default]:.2f} s wall, {args.seconds / fw[default]:.1f} x real time",
                     f"{baseline} {fw[baseline]:.2f} s, {args.seconds / fw[baseline]:.1f} x",
                     f"{fw[baseline] / fw[default]:.2f}", ">= 100 x real time"))
        accuracy.append((f"{arm}, fmpy runs: largest constraint violation", max(violations), None, None))

    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    header = ("plant (2 modes per direction, compliant joints)", "measured", "baseline", "ratio (baseline / measured)",
              "target")
    widths = [max(w, len(h)) for w, h in zip(widths, header)]
    line = lambda cells: "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"
    print(line(header))
    print("| " + " | ".join("-" * w for w in widths) + " |")
    for row in rows:
        print(line(row))
    print(f"\ndefault tolerances rtol {DEFAULT_TOLERANCES[0]:g}, atol {DEFAULT_TOLERANCES[1]:g}, against a dopri5"
          f" run at rtol {REFERENCE_TOLERANCES[0]:g}, atol {REFERENCE_TOLERANCES[1]:g} ({args.seconds:g} s, every 1 ms):")
    for what, dq, dee, travel in accuracy:
        if dee is None:
            print(f"  {what} {dq:.1e}")
        else:
            print(f"  {what}: largest joint-angle error {dq:.1e} rad (joints travel up to {travel:.2f} rad),"
                  f" end-effector position error {dee:.1e} m")


if __name__ == "__main__":
    sys.exit(main())
