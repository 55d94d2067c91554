"""The experiment matrix of DESIGN.md section 8 (scripts/experiments.py).

Its --quick form under the reference coupling (Gauss-Seidel, 1 ms): every arm, scenario and
controller for 2 s of simulated time through the fmpy master, in two worker processes. Each
run completes, keeps the constraint violation below 1e-9 and its energy and errors finite;
the report (Parquet, PNG, Markdown, JSON, HTML) is written; and a run repeated from scratch gives
bit-identical trajectories. A small matrix under two other couplings shows them side by side
with the DOB sampling at each step. The metrics are checked on synthetic signals whose
spectral content and time at the current limit are known exactly, and a run that fails or
diverges is recorded as unbounded instead of ending the matrix."""

from __future__ import annotations

import csv
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402
import master  # noqa: E402

CONFIG = experiments.load_config()
CONTROLLERS = list(CONFIG["controllers"])
COUPLINGS = experiments.couplings(CONFIG)
REFERENCE = COUPLINGS["gs-1ms"]


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert experiments.main(["--quick", "--couplings", REFERENCE.name, "--jobs", "2", "--out", str(out),
                            "--interval", "0"]) == 0
    return out


def read_signals(path: Path) -> dict[str, np.ndarray]:
    """A run's signal file, Parquet (the default) or CSV (--format csv)."""
    if path.suffix == ".parquet":
        return experiments.read_parquet(path)
    with path.open() as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, j] for j, name in enumerate(rows[0])}


def test_the_couplings_of_the_issue_are_configured():
    """Issue 10: Gauss-Seidel at 1 ms (the reference, first) and Jacobi at 1, 2 and 0.5 ms,
    with Gauss-Seidel at 2 ms as the 2 ms runs' reference. The DOB samples at the step, and
    each coupling's reference is a Gauss-Seidel one at the same step with the same joint
    layer; the runs at another step than [run] step take the packager's system file of it."""
    assert [(c.scheme, c.step) for c in COUPLINGS.values()] == [
        ("gauss-seidel", 1e-3), ("jacobi", 1e-3), ("gauss-seidel", 2e-3), ("jacobi", 2e-3), ("jacobi", 5e-4)]
    for name, c in COUPLINGS.items():
        reference = COUPLINGS[c.reference]
        toml, toml_reference = CONFIG["couplings"][name], CONFIG["couplings"][c.reference]
        assert toml["dob_sample_time"] == c.step
        assert reference.scheme == "gauss-seidel"
        assert toml.get("joint_layer") == toml_reference.get("joint_layer") and reference.step == c.step \
            or c.reference == "gs-1ms" and "joint_layer" not in toml
        assert c.system_step == (None if c.step == CONFIG["run"]["step"] else c.step)


def test_a_run_at_another_step_takes_the_dob_and_its_joint_layer_from_that_steps_system_file():
    """The 2 ms runs' DOB: T_s = 2 ms and lab9's joint layer replaced, name by name, by
    [joint_layers."2ms".lab9], as the packager wrote flexarm_lab9_2ms.ssp (checked here
    against systems/flexarm.toml itself); orbit9, which has no 2 ms tuning, keeps its own."""
    coupling = COUPLINGS["jacobi-2ms"]
    layer = CONFIG["joint_layers"][CONFIG["couplings"]["jacobi-2ms"]["joint_layer"]]
    for arm in ("lab9", "orbit9"):
        dob = experiments.parameters(CONFIG, experiments.Run(arm, "hold", "nn_adaptive", 1.0, 1.0, coupling))["dob"]
        assert dob["T_s"] == 2e-3
        expected = {**CONFIG["arms"][arm]["joint_layer"], **layer.get(arm, {})}
        for name, value in expected.items():
            each = value if isinstance(value, list) else [value] * 9
            assert [dob[f"{name}[{j}]"] for j in range(1, 10)] == each, (arm, name)
        plain = experiments.parameters(CONFIG, experiments.Run(arm, "hold", "nn_adaptive", 1.0, 1.0,
                                                                COUPLINGS["gs-1ms"]))["dob"]
        changed = {k for k in dob if dob[k] != plain.get(k)}
        assert changed == {"T_s"} | {f"{n}[{j}]" for n in layer.get(arm, {}) for j in range(1, 10)
                                     if dob[f"{n}[{j}]"] != plain[f"{n}[{j}]"]}, (arm, changed)
    assert layer["lab9"] and "orbit9" not in layer


