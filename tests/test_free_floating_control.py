"""The controller on orbit9's free-floating base, in the closed loop with the plant (fmpy
master, the shipped SSP configuration, 1 ms, Gauss-Seidel and Jacobi, libcosim's and
OMSimulator's coupling).

The controller predicts the base's reaction to its reference's joint motion from momentum
conservation of its rigid model (`adaptive_control::model`, outputs base_ref_pos and
base_ref_quat); the plant integrates the flexible multibody arm on its free base (the
`multibody` crate, which shares no code with the rigid model). Over 20 s of `track` and
`hold` the plant's base turns as predicted, to within the joints' tracking error of the
reference; a fixed-base model would predict no turn at all. On lab9's fixed base the
prediction stays at the origin."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import master  # noqa: E402

QUAT = [1, 2, 3, 4]


def run(arm: str, scenario: str, stop: float, scheme: str = "gauss-seidel") -> dict[str, np.ndarray]:
    system = master.three_fmus(arm, mode="adaptive", scenario=scenario, scheme=scheme)
    try:
        record = ([f"plant.base_quat[{k}]" for k in QUAT] + [f"controller.base_ref_quat[{k}]" for k in QUAT]
                  + [f"plant.base_pos[{k}]" for k in (1, 2, 3)] + [f"controller.base_ref_pos[{k}]" for k in (1, 2, 3)])
        return system.run(stop, 1e-3, record)
    finally:
        system.close()


def quaternions(r: dict, element: str, name: str) -> np.ndarray:
    return np.array([r[f"{element}.{name}[{k}]"] for k in QUAT])


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("scenario, share", [("track", 0.05), ("hold", 0.1)])
def test_the_plant_base_turns_as_the_controller_predicts(scenario, share, scheme):
    r = run("orbit9", scenario, 20.0, scheme)
    plant = quaternions(r, "plant", "base_quat")
    predicted = quaternions(r, "controller", "base_ref_quat")
    turn = 2.0 * np.arccos(np.clip(np.abs(plant[0]), 0.0, 1.0))
    apart = 2.0 * np.arccos(np.clip(np.abs(np.sum(plant * predicted, axis=0)), 0.0, 1.0))
    shift = np.array([r[f"plant.base_pos[{k}]"] for k in (1, 2, 3)])
    shift -= shift[:, :1]
    predicted_shift = np.array([r[f"controller.base_ref_pos[{k}]"] for k in (1, 2, 3)])
    print(f"\norbit9 {scenario}, {scheme}: the plant's base turns by up to {turn.max():.3e} rad, the prediction is "
          f"{apart.max():.3e} rad from it ({100 * apart.max() / turn.max():.2f} %); it shifts by up to "
          f"{np.abs(shift).max():.3e} m, the prediction {np.abs(shift - predicted_shift).max():.3e} m from it")
    # The base turns by centiradians (a 15 m arm: tens of millimetres at the end effector).
    assert turn.max() > 1e-2
    # The joints follow the reference to a few per cent of their motion (soft gains, the
    # flexible booms and joints), and the base with them.
    assert apart.max() < share * turn.max()
    assert np.abs(shift - predicted_shift).max() < share * np.abs(shift).max()


def test_on_a_fixed_base_the_prediction_stays_at_the_origin():
    r = run("lab9", "track", 0.2)
    predicted = quaternions(r, "controller", "base_ref_quat")
    assert np.all(predicted[0] == 1.0) and np.all(predicted[1:] == 0.0)
    for k in (1, 2, 3):
        assert np.all(r[f"controller.base_ref_pos[{k}]"] == 0.0)
