"""The baselines the paper's controller is compared with (issue 12, item 4): `pid` + DOB and
`adaptive` (DOB off), tuned by the rule of systems/flexarm.toml `[gains]` (the gains scale
with each joint's M_ii at the start pose; docs/design.md), stay bounded and do not oscillate
away, on both arms and in both scenarios, under Gauss-Seidel and under Jacobi (libcosim's
coupling) at 1 ms.

"No growing oscillation" is measured over whole periods of the reference: each run lasts
its start-up phase and two periods of the motion (lab9 1 + 2 x 4 s, orbit9 5 + 2 x 20 s),
and the peak end-effector error of the second period after start-up must not exceed that of
the first. A window shorter than the period would compare different phases of the motion,
not the loop at two times (scripts/experiments.py, `period_peaks`)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402

CONFIG = experiments.load_config()
COUPLINGS = experiments.couplings(CONFIG)
BASELINES = ("pid", "adaptive")
PERIODS = 2


def run_baseline(controller: str, arm: str, scenario: str, coupling: str,
                 overrides: dict[str, dict] | None = None) -> tuple[dict, list[str]]:
    """A run of start-up and PERIODS periods: its metrics and what the baselines must not
    show (unbounded, fewer whole periods than asked, a peak that grows)."""
    arm_config = CONFIG["arms"][arm]
    startup, period = arm_config["startup"], arm_config["period"]
    run = experiments.Run(arm, scenario, controller, startup + PERIODS * period, startup, COUPLINGS[coupling])
    _, m = experiments.measure(CONFIG, run, overrides)
    peaks = m.get("period_peaks", [])
    print(f"{COUPLINGS[coupling].label}, {arm} {scenario} {controller}: peak error per period after start-up"
          f" {', '.join(f'{p:.3f}' for p in peaks)} mm; {experiments.describe(m)}")
    problems = [] if m["bounded"] else [f"unbounded: {m['failure']}"]
    if len(peaks) != PERIODS:
        problems.append(f"{len(peaks)} whole periods after start-up in {run.duration} s")
    elif not peaks[-1] <= peaks[0]:
        problems.append(f"the error grows: {peaks[-1]:.3f} mm in the last period against {peaks[0]:.3f} mm"
                        " in the first after start-up")
    return m, problems


@pytest.mark.parametrize("coupling", ["gs-1ms", "jacobi-1ms"])
@pytest.mark.parametrize("scenario", ["hold", "track"])
@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
@pytest.mark.parametrize("controller", BASELINES)
def test_a_baseline_stays_bounded_and_its_error_does_not_grow(controller, arm, scenario, coupling):
    _, problems = run_baseline(controller, arm, scenario, coupling)
    assert not problems, "; ".join(problems)


def test_the_former_orbit9_pid_is_caught_growing():
    """The check against a loop known to oscillate away: orbit9's PID with the integral rate
    it had before the rule bounded it (0.5 1/s against a damping rate of 0.1 1/s: poles at
    +0.06 +- 0.21j 1/s on every rigid joint, Routh; its `track` error grew from 71 mm in the
    first 2 s to 237 mm in the last of 20 s; here 212 mm in the first period after start-up,
    315 mm in the second). The gains are set explicitly, which the rule's refusal of such an
    integral rate leaves to the user."""
    ssp = experiments.master.parameters_from_ssp(experiments.master.ssp_file("orbit9"))["controller"]
    former = {f"Ki[{n}]": 0.5 * ssp[f"Kp[{n}]"] for n in range(1, 10)}
    m, problems = run_baseline("pid", "orbit9", "track", "gs-1ms", {"controller": former})
    assert any(p.startswith("the error grows") for p in problems), \
        f"the check passes a PID with poles in the right half-plane: {experiments.describe(m)}"
