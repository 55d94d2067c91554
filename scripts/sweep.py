"""Runs a parameter study (scripts/study.py describes the file) on Dask and writes its results.

    scripts/sweep STUDY.toml [--out DIR] [--workers N | --scheduler ADDRESS | --serial]
                             [--retry-failed] [--no-report]

Every case runs through the project's master (experiments.measure) in a worker process with
its own FMU instances: by default on a local Dask cluster of one single-threaded worker
process per core, with --scheduler on an existing cluster (its workers need this project's
build/ and scripts/, which are put on their path), with --serial in this process, one case
after the other. A case that fails (an FMU error, a lost loop, its timeout, a worker that
died) is recorded with its message; the study goes on. Written to DIR (default
build/studies/<name>/):

    study.toml          the study file as run
    cases/NNNN.json     each finished case's record (factors, metrics, wall time), written
                        as it finishes: a study started again skips the cases recorded with
                        the same factors, so an interrupted study resumes where it stopped
    signals/NNNN.parquet  the kept signals of each case at the study's interval
    metrics.parquet     one row per case: its factors and metrics (pyarrow)
    index.html          the report: the metrics against the parameters, and the table
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
from pathlib import Path

import experiments
import study as studies

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = Path(__file__).resolve().parent
STUDIES = ROOT / "build" / "studies"


# ----------------------------------------------------------------------------------------
# the records of a study's folder


def record_path(out: Path, case: studies.Case) -> Path:
    return out / "cases" / f"{case.name}.json"


def finished(out: Path, cases: list[studies.Case], retry_failed: bool = False) -> dict[int, dict]:
    """The records in `out` of cases of this study, by case index: a record counts if its key
    is the case's (same factors and settings), and, with retry_failed, if the case did not
    fail."""
    done = {}
    for case in cases:
        path = record_path(out, case)
        if not path.is_file():
            continue
        record = json.loads(path.read_text())
        if record["key"] == case.key and not (retry_failed and record["metrics"]["failure"]):
            done[case.index] = record
    return done


def store(out: Path, case: studies.Case, record: dict) -> dict:
    """Writes a case's signals and then its record (each complete or not at all: written
    aside and renamed), and returns the record without its signals."""
    signals = record.pop("signals", None)
    if signals is not None:
        path = out / "signals" / f"{case.name}.parquet"
        aside = path.with_suffix(".parquet.part")
        experiments.write_parquet(aside, signals)
        aside.replace(path)
    path = record_path(out, case)
    aside = path.with_suffix(".json.part")
    # json writes a float as its shortest repr, which reads back as the same double
    aside.write_text(json.dumps(record, indent=1))
    aside.replace(path)
    return record


def metrics_table(out: Path, records: list[dict]) -> Path:
    """One row per case: case, key, the factors, the metrics, the wall time."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [{"case": r["case"], "key": r["key"], **r["factors"], **r["metrics"], "wall_s": r["wall_s"]}
            for r in sorted(records, key=lambda r: r["case"])]
    columns = list(dict.fromkeys(k for r in rows for k in r))
    table = pa.table({c: [r.get(c) for r in rows] for c in columns})
    path = out / "metrics.parquet"
    pq.write_table(table, path, compression="zstd")
    return path


