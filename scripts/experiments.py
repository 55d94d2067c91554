"""The paper's experiment (section V; DESIGN.md section 8) on the project's three FMUs: the
`hold` and `track` scenarios on `lab9` and `orbit9` with the controllers `pid` (+ DOB),
`adaptive` (DOB off) and `nn_adaptive` + DOB, stepped by the fmpy master (scripts/master.py).
The matrix and its tuning are in systems/flexarm.toml. Writes, under build/report/: one
CSV per run, PNG plots in the style of the paper's Figs. 9-12, summary.md, summary.json and
index.html (the report page).

    scripts/experiments.py [--quick] [--arms lab9,orbit9] [--scenarios hold,track]
                           [--controllers pid,adaptive,nn_adaptive] [--duration S] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import html
import json
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import master

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "systems" / "flexarm.toml"
REPORT = ROOT / "build" / "report"
JOINTS = range(1, 10)
PAPER = {"adaptive": (6.4, 5.7), "nn_adaptive": (3.0, 2.6)}  # peak error x, y in mm (section V)
PAPER_RATIO = 0.47
QUICK_DURATION = 2.0


def load_config(path: Path = CONFIG) -> dict:
    with path.open("rb") as f:
        return tomllib.load(f)


@dataclass
class Run:
    arm: str
    scenario: str
    controller: str
    duration: float
    startup: float

    @property
    def name(self) -> str:
        return f"{self.arm}_{self.scenario}_{self.controller}"


def parameters(config: dict, run: Run) -> dict[str, dict]:
    """The start values of the three FMUs for one run: the arm's tuned configuration from its
    SSP file (written by the packager from systems/flexarm.toml), with this run's controller
    and scenario."""
    law = config["controllers"][run.controller]
    values = master.parameters_from_ssp(master.SYSTEMS / f"flexarm_{run.arm}.ssp")
    master.choose(values["controller"], "mode", law["mode"])
    master.choose(values["controller"], "scenario", run.scenario)
    values["dob"]["enable_dob"] = bool(law["enable_dob"])
    return values


def record_list(wiring) -> list[str]:
    """Every connected signal, plus the plant's end-effector, modal, energy and constraint
    outputs and the controller's diagnostics."""
    connected = sorted({a for a, _ in wiring})
    extra = ([f"plant.ee_pos[{k}]" for k in (1, 2, 3)] + [f"plant.ee_vel[{k}]" for k in range(1, 7)]
             + [f"plant.tau_joint[{j}]" for j in JOINTS] + [f"plant.tip_deflection[{k}]" for k in (1, 2)]
             + ["plant.energy", "plant.constraint_violation"]
             + [f"controller.ee_err[{k}]" for k in (1, 2, 3)] + ["controller.lyapunov"]
             + [f"controller.theta_hat[{k}]" for k in range(1, 11)] + [f"dob.d_hat[{j}]" for j in JOINTS])
    return connected + [s for s in extra if s not in connected]


def modal_signals(system: master.System) -> list[str]:
    plant = system.units["plant"]
    return sorted((f"plant.{n}" for n in plant.vr if n.startswith("modal_q[")),
                  key=lambda s: int(s.split("[")[1].rstrip("]")))


def simulate(config: dict, run: Run, progress=None) -> dict[str, np.ndarray]:
    """One run through the fmpy master; the recorded signals by name, with "time"."""
    wiring = master.wiring_from_ssp(master.SYSTEMS / f"flexarm_{run.arm}.ssp")
    paths = {name: master.FMUS / f for name, f in master.FMU_FILES.items()}
    system = master.System(paths, wiring, parameters(config, run),
                           order=["controller", "dob", "plant"], scheme=config["run"]["scheme"])
    try:
        record = record_list(wiring) + modal_signals(system)
        return system.run(run.duration, config["run"]["step"], record, progress)
    finally:
        system.close()


def metrics(result: dict[str, np.ndarray], startup: float) -> dict:
    """Peak and RMS end-effector error in x and y (mm), in the start-up phase and overall."""
    t = result["time"]
    out = {}
    for axis, k in (("x", 1), ("y", 2), ("z", 3)):
        e = np.abs(result[f"controller.ee_err[{k}]"]) * 1e3
        first = e[t <= startup + 1e-12]
        out[axis] = {"peak_startup": float(first.max()), "rms_startup": float(np.sqrt(np.mean(first ** 2))),
                     "peak": float(e.max()), "rms": float(np.sqrt(np.mean(e ** 2)))}
    out["constraint_violation_max"] = float(result["plant.constraint_violation"].max())
    return out


def write_csv(path: Path, result: dict[str, np.ndarray]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(result))
        w.writerows(np.column_stack(list(result.values())).tolist())


# ----------------------------------------------------------------------------------------
# plots


