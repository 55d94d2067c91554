"""The fmpy co-simulation master (scripts/master.py): the three FMUs wired as in DESIGN.md
section 7 run deterministically with the constraint violation below 1e-9, and the master's
error paths say what went wrong instead of raising a traceback from deep inside fmpy."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import master  # noqa: E402

Q0 = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0]
RECORD = ["plant.ee_pos[3]", "plant.constraint_violation", "controller.tau_ff[2]", "dob.i_cmd[2]"]


def run(scheme: str, seconds=0.2):
    system = master.three_fmus("lab9", "adaptive", "track", Q0, scheme=scheme)
    try:
        return system.run(seconds, 1e-3, RECORD)
    finally:
        system.close()


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_the_three_fmus_run_deterministically(scheme):
    a, b = run(scheme), run(scheme)
    for name in RECORD:
        assert np.array_equal(a[name], b[name]), f"{scheme}: {name} differs between two runs"
    assert a["plant.constraint_violation"].max() < 1e-9
    assert np.all(np.isfinite(a["controller.tau_ff[2]"]))
    assert np.abs(a["dob.i_cmd[2]"]).max() > 0.0


def test_the_schemes_differ_by_the_one_step_delay():
    """Jacobi hands every FMU the outputs of t; Gauss-Seidel hands the DOB and the plant the
    outputs their predecessors just produced: the traces must differ, slightly."""
    gs, j = run("gauss-seidel"), run("jacobi")
    assert not np.array_equal(gs["dob.i_cmd[2]"], j["dob.i_cmd[2]"])


def test_a_missing_fmu_is_named(tmp_path):
    with pytest.raises(master.MasterError, match="does not exist"):
        master.three_fmus("lab9", "adaptive", "hold", Q0, fmus=tmp_path)


def test_a_bad_connection_is_named():
    with pytest.raises(master.MasterError, match="FMU 'plant' has no variable 'q\\[10\\]'"):
        master.System({"plant": master.FMUS / "flex_arm_plant.fmu"}, [("plant.q[10]", "plant.i_cmd[1]")])


def test_an_fmu_error_mid_run_names_the_fmu_the_call_the_time_and_its_messages():
    system = master.three_fmus("lab9", "adaptive", "hold", Q0)
    try:
        system.run(0.01, 1e-3, RECORD)
        with pytest.raises(master.MasterError) as caught:
            system.step(1.5e-3)  # not a multiple of the DOB's sample time
        text = str(caught.value)
        assert "FMU 'dob'" in text and "fmi2DoStep" in text and "t = 0.01" in text, text
        assert "not a multiple of T_s" in text, text
    finally:
        system.close()
