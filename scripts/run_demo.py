"""The main job: the project's FMUs wired as in DESIGN.md section 7 and stepped by a
Gauss-Seidel master on fmpy at 1 ms on lab9 for one second: the plant with the DOB current
loop holding the start pose against gravity, and all three FMUs (controller, DOB, plant) in
the hold scenario (not tuned yet). Writes CSV files to build/results/."""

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
          " (no outer controller: gravity is fought by the DOB and the joint servos alone)")
    print(f"  largest constraint violation {data[:, 16].max():.1e}; written to {out}")
    return out


def closed_loop(arm: str, mode: str, scenario: str, duration: float, step: float = 1e-3) -> Path:
    """Controller -> DOB -> plant, Gauss-Seidel in that order (each FMU sees the outputs the
    previous one produced at t)."""
    plant, pv = load(ROOT / "build/fmus/flex_arm_plant.fmu", "plant")
    dob, dv = load(ROOT / "build/fmus/joint_dob.fmu", "dob")
    ctl, cv = load(ROOT / "build/fmus/nn_adaptive_ctrl.fmu", "controller")
    for s, v in ((plant, pv), (dob, dv), (ctl, cv)):
        s.setString([v["arm"]], [arm])
    ctl.setString([cv["mode"], cv["scenario"]], [mode, scenario])

    def names(v, base, n=9):
        return [v[f"{base}[{i}]"] for i in range(1, n + 1)]

    plant.setReal(names(pv, "q0"), [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0])
    for s in (plant, dob, ctl):
        s.enterInitializationMode()
    ctl.setReal(names(cv, "q") + names(cv, "ee_pos", 3), plant.getReal(names(pv, "q")) + plant.getReal(names(pv, "ee_pos", 3)))
    dob.setReal(names(dv, "q_meas"), plant.getReal(names(pv, "theta_m")))
    for s in (plant, dob, ctl):
        s.exitInitializationMode()
    rows = []
    t = 0.0
    wall = time.perf_counter()
    while t < duration - 1e-12:
        ctl.setReal(names(cv, "q") + names(cv, "dq") + names(cv, "ee_pos", 3),
                    plant.getReal(names(pv, "q")) + plant.getReal(names(pv, "dq")) + plant.getReal(names(pv, "ee_pos", 3)))
        ctl.doStep(t, step)
        dob.setReal(names(dv, "q_ref") + names(dv, "dq_ref") + names(dv, "tau_ff") + names(dv, "q_meas"),
                    ctl.getReal(names(cv, "q_ref")) + ctl.getReal(names(cv, "dq_ref")) + ctl.getReal(names(cv, "tau_ff"))
                    + plant.getReal(names(pv, "theta_m")))
        dob.doStep(t, step)
        plant.setReal(names(pv, "i_cmd"), dob.getReal(names(dv, "i_cmd")))
        plant.doStep(t, step)
        t += step
        rows.append([t, *ctl.getReal(names(cv, "ee_err", 3)), *plant.getReal(names(pv, "q")), *ctl.getReal(names(cv, "tau_ff"))])
    wall = time.perf_counter() - wall
    for s in (plant, dob, ctl):
        s.terminate()
        s.freeInstance()
    out = RESULTS / f"{scenario}_{arm}_{mode}_three_fmus.csv"
    with out.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "ee_err_x", "ee_err_y", "ee_err_z", *[f"q[{i}]" for i in range(1, 10)],
                    *[f"tau_ff[{i}]" for i in range(1, 10)]])
        w.writerows(rows)
    e = np.abs(np.array(rows)[:, 1:4]) * 1e3
    print(f"{arm}: controller ({mode}, {scenario}) + joint_dob + plant, {duration:g} s in {wall:.2f} s wall;")
    print(f"  peak end-effector error x {e[:, 0].max():.2f} mm, y {e[:, 1].max():.2f} mm, z {e[:, 2].max():.2f} mm"
          " (the loop is not tuned yet); written to " + str(out))
    return out


def main():
    RESULTS.mkdir(parents=True, exist_ok=True)
    hold_pose("lab9", 1.0)
    closed_loop("lab9", "adaptive", "hold", 1.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
