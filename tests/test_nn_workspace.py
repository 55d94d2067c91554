"""Mode nn_correction away from the paper's one task (issue 12, items 1 and 2): its network maps
the rigid reference's state to the flexible correction, so the controller runs from a start
pose that is not the nominal one and on an `external` trajectory, which mode nn_adaptive (the
network of the paper's task family) refuses. Each run is the three FMUs
of the arm's SSP file in the fmpy master at 1 ms, under Gauss-Seidel and under Jacobi
(libcosim's and OMSimulator's coupling), on lab9, whose booms sag by
about 40 mm at the end effector; the measure is the peak end-effector error after the first
half second, against mode adaptive (the rigid model alone) on the same task."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import master  # noqa: E402

START_POSE = np.array([0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0])
# Inside the network's +-0.3 rad box and far from its centre (with hold's 0.1 rad null-space
# reciprocation on top).
OFF_NOMINAL = START_POSE + np.array([0.15, -0.12, 0.1, 0.15, -0.1, 0.12, -0.15, 0.1, 0.1])
STEP = 1e-3
SETTLE = 0.5
ERR = [f"controller.ee_err[{k}]" for k in (1, 2, 3)]


def peak_error(out: dict) -> float:
    err = np.linalg.norm(np.column_stack([out[name] for name in ERR]), axis=1)
    assert np.all(np.isfinite(err))
    return float(err[out["time"] > SETTLE].max())


SCHEMES = ["gauss-seidel", "jacobi"]


@pytest.mark.parametrize("scheme", SCHEMES)
def test_nn_correction_holds_from_a_start_pose_that_is_not_the_nominal_one(scheme):
    peaks = {}
    for mode in ("adaptive", "nn_correction"):
        system = master.three_fmus("lab9", mode, "hold", OFF_NOMINAL, scheme=scheme,
                                   overrides={"controller": {"null_amplitude": 0.1}})
        try:
            peaks[mode] = peak_error(system.run(3.0, STEP, ERR))
        finally:
            system.close()
    print(f"{scheme}, lab9 hold from {OFF_NOMINAL.round(3).tolist()}: peak end-effector error after {SETTLE} s,"
          f" mm: {({k: round(v * 1e3, 3) for k, v in peaks.items()})}")
    assert peaks["nn_correction"] <= 0.47 * peaks["adaptive"], peaks


def smooth_path(start: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """6 cm towards the base (lab9 starts near its reach) and 1.5 cm up and back, 4 s period,
    starting and ending at rest."""
    w = 2 * np.pi / 4.0
    offset = np.array([-0.03 * (1 - np.cos(w * t)), 0.0, 0.0075 * (1 - np.cos(2 * w * t))])
    rate = np.array([-0.03 * w * np.sin(w * t), 0.0, 0.015 * w * np.sin(2 * w * t)])
    return start + offset, rate


def run_external(mode: str, duration: float, scheme: str) -> float:
    system = master.three_fmus("lab9", mode, "external", START_POSE, scheme=scheme)
    try:
        controller = system.units["controller"]
        vr = [controller.vr[f"ee_ref_{kind}[{k}]"] for kind in ("pos", "vel") for k in (1, 2, 3)]
        start = np.array([system.get(f"plant.ee_pos[{k}]") for k in (1, 2, 3)])
        times, errors = [], []
        for _ in range(int(round(duration / STEP))):
            x, v = smooth_path(start, system.t)
            controller.slave.setReal(vr, [*x, *v])
            system.step(STEP)
            times.append(system.t)
            errors.append([system.get(name) for name in ERR])
    finally:
        system.close()
    errors = np.array(errors)
    return peak_error({"time": np.array(times), **{name: errors[:, j] for j, name in enumerate(ERR)}})


@pytest.mark.parametrize("scheme", SCHEMES)
def test_nn_correction_follows_an_external_trajectory(scheme):
    peaks = {mode: run_external(mode, 4.0, scheme) for mode in ("adaptive", "nn_correction")}
    print(f"{scheme}, lab9 external (6 cm x, 1.5 cm z, 4 s): peak end-effector error after {SETTLE} s, mm:"
          f" {({k: round(v * 1e3, 3) for k, v in peaks.items()})}")
    assert peaks["nn_correction"] <= 0.47 * peaks["adaptive"], peaks
