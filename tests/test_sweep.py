"""Parameter studies on Dask (scripts/sweep.py, scripts/study.py; issue 15).

A study of 8 cases (lab9 `hold`, two controllers x two payloads x two Coulomb frictions,
0.2 s each) gives the same metrics table, bit for bit, run serially in this process, on a
local cluster of two worker processes and on a scheduler with two workers that this test
starts on loopback. A case the FMU refuses, and one past its timeout, are recorded with
their messages while the rest completes; a study started again skips the cases it has
recorded and reruns those whose factors changed. The designs (factorial, Latin hypercube,
Monte Carlo) and the study file's checks are tested without running anything."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import study as studies  # noqa: E402
import sweep  # noqa: E402

EIGHT = """
[study]
name = "eight"
timeout = 300
[system]
arm = "lab9"
scenario = "hold"
controller = ["adaptive", "nn_adaptive"]
duration = 0.2
[parameters]
"system.payload_scale" = { range = [0.0, 2.0], count = 2 }
"system.drive_scale.coulomb_friction" = { values = [1.0, 2.0] }
[output]
signals = ["controller.ee_err[*]", "plant.q[2]"]
interval = 0.02
"""


def write_study(folder: Path, text: str, name: str = "study.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def columns(path: Path) -> dict[str, bytes | list]:
    """The metrics table without the wall time, each column as its bytes (floats: NaN equals
    NaN only if its bits do) or its values."""
    import pyarrow.parquet as pq

    table = pq.read_table(path).drop(["wall_s"])
    out = {}
    for name in table.column_names:
        values = table[name].to_numpy(zero_copy_only=False)
        out[name] = values.tobytes() if values.dtype.kind == "f" else list(values)
    return out


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    folder = tmp_path_factory.mktemp("serial")
    assert sweep.main([str(write_study(folder, EIGHT)), "--out", str(folder / "out"), "--serial"]) == 0
    return folder / "out"


@pytest.fixture(scope="module")
def loopback(tmp_path_factory):
    """A Dask scheduler and two single-threaded workers on 127.0.0.1, started as processes of
    their own (without this project on their path: the sweep puts it there) and stopped by
    their process ids."""
    folder = tmp_path_factory.mktemp("cluster")
    scheduler_file = folder / "scheduler.json"
    dask = str(Path(sys.executable).with_name("dask"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    started = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                 "--scheduler-file", str(scheduler_file)], cwd=folder, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:"), address
        for _ in range(2):
            started.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                                             "--no-dashboard"], cwd=folder, env=env,
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
        with Client(address, timeout=60) as client:
            client.shutdown()  # the scheduler and its workers, at once
    finally:
        for p in started:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_the_serial_study_writes_every_case(serial):
    rows = sweep.read_table(serial / "metrics.parquet")
    assert [r["case"] for r in rows] == list(range(8))
    assert all(r["bounded"] and r["failure"] is None and r["steps"] == 200 for r in rows)
    # each factor acts: no two cases of a controller have the same peak errors
    for controller in ("adaptive", "nn_adaptive"):
        peaks = {(r["peak_x_mm"], r["peak_y_mm"], r["peak_z_mm"]) for r in rows if r["system.controller"] == controller}
        assert len(peaks) == 4
    signals = studies.experiments.read_parquet(serial / "signals" / "0000.parquet")
    assert list(signals) == ["time", "controller.ee_err[1]", "controller.ee_err[2]", "controller.ee_err[3]",
                             "plant.q[2]"]
    np.testing.assert_allclose(signals["time"], np.arange(1, 11) * 0.02, rtol=1e-9)
    page = (serial / "index.html").read_text()
    assert page.count("<tr>") == 8 + 1 and "scatter_system_payload_scale.png" in page
    assert (serial / "boxes_system_payload_scale.png").stat().st_size > 5000
    assert (serial / "heat_system_payload_scale_system_drive_scale_coulomb_friction_peak_x_mm.png").is_file()


def test_a_local_cluster_gives_the_serial_metrics_bit_for_bit(serial, tmp_path):
    study = write_study(tmp_path, EIGHT)
    assert sweep.main([str(study), "--out", str(tmp_path / "out"), "--workers", "2", "--no-report"]) == 0
    assert columns(tmp_path / "out" / "metrics.parquet") == columns(serial / "metrics.parquet")


def test_a_loopback_scheduler_gives_the_serial_metrics_bit_for_bit(serial, loopback, tmp_path):
    study = write_study(tmp_path, EIGHT)
    assert sweep.main([str(study), "--out", str(tmp_path / "out"), "--scheduler", loopback, "--no-report"]) == 0
    assert columns(tmp_path / "out" / "metrics.parquet") == columns(serial / "metrics.parquet")
    a = studies.experiments.read_parquet(tmp_path / "out" / "signals" / "0005.parquet")
    b = studies.experiments.read_parquet(serial / "signals" / "0005.parquet")
    assert all(a[k].tobytes() == b[k].tobytes() for k in b)


def test_a_failing_case_is_recorded_and_the_rest_completes(loopback, tmp_path):
    """modal_damping = 1.5 is beyond the plant's declared maximum (0.99): the FMU refuses it."""
    study = write_study(tmp_path, """
[system]
arm = "orbit9"
duration = 0.2
[parameters]
"plant.modal_damping" = { values = [0.01, 1.5, 0.02] }
""")
    assert sweep.main([str(study), "--out", str(tmp_path / "out"), "--scheduler", loopback, "--no-report"]) == 0
    rows = sweep.read_table(tmp_path / "out" / "metrics.parquet")
    assert [r["bounded"] for r in rows] == [True, False, True]
    assert "FMU 'plant'" in rows[1]["failure"] and "modal_damping" in rows[1]["failure"], rows[1]["failure"]
    assert rows[1]["steps"] == 0 and rows[0]["steps"] == rows[2]["steps"] == 200


