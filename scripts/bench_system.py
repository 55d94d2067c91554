"""System benchmark: 20 s of simulated `track` on orbit9 (the three FMUs of DESIGN.md section
7 at a 1 ms step, Jacobi) in the project's fmpy master and in libcosim (the SSP file), side by
side in one run, as real-time factors; and the share of the wall time spent inside each FMU's
fmi2DoStep in the fmpy run, to tell whether the master or an FMU is the limit.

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


def fmpy_round(seconds: float):
    # the SSP file's configuration (track), as libcosim runs it
    system = master.three_fmus("orbit9", scheme="jacobi")
    try:
        start = time.perf_counter()
        system.run(seconds, STEP, ["plant.ee_pos[1]", "controller.ee_err[1]"])
        wall = time.perf_counter() - start
        return wall, dict(system.step_seconds)
    finally:
        system.close()


def libcosim_round(seconds: float) -> float:
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(master.SYSTEMS / "flexarm_orbit9.ssp"),
                                             step_size=int(round(STEP * 1e9)))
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
    fmpy_walls, libcosim_walls, shares = [], [], []
    for _ in range(args.rounds):  # alternating, so that machine load hits both alike
        wall, per_fmu = fmpy_round(args.seconds)
        fmpy_walls.append(wall)
        shares.append(per_fmu)
        libcosim_walls.append(libcosim_round(args.seconds))
    f, c = statistics.median(fmpy_walls), statistics.median(libcosim_walls)
    s = args.seconds
    print(f"three FMUs, orbit9 track, {s:g} s simulated at 1 ms (Jacobi), median of {args.rounds} alternating round(s):")
    print(f"  fmpy master (scripts/master.py): {f:7.2f} s wall, {s / f:6.1f} x real time (target >= 10)")
    print(f"  libcosim (SSP file)            : {c:7.2f} s wall, {s / c:6.1f} x real time (target >= 50)")
    last = shares[-1]
    inside = sum(last.values())
    print(f"  in the fmpy run, fmi2DoStep took {inside:.2f} s of {fmpy_walls[-1]:.2f} s:"
          + ", ".join(f" {name} {sec:.2f} s ({s / sec if sec else float('inf'):.0f} x real time alone)"
                      for name, sec in last.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
