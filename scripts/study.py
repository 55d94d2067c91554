"""A parameter study of the closed loop (issue 15): the study file, the cases it describes,
and the run of one case through the project's master with its metrics.

A study file (TOML; the shipped ones are in systems/studies/):

    [study]
    name = "payload"            # default: the file's stem
    design = "factorial"        # factorial | lhs (Latin hypercube) | montecarlo
    samples = 16                # lhs, montecarlo: points, crossed with the lists of [system]
    seed = 1                    # of lhs, montecarlo and every distribution without its own
    timeout = 600.0             # s of wall time per case; a case past it is recorded as failed

    [system]                    # each of arm, scenario, controller, coupling: a value or a list
    arm = ["lab9", "orbit9"]
    scenario = "hold"
    controller = ["adaptive", "nn_adaptive"]   # of systems/flexarm.toml [controllers]
    coupling = "gs-1ms"                        # of systems/flexarm.toml [couplings]
    duration = { lab9 = 4.0, orbit9 = 10.0 }   # s: a number, or one per arm
    settling_band = 1.0         # mm: settled once every later sample is within it

    [parameters]                # "<plant|dob|controller>.<variable>" or "system.<name>"
    "system.payload_scale" = { range = [0.0, 2.0], count = 5 }
    "plant.modal_damping" = { values = [0.005, 0.01, 0.02] }
    "dob.qf_cutoff[*]" = { distribution = "uniform", low = 1.0, high = 3.0, seed = 4 }

    [output]
    signals = ["controller.ee_err[*]", "dob.i_cmd[*]"]   # kept per case; [*]: every index
    interval = 0.01             # s between kept samples, 0: every step

    [report]
    metrics = ["peak_x_mm", "peak_y_mm"]       # plotted against the parameters
    ratio = ["nn_adaptive", "adaptive"]        # a controller's peak error over another's

A parameter is a list (`values`), a range with a count (`range`, `count`: evenly spaced, ends
included) or a distribution (`distribution` = uniform (low, high), normal (mean, std) or
loguniform (low, high), with an optional `seed`). factorial takes every combination of lists
and ranges; lhs and montecarlo draw `samples` points, ranges as uniform distributions and
lists as equally likely levels. `[*]` sets every index of an FMU's array variable to the
value. The system's parameters act on the plant only (the controller and the joint layer
keep the nominal arm they were designed for, which is what a robustness study asks):
`system.payload_scale` (the payload's mass over the arm description's) and
`system.drive_scale.<field>` (every drive's `<field>` of the arm description scaled, e.g.
coulomb_friction, viscous_friction, joint_stiffness).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import experiments
import master

DESIGNS = ("factorial", "lhs", "montecarlo")
SYSTEM_FACTORS = ("arm", "scenario", "controller", "coupling")
SYSTEM_PARAMETERS = ("payload_scale",)
DRIVE_SCALE = "drive_scale."
ELEMENTS = ("plant", "dob", "controller")
DEFAULT_SIGNALS = ["controller.ee_err[*]", "dob.i_cmd[*]"]
DEFAULT_REPORT_METRICS = ["peak_x_mm", "peak_y_mm", "peak_z_mm", "rms_x_mm", "rms_y_mm", "settling_x_s",
                          "peak_current_ratio", "constraint_violation_max"]
AXES = ("x", "y", "z")


class StudyError(ValueError):
    """A study file that cannot be run: the message names the entry and why."""


@dataclass(frozen=True)
class Case:
    """One run of a study: the value of every factor ("system.arm", ..., and each parameter)."""

    index: int
    factors: dict = field(hash=False)
    duration: float
    startup: float
    key: str  # a hash of all that decides the case's result: resume reruns a case whose key changed

    @property
    def name(self) -> str:
        return f"{self.index:04d}"


@dataclass(frozen=True)
class Study:
    name: str
    design: str
    samples: int
    seed: int
    timeout: float
    system: dict  # arm, scenario, controller, coupling: lists; duration: by arm; settling_band
    parameters: dict  # name -> spec, in the file's order
    signals: list[str]
    interval: float
    report_metrics: list[str]
    ratio: list[str] | None
    text: str  # the file as read, kept with the results


# ----------------------------------------------------------------------------------------
# the study file


def load(path: Path, config: dict | None = None) -> Study:
    """Reads and checks a study file against the project's configuration and the FMUs'
    variables, so that a mistake is refused before any case runs."""
    text = Path(path).read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise StudyError(f"{path}: {e}") from None
    config = config or experiments.load_config()
    head, system, output, report = (data.get(k, {}) for k in ("study", "system", "output", "report"))
    design = head.get("design", "factorial")
    if design not in DESIGNS:
        raise StudyError(f"[study] design = '{design}' is not one of {', '.join(DESIGNS)}")
    study = Study(name=head.get("name", Path(path).stem), design=design, samples=int(head.get("samples", 0)),
                  seed=int(head.get("seed", 0)), timeout=float(head.get("timeout", 600.0)),
                  system=_system(system, config), parameters=dict(data.get("parameters", {})),
                  signals=list(output.get("signals", DEFAULT_SIGNALS)),
                  interval=float(output.get("interval", experiments.SIGNAL_INTERVAL)),
                  report_metrics=list(report.get("metrics", DEFAULT_REPORT_METRICS)),
                  ratio=report.get("ratio"), text=text)
    if design != "factorial" and study.samples < 1:
        raise StudyError(f"[study] design = '{design}' needs samples >= 1")
    variables = fmu_variables()
    for name, spec in study.parameters.items():
        _check_parameter(name, spec, design, variables)
    expand_signals(study.signals, variables)
    return study


def _system(system: dict, config: dict) -> dict:
    lists = {k: _as_list(system.get(k, default)) for k, default in
             (("arm", "lab9"), ("scenario", "hold"), ("controller", "nn_adaptive"), ("coupling", "gs-1ms"))}
    known = {"arm": config["arms"], "controller": config["controllers"], "coupling": config["couplings"],
             "scenario": ("hold", "track")}
    for k, values in lists.items():
        for v in values:
            if v not in known[k]:
                raise StudyError(f"[system] {k} = '{v}' is not one of {', '.join(known[k])}")
    duration = system.get("duration", {a: config["arms"][a]["duration"] for a in lists["arm"]})
    if not isinstance(duration, dict):
        duration = {a: duration for a in lists["arm"]}
    for a in lists["arm"]:
        if not float(duration.get(a, 0.0)) > 0.0:
            raise StudyError(f"[system] duration: none given for arm '{a}'")
    return {**lists, "duration": {a: float(duration[a]) for a in lists["arm"]},
            "settling_band": float(system.get("settling_band", 1.0))}


def _as_list(v) -> list:
    return list(v) if isinstance(v, list) else [v]


def fmu_variables() -> dict[str, set[str]]:
    """The variable names of each packaged FMU (its modelDescription.xml)."""
    from fmpy import read_model_description

    out = {}
    for element, file in master.FMU_FILES.items():
        path = master.FMUS / file
        if not path.is_file():
            raise StudyError(f"{path} does not exist (run scripts/package)")
        out[element] = {v.name for v in read_model_description(str(path)).modelVariables}
    return out


def _check_parameter(name: str, spec: dict, design: str, variables: dict[str, set[str]]) -> None:
    element, _, variable = name.partition(".")
    if element == "system":
        if variable not in SYSTEM_PARAMETERS and not variable.startswith(DRIVE_SCALE):
            raise StudyError(f"parameter '{name}': the system's are {', '.join(SYSTEM_PARAMETERS)} and"
                             f" {DRIVE_SCALE}<drive field>")
    elif element not in ELEMENTS:
        raise StudyError(f"parameter '{name}': '{element}' is not one of system, {', '.join(ELEMENTS)}")
    elif not _variable_names(variable, variables[element]):
        raise StudyError(f"parameter '{name}': FMU '{element}' has no variable '{variable}'")
    if not isinstance(spec, dict) or sum(k in spec for k in ("values", "range", "distribution")) != 1:
        raise StudyError(f"parameter '{name}': give exactly one of values, range (with count), distribution")
    if "range" in spec and (len(spec["range"]) != 2 or (design == "factorial" and int(spec.get("count", 0)) < 1)):
        raise StudyError(f"parameter '{name}': range = [low, high] with count >= 1")
    if "distribution" in spec:
        if design == "factorial":
            raise StudyError(f"parameter '{name}': a distribution needs design lhs or montecarlo")
        if spec["distribution"] not in _INVERSE_CDF:
            raise StudyError(f"parameter '{name}': distribution '{spec['distribution']}' is not one of"
                             f" {', '.join(_INVERSE_CDF)}")


def _variable_names(pattern: str, names: set[str]) -> list[str]:
    """The variables a parameter or signal names: itself, or with `[*]` every index of the
    array, in index order."""
    if not pattern.endswith("[*]"):
        return [pattern] if pattern in names else []
    stem = re.escape(pattern[:-3])
    found = [(int(m.group(1)), n) for n in names if (m := re.fullmatch(stem + r"\[(\d+)\]", n))]
    return [n for _, n in sorted(found)]


def expand_signals(signals: list[str], variables: dict[str, set[str]]) -> list[str]:
    """The kept signals as "element.variable" names, `[*]` expanded."""
    out = []
    for s in signals:
        element, _, variable = s.partition(".")
        names = _variable_names(variable, variables.get(element, set()))
        if not names:
            raise StudyError(f"[output] signals: '{s}' names no variable of an FMU")
        out += [f"{element}.{n}" for n in names]
    return out


# ----------------------------------------------------------------------------------------
# the cases


def cases(study: Study, config: dict | None = None) -> list[Case]:
    """Every case of the study: the lists of [system] crossed with the design's points."""
    config = config or experiments.load_config()
    points = _points(study)
    out = []
    for combination in itertools.product(*(study.system[k] for k in SYSTEM_FACTORS)):
        system = dict(zip(SYSTEM_FACTORS, combination))
        duration = study.system["duration"][system["arm"]]
        startup = min(config["arms"][system["arm"]]["startup"], duration)
        for point in points:
            factors = {**{f"system.{k}": v for k, v in system.items()}, **point}
            key = hashlib.sha256(json.dumps([factors, duration, startup, study.system["settling_band"],
                                             study.timeout], sort_keys=True).encode()).hexdigest()[:16]
            out.append(Case(len(out), factors, duration, startup, key))
    return out


