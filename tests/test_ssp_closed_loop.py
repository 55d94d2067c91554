"""The shipped systems (build/systems/flexarm_<arm>.ssp) in libcosim, the second,
independent master, for the experiment's full duration (lab9 8 s, orbit9 20 s): libcosim
couples them by Jacobi at 1 ms, as most FMI masters would. The loop stays bounded in both
scenarios on both arms with the file's controller (nn_adaptive + DOB), and on lab9 the
network with the DOB reaches the paper's result against the adaptive law alone (DOB off):
a peak error ratio of at most 0.47 in x and y (`hold`) and in x (`track`, which moves in the
arm's x-z plane and leaves y at 0). The other controller and the scenario are chosen through
the start values libcosim sets (read back after the run). The metrics are
scripts/experiments.py's."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402
import master  # noqa: E402

CONFIG = experiments.load_config()
STEP = 1e-3  # the DOB's T_s in the shipped parameter sets (its default)
PAPER_RATIO = experiments.PAPER_RATIO
JOINTS = range(1, 10)
SIGNALS = {"plant": [f"tau_joint[{j}]" for j in JOINTS] + ["constraint_violation"],
           "dob": [f"i_cmd[{j}]" for j in JOINTS],
           "controller": [f"ee_err[{k}]" for k in (1, 2, 3)]}


def system_controller(arm: str) -> str:
    """The controller of `arm`'s system files: its [arms] section's, else the file's."""
    return CONFIG["arms"][arm].get("system_controller", CONFIG["system_controller"])


_runs: dict[tuple[str, str, str, float | None], dict] = {}


def libcosim_closed_loop(arm: str, scenario: str, controller: str, system_step: float | None = None) -> dict:
    """One run of the arm's system file (at `system_step`: the packager's file of that
    communication step, run at it) in libcosim, with `controller` (systems/flexarm.toml's
    mode and DOB switch) and `scenario` set as start values; its metrics, computed once."""
    key = (arm, scenario, controller, system_step)
    if key in _runs:
        return _runs[key]
    log_output_level(CosimLogLevel.ERROR)
    law = CONFIG["controllers"][controller]
    step = STEP if system_step is None else system_step
    ssp = master.ssp_file(arm, step=system_step)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {e: {v.name.decode(): v.reference for v in execution.slave_variables(index[e])} for e in SIGNALS}
    # the String and its Integer code both: the file sets both, and a String beside another
    # code is a contradiction the controller refuses
    mode_code = ["pid", "adaptive", "nn_adaptive", "nn_correction"].index(law["mode"]) + 1
    scenario_code = ["hold", "track", "external"].index(scenario) + 1
    for name, text, code in [("mode", law["mode"], mode_code), ("scenario", scenario, scenario_code)]:
        assert execution.string_initial_value(index["controller"], refs["controller"][name], text)
        assert execution.integer_initial_value(index["controller"], refs["controller"][f"{name}_code"], code)
    assert execution.boolean_initial_value(index["dob"], refs["dob"]["enable_dob"], bool(law["enable_dob"]))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    duration = CONFIG["arms"][arm]["duration"]
    n = int(round(duration / step))
    rows, failure = [], None
    for k in range(n):
        if not execution.step(1):
            failure = f"libcosim: the step at t = {k * step:g} s failed"
            break
        row = []
        for element, names in SIGNALS.items():
            row += observer.last_real_values(index[element], [refs[element][v] for v in names])
        rows.append(row)
    # the start values took effect
    assert observer.last_string_values(index["controller"], [refs["controller"]["mode"]]) == [law["mode"].encode()]
    assert observer.last_string_values(index["controller"], [refs["controller"]["scenario"]]) == [scenario.encode()]
    names = [f"{e}.{v}" for e, vs in SIGNALS.items() for v in vs]
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    result = {"time": step * np.arange(1, len(rows) + 1), **{name: data[:, j] for j, name in enumerate(names)}}
    dob = master.parameters_from_ssp(ssp)["dob"]
    m = experiments.metrics(result, CONFIG["arms"][arm]["startup"], step,
                            experiments.drives(arm, dob), failure)
    _runs[key] = m
    return m


@pytest.mark.parametrize("scenario", ["hold", "track"])
@pytest.mark.parametrize("arm", list(CONFIG["arms"]))
def test_libcosim_runs_the_shipped_system_bounded_for_the_whole_experiment(arm, scenario):
    controller = system_controller(arm)
    m = libcosim_closed_loop(arm, scenario, controller)
    print(f"libcosim, {arm} {scenario} {controller}: {experiments.describe(m)}")
    assert m["bounded"], f"{arm} {scenario}: {experiments.describe(m)}"


