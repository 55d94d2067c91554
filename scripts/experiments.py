"""The paper's experiment (section V; DESIGN.md section 8) on the project's three FMUs: the
`hold` and `track` scenarios on `lab9` and `orbit9` with the controllers `pid` (+ DOB),
`adaptive` (DOB off), `nn_adaptive` + DOB and `nn_correction` + DOB, stepped by the fmpy master (scripts/master.py)
under one or more coupling schemes (Gauss-Seidel or Jacobi at a communication step, every
FMU stepped at it). The matrix, its tuning and the coupling schemes are in
systems/flexarm.toml. Writes, under build/report/: per coupling scheme a folder with one Parquet
file per run (the signals every SIGNAL_INTERVAL; CSV with --format csv) and PNG plots in the
style of the paper's Figs. 9-12 plus the torque and current spectra; summary.md, summary.json and index.html (the report page).

    scripts/experiments.py [--quick] [--couplings gs-1ms,jacobi-1ms,jacobi-2ms,jacobi-0.5ms]
                           [--arms lab9,orbit9] [--scenarios hold,track]
                           [--controllers pid,adaptive,nn_adaptive,nn_correction] [--duration S] [--jobs N]
                           [--out DIR] [--interval S] [--format parquet|csv]

What is measured per run (`metrics`):
- end-effector error (controller.ee_err, reference minus measured): peak and RMS per axis
  in the start-up phase (t <= startup of [arms.<arm>]) and over the whole run;
- torque above 20 Hz, after start-up (t > startup): for each joint the link-side torque
  plant.tau_joint minus its mean over that window, and its share above 20 Hz,
  sqrt(P(f > 20 Hz) / P(all f)) with P Welch's power spectrum (Hann windows of 1 s, half
  overlapping, no other detrending): the RMS of the torque's ideal 20 Hz high-pass over its
  RMS about the mean, where that RMS is taken as at least SHARE_FLOOR (1 %) of the drive's
  peak torque N K_t i_max: a joint that barely moves (lab9's wrist yaw in `hold`, 0.01 N m
  of variation on a 9 N m drive) would otherwise count a ringing of 0.002 N m, 0.02 % of
  what its gear carries, as chatter. Reported: the worst joint, its share, the frequency of
  its largest spectral line above 20 Hz and that band's RMS in N m. Joints at rest (torque
  varying by less than AT_REST of the drive's peak torque) are left out;
- current at its limit, after start-up: for each joint the fraction of the samples at which
  |dob.i_cmd| >= i_max (1 - 1e-6), i_max the joint's limit in effect (the arm's drive
  max_current unless the parameter set overrides i_max[k]); the worst joint;
- bounded: the run finished (no FMU error) with finite signals and every component of the
  end-effector error below ERROR_BOUND. A run whose error passes LOST is stopped there;
- period peaks, given the reference's period: the peak end-effector error (largest
  component) in each whole period after start-up. Under a periodic reference the error of a
  settled loop repeats with the motion, so only whole periods compare: a window shorter than
  the period measures the motion's phase as much as the loop (lab9's last second of `track`
  and its first after start-up see different parts of the 4 s stroke). A loop whose peaks
  grow from period to period is oscillating away.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import html
import json
import math
import multiprocessing
import os
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import master

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "systems" / "flexarm.toml"
ARMS = ROOT / "crates" / "arm" / "arms"
REPORT = ROOT / "build" / "report"
JOINTS = range(1, 10)
PAPER = {"adaptive": (6.4, 5.7), "nn_adaptive": (3.0, 2.6)}  # peak error x, y in mm (section V)
PAPER_RATIO = 0.47
QUICK_DURATION = 2.0

# A peak error below this (1 um, far below the smallest error the report shows, 0.03 mm) is
# no error but a planar task's out-of-plane rounding, and no ratio is taken over it.
NO_ERROR_MM = 1e-3
# A stable loop on lab9 keeps a z error of up to 121 mm (pid: the booms' sag, which its rigid
# model does not know), so the bound that tells a lost loop from a poor one sits above that:
# 0.3 m, a fifth of lab9's reach.
ERROR_BOUND = 0.3  # m, every component of the end-effector error
# Beyond this the loop is lost for good; the rest of the run would only cost time.
LOST = 3.0  # m
SIGNAL_INTERVAL = 0.01  # s, the sample interval of the runs' signal files
CHATTER_HZ = 20.0  # torque content above this counts as chatter (lab9's link modes are 6-13 Hz)
SPECTRUM_SEGMENT = 1.0  # s, Welch's segment: 1 Hz resolution
AT_LIMIT_TOLERANCE = 1e-6  # relative: |i| >= i_max (1 - this) is at the limit
# A joint whose torque varies by less than this fraction of its drive's peak torque after
# start-up is at rest (track moves in the x-z plane: the other joints' torques vary by 1e-17
# N m), and the share of its rounding noise above 20 Hz says nothing: it is not counted.
AT_REST = 1e-6
# The share above 20 Hz is of the torque's variation, but of no less than this fraction of
# the drive's peak torque (see the module's docstring).
SHARE_FLOOR = 0.01


def load_config(path: Path = CONFIG) -> dict:
    with path.open("rb") as f:
        return tomllib.load(f)


@dataclass(frozen=True)
class Coupling:
    """How the master couples the FMUs: its scheme and communication step, at which every
    FMU is stepped, and the coupling whose runs this one's are compared with (a Gauss-Seidel
    run at the same step: the coupling must not matter, a slower joint layer is another
    controller)."""

    name: str
    scheme: str  # "gauss-seidel" | "jacobi"
    step: float  # s
    reference: str
    # The step of the system file the runs take their start values from: None for the
    # shipped flexarm_<arm>.ssp at [run] step, else flexarm_<arm>_<step>ms.ssp, in which the
    # packager set the DOB's T_s and the joint layer of that step (systems/flexarm.toml's
    # dob_sample_time and joint_layer, read there only).
    system_step: float | None = None

    @property
    def label(self) -> str:
        return f"{'Gauss-Seidel' if self.scheme == 'gauss-seidel' else 'Jacobi'} {self.step * 1e3:g} ms"


def couplings(config: dict) -> dict[str, Coupling]:
    """The coupling schemes of systems/flexarm.toml, the reference first: each with the
    coupling it is compared with (its own `reference`, else the first)."""
    first = next(iter(config["couplings"]))
    run_step = float(config["run"]["step"])
    out = {}
    for name, c in config["couplings"].items():
        reference = c.get("reference", first)
        if reference not in config["couplings"]:
            raise ValueError(f"coupling {name!r}: its reference {reference!r} is not a coupling")
        step = float(c["step"])
        out[name] = Coupling(name, c["scheme"], step, reference,
                             None if math.isclose(step, run_step, rel_tol=1e-9) else step)
    return out


def system_steps(config: dict) -> list[float | None]:
    """The steps the packager writes a system file for: None (the shipped flexarm_<arm>.ssp
    at [run] step), then each other step of the couplings, ascending."""
    others = {c.system_step for c in couplings(config).values()} - {None}
    return [None, *sorted(others)]


@dataclass(frozen=True)
class Run:
    arm: str
    scenario: str
    controller: str
    duration: float
    startup: float
    coupling: Coupling

    @property
    def name(self) -> str:
        return f"{self.arm}_{self.scenario}_{self.controller}"

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.coupling.step))


def parameters(config: dict, run: Run, overrides: dict[str, dict] | None = None) -> dict[str, dict]:
    """The start values of the three FMUs for one run: the arm's tuned configuration from its
    SSP file (written by the packager from systems/flexarm.toml), with this run's controller
    and scenario (the system file of the coupling's step: the DOB sampling at it, with its
    joint layer), then `overrides` (by element, by name: a parameter study's case)."""
    law = config["controllers"][run.controller]
    dob = {"enable_dob": bool(law["enable_dob"])}
    return master.system_parameters(run.arm, law["mode"], run.scenario, step=run.coupling.system_step,
                                    overrides=master.merged({"dob": dob}, overrides))


@dataclass(frozen=True)
class Drives:
    """Per joint: the current limit the DOB saturates i_cmd at, and the peak joint torque
    N K_t max_current of the arm's drive."""

    i_max: np.ndarray  # A
    peak_torque: np.ndarray  # N m


def drives(arm: str, dob_parameters: dict) -> Drives:
    """The drives of `arm` (a shipped arm's name or a TOML file) as the DOB uses them: i_max[k]
    where the parameter set gives it, else the drive's max_current (as joint_dob does; its
    i_max getter reports lab9's default, not the value in effect)."""
    path = Path(arm) if arm.endswith(".toml") else ARMS / f"{arm}.toml"
    with path.open("rb") as f:
        drive = [body["drive"] for body in tomllib.load(f)["bodies"]]
    i_max = np.array([float(dob_parameters.get(f"i_max[{j}]", drive[j - 1]["max_current"])) for j in JOINTS])
    peak = np.array([d["gear_ratio"] * d["torque_constant"] * d["max_current"] for d in drive], dtype=float)
    return Drives(i_max, peak)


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


def simulate(config: dict, run: Run, progress=None, stop_if_lost: bool = False,
             overrides: dict[str, dict] | None = None, timeout: float | None = None) -> dict[str, np.ndarray]:
    """One run through the fmpy master; the recorded signals by name, with "time". With
    stop_if_lost the run ends (master.RunStopped) once the end-effector error passes LOST;
    with a timeout, once it has taken more than `timeout` seconds of wall time (set-up
    included). `overrides` change the start values (see `parameters`)."""
    started = time.perf_counter()
    system = master.wired_system(run.arm, parameters(config, run, overrides), run.coupling.scheme)
    try:
        record = record_list(system.wiring) + modal_signals(system)
        checks = []
        if stop_if_lost:
            checks.append(_lost_check(record))
        if timeout is not None:
            checks.append(_timeout_check(started, timeout))
        stop_if = (lambda t, row: next((r for r in (c(row) for c in checks) if r), None)) if checks else None
        return system.run(run.duration, run.coupling.step, record, progress, stop_if)
    finally:
        system.close()


def _lost_check(record: list[str]):
    """A stop condition: the end-effector error has passed LOST."""
    columns = [record.index(f"controller.ee_err[{k}]") for k in (1, 2, 3)]

    def lost(row):
        worst = float(np.max(np.abs(row[columns])))
        return f"end-effector error {worst:.3g} m, the loop is lost" if not worst < LOST else None

    return lost


def _timeout_check(started: float, timeout: float):
    """A stop condition: more than `timeout` seconds of wall time since `started`. Checked
    after every step, so a run ends at most one step late (a step returns in bounded time)."""

    def overdue(row):
        spent = time.perf_counter() - started
        return f"timeout: {spent:.1f} s of wall time, the limit is {timeout:g} s" if spent > timeout else None

    return overdue


# ----------------------------------------------------------------------------------------
# metrics


def power_spectrum(x: np.ndarray, step: float, segment: float = SPECTRUM_SEGMENT) -> tuple[np.ndarray, np.ndarray]:
    """Welch's power spectral density of x minus its mean: Hann windows of `segment` seconds
    (the whole signal if it is shorter), half overlapping, no detrending within a segment
    (which would take a share of the slow motion out of the total)."""
    from scipy import signal

    n = min(len(x), int(round(segment / step)))
    return signal.welch(x - np.mean(x), fs=1.0 / step, window="hann", nperseg=n, noverlap=n // 2,
                        detrend=False, scaling="density")


def share_above(x: np.ndarray, step: float, cutoff: float = CHATTER_HZ,
                segment: float = SPECTRUM_SEGMENT, floor: float = 0.0) -> tuple[float, float, float]:
    """(share, dominant frequency, band RMS) of x's content above `cutoff`:
    share = sqrt(P(f > cutoff) / P(all f)) on Welch's spectrum of x about its mean, the RMS
    of x's ideal high-pass over x's RMS about the mean (that RMS taken as at least `floor`,
    in x's unit); the frequency of the largest line above the cut-off; the RMS above the
    cut-off in x's unit."""
    f, p = power_spectrum(x, step, segment)
    total = float(p.sum())
    high = f > cutoff
    if total <= 0.0 or not high.any():
        return 0.0, float("nan"), 0.0
    band = float(p[high].sum())
    resolution = f[1] - f[0]
    band_rms, total_rms = np.sqrt(band * resolution), np.sqrt(total * resolution)
    return float(band_rms / max(total_rms, floor)), float(f[high][np.argmax(p[high])]), float(band_rms)


def fraction_at_limit(i: np.ndarray, limit: float, tolerance: float = AT_LIMIT_TOLERANCE) -> float:
    """The fraction of the samples of i at its limit: |i| >= limit (1 - tolerance)."""
    return float(np.mean(np.abs(i) >= limit * (1.0 - tolerance))) if len(i) else float("nan")


def period_peaks(t: np.ndarray, errors_mm: np.ndarray, startup: float, period: float, step: float) -> list[float]:
    """The largest of `errors_mm` (one value per sample) in each whole period after start-up:
    the windows (startup + k period, startup + (k + 1) period] that end by the last sample
    (to half a step: the master's time is a sum of steps)."""
    peaks = []
    k = 0
    while startup + (k + 1) * period <= t[-1] + 0.5 * step:
        start, end = startup + k * period, startup + (k + 1) * period
        inside = (t > start + 0.5 * step) & (t <= end + 0.5 * step)
        peaks.append(float(errors_mm[inside].max()))
        k += 1
    return peaks


def metrics(result: dict[str, np.ndarray] | None, startup: float, step: float, drive: Drives,
            failure: str | None = None, period: float | None = None) -> dict:
    """Everything measured of one run (see the module's docstring); `failure` is the message
    of a run that did not finish, `period` the reference's (for the period peaks). End-effector
    errors in mm."""
    out: dict = {"bounded": False, "failure": failure, "steps": 0}
    if result is None or len(result["time"]) == 0:
        out["failure"] = failure or "no step completed"
        return out
    t = result["time"]
    out["steps"] = len(t)
    out["end_time"] = float(t[-1])
    after = t > startup + 1e-12
    for axis, k in (("x", 1), ("y", 2), ("z", 3)):
        e = np.abs(result[f"controller.ee_err[{k}]"]) * 1e3
        first, rest = e[~after], e[after]
        rms = lambda v: float(np.sqrt(np.mean(v ** 2))) if len(v) else None  # noqa: E731
        out[axis] = {"peak_startup": float(first.max()) if len(first) else None, "rms_startup": rms(first),
                     "peak": float(e.max()), "rms": rms(e),
                     "peak_after_startup": float(rest.max()) if len(rest) else None, "rms_after_startup": rms(rest)}
    out["constraint_violation_max"] = float(result["plant.constraint_violation"].max())
    # bounded: finished, finite, and within the bound
    finite = all(np.all(np.isfinite(v)) for v in result.values())
    errors = np.abs(np.column_stack([result[f"controller.ee_err[{k}]"] for k in (1, 2, 3)]))
    largest_error = float(np.nanmax(errors)) if np.isfinite(errors).any() else float("nan")
    if failure is None and not finite:
        out["failure"] = "non-finite signals"
    elif failure is None and not largest_error < ERROR_BOUND:
        k, axis = np.unravel_index(np.argmax(errors >= ERROR_BOUND), errors.shape)  # the first sample beyond
        out["failure"] = (f"end-effector error {'xyz'[axis]} passed {ERROR_BOUND * 1e3:.0f} mm at t = {t[k]:.3f} s"
                          f" (peak {largest_error * 1e3:.0f} mm)")
    out["bounded"] = out["failure"] is None
    if period is not None:
        out["period_peaks"] = period_peaks(t, errors.max(axis=1) * 1e3, startup, period, step)
    # chatter and saturation after start-up
    if after.sum() >= 2:
        shares: list[tuple[float, float, float] | None] = [None] * len(JOINTS)  # None: the joint is at rest
        for j in JOINTS:
            tau = result[f"plant.tau_joint[{j}]"][after]
            if np.std(tau) >= AT_REST * drive.peak_torque[j - 1]:
                shares[j - 1] = share_above(tau, step, floor=SHARE_FLOOR * drive.peak_torque[j - 1])
        moving = [j for j in JOINTS if shares[j - 1] is not None]
        ringing = max(moving, key=lambda j: shares[j - 1][0]) if moving else None
        share, dominant, band_rms = shares[ringing - 1] if ringing else (0.0, None, 0.0)
        out["torque_above_20hz"] = {"share": [s[0] if s else None for s in shares], "worst_joint": ringing,
                                    "worst_share": share, "dominant_hz": dominant, "band_rms_nm": band_rms}
        fractions = [fraction_at_limit(result[f"dob.i_cmd[{j}]"][after], drive.i_max[j - 1]) for j in JOINTS]
        saturated = int(np.argmax(fractions)) + 1
        out["current_at_limit"] = {"fraction": fractions, "worst_joint": saturated,
                                   "worst_fraction": fractions[saturated - 1], "i_max": drive.i_max.tolist()}
    return out


# ----------------------------------------------------------------------------------------
# one run, in this process or in a worker


PLOTTED = (["time"] + [f"plant.{n}[{j}]" for n in ("q", "dq", "tau_joint") for j in JOINTS]
           + [f"dob.i_cmd[{j}]" for j in JOINTS] + [f"controller.ee_err[{k}]" for k in (1, 2)])


def measure(config: dict, run: Run, overrides: dict[str, dict] | None = None,
            timeout: float | None = None) -> tuple[dict[str, np.ndarray] | None, dict]:
    """Runs one experiment: its signals (up to where it stopped; None if it never started)
    and its metrics. A run that fails, is lost or times out is recorded in the metrics, not
    raised."""
    failure = None
    drive = drives(run.arm, parameters(config, run, overrides)["dob"])
    try:
        result = simulate(config, run, stop_if_lost=True, overrides=overrides, timeout=timeout)
    except master.MasterError as e:
        result, failure = e.partial, str(e)
    return result, metrics(result, run.startup, run.coupling.step, drive, failure,
                           period=config["arms"][run.arm]["period"])


def execute(config: dict, run: Run, out: Path, interval: float = SIGNAL_INTERVAL,
            signal_format: str = "parquet") -> dict:
    """Runs one experiment, writes its signals (Parquet or CSV), and returns its metrics, its
    wall time, the signals the plots need and the spectra of its worst joint."""
    start = time.perf_counter()
    result, m = measure(config, run)
    wall = time.perf_counter() - start
    out.mkdir(parents=True, exist_ok=True)
    if result is not None and len(result["time"]):
        write_signals(out / f"{run.name}.{signal_format}", result, interval, signal_format)
    spectra = None
    if m.get("torque_above_20hz", {}).get("worst_joint"):
        j = m["torque_above_20hz"]["worst_joint"]
        after = result["time"] > run.startup + 1e-12
        f, p_tau = power_spectrum(result[f"plant.tau_joint[{j}]"][after], run.coupling.step)
        _, p_i = power_spectrum(result[f"dob.i_cmd[{j}]"][after], run.coupling.step)
        spectra = {"joint": j, "f": f, "torque": p_tau, "current": p_i}
    plotted = {k: result[k] for k in PLOTTED} if result is not None and len(result["time"]) else None
    return {"metrics": m, "wall": wall, "signals": plotted, "spectra": spectra}


def decimate(result: dict[str, np.ndarray], interval: float = SIGNAL_INTERVAL) -> dict[str, np.ndarray]:
    """The recorded signals every `interval` seconds (the last sample of each), 0: every
    step (the metrics and plots use every step; at every 1 ms the 48 runs of the matrix
    wrote 1.5 GB of CSV)."""
    t = result["time"]
    step = float(t[1] - t[0]) if len(t) > 1 else 1.0
    every = max(1, int(round(interval / step))) if interval > 0 else 1
    return {name: values[every - 1::every] for name, values in result.items()}


def write_signals(path: Path, result: dict[str, np.ndarray], interval: float = SIGNAL_INTERVAL,
                  signal_format: str = "parquet") -> None:
    """The recorded signals every `interval` seconds as Parquet or CSV."""
    kept = decimate(result, interval)
    if signal_format == "csv":
        write_csv(path, kept)
    else:
        write_parquet(path, kept)


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(columns))
        w.writerows(np.column_stack(list(columns.values())).tolist())


