"""The main job: the project's FMUs wired as in DESIGN.md section 7 and stepped by the fmpy
master (scripts/master.py, Gauss-Seidel at 1 ms) on lab9 for one second: the plant with the
DOB current loop holding the start pose against gravity, and all three FMUs (controller, DOB,
plant) in the hold scenario (not tuned yet). Writes CSV files to build/results/."""

import csv
import sys
import time
from pathlib import Path

import numpy as np

import master

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "build" / "results"
Q0 = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0]
JOINTS = range(1, 10)


def write(path: Path, result: dict) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(result))
        w.writerows(np.column_stack(list(result.values())))


def record_list() -> list[str]:
    return ([f"plant.q[{i}]" for i in JOINTS] + [f"plant.ee_pos[{i}]" for i in range(1, 4)]
            + ["plant.tip_deflection[1]", "plant.tip_deflection[2]", "plant.energy", "plant.constraint_violation"]
            + [f"dob.i_cmd[{i}]" for i in JOINTS])


def plant_with_dob(arm: str, duration: float) -> None:
    wiring = [(a, b) for a, b in master.wiring_from_ssp(master.SYSTEMS / f"flexarm_{arm}.ssp")
              if not a.startswith("controller") and not b.startswith("controller")]
    system = master.System({"plant": master.FMUS / "flex_arm_plant.fmu", "dob": master.FMUS / "joint_dob.fmu"},
                           wiring, {"plant": {"arm": arm, **{f"q0[{i}]": q for i, q in zip(JOINTS, Q0)}},
                                    "dob": {"arm": arm}}, order=["dob", "plant"])
    start = np.array([system.get(f"plant.ee_pos[{i}]") for i in range(1, 4)])
    wall = time.perf_counter()
    result = system.run(duration, 1e-3, record_list())
    wall = time.perf_counter() - wall
    system.close()
    out = RESULTS / f"hold_{arm}_plant_dob.csv"
    write(out, result)
    ee = np.column_stack([result[f"plant.ee_pos[{i}]"] for i in range(1, 4)])
    drift = np.linalg.norm(ee - start, axis=1) * 1e3
    print(f"{arm}: plant + joint_dob, Gauss-Seidel at 1 ms, {duration:g} s in {wall:.2f} s wall;")
    print(f"  end-effector drift from the start pose: final {drift[-1]:.2f} mm, largest {drift.max():.2f} mm"
          " (no outer controller: gravity is fought by the DOB and the joint servos alone)")
    print(f"  largest constraint violation {result['plant.constraint_violation'].max():.1e}; written to {out}")


def three_fmus(arm: str, mode: str, scenario: str, duration: float) -> None:
    system = master.three_fmus(arm, mode, scenario, Q0)
    wall = time.perf_counter()
    result = system.run(duration, 1e-3, record_list() + [f"controller.ee_err[{i}]" for i in range(1, 4)]
                        + [f"controller.tau_ff[{i}]" for i in JOINTS])
    wall = time.perf_counter() - wall
    system.close()
    out = RESULTS / f"{scenario}_{arm}_{mode}_three_fmus.csv"
    write(out, result)
    e = np.abs(np.column_stack([result[f"controller.ee_err[{i}]"] for i in range(1, 4)])) * 1e3
    print(f"{arm}: controller ({mode}, {scenario}) + joint_dob + plant, {duration:g} s in {wall:.2f} s wall;")
    print(f"  peak end-effector error x {e[:, 0].max():.2f} mm, y {e[:, 1].max():.2f} mm, z {e[:, 2].max():.2f} mm"
          f" (the loop is not tuned yet); written to {out}")


def main():
    RESULTS.mkdir(parents=True, exist_ok=True)
    try:
        plant_with_dob("lab9", 1.0)
        three_fmus("lab9", "adaptive", "hold", 1.0)
    except master.MasterError as e:
        print(f"run_demo: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