@pytest.mark.parametrize("scenario, axes", [("hold", "xy"), ("track", "x")])
def test_libcosim_lab9_reaches_the_papers_ratio(scenario, axes):
    network, adaptive = (libcosim_closed_loop("lab9", scenario, c) for c in ("nn_adaptive", "adaptive"))
    print(f"libcosim, lab9 {scenario}: nn_adaptive {experiments.describe(network)}; adaptive {experiments.describe(adaptive)}")
    assert network["bounded"] and adaptive["bounded"], \
        f"nn_adaptive: {experiments.describe(network)}; adaptive: {experiments.describe(adaptive)}"
    for axis in axes:
        ratio = network[axis]["peak"] / adaptive[axis]["peak"]
        print(f"  ratio {axis}: {ratio:.2f} ({network[axis]['peak']:.2f} against {adaptive[axis]['peak']:.2f} mm)")
        assert ratio <= PAPER_RATIO, (f"lab9 {scenario}: peak {axis} error ratio {ratio:.2f}"
                                      f" ({network[axis]['peak']:.2f} against {adaptive[axis]['peak']:.2f} mm)"
                                      f" above the paper's {PAPER_RATIO}")


@pytest.mark.parametrize("scenario", ["hold", "track"])
@pytest.mark.parametrize("arm", list(CONFIG["arms"]))
def test_libcosim_runs_the_2ms_system_file_bounded_and_as_the_fmpy_masters_jacobi_matrix(arm, scenario):
    """flexarm_<arm>_2ms.ssp at its 2 ms step for the whole experiment, with the file's
    controller: bounded, smooth (the 20 Hz metric of issue 10), and with the peak errors of
    the experiment matrix's Jacobi 2 ms run (the fmpy master, the same start values) to
    1e-8 relative: two Jacobi masters of the same FMUs at the same step compute the same
    loop (measured: 6e-10 at most, the rounding of 4000 steps; test_ssp.py asks 1e-9 of
    200 steps)."""
    controller = system_controller(arm)
    m = libcosim_closed_loop(arm, scenario, controller, 2e-3)
    print(f"libcosim 2 ms, {arm} {scenario} {controller}: {experiments.describe(m)}")
    assert m["bounded"], f"{arm} {scenario}: {experiments.describe(m)}"
    assert m["torque_above_20hz"]["worst_share"] <= 0.05, experiments.describe(m)
    coupling = experiments.couplings(CONFIG)["jacobi-2ms"]
    run = experiments.Run(arm, scenario, controller, CONFIG["arms"][arm]["duration"],
                          CONFIG["arms"][arm]["startup"], coupling)
    _, theirs = experiments.measure(CONFIG, run)
    for axis in "xyz":
        ours, fmpy = m[axis]["peak"], theirs[axis]["peak"]
        assert abs(ours - fmpy) <= 1e-8 * fmpy, f"peak {axis}: libcosim {ours!r} mm, fmpy master {fmpy!r} mm"


@pytest.mark.parametrize("scenario", ["hold", "track"])
def test_libcosim_runs_nn_correction_as_the_fmpy_masters_jacobi_matrix(scenario):
    """Mode nn_correction in the second master: lab9's shipped 1 ms system file with the mode
    set as a start value (String and code) runs the whole experiment in libcosim with the
    peak errors of the matrix's Jacobi 1 ms run in the fmpy master to 1e-8 of the run's
    largest peak (measured: 1.3e-9 at most, on `track`'s out-of-plane y, 0.37 mm, where the
    two masters part by 4e-9 mm; 1.5e-11 at most on the other axes)."""
    m = libcosim_closed_loop("lab9", scenario, "nn_correction")
    print(f"libcosim, lab9 {scenario} nn_correction: {experiments.describe(m)}")
    assert m["bounded"], experiments.describe(m)
    coupling = experiments.couplings(CONFIG)["jacobi-1ms"]
    run = experiments.Run("lab9", scenario, "nn_correction", CONFIG["arms"]["lab9"]["duration"],
                          CONFIG["arms"]["lab9"]["startup"], coupling)
    _, theirs = experiments.measure(CONFIG, run)
    scale = max(theirs[axis]["peak"] for axis in "xyz")
    for axis in "xyz":
        ours, fmpy = m[axis]["peak"], theirs[axis]["peak"]
        print(f"  peak {axis}: libcosim {ours!r}, fmpy {fmpy!r}, apart {abs(ours - fmpy) / scale:.2e} of {scale:.2f} mm")
        assert abs(ours - fmpy) <= 1e-8 * scale, f"peak {axis}: libcosim {ours!r} mm, fmpy master {fmpy!r} mm"