def write_parquet(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Float columns, losslessly: each value's bytes split into streams (the exponent bytes of
    a smooth signal repeat) and zstd, about a quarter of the CSV's size."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table(columns), path, compression="zstd", compression_level=9,
                   use_byte_stream_split=True, use_dictionary=False)


def read_parquet(path: Path) -> dict[str, np.ndarray]:
    """A signals file written by write_parquet, by column name."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    return {name: table[name].to_numpy() for name in table.column_names}


# ----------------------------------------------------------------------------------------
# plots


def _plots(out: Path, arm: str, scenario: str, coupling: Coupling, results: dict[str, dict], startup: float) -> list[str]:
    """The plots of one arm, scenario and coupling scheme (results: by controller, the
    outcomes of `execute`), written to out; their paths relative to out's parent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    base = f"{arm}_{scenario}"
    where = f"{arm} {scenario}, {coupling.label}"
    have = {name: r for name, r in results.items() if r["signals"] is not None}
    if not have:
        return files
    label = next((c for c in ("nn_adaptive", "adaptive") if c in have), next(iter(have)))
    main = have[label]["signals"]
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
    ax[0].set_title(f"Joint motion, {where}, {label} (cf. the paper's Fig. 9)")
    files.append(_save(fig, out / f"{base}_joints.png"))
    # Fig. 10: joint torques
    fig, ax = plt.subplots(figsize=(8, 4))
    for j in JOINTS:
        ax.plot(t, main[f"plant.tau_joint[{j}]"], label=f"joint {j}")
    ax.set_ylabel("joint torque (N m)")
    ax.set_xlabel("time (s)")
    ax.legend(ncol=5, fontsize=7)
    ax.set_title(f"Joint torques, {where}, {label} (cf. Fig. 10)")
    files.append(_save(fig, out / f"{base}_torques.png"))
    # Figs. 11 and 12: end-effector error of every controller, overall and in the start-up phase
    for window, suffix, title in ((None, "error", "overall (cf. Fig. 11)"),
                                  (startup, "error_startup", "start-up phase (cf. Fig. 12)")):
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for name, r in have.items():
            s = r["signals"]
            keep = s["time"] <= window + 1e-12 if window else slice(None)
            for k, axis in ((0, "x"), (1, "y")):
                ax[k].plot(s["time"][keep], 1e3 * s[f"controller.ee_err[{k + 1}]"][keep], label=name)
                ax[k].set_ylabel(f"error {axis} (mm)")
        ax[1].set_xlabel("time (s)")
        ax[0].legend(fontsize=8)
        ax[0].set_title(f"End-effector error, {where}, {title}")
        files.append(_save(fig, out / f"{base}_{suffix}.png"))
    # the spectra after start-up of each controller's joint with the most torque above 20 Hz
    spectra = {name: r["spectra"] for name, r in results.items() if r["spectra"] is not None}
    if spectra:
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for name, s in spectra.items():
            share = results[name]["metrics"]["torque_above_20hz"]["worst_share"]
            ax[0].semilogy(s["f"], np.sqrt(s["torque"]),
                           label=f"{name}: joint {s['joint']}, {100 * share:.1f} % above {CHATTER_HZ:g} Hz")
            ax[1].semilogy(s["f"], np.sqrt(s["current"]), label=f"{name}: joint {s['joint']}")
        for a in ax:
            a.axvline(CHATTER_HZ, color="k", lw=0.8, ls="--")
        ax[0].set_ylabel("torque (N m / sqrt(Hz))")
        ax[1].set_ylabel("current i_cmd (A / sqrt(Hz))")
        ax[1].set_xlabel("frequency (Hz)")
        ax[0].legend(fontsize=8)
        ax[1].legend(fontsize=8)
        ax[0].set_title(f"Spectra after start-up (t > {startup:g} s), {where}")
        files.append(_save(fig, out / f"{base}_spectra.png"))
    return [f"{out.name}/{f}" for f in files]


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path.name