def test_a_case_past_its_timeout_is_recorded(tmp_path):
    study = studies.load(write_study(tmp_path, '[study]\ntimeout = 0.5\n[system]\narm = "lab9"\nduration = 5.0\n'))
    [case] = studies.cases(study)
    start = time.perf_counter()
    record = studies.run_case(study, case)
    assert time.perf_counter() - start < 4.0
    failure = record["metrics"]["failure"]
    assert failure and "timeout" in failure, failure
    assert 0 < record["metrics"]["steps"] < 5000


def test_a_study_started_again_resumes(serial, tmp_path, capsys):
    """Three records deleted (as if the study had been stopped there) are run again and the
    others are not touched; the table equals the uninterrupted study's."""
    out = tmp_path / "out"
    subprocess.run(["cp", "-r", str(serial), str(out)], check=True)
    for name in ("0001", "0004", "0007"):
        (out / "cases" / f"{name}.json").unlink()
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "cases").iterdir()}
    capsys.readouterr()
    assert sweep.main([str(write_study(tmp_path, EIGHT)), "--out", str(out), "--serial", "--no-report"]) == 0
    assert "5 of 8 cases already done, 3 to run" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in (out / "cases").iterdir() if p.name in kept} == kept
    assert sorted(p.name for p in (out / "cases").iterdir()) == [f"{i:04d}.json" for i in range(8)]
    assert columns(out / "metrics.parquet") == columns(serial / "metrics.parquet")


def test_a_changed_case_is_not_taken_from_the_records(serial, tmp_path):
    study = studies.load(write_study(tmp_path, EIGHT.replace("duration = 0.2", "duration = 0.25")))
    assert sweep.finished(serial, studies.cases(study)) == {}
    same = studies.load(write_study(tmp_path, EIGHT, "same.toml"))
    assert sorted(sweep.finished(serial, studies.cases(same))) == list(range(8))


# ----------------------------------------------------------------------------------------
# the study file and its designs


def design(tmp_path, text: str) -> list[dict]:
    return [c.factors for c in studies.cases(studies.load(write_study(tmp_path, text)))]


def test_a_factorial_design_takes_every_combination(tmp_path):
    factors = design(tmp_path, """
[system]
arm = ["lab9", "orbit9"]
[parameters]
"plant.modal_damping" = { range = [0.0, 0.02], count = 3 }
"dob.qf_cutoff[*]" = { values = [1.0, 2.0] }
""")
    assert len(factors) == 2 * 3 * 2
    assert sorted({f["plant.modal_damping"] for f in factors}) == [0.0, 0.01, 0.02]
    assert {(f["system.arm"], f["plant.modal_damping"], f["dob.qf_cutoff[*]"]) for f in factors} == {
        (a, d, q) for a in ("lab9", "orbit9") for d in (0.0, 0.01, 0.02) for q in (1.0, 2.0)}