def test_a_coupling_naming_an_unknown_reference_is_refused():
    config = {**CONFIG, "couplings": {**CONFIG["couplings"], "jacobi-2ms": {**CONFIG["couplings"]["jacobi-2ms"],
                                                                          "reference": "gs-3ms"}}}
    with pytest.raises(ValueError, match="its reference 'gs-3ms' is not a coupling"):
        experiments.couplings(config)


@pytest.mark.parametrize("arm", list(CONFIG["arms"]))
@pytest.mark.parametrize("scenario", ["hold", "track"])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_each_run_completes_consistent_and_finite(quick_report, arm, scenario, controller):
    result = read_signals(quick_report / REFERENCE.name / f"{arm}_{scenario}_{controller}.parquet")
    assert result["time"][-1] == pytest.approx(experiments.QUICK_DURATION, abs=1e-9)
    assert len(result["time"]) == round(experiments.QUICK_DURATION / REFERENCE.step)
    violation = result["plant.constraint_violation"].max()
    assert violation < 1e-9, f"constraint violation {violation:.2e}"
    for name, values in result.items():
        assert np.all(np.isfinite(values)), f"{name} is not finite"
    e = np.abs(np.column_stack([result[f"controller.ee_err[{k}]"] for k in (1, 2, 3)]))
    # bounded: the end effector stays within 0.3 m of its reference (a diverging loop leaves it)
    assert e.max() < 0.3, f"end-effector error up to {e.max():.3f} m"
    print(f"{arm} {scenario} {controller}: peak |e| x {1e3 * e[:, 0].max():.2f} y {1e3 * e[:, 1].max():.2f}"
          f" z {1e3 * e[:, 2].max():.2f} mm, violation {violation:.1e}")


def test_the_report_is_written(quick_report):
    summary = json.loads((quick_report / "summary.json").read_text())
    keys = {f"{a}/{s}" for a in CONFIG["arms"] for s in ("hold", "track")}
    assert set(summary["runs"]) == {REFERENCE.name}
    runs = summary["runs"][REFERENCE.name]
    assert set(runs) == keys
    for by_controller in runs.values():
        assert set(by_controller) == set(CONTROLLERS)
        for m in by_controller.values():
            assert m["bounded"], m["failure"]
    if "nn_adaptive" in CONTROLLERS:
        assert set(summary["ratio_nn_adaptive_to_adaptive"][REFERENCE.name]) == keys
    page = (quick_report / "index.html").read_text()
    pngs = sorted((quick_report / REFERENCE.name).glob("*.png"))
    for png in pngs:
        assert png.stat().st_size > 5000
        assert f'src="{REFERENCE.name}/{png.name}"' in page
    # Figs. 9-12 per arm and scenario, and the spectra where a quick run outlasts the start-up
    spectra = sum(2 for a in CONFIG["arms"].values() if a["startup"] < experiments.QUICK_DURATION)
    assert len(pngs) == 4 * len(keys) + spectra
    assert "| lab9 | hold |" in (quick_report / "summary.md").read_text()


def test_the_reported_metrics_are_those_of_the_signal_file(quick_report):
    """The summary's numbers recomputed from a run's signal file with the limits read from the arm's
    own description: the peak error, and the fraction of the time after start-up at which
    each joint's current sits at its drive's max_current."""
    summary = json.loads((quick_report / "summary.json").read_text())
    for arm in CONFIG["arms"]:
        m = summary["runs"][REFERENCE.name][f"{arm}/hold"]["nn_adaptive"]
        result = read_signals(quick_report / REFERENCE.name / f"{arm}_hold_nn_adaptive.parquet")
        assert m["y"]["peak"] == pytest.approx(1e3 * np.abs(result["controller.ee_err[2]"]).max(), rel=1e-12)
        with (ROOT / "crates" / "arm" / "arms" / f"{arm}.toml").open("rb") as f:
            i_max = [b["drive"]["max_current"] for b in tomllib.load(f)["bodies"]]
        after = result["time"] > min(CONFIG["arms"][arm]["startup"], experiments.QUICK_DURATION)
        if not after.any():  # orbit9's start-up outlasts a quick run
            assert "current_at_limit" not in m
            continue
        for j in range(1, 10):
            i = result[f"dob.i_cmd[{j}]"][after]
            assert np.abs(i).max() <= i_max[j - 1] * (1 + 1e-12), f"joint {j} beyond its limit"
            fraction = np.count_nonzero(np.abs(i) >= 0.999999 * i_max[j - 1]) / len(i)
            assert m["current_at_limit"]["fraction"][j - 1] == fraction, f"joint {j}"