# ----------------------------------------------------------------------------------------
# the report


# The network controllers whose peak error the report sets against adaptive alone: the
# paper's (a network of the hold/track task family) and the network of the flexible
# correction over a domain of states.
NETWORK_CONTROLLERS = ("nn_adaptive", "nn_correction")


def ratios(summary: dict, network: str = "nn_adaptive") -> dict:
    """Peak error of `network` + DOB over adaptive alone, per arm, scenario and axis (of
    one coupling scheme's runs); None where either run is unbounded or the baseline has no
    error to compare (track is planar in x-z: adaptive's y error is rounding, up to 1.1e-6
    mm, below NO_ERROR_MM)."""
    out = {}
    for key, runs in summary.items():
        if network in runs and "adaptive" in runs:
            a, b = runs[network], runs["adaptive"]
            usable = a["bounded"] and b["bounded"]
            out[key] = {axis: (a[axis]["peak"] / b[axis]["peak"] if usable and b[axis]["peak"] > NO_ERROR_MM else None)
                        for axis in "xy"}
            out[key]["bounded"] = usable
    return out


def _pct(v) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{100 * v:.1f} %"


def _torque(tq: dict, brief: bool = False) -> str:
    """The worst joint's share above 20 Hz (joint[, frequency of its largest line, band RMS])."""
    if not tq["worst_joint"]:
        return "every joint at rest"
    if brief:
        return f"{_pct(tq['worst_share'])} (j{tq['worst_joint']})"
    return f"{_pct(tq['worst_share'])} (j{tq['worst_joint']}, {tq['dominant_hz']:.0f} Hz, {tq['band_rms_nm']:.2g} N m)"