def _points(study: Study) -> list[dict]:
    names = list(study.parameters)
    if not names:
        return [{}]
    if study.design == "factorial":
        levels = [_levels(study.parameters[n]) for n in names]
        return [dict(zip(names, values)) for values in itertools.product(*levels)]
    columns = [_draw(study, i, n) for i, n in enumerate(names)]
    return [dict(zip(names, values)) for values in zip(*columns)]


def _levels(spec: dict) -> list:
    if "values" in spec:
        return list(spec["values"])
    low, high = (float(v) for v in spec["range"])
    return [float(v) for v in np.linspace(low, high, int(spec["count"]))]


def _draw(study: Study, index: int, name: str) -> list:
    """`study.samples` values of parameter `name`: Latin hypercube strata (one sample in each
    of n equal-probability intervals, in random order) or independent uniforms, through the
    parameter's inverse CDF. Each parameter has its own stream (its seed, or the study's
    with the parameter's position), so adding a parameter does not move the others."""
    spec = study.parameters[name]
    rng = np.random.default_rng(spec["seed"] if "seed" in spec else [study.seed, index])
    n = study.samples
    if study.design == "lhs":
        u = (rng.permutation(n) + rng.uniform(size=n)) / n
    else:
        u = rng.uniform(size=n)
    if "values" in spec:
        levels = list(spec["values"])
        return [levels[min(int(x * len(levels)), len(levels) - 1)] for x in u]
    if "range" in spec:
        spec = {"distribution": "uniform", "low": spec["range"][0], "high": spec["range"][1]}
    return [float(v) for v in _INVERSE_CDF[spec["distribution"]](u, spec)]