def test_a_latin_hypercube_has_one_sample_in_every_stratum(tmp_path):
    text = """
[study]
design = "lhs"
samples = 10
seed = 3
[parameters]
"plant.modal_damping" = { range = [0.0, 0.05] }
"controller.eta" = { distribution = "loguniform", low = 0.01, high = 1.0 }
"dob.qf_cutoff[7]" = { distribution = "normal", mean = 2.0, std = 0.1, seed = 11 }
"""
    factors = design(tmp_path, text)
    damping = np.array([f["plant.modal_damping"] for f in factors])
    eta = np.array([f["controller.eta"] for f in factors])
    assert sorted(np.floor(damping / 0.005).astype(int)) == list(range(10))
    assert sorted(np.floor(10 * np.log(eta / 0.01) / np.log(100.0)).astype(int)) == list(range(10))
    from scipy.stats import norm

    strata = np.floor(10 * norm.cdf([f["dob.qf_cutoff[7]"] for f in factors], 2.0, 0.1)).astype(int)
    assert sorted(strata) == list(range(10))
    assert design(tmp_path, text) == factors  # the seed decides
    assert design(tmp_path, text.replace("seed = 3", "seed = 4")) != factors


def test_a_monte_carlo_design_draws_from_its_seed(tmp_path):
    text = """
[study]
design = "montecarlo"
samples = 200
seed = 5
[system]
controller = ["pid", "nn_adaptive"]
[parameters]
"system.payload_scale" = { distribution = "uniform", low = 0.5, high = 1.5 }
"plant.modal_damping" = { values = [0.01, 0.02] }
"""
    factors = design(tmp_path, text)
    assert len(factors) == 400
    scale = np.array([f["system.payload_scale"] for f in factors[:200]])
    assert 0.5 <= scale.min() and scale.max() <= 1.5 and abs(scale.mean() - 1.0) < 0.06
    assert {f["plant.modal_damping"] for f in factors} == {0.01, 0.02}
    assert design(tmp_path, text) == factors


def test_the_overrides_of_a_case(tmp_path):
    """[*] sets every index; payload_scale is of the arm's payload; a drive scale becomes a
    derived arm description for the plant, every drive's field scaled and nothing else."""
    import tomllib

    [case] = studies.cases(studies.load(write_study(tmp_path, """
[system]
arm = "lab9"
[parameters]
"dob.qf_cutoff[*]" = { values = [1.5] }
"system.payload_scale" = { values = [2.0] }
"system.drive_scale.coulomb_friction" = { values = [0.5] }
""")))
    overrides = studies.case_overrides(case, studies.fmu_variables(), tmp_path)
    assert overrides["dob"] == {f"qf_cutoff[{j}]": 1.5 for j in range(1, 10)}
    nominal = studies.arm_description("lab9")
    assert overrides["plant"]["payload_mass"] == 2.0 * nominal["payload"]["mass"]
    derived = tomllib.loads(Path(overrides["plant"]["arm"]).read_text())
    assert [b["drive"]["coulomb_friction"] for b in derived["bodies"]] == [
        0.5 * b["drive"]["coulomb_friction"] for b in nominal["bodies"]]
    for b in nominal["bodies"]:
        b["drive"]["coulomb_friction"] *= 0.5
    assert derived == nominal


@pytest.mark.parametrize("text, message", [
    ('[parameters]\n"plant.stiffness" = { values = [1.0] }', "has no variable 'stiffness'"),
    ('[parameters]\n"plant.modal_damping" = { distribution = "uniform", low = 0, high = 1 }',
     "needs design lhs or montecarlo"),
    ('[parameters]\n"plant.modal_damping" = { values = [1.0], range = [0, 1] }', "exactly one of"),
    ('[system]\ncontroller = "lqr"', "controller = 'lqr'"),
    ('[study]\ndesign = "sobol"', "design = 'sobol'"),
    ('[output]\nsignals = ["plant.nothing[*]"]', "names no variable"),
])
def test_a_study_file_with_a_mistake_is_refused_naming_it(tmp_path, capsys, text, message):
    assert sweep.main([str(write_study(tmp_path, text)), "--out", str(tmp_path / "out"), "--serial"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_settling_time():
    t = np.arange(1, 11) * 0.1
    assert studies.settling_time(t, np.array([5, 3, 2, 0.5, 0.2, 0.1, 0.9, 0.1, 0, 0]), 1.0) == pytest.approx(0.4)
    assert studies.settling_time(t, np.zeros(10), 1.0) == 0.0
    assert np.isnan(studies.settling_time(t, np.r_[np.zeros(9), 2.0], 1.0))