def describe(m: dict) -> str:
    """One run's metrics in a line: peaks, the worst torque share above 20 Hz, the worst time
    at the current limit, and why it was unbounded if it was."""
    text = "peak x / y / z " + " / ".join(_mm(m, a) for a in "xyz") + " mm"
    if "torque_above_20hz" in m:
        cur = m["current_at_limit"]
        text += (f"; torque above 20 Hz {_torque(m['torque_above_20hz'])};"
                 f" current at limit {_pct(cur['worst_fraction'])} of the time (j{cur['worst_joint']})")
    return text + ("" if m["bounded"] else f"; UNBOUNDED: {m['failure'].splitlines()[0]}")


def _mm(m: dict, axis: str, what: str = "peak") -> str:
    v = m.get(axis, {}).get(what) if axis in m else None
    return "n/a" if v is None else f"{v:.2f}"


def _rows(summaries: dict) -> list[tuple[str, str, str]]:
    """(arm, scenario, controller) of every run in any coupling's summary, in order."""
    seen = []
    for summary in summaries.values():
        for key, runs in summary.items():
            for name in runs:
                row = (*key.split("/"), name)
                if row not in seen:
                    seen.append(row)
    return seen


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]


@dataclass(frozen=True)
class Item:
    """A line of a list."""

    text: str


