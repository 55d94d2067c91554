"""The workspace sweep (issue 12, item 5): per arm, seeded random tasks from random start
poses inside the correction network's domain, each run with `adaptive` (DOB off) and
`nn_correction` + DOB, the three FMUs of the arm's SSP file in the fmpy master at 1 ms
(Gauss-Seidel, or with --scheme jacobi the coupling of libcosim and OMSimulator). Writes build/report/workspace/summary.md, summary.json and ratios.png (the ratios as
a strip plot per arm).

    scripts/workspace_sweep.py [--arms lab9,orbit9] [--tasks 20] [--seed 1] [--duration S]
                               [--scheme gauss-seidel|jacobi] [--jobs N] [--out DIR]

The tasks cycle through three kinds:
- `hold`: the controller's own scenario, a null-space reciprocation of random amplitude and
  period;
- `line`: an `external` straight line of random length and direction, out and back in one
  period, starting and ending at rest (the controller's `track` moves along x only);
- `path`: an `external` smooth path, two harmonics of random amplitudes per axis.
Directions that would carry the end effector outwards, towards the arm's reach, are turned
round (lab9 starts 1.39 m out on a 1.4 m arm). Start poses are the nominal one plus a
uniform offset of up to POSE_SPREAD per joint, half the network's +-0.3 rad, so that the
motion stays inside the domain.

The measure is the paper's: the peak end-effector error in x and in y over the whole run,
and per task the worse of the two ratios nn_correction / adaptive (an axis on which
adaptive has no error, below experiments.NO_ERROR_MM, is left out). A run that fails is
recorded with its reason; its task has no ratio."""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402
import master  # noqa: E402

OUT = experiments.REPORT / "workspace"
START_POSE = np.array([0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0])
POSE_SPREAD = 0.15  # rad
STEP = 1e-3
CONTROLLERS = ("adaptive", "nn_correction")
KINDS = ("hold", "line", "path")
# Per arm: run length, and the ranges of the tasks' period (s), null-space amplitude (rad)
# and path amplitude (m), at the pace of systems/flexarm.toml's [arms.<arm>].
PACE = {
    "lab9": {"duration": 6.0, "period": (3.0, 6.0), "null_amplitude": (0.05, 0.15), "amplitude": (0.02, 0.05)},
    "orbit9": {"duration": 20.0, "period": (15.0, 30.0), "null_amplitude": (0.005, 0.02),
               "amplitude": (0.05, 0.2)},
}


@dataclass(frozen=True)
class Task:
    arm: str
    index: int
    kind: str
    q0: tuple
    period: float
    null_amplitude: float = 0.0
    # the path's first and second harmonic amplitudes (m); a line has only the first
    first: tuple = (0.0, 0.0, 0.0)
    second: tuple = (0.0, 0.0, 0.0)
    duration: float = 0.0


