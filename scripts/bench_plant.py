"""Plant benchmark, measured side by side in alternating rounds: one evaluation of the
plant's dynamics (accelerations from state and inputs, orbit9 with the default two modes per
direction and compliant joints; Rust, `eval_timing`) against Pinocchio's ABA on the
rigid-equivalent URDF with a free-flyer root (from Python, as a user would call it); and the
plant FMU alone simulating arm motion at a 1 ms communication step (fmpy), against real
time."""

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
BIN = ROOT / "target" / "release"


def pinocchio_round(model, data, q, v, tau, calls):
    start = time.perf_counter()
    for _ in range(calls):
        pin.aba(model, data, q, v, tau)
    return (time.perf_counter() - start) / calls * 1e6


def main():
    folder = Path(tempfile.mkdtemp())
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
    plant, rigid = [], []
    for _ in range(9):
        out = subprocess.run([str(BIN / "examples" / "eval_timing"), "orbit9", "2000", "1"],
                             capture_output=True, text=True, check=True)
        plant.append(float(out.stdout.split()[0]))
        rigid.append(pinocchio_round(model, data, q, v, tau, 20000))
    p, r = statistics.median(plant), statistics.median(rigid)
    print("one evaluation of the dynamics, orbit9, medians of 9 alternating rounds:")
    print(f"  Pinocchio ABA, rigid, free flyer (Python)        : {r:7.2f} us  (baseline)")
    print(f"  plant, 8 modal coordinates, compliant joints (Rust): {p:7.2f} us  ratio {p / r:5.1f} x baseline (target <= 5)")
    for arm in ["orbit9", "lab9"]:
        seconds = 2.0
        start = time.perf_counter()
        result = simulate_fmu(str(ROOT / "build/fmus/flex_arm_plant.fmu"), fmi_type="CoSimulation",
                              stop_time=seconds, output_interval=1e-3,
                              start_values={"arm": arm, "dq0[1]": 0.05, "dq0[4]": -0.05, "i_cmd[2]": 0.2},
                              output=["constraint_violation"])
        wall = time.perf_counter() - start
        print(f"plant FMU alone, {arm}, {seconds:g} s of motion at 1 ms (rtol 1e-6, atol 1e-8): {wall:.2f} s wall,"
              f" {seconds / wall:.1f} x real time (target >= 100); largest constraint violation"
              f" {result['constraint_violation'].max():.1e}")


if __name__ == "__main__":
    sys.exit(main())