def report(summaries: dict, config: dict, schemes: dict[str, Coupling]) -> list[str | Table | Item]:
    """The summary as blocks (a paragraph's text, a Table, an Item), which `markdown` and
    `write_html` render. summaries: by coupling name, by "arm/scenario", by controller, the
    metrics."""
    names = [n for n in schemes if n in summaries]
    head = lambda first: first + [schemes[n].label for n in names]  # noqa: E731
    cell = lambda n, arm, sc, c: summaries[n].get(f"{arm}/{sc}", {}).get(c)  # noqa: E731
    startups = ", ".join(f"{a['startup']:g} s ({n})" for n, a in config["arms"].items())
    peaks = []
    for arm, sc, c in _rows(summaries):
        cells = []
        for n in names:
            m = cell(n, arm, sc, c)
            if m is None:
                cells.append("")
                continue
            text = " / ".join(_mm(m, a) for a in "xyz")
            cells.append(text if m["bounded"] else f"UNBOUNDED {text}")
        peaks.append([arm, sc, c] + cells)
    chatter = []
    for arm, sc, c in _rows(summaries):
        cells = []
        for n in names:
            m = cell(n, arm, sc, c)
            if m is None or "torque_above_20hz" not in m:
                cells.append("n/a")
                continue
            cur = m["current_at_limit"]
            cells.append(f"{_torque(m['torque_above_20hz'])}; {_pct(cur['worst_fraction'])} (j{cur['worst_joint']})")
        chatter.append([arm, sc, c] + cells)
    paper = f"{PAPER['nn_adaptive'][0] / PAPER['adaptive'][0]:.2f} / {PAPER['nn_adaptive'][1] / PAPER['adaptive'][1]:.2f}"
    show = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731

    def ratio_rows(network: str) -> list:
        by_key = {n: ratios(summaries[n], network) for n in names}
        keys = list(dict.fromkeys(k for r in by_key.values() for k in r))
        return [key.split("/") + [(f"{show(by_key[n][key]['x'])} / {show(by_key[n][key]['y'])}"
                                   if key in by_key[n] else "") for n in names]
                for key in keys]
    blocks: list[str | Table | Item] = [
        "Peak end-effector error x / y / z (mm) over the whole run; UNBOUNDED: the run failed or its"
        f" error passed {ERROR_BOUND * 1e3:.0f} mm (the peaks are those until it stopped).",
        Table(head(["arm", "scenario", "controller"]), peaks),
        f"After start-up (t > {startups}): the worst joint's share of torque RMS above"
        f" {CHATTER_HZ:g} Hz (joint, frequency of its largest line above {CHATTER_HZ:g} Hz, RMS above"
        f" {CHATTER_HZ:g} Hz);"
        " the worst joint's fraction of the time with its current at the limit (joint).",
        Table(head(["arm", "scenario", "controller"]), chatter),
        "Peak error of nn_adaptive + DOB over adaptive alone, x / y (the paper: "
        f"{paper}, 6.4/5.7 mm to 3.0/2.6 mm; n/a: no error to compare, or a run unbounded).",
        Table(head(["arm", "scenario"]), ratio_rows("nn_adaptive"))]
    correction_rows = ratio_rows("nn_correction")
    if any(cell for row in correction_rows for cell in row[2:]):
        blocks += ["The same for nn_correction + DOB (the network of the flexible correction over a"
                   " domain of states, which takes any task and start pose in it).",
                   Table(head(["arm", "scenario"]), correction_rows)]
    failures = [(n, arm, sc, c, cell(n, arm, sc, c)["failure"]) for n in names for arm, sc, c in _rows(summaries)
                if cell(n, arm, sc, c) is not None and not cell(n, arm, sc, c)["bounded"]]
    if failures:
        blocks += ["Unbounded runs:"]
        blocks += [Item(f"{schemes[n].label}, {arm} {sc} {c}: {msg.splitlines()[0]}") for n, arm, sc, c, msg in failures]
    for n in names:
        rows = []
        for key, runs in summaries[n].items():
            arm, sc = key.split("/")
            for c, m in runs.items():
                tq, cur = m.get("torque_above_20hz"), m.get("current_at_limit")
                violation = f"{m['constraint_violation_max']:.1e}" if "constraint_violation_max" in m else "n/a"
                rows.append([arm, sc, c, "yes" if m["bounded"] else "NO", _mm(m, "x", "peak_startup"),
                             _mm(m, "y", "peak_startup"), _mm(m, "x"), _mm(m, "y"), _mm(m, "x", "rms"),
                             _mm(m, "y", "rms"), _mm(m, "z"), _torque(tq, brief=True) if tq else "n/a",
                             _pct(cur["worst_fraction"]) + " (j" + str(cur["worst_joint"]) + ")" if cur else "n/a",
                             violation])
        blocks += [f"{schemes[n].label} (scheme {schemes[n].scheme}, step {schemes[n].step * 1e3:g} ms),"
                   " every run:",
                   Table(["arm", "scenario", "controller", "bounded", "peak x start-up", "peak y start-up", "peak x",
                          "peak y", "RMS x", "RMS y", "peak z", f"torque > {CHATTER_HZ:g} Hz", "current at limit",
                          "violation"], rows)]
    blocks += [f"End-effector errors in mm; start-up = the first {startups}."]
    return blocks


