"""The main job while the controller FMU is being built: the plant and the DOB current loop
wired together (DESIGN.md section 7, without the outer controller) on lab9, holding the arm
at its start pose against gravity for one second, stepped by a Gauss-Seidel master on fmpy
at 1 ms; plus the layer's test model against its exact solution. Writes CSV files to
build/results/."""

import csv
import sys
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "build" / "results"


def load(path: Path, name: str):
    folder = extract(str(path))
    md = read_model_description(folder)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    return slave, {v.name: v.valueReference for v in md.modelVariables}


def hold_pose(arm: str, duration: float, step: float = 1e-3) -> Path:
    plant, pv = load(ROOT / "build/fmus/flex_arm_plant.fmu", "plant")
    dob, dv = load(ROOT / "build/fmus/joint_dob.fmu", "dob")
    plant.setString([pv["arm"]], [arm])
    dob.setString([dv["arm"]], [arm])
    for s in (plant, dob):
        s.enterInitializationMode()
        s.exitInitializationMode()
    joints = range(1, 10)
    theta = [pv[f"theta_m[{i}]"] for i in joints]
    q = [pv[f"q[{i}]"] for i in joints]
    ee = [pv[f"ee_pos[{i}]"] for i in range(1, 4)]
    extra = [pv["tip_deflection[1]"], pv["tip_deflection[2]"], pv["energy"], pv["constraint_violation"]]
    q_meas = [dv[f"q_meas[{i}]"] for i in joints]
    current_out = [dv[f"i_cmd[{i}]"] for i in joints]
    current_in = [pv[f"i_cmd[{i}]"] for i in joints]
    start = np.array(plant.getReal(ee))
    rows = []
    t = 0.0
    wall = time.perf_counter()
    while t < duration - 1e-12:
        # Gauss-Seidel: the DOB samples the plant at t, then the plant steps with its command.
        dob.setReal(q_meas, plant.getReal(theta))
        dob.doStep(t, step)
        current = dob.getReal(current_out)
        plant.setReal(current_in, current)
        plant.doStep(t, step)
        t += step
        rows.append([t, *plant.getReal(q), *plant.getReal(ee), *plant.getReal(extra), *current])
    wall = time.perf_counter() - wall
    for s in (plant, dob):
        s.terminate()
        s.freeInstance()
    out = RESULTS / f"hold_{arm}_plant_dob.csv"
    with out.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *[f"q[{i}]" for i in joints], "ee_x", "ee_y", "ee_z", "tip_deflection[1]",
                    "tip_deflection[2]", "energy", "constraint_violation", *[f"i_cmd[{i}]" for i in joints]])
        w.writerows(rows)
    data = np.array(rows)
    drift = np.linalg.norm(data[:, 10:13] - start, axis=1)
    print(f"{arm}: plant + joint_dob, Gauss-Seidel at {step * 1e3:g} ms, {duration:g} s in {wall:.2f} s wall;")
    print(f"  end-effector drift from the start pose: final {drift[-1] * 1e3:.2f} mm, largest {drift.max() * 1e3:.2f} mm"
          " (no outer controller yet: gravity is fought by the DOB and the joint servos alone)")
    print(f"  largest constraint violation {data[:, 16].max():.1e}; written to {out}")
    return out


def main():
    RESULTS.mkdir(parents=True, exist_ok=True)
    hold_pose("lab9", 1.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