def read_table(path: Path) -> list[dict]:
    """The metrics table as rows."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


# ----------------------------------------------------------------------------------------
# running the cases


def run_serial(study: studies.Study, pending: list[studies.Case]):
    """The cases one after the other in this process: yields (case, record)."""
    for case in pending:
        yield case, studies.run_case(study, case)


def run_dask(client, study: studies.Study, pending: list[studies.Case]):
    """The cases as Dask tasks, longest first: yields (case, record) as they finish. A task
    that raised (a worker that died under it, Dask's KilledWorker) is a failed case's record."""
    from distributed import as_completed

    order = sorted(pending, key=lambda c: -c.duration * (3.0 if c.factors["system.arm"] == "lab9" else 1.0))
    futures = {client.submit(studies.run_case, study, case, key=f"case-{study.name}-{case.name}-{case.key}",
                             pure=False): case for case in order}
    for future in as_completed(futures):
        case = futures.pop(future)
        try:
            record = future.result()
        except Exception as e:  # the case's own failures are records; this is the worker's
            record = failed_record(case, f"the worker failed: {type(e).__name__}: {e}")
        future.release()
        yield case, record


def failed_record(case: studies.Case, message: str) -> dict:
    metrics = studies.flat_metrics(None, {"bounded": False, "failure": message, "steps": 0}, None, 0.0)
    return {"case": case.index, "key": case.key, "factors": case.factors, "metrics": metrics,
            "signals": None, "wall_s": float("nan")}


def dask_client(scheduler: str | None, workers: int):
    """A client of the cluster at `scheduler`, whose workers get this project's scripts/ on
    their path, or of a local cluster of `workers` single-threaded processes (fmpy holds
    the GIL through every FMU call: threads would not run cases in parallel)."""
    import site

    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler)
        # the scheduler unpickles the tasks' arguments (a Study, a Case) too
        client.run_on_scheduler(site.addsitedir, str(SCRIPTS))
        client.run(site.addsitedir, str(SCRIPTS))
        return client
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    return Client(cluster)


def run_study(study: studies.Study, out: Path, scheduler: str | None = None, workers: int | None = None,
              serial: bool = False, retry_failed: bool = False, progress: bool = True) -> list[dict]:
    """Runs the cases of `study` not yet recorded in `out` and returns every case's record."""
    from tqdm import tqdm

    cases = studies.cases(study)
    for sub in ("cases", "signals"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    (out / "study.toml").write_text(study.text)
    done = finished(out, cases, retry_failed)
    pending = [c for c in cases if c.index not in done]
    failures = sum(1 for r in done.values() if r["metrics"]["failure"])
    with tqdm(total=len(cases), initial=len(done), unit="case", dynamic_ncols=True, disable=not progress,
              desc=study.name) as bar:
        if done:
            bar.write(f"{study.name}: {len(done)} of {len(cases)} cases already done, {len(pending)} to run")
        client = None if serial or not pending else dask_client(scheduler, workers or os.cpu_count() or 1)
        try:
            stream = run_serial(study, pending) if client is None else run_dask(client, study, pending)
            for case, record in stream:
                done[case.index] = store(out, case, record)
                failures += bool(record["metrics"]["failure"])
                bar.set_postfix_str(f"case {case.name} {record['wall_s']:.0f} s, {failures} failed")
                bar.update(1)
        finally:
            if client is not None:
                close(client, scheduler)
    return [done[c.index] for c in cases]


def close(client, scheduler: str | None) -> None:
    """Closes the client, and the local cluster it started (not a cluster it was given)."""
    cluster = client.cluster if scheduler is None else None
    client.close()
    if cluster is not None:
        cluster.close()


# ----------------------------------------------------------------------------------------
# the command


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("study", type=Path, help="the study file (TOML)")
    p.add_argument("--out", type=Path, help="the study's folder (default build/studies/<name>)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="worker processes of the local cluster (default: the cores)")
    where.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:port)")
    where.add_argument("--serial", action="store_true", help="every case in this process, one after the other")
    p.add_argument("--retry-failed", action="store_true", help="run again the cases recorded as failed")
    p.add_argument("--fresh", action="store_true", help="discard what the folder holds and run every case")
    p.add_argument("--no-report", action="store_true", help="write the table but not the report page")
    args = p.parse_args(argv)
    try:
        study = studies.load(args.study)
    except (studies.StudyError, OSError) as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2
    out = args.out or STUDIES / study.name
    if args.fresh and out.exists():
        shutil.rmtree(out)
    records = run_study(study, out, args.scheduler, args.workers, args.serial, args.retry_failed)
    table = metrics_table(out, records)
    failed = [r for r in records if r["metrics"]["failure"]]
    print(f"{study.name}: {len(records)} cases, {len(failed)} failed; table: {table}")
    for r in failed:
        print(f"  case {r['case']:04d} failed: {r['metrics']['failure'].splitlines()[0]}")
    if not args.no_report:
        import sweep_report

        print(f"report: {sweep_report.write(out, study, read_table(table))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
