"""The plant's default integrator on every run of the experiment matrix against a tight
reference: each run (arm x scenario x controller x coupling, as scripts/experiments.py runs
them) once with the plant as shipped (bs3 at rtol 1e-6, atol 1e-8) and once with dopri5 at
rtol 1e-10, atol 1e-12; the largest joint-angle and end-effector-position differences over
the run at every communication point, and the wall times. Issue 11's bar: 1e-5 rad, 1e-5 m.

    integrator_accuracy.py [--jobs N] [--couplings a,b] [--arms lab9,orbit9] [--duration S]
"""

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import experiments  # noqa: E402

REFERENCE = {"plant": {"integrator": "dopri5", "rtol": 1e-10, "atol": 1e-12}}
JOINT_SIGNALS = [f"plant.q[{j}]" for j in range(1, 10)]
EE_SIGNALS = [f"plant.ee_pos[{k}]" for k in (1, 2, 3)]
BAR = 1e-5


def compare(run: experiments.Run) -> tuple[str, str, float, float, float, float]:
    config = experiments.load_config(experiments.CONFIG)
    started = time.perf_counter()
    shipped = experiments.simulate(config, run)
    wall = time.perf_counter() - started
    started = time.perf_counter()
    reference = experiments.simulate(config, run, overrides=REFERENCE)
    reference_wall = time.perf_counter() - started
    q = np.column_stack([shipped[s] for s in JOINT_SIGNALS])
    q_ref = np.column_stack([reference[s] for s in JOINT_SIGNALS])
    ee = np.column_stack([shipped[s] for s in EE_SIGNALS])
    ee_ref = np.column_stack([reference[s] for s in EE_SIGNALS])
    joint_error = float(np.abs(q - q_ref).max())
    ee_error = float(np.linalg.norm(ee - ee_ref, axis=1).max())
    return run.coupling.name, run.name, joint_error, ee_error, wall, reference_wall


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--couplings", help="coupling schemes of systems/flexarm.toml (default: all)")
    p.add_argument("--arms", default="lab9,orbit9")
    p.add_argument("--scenarios", default="hold,track")
    p.add_argument("--controllers", help="default: all of the config's")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: the config's)")
    args = p.parse_args()
    config = experiments.load_config(experiments.CONFIG)
    schemes = experiments.couplings(config)
    chosen = args.couplings.split(",") if args.couplings else list(schemes)
    runs = []
    for name in chosen:
        for arm in args.arms.split(","):
            a = config["arms"][arm]
            duration = args.duration or a["duration"]
            for scenario in args.scenarios.split(","):
                for controller in (args.controllers.split(",") if args.controllers else config["controllers"]):
                    runs.append(experiments.Run(arm, scenario, controller, duration, min(a["startup"], duration),
                                                schemes[name]))
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(compare, runs))
    print(f"{len(rows)} runs, each as shipped (bs3, rtol 1e-6) and with dopri5 at rtol 1e-10,"
          f" in {time.perf_counter() - started:.0f} s ({args.jobs} workers)\n")
    print("| coupling | run | joint angles, rad | end effector, m | wall shipped / reference, s |")
    print("| --- | --- | --- | --- | --- |")
    for coupling, name, dq, dee, wall, reference_wall in rows:
        print(f"| {coupling} | {name} | {dq:.1e} | {dee:.1e} | {wall:.1f} / {reference_wall:.1f} |")
    worst_q = max(r[2] for r in rows)
    worst_ee = max(r[3] for r in rows)
    print(f"\nlargest: joint angles {worst_q:.1e} rad, end effector {worst_ee:.1e} m (bar {BAR:g})")
    return 0 if worst_q <= BAR and worst_ee <= BAR else 1


if __name__ == "__main__":
    sys.exit(main())
