"""System benchmark: 20 s of each arm's shipped system (the three FMUs of DESIGN.md section 7
at a 1 ms step, Jacobi, the SSP file's configuration: orbit9 `track`, lab9 `hold`) in the
project's fmpy master and in libcosim, side by side in one run, as real-time factors, with the
plant's default integrator (bs3) and with dopri5 as the baseline; and the share of the wall
time spent inside each FMU's fmi2DoStep in the fmpy run, to tell whether the master or an FMU
is the limit.

    bench_system.py [--seconds S] [--rounds N]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

sys.path.insert(0, str(Path(__file__).resolve().parent))
import master  # noqa: E402

STEP = 1e-3
INTEGRATORS = ["bs3", "dopri5"]  # the plant's default first, then the baseline


def fmpy_round(arm: str, integrator: str, seconds: float):
    # the SSP file's configuration, as libcosim runs it
    system = master.three_fmus(arm, scheme="jacobi", overrides={"plant": {"integrator": integrator}})
    try:
        start = time.perf_counter()
        system.run(seconds, STEP, ["plant.ee_pos[1]", "controller.ee_err[1]"])
        wall = time.perf_counter() - start
        return wall, dict(system.step_seconds)
    finally:
        system.close()


def libcosim_round(arm: str, integrator: str, seconds: float) -> float:
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(master.SYSTEMS / f"flexarm_{arm}.ssp"),
                                             step_size=int(round(STEP * 1e9)))
    plant = execution.slave_index_from_instance_name("plant")
    reference = next(v.reference for v in execution.slave_variables(plant) if v.name.decode() == "integrator")
    if not execution.string_initial_value(plant, reference, integrator):
        raise RuntimeError(f"libcosim: cannot set the plant's integrator to {integrator}")
    steps = int(round(seconds / STEP))
    start = time.perf_counter()
    if not execution.step(steps):
        raise RuntimeError("libcosim step failed")
    return time.perf_counter() - start


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--rounds", type=int, default=1)
    args = p.parse_args()
    s = args.seconds
    print(f"three FMUs, {s:g} s simulated at 1 ms (Jacobi), the SSP files' configurations, median of"
          f" {args.rounds} alternating round(s); ratio = dopri5's wall / bs3's:")
    for arm in ["orbit9", "lab9"]:
        walls = {(m, master_name): [] for m in INTEGRATORS for master_name in ["fmpy", "libcosim"]}
        shares = {}
        for _ in range(args.rounds):  # alternating, so that machine load hits all alike
            for m in INTEGRATORS:
                wall, per_fmu = fmpy_round(arm, m, s)
                walls[(m, "fmpy")].append(wall)
                shares[m] = (wall, per_fmu)
                walls[(m, "libcosim")].append(libcosim_round(arm, m, s))
        w = {k: statistics.median(v) for k, v in walls.items()}
        for master_name, label, target in [("fmpy", "fmpy master (scripts/master.py)", 20),
                                           ("libcosim", "libcosim (SSP file)", 50)]:
            fast, slow = w[("bs3", master_name)], w[("dopri5", master_name)]
            print(f"  {arm} {label:32s}: bs3 {fast:6.2f} s wall, {s / fast:5.1f} x real time; dopri5 {slow:6.2f} s,"
                  f" {s / slow:5.1f} x; ratio {slow / fast:.2f} (target >= {target} x real time)")
        for m in INTEGRATORS:
            wall, per_fmu = shares[m]
            inside = sum(per_fmu.values())
            print(f"    {m}: in the fmpy run, fmi2DoStep took {inside:.2f} s of {wall:.2f} s:"
                  + ", ".join(f" {name} {sec:.2f} s ({s / sec if sec else float('inf'):.0f} x real time alone)"
                              for name, sec in per_fmu.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