def test_a_run_repeated_from_scratch_is_bit_identical(quick_report):
    run = experiments.Run("lab9", "track", CONTROLLERS[-1], experiments.QUICK_DURATION, 1.0, REFERENCE)
    again = experiments.simulate(CONFIG, run)
    first = read_signals(quick_report / REFERENCE.name / f"{run.name}.parquet")
    assert set(again) == set(first)
    for name in first:
        assert again[name].tobytes() == first[name].tobytes(), f"{name} differs between two runs"


def test_couplings_side_by_side_with_the_dob_sampling_at_the_step(tmp_path):
    """Two Jacobi couplings at 2 ms and 0.5 ms (each names the DOB's sample time, the step)
    in one report; whether the loop stays bounded is the business of test_coupling.py."""
    names = ["jacobi-2ms", "jacobi-0.5ms"]
    assert experiments.main(["--couplings", ",".join(names), "--arms", "lab9", "--scenarios", "hold",
                             "--controllers", "adaptive,nn_adaptive", "--duration", "1.5", "--jobs", "1",
                             "--out", str(tmp_path), "--interval", "0", "--format", "csv"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert list(summary["couplings"]) == names
    for name in names:
        step = COUPLINGS[name].step
        result = read_signals(tmp_path / name / "lab9_hold_nn_adaptive.csv")
        m = summary["runs"][name]["lab9/hold"]["nn_adaptive"]
        # the whole run, sampled at the coupling's step, unless the run was stopped as lost
        assert len(result["time"]) == m["steps"]
        assert np.allclose(np.diff(result["time"]), step, rtol=1e-9)
        if m["failure"] is None or "lost" not in m["failure"]:
            assert m["steps"] == round(1.5 / step)
        assert (tmp_path / name / "lab9_hold_spectra.png").stat().st_size > 5000
    table = (tmp_path / "summary.md").read_text()
    assert "| arm | scenario | controller | Jacobi 2 ms | Jacobi 0.5 ms |" in table
    assert "| arm | scenario | Jacobi 2 ms | Jacobi 0.5 ms |" in table
    page = (tmp_path / "index.html").read_text()
    assert "<h3>Jacobi 0.5 ms</h3>" in page and 'src="jacobi-0.5ms/lab9_hold_spectra.png"' in page


def test_an_unknown_controller_is_refused(capsys):
    assert experiments.main(["--quick", "--controllers", "lqr", "--out", "/tmp/unused-report"]) == 2
    assert "controller 'lqr'" in capsys.readouterr().err


def test_an_unknown_coupling_is_refused(capsys):
    assert experiments.main(["--quick", "--couplings", "jacobi-3ms", "--out", "/tmp/unused-report"]) == 2
    assert "coupling 'jacobi-3ms'" in capsys.readouterr().err


def test_a_missing_fmu_is_reported_without_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(master, "FMUS", tmp_path)
    code = experiments.main(["--quick", "--arms", "lab9", "--scenarios", "hold", "--controllers", "pid",
                             "--out", str(tmp_path / "r")])
    assert code == 1
    assert "does not exist" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------
# the metrics, on signals whose content is known exactly


@pytest.mark.parametrize("step", [1e-3, 2e-3, 5e-4])
def test_the_share_above_20_hz_of_two_sines(step):
    """A 5 Hz sine of amplitude 3 and a 30 Hz sine of amplitude 0.4 on an offset: the RMS
    above 20 Hz is 0.4/sqrt(2), the RMS about the mean sqrt(3^2 + 0.4^2)/sqrt(2)."""
    rng = np.random.default_rng(7)
    t = np.arange(round(4.0 / step)) * step
    a, b = rng.uniform(0, 2 * np.pi, 2)
    x = 12.0 + 3.0 * np.sin(2 * np.pi * 5 * t + a) + 0.4 * np.sin(2 * np.pi * 30 * t + b)
    share, dominant, band_rms = experiments.share_above(x, step)
    assert share == pytest.approx(0.4 / np.hypot(3.0, 0.4), rel=1e-9)
    assert dominant == 30.0
    assert band_rms == pytest.approx(0.4 / np.sqrt(2), rel=1e-9)


@pytest.mark.parametrize("signal_format", ["parquet", "csv"])
def test_the_signals_are_written_at_their_interval(tmp_path, signal_format):
    """Every 10th sample of a 1 ms run at a 10 ms interval, the last one at the end; Parquet
    keeps every bit."""
    t = np.arange(1, 1001) * 1e-3
    x = np.sin(t) / 3
    experiments.write_signals(tmp_path / f"run.{signal_format}", {"time": t, "x": x}, 0.01, signal_format)
    written = read_signals(tmp_path / f"run.{signal_format}")
    np.testing.assert_allclose(written["time"], t[9::10], rtol=1e-12)
    np.testing.assert_allclose(written["x"], x[9::10], rtol=1e-12)
    if signal_format == "parquet":
        assert written["x"].tobytes() == x[9::10].tobytes()


def test_the_share_is_of_no_less_than_the_floor():
    """A quiet joint: 0.01 of 5 Hz motion and a 0.002 ringing at 80 Hz. Against its own
    variation the ringing is 20 % of it; against a floor of 0.09 (1 % of a 9 N m drive) it
    is 0.002/sqrt(2)/0.09. A floor below the variation changes nothing."""
    step = 1e-3
    t = np.arange(4000) * step
    x = 0.01 * np.sin(2 * np.pi * 5 * t) + 0.002 * np.sin(2 * np.pi * 80 * t + 0.4)
    bare, _, band_rms = experiments.share_above(x, step)
    assert bare == pytest.approx(0.002 / np.hypot(0.01, 0.002), rel=1e-9)
    floored, _, _ = experiments.share_above(x, step, floor=0.09)
    assert floored == pytest.approx(0.002 / np.sqrt(2) / 0.09, rel=1e-9)
    assert band_rms == pytest.approx(0.002 / np.sqrt(2), rel=1e-9)
    assert experiments.share_above(x, step, floor=1e-4)[0] == bare


def test_slow_motion_is_not_counted_above_20_hz():
    """Torque that follows the arm's motion (0.25 and 1.3 Hz, not whole periods in the
    window) leaks less than 0.1 % into the band above 20 Hz: the window, not the cut-off,
    would otherwise decide the share."""
    step = 1e-3
    t = 1.0 + np.arange(7000) * step
    x = 40 + 10 * np.sin(2 * np.pi * 0.25 * t + 0.3) + 3 * np.sin(2 * np.pi * 1.3 * t + 1.1)
    share, _, _ = experiments.share_above(x, step)
    assert share < 1e-3


def test_the_fraction_of_time_at_the_current_limit():
    """400 of 1000 samples at +-2.5 A or within 1e-7 of it count; 1e-5 below does not."""
    limit = 2.5
    i = np.concatenate([np.full(250, limit), np.full(100, -limit), np.full(50, limit * (1 - 1e-7)),
                        np.full(300, limit * (1 - 1e-5)), np.linspace(-2.0, 2.0, 300)])
    assert experiments.fraction_at_limit(np.random.default_rng(3).permutation(i), limit) == 0.4


LAB9_DRIVES = experiments.Drives(i_max=np.array([6, 6, 6, 5, 5, 5, 3, 3, 3], dtype=float),
                                 peak_torque=np.array([96, 96, 96, 36, 36, 36, 9, 9, 9], dtype=float))


def test_the_drives_are_the_arms():
    """lab9's limits and peak torques as its description's comment states them (6, 5, 3 A;
    N K_t i_max = 96, 36, 9 N m); an i_max[k] of the parameter set overrides the drive's."""
    lab9 = experiments.drives("lab9", {})
    assert lab9.i_max.tolist() == LAB9_DRIVES.i_max.tolist()
    assert lab9.peak_torque == pytest.approx(LAB9_DRIVES.peak_torque, rel=1e-12)
    assert experiments.drives("lab9", {"i_max[4]": 2.0}).i_max[3] == 2.0
    assert experiments.drives("orbit9", {}).i_max.tolist() == [5.0] * 9


def synthetic_run(step: float, duration: float, startup: float) -> dict[str, np.ndarray]:
    """Joint 4's torque carries 30 Hz content of known share after start-up, joint 9's is
    constant up to a 30 Hz ripple of 1e-12 N m (at rest: not counted), joint 7's current sits
    at its limit for a known time (and before start-up, which must not count)."""
    t = (1 + np.arange(round(duration / step))) * step
    result = {"time": t, "plant.constraint_violation": np.full(len(t), 1e-13)}
    for k in (1, 2, 3):
        result[f"controller.ee_err[{k}]"] = 1e-3 * k * np.sin(2 * np.pi * t / 4)
    for j in range(1, 10):
        result[f"plant.tau_joint[{j}]"] = 5.0 * np.sin(2 * np.pi * 2.0 * t + j)
        result[f"dob.i_cmd[{j}]"] = 0.1 * np.sin(2 * np.pi * t / 4 + j)
    result["plant.tau_joint[4]"] += 1.0 * np.sin(2 * np.pi * 30.0 * t)
    result["plant.tau_joint[9]"] = 0.3 + 1e-12 * np.sin(2 * np.pi * 30.0 * t)
    i7 = np.zeros(len(t))
    i7[t <= startup] = -3.0  # at the limit during start-up only
    after = np.flatnonzero(t > startup)
    i7[after[: len(after) // 4]] = 3.0
    result["dob.i_cmd[7]"] = i7
    return result


def test_the_metrics_of_a_synthetic_run():
    step, duration, startup = 1e-3, 5.0, 1.0
    m = experiments.metrics(synthetic_run(step, duration, startup), startup, step, LAB9_DRIVES)
    assert m["bounded"] and m["failure"] is None
    tq = m["torque_above_20hz"]
    assert tq["worst_joint"] == 4
    assert tq["worst_share"] == pytest.approx(1.0 / np.hypot(5.0, 1.0), rel=1e-9)
    assert tq["dominant_hz"] == 30.0
    assert max(s for j, s in enumerate(tq["share"], 1) if j not in (4, 9)) < 1e-9
    assert tq["share"][8] is None  # joint 9 at rest
    cur = m["current_at_limit"]
    assert cur["worst_joint"] == 7 and cur["worst_fraction"] == 0.25
    assert m["y"]["peak"] == pytest.approx(2.0, rel=1e-6)


def test_the_peaks_of_whole_periods_after_start_up():
    """Each whole period after start-up gives the largest error component in it: a sample on
    a window's end belongs to the window it ends, start-up's errors and a period the run does
    not finish count nowhere."""
    step, duration, startup, period = 1e-3, 7.5, 1.0, 2.0
    result = synthetic_run(step, duration, startup)
    t = result["time"]
    for k in (1, 2, 3):
        result[f"controller.ee_err[{k}]"] = np.zeros(len(t))
    spikes = {0.5: (1, 9e-3), 2.0: (1, 2e-3), 3.0: (2, -2.5e-3), 4.5: (3, -3e-3), 6.2: (2, 1e-3), 7.2: (1, 8e-3)}
    for at, (k, value) in spikes.items():
        result[f"controller.ee_err[{k}]"][int(round(at / step)) - 1] = value
    m = experiments.metrics(result, startup, step, LAB9_DRIVES, period=period)
    assert m["period_peaks"] == pytest.approx([2.5, 3.0, 1.0], rel=1e-12)
    assert "period_peaks" not in experiments.metrics(result, startup, step, LAB9_DRIVES)
    assert experiments.metrics(result, startup, step, LAB9_DRIVES, period=10.0)["period_peaks"] == []


def test_an_error_beyond_the_bound_makes_a_run_unbounded():
    step, duration, startup = 1e-3, 3.0, 1.0
    result = synthetic_run(step, duration, startup)
    result["controller.ee_err[3]"][2500] = 0.30
    result["controller.ee_err[1]"][2700] = -0.45
    m = experiments.metrics(result, startup, step, LAB9_DRIVES)
    assert not m["bounded"]
    assert m["failure"] == "end-effector error z passed 300 mm at t = 2.501 s (peak 450 mm)"


def test_a_failed_and_a_lost_run_are_recorded_not_raised(tmp_path, monkeypatch):
    """An FMU that fails its first step (a DOB sample time that does not divide the step) and
    a loop declared lost (at 0.1 mm of error) are recorded as unbounded with their messages;
    the matrix goes on and writes its report."""
    original = experiments.parameters

    def parameters(config, run, overrides=None):
        values = original(config, run, overrides)
        if run.controller == "pid":
            values["dob"]["T_s"] = 3e-4
        return values

    monkeypatch.setattr(experiments, "parameters", parameters)
    monkeypatch.setattr(experiments, "LOST", 1e-4)
    assert experiments.main(["--couplings", "gs-1ms", "--arms", "lab9", "--scenarios", "hold",
                             "--controllers", "pid,nn_adaptive", "--duration", "0.5", "--jobs", "1",
                             "--out", str(tmp_path), "--interval", "0"]) == 0
    runs = json.loads((tmp_path / "summary.json").read_text())["runs"]["gs-1ms"]["lab9/hold"]
    failed, lost = runs["pid"], runs["nn_adaptive"]
    assert not failed["bounded"] and failed["steps"] == 0
    assert "FMU 'dob'" in failed["failure"] and "not a multiple of T_s" in failed["failure"], failed["failure"]
    assert not lost["bounded"] and "the loop is lost" in lost["failure"], lost["failure"]
    assert 0 < lost["steps"] < 500
    assert len(read_signals(tmp_path / "gs-1ms" / "lab9_hold_nn_adaptive.parquet")["time"]) == lost["steps"]
    table = (tmp_path / "summary.md").read_text()
    assert "Unbounded runs:" in table and "the loop is lost" in table