def inward(direction: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """`direction` turned round if it points along `outward`."""
    return -direction if direction @ outward > 0 else direction


def tasks(arm: str, count: int, seed: int, duration: float | None = None) -> list[Task]:
    """`count` seeded random tasks of `arm` (see the module's documentation)."""
    rng = np.random.default_rng([seed, list(PACE).index(arm)])
    pace = PACE[arm]
    outward = np.array([1.0, 0.0, 0.0])  # both arms start stretched out along x
    out = []
    for k in range(count):
        kind = KINDS[k % len(KINDS)]
        q0 = START_POSE + rng.uniform(-POSE_SPREAD, POSE_SPREAD, 9)
        period = float(rng.uniform(*pace["period"]))
        task = {"arm": arm, "index": k, "kind": kind, "q0": tuple(q0), "period": period,
                "duration": duration or pace["duration"]}
        a = float(rng.uniform(*pace["amplitude"]))
        if kind == "hold":
            task["null_amplitude"] = float(rng.uniform(*pace["null_amplitude"]))
        elif kind == "line":
            u = rng.normal(size=3)
            task["first"] = tuple(a * inward(u / np.linalg.norm(u), outward))
        else:
            first, second = rng.uniform(-a, a, 3), rng.uniform(-a / 2, a / 2, 3)
            # both harmonics inwards along x: (1 - cos) >= 0, so x never passes the start
            first[0], second[0] = -abs(first[0]), -abs(second[0])
            task["first"], task["second"] = tuple(first), tuple(second)
        out.append(Task(**task))
    return out


def external(task: Task, start: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The task's end-effector path at `t` from `start`: harmonics of (1 - cos), at rest at
    t = 0 and after every period."""
    w = 2 * np.pi / task.period
    first, second = np.array(task.first), np.array(task.second)
    x = start + first * (1 - np.cos(w * t)) / 2 + second * (1 - np.cos(2 * w * t)) / 2
    v = first * w * np.sin(w * t) / 2 + second * w * np.sin(2 * w * t)
    return x, v


ERR = [f"controller.ee_err[{k}]" for k in (1, 2, 3)]


def run(task: Task, controller: str, scheme: str = "gauss-seidel") -> dict:
    """One task with one controller: peak |error| in x, y, z (mm) over the whole run, or the
    failure."""
    law = experiments.load_config()["controllers"][controller]
    scenario = "hold" if task.kind == "hold" else "external"
    overrides = {"dob": {"enable_dob": bool(law["enable_dob"])}, "controller": {"period": task.period}}
    if task.kind == "hold":
        overrides["controller"]["null_amplitude"] = task.null_amplitude
    system = master.three_fmus(task.arm, law["mode"], scenario, list(task.q0), scheme=scheme,
                               overrides=overrides)
    peaks = np.zeros(3)
    try:
        controller_unit = system.units["controller"]
        vr = [controller_unit.vr[f"ee_ref_{kind}[{k}]"] for kind in ("pos", "vel") for k in (1, 2, 3)]
        start = np.array([system.get(f"plant.ee_pos[{k}]") for k in (1, 2, 3)])
        for _ in range(int(round(task.duration / STEP))):
            if scenario == "external":
                x, v = external(task, start, system.t)
                controller_unit.slave.setReal(vr, [*x, *v])
            system.step(STEP)
            e = np.abs([system.get(name) for name in ERR])
            if not np.all(e < experiments.ERROR_BOUND):
                raise master.MasterError(f"end-effector error {1e3 * e.max():.1f} mm at t = {system.t:g} s")
            peaks = np.maximum(peaks, e)
    except master.MasterError as error:
        return {"failure": str(error).splitlines()[0]}
    finally:
        system.close()
    return {"peak_mm": (1e3 * peaks).tolist()}


def ratio(adaptive: dict, network: dict) -> float | None:
    """The worse of the x and y peak-error ratios, or None if a run failed."""
    if "peak_mm" not in adaptive or "peak_mm" not in network:
        return None
    pairs = [(network["peak_mm"][k], adaptive["peak_mm"][k]) for k in (0, 1)
             if adaptive["peak_mm"][k] > experiments.NO_ERROR_MM]
    return max(n / a for n, a in pairs) if pairs else None


def _job(args):
    return run(*args)


def sweep(arms: list[str], count: int, seed: int, duration: float | None, jobs: int,
          scheme: str = "gauss-seidel") -> list[dict]:
    all_tasks = [t for arm in arms for t in tasks(arm, count, seed, duration)]
    work = [(t, c, scheme) for t in all_tasks for c in CONTROLLERS]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(_job, work))
    by = {(w[0].arm, w[0].index, w[1]): r for w, r in zip(work, results)}
    rows = []
    for t in all_tasks:
        a, n = by[(t.arm, t.index, "adaptive")], by[(t.arm, t.index, "nn_correction")]
        rows.append({"task": asdict(t), "adaptive": a, "nn_correction": n, "ratio": ratio(a, n)})
    return rows


def statistics(rows: list[dict], arm: str) -> dict:
    values = [r["ratio"] for r in rows if r["task"]["arm"] == arm and r["ratio"] is not None]
    failed = sum(1 for r in rows if r["task"]["arm"] == arm and r["ratio"] is None)
    if not values:
        return {"tasks": 0, "failed": failed}
    return {"tasks": len(values), "failed": failed, "median": float(np.median(values)),
            "worst": float(max(values)), "best": float(min(values))}


def markdown(rows: list[dict], arms: list[str]) -> str:
    def peaks(r):
        return " / ".join(f"{v:.2f}" for v in r["peak_mm"]) if "peak_mm" in r else f"failed: {r['failure']}"

    lines = ["Peak end-effector error x / y / z (mm) over the whole run; ratio: the worse of x and y,"
             " nn_correction + DOB over adaptive alone.", "",
             "| arm | task | kind | start pose offset, max (rad) | adaptive | nn_correction | ratio |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        t = r["task"]
        offset = np.abs(np.array(t["q0"]) - START_POSE).max()
        shown = "n/a" if r["ratio"] is None else f"{r['ratio']:.2f}"
        lines.append(f"| {t['arm']} | {t['index']} | {t['kind']} | {offset:.3f} | {peaks(r['adaptive'])} |"
                     f" {peaks(r['nn_correction'])} | {shown} |")
    lines += ["", "| arm | tasks | failed | median ratio | worst | best |", "| --- | --- | --- | --- | --- | --- |"]
    for arm in arms:
        s = statistics(rows, arm)
        if s["tasks"]:
            lines.append(f"| {arm} | {s['tasks']} | {s['failed']} | {s['median']:.2f} | {s['worst']:.2f} |"
                         f" {s['best']:.2f} |")
        else:
            lines.append(f"| {arm} | 0 | {s['failed']} | n/a | n/a | n/a |")
    return "\n".join(lines) + "\n"


def strip_plot(rows: list[dict], arms: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for i, arm in enumerate(arms):
        for k, kind in enumerate(KINDS):
            values = [r["ratio"] for r in rows
                      if r["task"]["arm"] == arm and r["task"]["kind"] == kind and r["ratio"] is not None]
            jitter = (k - 1) * 0.12
            ax.plot([i + jitter] * len(values), values, "o", alpha=0.7, color=f"C{k}",
                    label=kind if i == 0 else None)
        s = statistics(rows, arm)
        if s["tasks"]:
            ax.hlines(s["median"], i - 0.3, i + 0.3, colors="k")
    ax.axhline(experiments.PAPER_RATIO, color="r", linestyle="--", label=f"paper's {experiments.PAPER_RATIO}")
    ax.set_xticks(range(len(arms)), arms)
    ax.set_yscale("log")
    ax.set_ylabel("peak error ratio, nn_correction / adaptive")
    ax.set_title("Random tasks and start poses (black: median)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arms", default="lab9,orbit9")
    p.add_argument("--tasks", type=int, default=20, help="tasks per arm (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: the arm's)")
    p.add_argument("--scheme", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    arms = args.arms.split(",")
    unknown = [a for a in arms if a not in PACE]
    if unknown:
        print(f"workspace_sweep: no pace for arm(s) {', '.join(unknown)} (have {', '.join(PACE)})", file=sys.stderr)
        return 2
    rows = sweep(arms, args.tasks, args.seed, args.duration, args.jobs, args.scheme)
    args.out.mkdir(parents=True, exist_ok=True)
    table = markdown(rows, arms)
    (args.out / "summary.md").write_text(table)
    (args.out / "summary.json").write_text(json.dumps(
        {"rows": rows, "statistics": {arm: statistics(rows, arm) for arm in arms}, "seed": args.seed,
         "scheme": args.scheme}, indent=2))
    strip_plot(rows, arms, args.out / "ratios.png")
    print(table)
    print(f"report: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