def _plots(out: Path, arm: str, scenario: str, results: dict[str, dict], startup: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    base = f"{arm}_{scenario}"
    main = results.get("nn_adaptive") or results.get("adaptive") or next(iter(results.values()))
    label = next(k for k, v in results.items() if v is main)
    t = main["time"]
    # Fig. 9: joint angles and rates
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for j in JOINTS:
        ax[0].plot(t, main[f"plant.q[{j}]"], label=f"joint {j}")
        ax[1].plot(t, main[f"plant.dq[{j}]"])
    ax[0].set_ylabel("angle (rad)")
    ax[1].set_ylabel("rate (rad/s)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(ncol=5, fontsize=7)
    ax[0].set_title(f"Joint motion, {arm} {scenario}, {label} (cf. the paper's Fig. 9)")
    files.append(_save(fig, out / f"{base}_joints.png"))
    # Fig. 10: joint torques
    fig, ax = plt.subplots(figsize=(8, 4))
    for j in JOINTS:
        ax.plot(t, main[f"plant.tau_joint[{j}]"], label=f"joint {j}")
    ax.set_ylabel("joint torque (N m)")
    ax.set_xlabel("time (s)")
    ax.legend(ncol=5, fontsize=7)
    ax.set_title(f"Joint torques, {arm} {scenario}, {label} (cf. Fig. 10)")
    files.append(_save(fig, out / f"{base}_torques.png"))
    # Figs. 11 and 12: end-effector error of every controller, overall and in the start-up phase
    for window, suffix, title in ((None, "error", "overall (cf. Fig. 11)"),
                                  (startup, "error_startup", "start-up phase (cf. Fig. 12)")):
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for name, r in results.items():
            keep = r["time"] <= window + 1e-12 if window else slice(None)
            for k, axis in ((0, "x"), (1, "y")):
                ax[k].plot(r["time"][keep], 1e3 * r[f"controller.ee_err[{k + 1}]"][keep], label=name)
                ax[k].set_ylabel(f"error {axis} (mm)")
        ax[1].set_xlabel("time (s)")
        ax[0].legend(fontsize=8)
        ax[0].set_title(f"End-effector error, {arm} {scenario}, {title}")
        files.append(_save(fig, out / f"{base}_{suffix}.png"))
    return files


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path.name


# ----------------------------------------------------------------------------------------
# the report


def ratios(summary: dict) -> dict:
    """Peak error of nn_adaptive + DOB over adaptive alone, per arm, scenario and axis."""
    out = {}
    for key, runs in summary.items():
        if "nn_adaptive" in runs and "adaptive" in runs:
            # None where the baseline has no error at all (track is planar in x-z: y stays 0)
            out[key] = {axis: (runs["nn_adaptive"][axis]["peak"] / runs["adaptive"][axis]["peak"]
                               if runs["adaptive"][axis]["peak"] > 1e-6 else None) for axis in "xy"}
    return out


def markdown(summary: dict, config: dict) -> str:
    lines = ["| arm | scenario | controller | peak x start-up | peak y start-up | peak x | peak y | RMS x | RMS y |"
             " peak z | violation |", "|" + " --- |" * 11]
    for key, runs in summary.items():
        arm, scenario = key.split("/")
        for name, m in runs.items():
            lines.append(f"| {arm} | {scenario} | {name} | {m['x']['peak_startup']:.2f} | {m['y']['peak_startup']:.2f}"
                         f" | {m['x']['peak']:.2f} | {m['y']['peak']:.2f} | {m['x']['rms']:.2f} | {m['y']['rms']:.2f}"
                         f" | {m['z']['peak']:.2f} | {m['constraint_violation_max']:.1e} |")
    lines += ["", "End-effector errors in mm; start-up = the first "
              + ", ".join(f"{a['startup']:g} s ({n})" for n, a in config["arms"].items()) + ".", "",
              "| arm | scenario | ratio x (nn_adaptive + DOB / adaptive) | ratio y | paper |", "| --- | --- | --- | --- | --- |"]
    for key, r in ratios(summary).items():
        arm, scenario = key.split("/")
        show = lambda v: "n/a (no error)" if v is None else f"{v:.2f}"  # noqa: E731
        lines.append(f"| {arm} | {scenario} | {show(r['x'])} | {show(r['y'])} | {PAPER['nn_adaptive'][0] / PAPER['adaptive'][0]:.2f}"
                     f" / {PAPER['nn_adaptive'][1] / PAPER['adaptive'][1]:.2f} (6.4/5.7 mm to 3.0/2.6 mm) |")
    return "\n".join(lines) + "\n"


def write_html(out: Path, summary: dict, config: dict, plots: dict[str, list[str]], wall: dict[str, float]) -> Path:
    table = markdown(summary, config)

    def md_table(text: str) -> str:
        rows, html_rows, blocks = [r for r in text.splitlines()], [], []
        for r in rows + [""]:
            if r.startswith("|"):
                if "---" in r:
                    continue
                cells = [html.escape(c.strip()) for c in r.strip("|").split("|")]
                tag = "th" if not html_rows else "td"
                html_rows.append("<tr>" + "".join(f"<{tag}>{c}</{tag}>" for c in cells) + "</tr>")
            else:
                if html_rows:
                    blocks.append("<table>" + "".join(html_rows) + "</table>")
                    html_rows = []
                if r:
                    blocks.append(f"<p>{html.escape(r)}</p>")
        return "\n".join(blocks)

    sections = []
    for key, files in plots.items():
        imgs = "".join(f'<img src="{f}" alt="{html.escape(f)}">' for f in files)
        sections.append(f"<h2>{html.escape(key)}</h2>{imgs}")
    walls = ", ".join(f"{k}: {v:.1f} s" for k, v in wall.items())
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>flexarm-fmu: the paper's experiment</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #aaa;padding:3px 8px;text-align:right}}
img{{max-width:100%;display:block;margin:1em 0}}</style></head><body>
<h1>The paper's experiment on the flexarm-fmu FMUs</h1>
<p>He et al., IEEE Access 2019, section V: the end effector held while the redundant arm
reciprocates in its null space (<em>hold</em>), and the end effector reciprocating along x
(<em>track</em>), on the bench arm <em>lab9</em> (gravity) and the orbital arm <em>orbit9</em>
(free-floating base). Controllers: <em>pid</em> (distributed PID with the DOB),
<em>adaptive</em> (the passivity-based adaptive law alone, DOB off) and <em>nn_adaptive</em>
(RBF-BP network + adaptive law + DOB). The paper's figures: adaptive alone 6.4 mm (x) and
5.7 mm (y) peak, network + DOB 3.0 and 2.6 mm, a ratio of about {PAPER_RATIO}.
Co-simulation: fmpy master, {html.escape(config['run']['scheme'])}, step {config['run']['step'] * 1e3:g} ms.
Tuning: systems/flexarm.toml (the parameter sets of build/systems/flexarm_&lt;arm&gt;.ssp). Wall time per run: {html.escape(walls)}.</p>
{md_table(table)}
{''.join(sections)}
</body></html>
"""
    path = out / "index.html"
    path.write_text(page)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help=f"{QUICK_DURATION:g} s per run (for tests)")
    p.add_argument("--arms", default="lab9,orbit9")
    p.add_argument("--scenarios", default="hold,track")
    p.add_argument("--controllers", default="pid,adaptive,nn_adaptive")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: the config's)")
    p.add_argument("--out", type=Path, default=REPORT)
    p.add_argument("--config", type=Path, default=CONFIG)
    args = p.parse_args(argv)
    from tqdm import tqdm

    config = load_config(args.config)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for arm in args.arms.split(","):
        if arm not in config["arms"]:
            print(f"experiments: arm '{arm}' is not in {args.config}", file=sys.stderr)
            return 2
        a = config["arms"][arm]
        duration = QUICK_DURATION if args.quick else (args.duration or a["duration"])
        for scenario in args.scenarios.split(","):
            for controller in args.controllers.split(","):
                if controller not in config["controllers"]:
                    print(f"experiments: controller '{controller}' is not in {args.config}", file=sys.stderr)
                    return 2
                runs.append(Run(arm, scenario, controller, duration, min(a["startup"], duration)))
    steps = sum(int(round(r.duration / config["run"]["step"])) for r in runs)
    summary: dict[str, dict] = {}
    results: dict[str, dict] = {}
    wall: dict[str, float] = {}
    try:
        with tqdm(total=steps, unit="step", unit_scale=True, dynamic_ncols=True) as bar:
            for run in runs:
                bar.set_description(run.name)
                done = [0]

                def progress(k, n, done=done):
                    if k % 100 == 0 or k == n:
                        bar.update(k - done[0])
                        done[0] = k

                start = time.perf_counter()
                result = simulate(config, run, progress)
                wall[run.name] = time.perf_counter() - start
                write_csv(out / f"{run.name}.csv", result)
                key = f"{run.arm}/{run.scenario}"
                summary.setdefault(key, {})[run.controller] = metrics(result, run.startup)
                results.setdefault(key, {})[run.controller] = result
    except master.MasterError as e:
        print(f"experiments: {e}", file=sys.stderr)
        return 1
    plots = {}
    for key, by_controller in results.items():
        arm, scenario = key.split("/")
        startup = next(r.startup for r in runs if r.arm == arm)
        plots[key] = _plots(out, arm, scenario, by_controller, startup)
    (out / "summary.json").write_text(json.dumps(
        {"runs": summary, "ratio_nn_adaptive_to_adaptive": ratios(summary), "paper": {
            "adaptive_peak_mm": PAPER["adaptive"], "nn_adaptive_peak_mm": PAPER["nn_adaptive"], "ratio": PAPER_RATIO},
         "wall_seconds": wall}, indent=2))
    table = markdown(summary, config)
    (out / "summary.md").write_text(table)
    page = write_html(out, summary, config, plots, wall)
    print(table)
    print(f"report: {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
