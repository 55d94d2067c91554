"""scripts/integrator_accuracy.py (issue 11, item 2): the closed loop as shipped (the plant's
default bs3 at rtol 1e-6) follows a dopri5 run at rtol 1e-10 to 1e-5 rad and 1e-5 m, here
on the first second of two runs of the experiment matrix (the script measures all 80)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402
import integrator_accuracy  # noqa: E402


@pytest.mark.parametrize("arm, scenario, controller", [("lab9", "hold", "nn_adaptive"),
                                                       ("orbit9", "track", "adaptive")])
def test_the_shipped_closed_loop_follows_a_tight_dopri5_run(arm, scenario, controller):
    config = experiments.load_config(experiments.CONFIG)
    coupling = experiments.couplings(config)["jacobi-1ms"]
    run = experiments.Run(arm, scenario, controller, 1.0, 0.5, coupling)
    _, name, joint_error, ee_error, _, _ = integrator_accuracy.compare(run)
    assert name == f"{arm}_{scenario}_{controller}"
    assert joint_error < integrator_accuracy.BAR and ee_error < integrator_accuracy.BAR, (
        f"{name}: {joint_error:.1e} rad, {ee_error:.1e} m from the tight run")
    # The comparison sees the run: the two integrators do not agree to rounding.
    assert joint_error > 1e-13
