"""The closed loop under the coupling schemes of issue 10 (systems/flexarm.toml [couplings]):
Gauss-Seidel and Jacobi at 1 and 2 ms, Jacobi at 0.5 ms, every FMU stepped at the
communication step and the DOB sampling at it (at 2 ms with the joint layer tuned for it,
[joint_layers."2ms"]). A co-simulation master may couple the FMUs either way, so the loop
must not depend on it: under each scheme, nn_adaptive + DOB and adaptive (DOB off) holding
the end effector (`hold`) on lab9 for 2 s and on orbit9 for 7 s (1 s and 2 s after their
start-up phases) stay bounded, its joint torques carry at most 5 % of their RMS above 20 Hz,
no joint's current sits at its limit for more than 1 % of the time after start-up, and
under Jacobi the peak end-effector errors stay within 20 % (or 0.5 mm) of those of the
coupling's Gauss-Seidel reference (the same step and joint layer).

The metrics are scripts/experiments.py's (checked on synthetic signals in
test_experiments.py); each loop runs once per module and is shared by the tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402

CONFIG = experiments.load_config()
COUPLINGS = experiments.couplings(CONFIG)
# nn_adaptive + DOB, the shipped system; adaptive alone, whose link-side rate feedback rang
# lab9's wrist gears at 75-81 Hz until the law took its rates through the velocity filter
CONTROLLERS = ("nn_adaptive", "adaptive")
SCENARIO = "hold"
# long enough to leave 1 s (lab9) and 2 s (orbit9) after the start-up phase
DURATION = {"lab9": 2.0, "orbit9": 7.0}
MAX_SHARE_ABOVE_20_HZ = 0.05
MAX_TIME_AT_LIMIT = 0.01
PEAK_RELATIVE, PEAK_ABSOLUTE_MM = 0.2, 0.5

_loops: dict[tuple[str, str, str], dict] = {}


def closed_loop(coupling: str, arm: str, controller: str) -> dict:
    """The metrics of one short run, computed once."""
    key = (coupling, arm, controller)
    if key not in _loops:
        run = experiments.Run(arm, SCENARIO, controller, DURATION[arm], CONFIG["arms"][arm]["startup"],
                              COUPLINGS[coupling])
        _, _loops[key] = experiments.measure(CONFIG, run)
    return _loops[key]


@pytest.mark.parametrize("coupling, arm, controller", [
    (c, a, law) for law in CONTROLLERS for c in COUPLINGS for a in DURATION])
def test_the_closed_loop_does_not_depend_on_the_coupling(coupling, arm, controller):
    m = closed_loop(coupling, arm, controller)
    print(f"{COUPLINGS[coupling].label}, {arm} {SCENARIO} {controller}: {experiments.describe(m)}")
    problems = []
    if not m["bounded"]:
        problems.append(f"unbounded: {m['failure']}")
    if "torque_above_20hz" not in m:
        problems.append("no samples after start-up")
    else:
        tq, cur = m["torque_above_20hz"], m["current_at_limit"]
        if not tq["worst_share"] <= MAX_SHARE_ABOVE_20_HZ:
            problems.append(f"joint {tq['worst_joint']}'s torque has {100 * tq['worst_share']:.1f} % of its RMS above"
                            f" 20 Hz (at {tq['dominant_hz']:.0f} Hz; at most {100 * MAX_SHARE_ABOVE_20_HZ:g} %)")
        if not cur["worst_fraction"] <= MAX_TIME_AT_LIMIT:
            problems.append(f"joint {cur['worst_joint']}'s current is at its limit {100 * cur['worst_fraction']:.1f} %"
                            f" of the time after start-up (at most {100 * MAX_TIME_AT_LIMIT:g} %)")
    reference = COUPLINGS[coupling].reference
    if coupling != reference:
        gs = closed_loop(reference, arm, controller)
        for axis in "xyz":
            if axis not in m or axis not in gs:
                problems.append(f"peak {axis}: no run to compare")
                continue
            ours, theirs = m[axis]["peak"], gs[axis]["peak"]
            if not abs(ours - theirs) <= max(PEAK_RELATIVE * theirs, PEAK_ABSOLUTE_MM):
                problems.append(f"peak {axis} error {ours:.2f} mm against {theirs:.2f} mm under"
                                f" {COUPLINGS[reference].label} (allowed: 20 % or 0.5 mm)")
    assert not problems, f"{COUPLINGS[coupling].label}, {arm} {controller}: " + "; ".join(problems)
