"""The experiment matrix of DESIGN.md section 8 (scripts/experiments.py) in its --quick form:
every arm, scenario and controller for 2 s of simulated time through the fmpy master. Each
run completes, keeps the constraint violation below 1e-9 and its energy and errors finite;
the report (CSV, PNG, Markdown, JSON, HTML) is written; and a run repeated from scratch
gives bit-identical trajectories."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402
import master  # noqa: E402

CONFIG = experiments.load_config()
CONTROLLERS = list(CONFIG["controllers"])


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert experiments.main(["--quick", "--out", str(out)]) == 0
    return out


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, j] for j, name in enumerate(rows[0])}


@pytest.mark.parametrize("arm", list(CONFIG["arms"]))
@pytest.mark.parametrize("scenario", ["hold", "track"])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_each_run_completes_consistent_and_finite(quick_report, arm, scenario, controller):
    result = read_csv(quick_report / f"{arm}_{scenario}_{controller}.csv")
    assert result["time"][-1] == pytest.approx(experiments.QUICK_DURATION, abs=1e-9)
    assert len(result["time"]) == round(experiments.QUICK_DURATION / CONFIG["run"]["step"])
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
    assert set(summary["runs"]) == keys
    for runs in summary["runs"].values():
        assert set(runs) == set(CONTROLLERS)
    if "nn_adaptive" in CONTROLLERS:
        assert set(summary["ratio_nn_adaptive_to_adaptive"]) == keys
    page = (quick_report / "index.html").read_text()
    for png in sorted(quick_report.glob("*.png")):
        assert png.stat().st_size > 5000
        assert f'src="{png.name}"' in page
    assert len(list(quick_report.glob("*.png"))) == 4 * len(keys)
    assert "| lab9 | hold |" in (quick_report / "summary.md").read_text()


def test_a_run_repeated_from_scratch_is_bit_identical(quick_report):
    run = experiments.Run("lab9", "track", CONTROLLERS[-1], experiments.QUICK_DURATION, 1.0)
    again = experiments.simulate(CONFIG, run)
    first = read_csv(quick_report / f"{run.name}.csv")
    assert set(again) == set(first)
    for name in first:
        assert again[name].tobytes() == first[name].tobytes(), f"{name} differs between two runs"


def test_an_unknown_controller_is_refused(capsys):
    assert experiments.main(["--quick", "--controllers", "lqr", "--out", "/tmp/unused-report"]) == 2
    assert "controller 'lqr'" in capsys.readouterr().err


def test_a_missing_fmu_is_reported_without_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(master, "FMUS", tmp_path)
    code = experiments.main(["--quick", "--arms", "lab9", "--scenarios", "hold", "--controllers", "pid",
                             "--out", str(tmp_path / "r")])
    assert code == 1
    assert "does not exist" in capsys.readouterr().err
