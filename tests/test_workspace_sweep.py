"""scripts/workspace_sweep.py (issue 12, item 5): its tasks are seeded, start inside the
correction network's domain and at rest, and its paths are what their velocities integrate
to; a short sweep runs every kind of task with both controllers and writes its report."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import workspace_sweep as ws  # noqa: E402


@pytest.mark.parametrize("arm", list(ws.PACE))
def test_tasks_are_seeded_and_start_inside_the_domain(arm):
    first, again, other = ws.tasks(arm, 9, 1), ws.tasks(arm, 9, 1), ws.tasks(arm, 9, 2)
    assert first == again and first != other
    assert {t.kind for t in first} == set(ws.KINDS)
    domain = json.loads((ROOT / "fmus/nn_adaptive_ctrl/weights" / f"{arm}_correction.json").read_text())
    box = domain["metadata"]["domain"]
    for t in first:
        offset = np.abs(np.array(t.q0) - np.array(box["start_pose"]))
        assert offset.max() <= ws.POSE_SPREAD < box["pose_half_width"]


@pytest.mark.parametrize("kind", ["line", "path"])
def test_an_external_path_starts_at_rest_and_its_velocity_is_its_derivative(kind):
    task = next(t for t in ws.tasks("lab9", 9, 3) if t.kind == kind)
    start = np.array([1.0, 0.0, 0.1])
    x0, v0 = ws.external(task, start, 0.0)
    assert np.allclose(x0, start, atol=1e-15) and np.allclose(v0, 0.0, atol=1e-15)
    assert ws.external(task, start, task.period)[0] == pytest.approx(start, abs=1e-12)
    for t in np.linspace(0.1, task.period, 7):
        h = 1e-6
        rate = (ws.external(task, start, t + h)[0] - ws.external(task, start, t - h)[0]) / (2 * h)
        assert ws.external(task, start, t)[1] == pytest.approx(rate, rel=1e-6, abs=1e-9)
    # never outwards, towards lab9's reach
    assert ws.external(task, start, task.period / 2)[0][0] <= start[0]


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_a_short_sweep_runs_every_kind_with_both_controllers(tmp_path, scheme):
    assert ws.main(["--arms", "lab9", "--tasks", "3", "--duration", "1.0", "--jobs", "2", "--scheme", scheme,
                    "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["scheme"] == scheme
    assert [r["task"]["kind"] for r in summary["rows"]] == list(ws.KINDS)
    for row in summary["rows"]:
        for controller in ws.CONTROLLERS:
            assert "peak_mm" in row[controller], row[controller]
        assert row["ratio"] is not None
    assert summary["statistics"]["lab9"]["tasks"] == 3
    assert (tmp_path / "ratios.png").stat().st_size > 5000
    assert "median ratio" in (tmp_path / "summary.md").read_text()