def _normal_ppf(u, spec):
    from scipy.stats import norm

    return norm.ppf(u, loc=float(spec["mean"]), scale=float(spec["std"]))


_INVERSE_CDF = {
    "uniform": lambda u, s: float(s["low"]) + u * (float(s["high"]) - float(s["low"])),
    "loguniform": lambda u, s: np.exp(np.log(float(s["low"])) + u * np.log(float(s["high"]) / float(s["low"]))),
    "normal": _normal_ppf,
}


# ----------------------------------------------------------------------------------------
# one case


def run_case(study: Study, case: Case) -> dict:
    """Runs one case through the project's master with its own FMU instances (in whatever
    process calls it: a Dask worker, or the serial loop) and returns its record: the
    factors, the metrics, the kept signals, the wall time. A case that fails (an FMU error,
    a lost loop, its timeout) is a record with its message, not an exception."""
    start = time.perf_counter()
    config = experiments.load_config()
    arm, coupling = case.factors["system.arm"], case.factors["system.coupling"]
    run = experiments.Run(arm, case.factors["system.scenario"], case.factors["system.controller"],
                          case.duration, case.startup, experiments.couplings(config)[coupling])
    variables = fmu_variables()
    with tempfile.TemporaryDirectory(prefix="flexarm-case-") as folder:
        overrides = case_overrides(case, variables, Path(folder))
        result, m = experiments.measure(config, run, overrides, study.timeout)
        drive = experiments.drives(arm, experiments.parameters(config, run, overrides)["dob"])
    kept = None
    if result is not None and len(result["time"]):
        names = ["time"] + expand_signals(study.signals, variables)
        kept = experiments.decimate({n: result[n] for n in names}, study.interval)
    return {"case": case.index, "key": case.key, "factors": case.factors,
            "metrics": flat_metrics(result, m, drive, study.system["settling_band"]),
            "signals": kept, "wall_s": time.perf_counter() - start}