def markdown(summaries: dict, config: dict, schemes: dict[str, Coupling]) -> str:
    """The summary (`report`) as Markdown."""
    lines: list[str] = []
    previous = None
    for block in report(summaries, config, schemes):
        if lines and not (isinstance(block, Item) and isinstance(previous, Item)):
            lines.append("")
        if isinstance(block, Table):
            lines += ["| " + " | ".join(block.header) + " |", "|" + " --- |" * len(block.header)]
            lines += ["| " + " | ".join(row) + " |" for row in block.rows]
        else:
            lines.append(f"- {block.text}" if isinstance(block, Item) else block)
        previous = block
    return "\n".join(lines) + "\n"


def _html(blocks: list[str | Table | Item]) -> str:
    """The summary (`report`) as HTML."""
    def row(tag: str, cells: list[str]) -> str:
        return "<tr>" + "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in cells) + "</tr>"

    out = []
    for block in blocks:
        if isinstance(block, Table):
            out.append("<table>" + row("th", block.header) + "".join(row("td", r) for r in block.rows) + "</table>")
        elif isinstance(block, Item):
            out.append(f"<p class=item>{html.escape(block.text)}</p>")
        else:
            out.append(f"<p>{html.escape(block)}</p>")
    return "\n".join(out)


def write_html(out: Path, summaries: dict, config: dict, schemes: dict[str, Coupling],
               plots: dict[str, dict[str, list[str]]], wall: dict[str, float]) -> Path:
    """plots: by "arm/scenario", by coupling name, the image paths relative to out."""
    sections = []
    for key, by_coupling in plots.items():
        parts = [f"<h2>{html.escape(key)}</h2>"]
        for name, files in by_coupling.items():
            imgs = "".join(f'<img src="{html.escape(f)}" alt="{html.escape(f)}">' for f in files)
            parts.append(f"<h3>{html.escape(schemes[name].label)}</h3>{imgs}")
        sections.append("".join(parts))
    walls = ", ".join(f"{k}: {v:.1f} s" for k, v in wall.items())
    labels = ", ".join(schemes[n].label for n in schemes if n in summaries)
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>flexarm-fmu: the paper's experiment</title>
<style>body{{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #aaa;padding:3px 8px;text-align:right}}
img{{max-width:49%;display:inline-block;margin:0.5em 0}}p.item{{margin:0.2em 0 0.2em 1em}}</style></head><body>
<h1>The paper's experiment on the flexarm-fmu FMUs</h1>
<p>He et al., IEEE Access 2019, section V: the end effector held while the redundant arm
reciprocates in its null space (<em>hold</em>), and the end effector reciprocating along x
(<em>track</em>), on the bench arm <em>lab9</em> (gravity) and the orbital arm <em>orbit9</em>
(free-floating base). Controllers: <em>pid</em> (distributed PID with the DOB),
<em>adaptive</em> (the passivity-based adaptive law alone, DOB off) and <em>nn_adaptive</em>
(RBF-BP network + adaptive law + DOB). The paper's figures: adaptive alone 6.4 mm (x) and
5.7 mm (y) peak, network + DOB 3.0 and 2.6 mm, a ratio of about {PAPER_RATIO}.
Co-simulation: fmpy master under {html.escape(labels)}; every FMU is stepped at the
communication step and the DOB samples at it.
Torque above {CHATTER_HZ:g} Hz: sqrt(P(f &gt; {CHATTER_HZ:g} Hz) / P(all f)) of the link-side joint torque about its
mean after start-up (Welch, Hann windows of {SPECTRUM_SEGMENT:g} s, half overlapping); current at its limit:
the fraction of the samples after start-up with |i_cmd| &ge; i_max (1 - {AT_LIMIT_TOLERANCE:g}).
Tuning: systems/flexarm.toml (the parameter sets of build/systems/flexarm_&lt;arm&gt;.ssp). Wall time per run: {html.escape(walls)}.</p>
{_html(report(summaries, config, schemes))}
{''.join(sections)}
</body></html>
"""
    path = out / "index.html"
    path.write_text(page)
    return path


# ----------------------------------------------------------------------------------------
# the matrix


def _cost(run: Run) -> float:
    """Relative wall time of a run, to start the longest first: the steps, each costing the
    master's overhead plus the plant (lab9's flexible booms cost about 4 x orbit9's per step,
    scripts/bench_plant.py)."""
    return run.steps * (1.0 + (2.0 if run.arm == "lab9" else 0.5))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help=f"{QUICK_DURATION:g} s per run (for tests)")
    p.add_argument("--couplings", help="coupling schemes of systems/flexarm.toml's [couplings] (default: all)")
    p.add_argument("--arms", default="lab9,orbit9")
    p.add_argument("--scenarios", default="hold,track")
    p.add_argument("--controllers", help="controllers of the config's [controllers] (default: all)")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: the config's)")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="runs in parallel processes (default: %(default)s)")
    p.add_argument("--out", type=Path, default=REPORT)
    p.add_argument("--interval", "--csv-interval", type=float, default=SIGNAL_INTERVAL, dest="interval",
                   help=f"sample interval of the runs' signal files, s; 0: every step (default {SIGNAL_INTERVAL:g})")
    p.add_argument("--format", choices=["parquet", "csv"], default="parquet",
                   help="the runs' signal files (default %(default)s)")
    p.add_argument("--config", type=Path, default=CONFIG)
    args = p.parse_args(argv)
    from tqdm import tqdm

    config = load_config(args.config)
    schemes = couplings(config)
    chosen = args.couplings.split(",") if args.couplings else list(schemes)
    for name in chosen:
        if name not in schemes:
            print(f"experiments: coupling '{name}' is not in {args.config} (have {', '.join(schemes)})",
                  file=sys.stderr)
            return 2
    runs = []
    for name in chosen:
        for arm in args.arms.split(","):
            if arm not in config["arms"]:
                print(f"experiments: arm '{arm}' is not in {args.config}", file=sys.stderr)
                return 2
            a = config["arms"][arm]
            duration = QUICK_DURATION if args.quick else (args.duration or a["duration"])
            for scenario in args.scenarios.split(","):
                for controller in (args.controllers.split(",") if args.controllers else config["controllers"]):
                    if controller not in config["controllers"]:
                        print(f"experiments: controller '{controller}' is not in {args.config}", file=sys.stderr)
                        return 2
                    runs.append(Run(arm, scenario, controller, duration, min(a["startup"], duration), schemes[name]))
    # what cannot be run at all stops the matrix; what fails in a run is recorded with the run
    missing = [p for p in [master.FMUS / f for f in master.FMU_FILES.values()]
               + [master.ssp_file(arm, step=step) for arm, step in {(r.arm, r.coupling.system_step) for r in runs}]
               if not p.is_file()]
    if missing:
        print(f"experiments: {', '.join(map(str, missing))} does not exist (run scripts/package)", file=sys.stderr)
        return 1
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    outcomes: dict[Run, dict] = {}
    start = time.perf_counter()
    with tqdm(total=len(runs), unit="run", dynamic_ncols=True) as bar:
        def done(r: Run, outcome: dict):
            outcomes[r] = outcome
            bar.set_postfix_str(f"{r.coupling.name} {r.name} {outcome['wall']:.0f} s"
                                + ("" if outcome["metrics"]["bounded"] else " UNBOUNDED"))
            bar.update(1)

        if args.jobs <= 1:
            for run in runs:
                bar.set_description(f"{run.coupling.name} {run.name}")
                done(run, execute(config, run, out / run.coupling.name, args.interval, args.format))
        else:
            # processes, not threads: fmpy holds the GIL in each FMU call. spawn: no fork of
            # this process's threads (tqdm's monitor) and loaded libraries
            context = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
                futures = {pool.submit(execute, config, run, out / run.coupling.name, args.interval, args.format): run
                           for run in sorted(runs, key=_cost, reverse=True)}
                for f in concurrent.futures.as_completed(futures):
                    done(futures[f], f.result())
    matrix_wall = time.perf_counter() - start
    summaries: dict[str, dict] = {}
    wall: dict[str, float] = {}
    groups: dict[tuple[str, str, str], dict[str, dict]] = {}
    for run in runs:  # in the matrix's order, whatever order they finished in
        o = outcomes[run]
        key = f"{run.arm}/{run.scenario}"
        summaries.setdefault(run.coupling.name, {}).setdefault(key, {})[run.controller] = o["metrics"]
        wall[f"{run.coupling.name} {run.name}"] = o["wall"]
        groups.setdefault((run.coupling.name, run.arm, run.scenario), {})[run.controller] = o
    plots: dict[str, dict[str, list[str]]] = {}
    jobs = [(out / name, arm, scenario, schemes[name], by_controller, min(config["arms"][arm]["startup"], duration))
            for (name, arm, scenario), by_controller in groups.items()
            for duration in [next(r.duration for r in runs if r.arm == arm)]]
    if args.jobs <= 1:
        drawn = [_plots(*job) for job in jobs]
    else:
        with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            drawn = list(pool.map(_plots, *zip(*jobs)))
    for (name, arm, scenario), files in zip(groups, drawn):
        plots.setdefault(f"{arm}/{scenario}", {})[name] = files
    (out / "summary.json").write_text(json.dumps(
        {"couplings": {n: {"scheme": schemes[n].scheme, "step": schemes[n].step, "label": schemes[n].label}
                       for n in chosen},
         "runs": summaries,
         **{f"ratio_{net}_to_adaptive": {n: ratios(s, net) for n, s in summaries.items()}
            for net in NETWORK_CONTROLLERS},
         "paper": {"adaptive_peak_mm": PAPER["adaptive"], "nn_adaptive_peak_mm": PAPER["nn_adaptive"],
                   "ratio": PAPER_RATIO},
         "limits": {"error_bound_m": ERROR_BOUND, "lost_m": LOST, "chatter_hz": CHATTER_HZ},
         "wall_seconds": wall, "matrix_wall_seconds": matrix_wall, "jobs": args.jobs}, indent=2))
    table = markdown(summaries, config, schemes)
    (out / "summary.md").write_text(table)
    page = write_html(out, summaries, config, schemes, plots, wall)
    print(table)
    print(f"{len(runs)} runs in {matrix_wall:.0f} s ({args.jobs} job{'s' if args.jobs > 1 else ''}); report: {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
