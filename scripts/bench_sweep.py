"""Cases per minute of a parameter study on a local Dask cluster of N worker processes
against the serial loop in one process (scripts/sweep.py), in one run: alternating rounds,
medians, the ratio printed. The cluster is started once, before the rounds (its start-up is
printed on its own); each round runs every case of the study and checks that the two give
the same metrics.

    .venv/bin/python scripts/bench_sweep.py [--workers 2] [--rounds 3] [--cases 8] [--duration 1.0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import study as studies
import sweep


def bench_study(cases: int, duration: float, folder: Path) -> studies.Study:
    """lab9 `hold` with network + DOB, `cases` payloads from 0 to 2 times the nominal."""
    path = folder / "bench.toml"
    path.write_text(f"""[study]
name = "bench"
[system]
arm = "lab9"
controller = "nn_adaptive"
duration = {duration}
[parameters]
"system.payload_scale" = {{ range = [0.0, 2.0], count = {cases} }}
""")
    return studies.load(path)


def timed(stream) -> tuple[float, dict[int, dict]]:
    start = time.perf_counter()
    records = {case.index: record["metrics"] for case, record in stream}
    return time.perf_counter() - start, records


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--cases", type=int, default=8)
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds per case")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        study = bench_study(args.cases, args.duration, Path(folder))
    cases = studies.cases(study)
    start = time.perf_counter()
    client = sweep.dask_client(None, args.workers)
    print(f"local cluster of {args.workers} workers started in {time.perf_counter() - start:.1f} s")
    rates = {"serial": [], "dask": []}
    try:
        for r in range(args.rounds):
            serial_wall, serial = timed(sweep.run_serial(study, cases))
            dask_wall, parallel = timed(sweep.run_dask(client, study, cases))
            same = all(str(serial[i]) == str(parallel[i]) for i in serial)
            rates["serial"].append(60.0 * len(cases) / serial_wall)
            rates["dask"].append(60.0 * len(cases) / dask_wall)
            print(f"round {r + 1}: serial {serial_wall:.1f} s, {args.workers} workers {dask_wall:.1f} s"
                  f" ({len(cases)} cases of {args.duration:g} s; same metrics: {same})")
    finally:
        sweep.close(client, None)
    serial_rate, dask_rate = statistics.median(rates["serial"]), statistics.median(rates["dask"])
    print(f"cases per minute (median of {args.rounds}): serial {serial_rate:.1f}, {args.workers} workers"
          f" {dask_rate:.1f}; ratio {dask_rate / serial_rate:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