def case_overrides(case: Case, variables: dict[str, set[str]], folder: Path) -> dict[str, dict]:
    """The start values a case changes, by element; a scaled drive field becomes a derived arm
    description written into `folder`, which the plant is given as its arm."""
    out: dict[str, dict] = {e: {} for e in ELEMENTS}
    drive_scales = {}
    arm = case.factors["system.arm"]
    for name, value in case.factors.items():
        element, _, variable = name.partition(".")
        if element in ELEMENTS:
            out[element].update({n: value for n in _variable_names(variable, variables[element])})
        elif variable == "payload_scale":
            out["plant"]["payload_mass"] = float(value) * arm_description(arm)["payload"]["mass"]
        elif variable.startswith(DRIVE_SCALE):
            drive_scales[variable[len(DRIVE_SCALE):]] = float(value)
    if drive_scales:
        out["plant"]["arm"] = str(scaled_arm(arm, drive_scales, folder))
    return {e: v for e, v in out.items() if v}


def arm_description(arm: str) -> dict:
    with (experiments.ARMS / f"{arm}.toml").open("rb") as f:
        return tomllib.load(f)


def scaled_arm(arm: str, scales: dict[str, float], folder: Path) -> Path:
    """A copy of the shipped arm's description with every drive's fields scaled."""
    import tomli_w

    description = arm_description(arm)
    for body in description["bodies"]:
        for name, scale in scales.items():
            if name not in body["drive"]:
                raise StudyError(f"system.{DRIVE_SCALE}{name}: the drives of '{arm}' have no field '{name}'")
            body["drive"][name] = float(body["drive"][name]) * scale
    path = folder / f"{arm}_scaled.toml"
    path.write_text(tomli_w.dumps(description))
    return path


# ----------------------------------------------------------------------------------------
# metrics


def flat_metrics(result: dict[str, np.ndarray] | None, m: dict, drive: experiments.Drives,
                 settling_band: float) -> dict:
    """One row of the metrics table: experiments.metrics' figures (peak and RMS end-effector
    error per axis, over the run and in the start-up phase, in mm; the worst torque share
    above 20 Hz and time at the current limit), with the settling time per axis, the peak
    current and the constraint violation. None where a figure does not exist (a case that
    never ran)."""
    row: dict = {"bounded": bool(m["bounded"]), "failure": m["failure"], "steps": int(m["steps"]),
                 "end_time_s": m.get("end_time")}
    for axis in AXES:
        a = m.get(axis, {})
        for what in ("peak", "rms", "peak_startup", "rms_startup"):
            row[f"{what}_{axis}_mm"] = a.get(what)
    row["constraint_violation_max"] = m.get("constraint_violation_max")
    row["torque_above_20hz_share"] = m.get("torque_above_20hz", {}).get("worst_share")
    row["current_at_limit_fraction"] = m.get("current_at_limit", {}).get("worst_fraction")
    ran = result is not None and len(result["time"]) > 0
    for k, axis in enumerate(AXES, start=1):
        row[f"settling_{axis}_s"] = (settling_time(result["time"], result[f"controller.ee_err[{k}]"] * 1e3,
                                                   settling_band) if ran else None)
    if ran:
        currents = np.abs(np.column_stack([result[f"dob.i_cmd[{j}]"] for j in experiments.JOINTS]))
        peaks = currents.max(axis=0)
        ratios = peaks / drive.i_max
        row["peak_current_a"] = float(peaks.max())
        row["peak_current_ratio"] = float(ratios.max())
        row["peak_current_joint"] = int(np.argmax(ratios)) + 1
    else:
        row.update(peak_current_a=None, peak_current_ratio=None, peak_current_joint=None)
    return row


def settling_time(t: np.ndarray, error: np.ndarray, band: float) -> float:
    """The time from which |error| stays within `band` to the end: 0 if it always is, NaN if
    it is outside at the last sample (not settled within the run)."""
    outside = np.flatnonzero(np.abs(error) > band)
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return float("nan")
    return float(t[outside[-1] + 1])
