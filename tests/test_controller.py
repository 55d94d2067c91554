"""The nn_adaptive_ctrl FMU (modes pid and adaptive so far): a valid modelDescription, the
refusals of unknown or unavailable modes and bad gains, and the reference generator's
hold scenario keeping the end effector of its own rigid model still while the joints
reciprocate in the null space."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pinocchio as pin
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parent.parent
FMU = Path(os.environ.get("FLEXARM_FMUS", ROOT / "build" / "fmus")) / "nn_adaptive_ctrl.fmu"


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    assert FMU.is_file(), f"{FMU} missing: run scripts/package"
    return fmpy.extract(str(FMU), unzipdir=str(tmp_path_factory.mktemp("ctrl")))


@pytest.fixture(scope="module")
def md():
    return fmpy.read_model_description(str(FMU))


def slave(unzipped, md, **strings):
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="nn_adaptive_ctrl", instanceName="ctl")
    s.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    for name, value in strings.items():
        s.setString([vr[name]], [value])
    return s, vr


def test_model_description_is_valid(md):
    assert validate_fmu(str(FMU)) == []
    names = {v.name for v in md.modelVariables}
    for i in range(1, 10):
        assert {f"q[{i}]", f"dq[{i}]", f"tau_ff[{i}]", f"q_ref[{i}]", f"dq_ref[{i}]"} <= names
    assert {"lyapunov", "ee_err[1]", "theta_hat[10]", "ee_ref_pos[3]", "ee_pos[3]"} <= names


@pytest.mark.parametrize("value", ["nn_adaptive", "mpc"])
def test_unavailable_modes_are_refused(unzipped, md, value):
    s, vr = slave(unzipped, md)
    with pytest.raises(FMICallException):
        s.setString([vr["mode"]], [value])
    s.freeInstance()


def test_non_positive_gain_is_refused(unzipped, md):
    s, vr = slave(unzipped, md)
    with pytest.raises(FMICallException):
        s.setReal([vr["Lambda[4]"]], [0.0])
    s.freeInstance()


def pinocchio_lab9(tmp_path):
    """lab9's rigid arm in Pinocchio, from the URDF export: an independent kinematics."""
    urdf = tmp_path / "lab9.urdf"
    binary = Path(os.environ.get("FLEXARM_HOST_BIN", ROOT / "target" / "release")) / "arm_urdf"
    subprocess.run([str(binary), "lab9", str(urdf)], check=True, capture_output=True)
    model = pin.buildModelFromUrdf(str(urdf))
    return model, model.createData(), model.getFrameId("end_effector")


def test_hold_reference_keeps_the_end_effector_still_while_the_joints_move(unzipped, md, tmp_path):
    """Fed with its own reference as the measurement (a perfect plant), the hold scenario's
    joint reference starts at the measured pose and then reciprocates visibly in the null
    space, while the end effector of that reference, computed by Pinocchio from the URDF
    export, stays within 1 mm of its start."""
    s, vr = slave(unzipped, md, scenario="hold", mode="pid")
    q0 = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0]
    q_in = [vr[f"q[{i}]"] for i in range(1, 10)]
    q_ref = [vr[f"q_ref[{i}]"] for i in range(1, 10)]
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal(q_in, q0)
    s.exitInitializationMode()
    start = np.array(s.getReal(q_ref))
    model, data, frame = pinocchio_lab9(tmp_path)
    def ee(q):
        pin.framesForwardKinematics(model, data, np.array(q))
        return data.oMf[frame].translation.copy()
    ee_start = ee(start)
    moved, drift = 0.0, 0.0
    t, h = 0.0, 1e-3
    for _ in range(1000):
        s.setReal(q_in, s.getReal(q_ref))
        s.doStep(t, h)
        t += h
        q = np.array(s.getReal(q_ref))
        moved = max(moved, float(np.abs(q - start).max()))
        drift = max(drift, float(np.linalg.norm(ee(q) - ee_start)))
    s.terminate()
    s.freeInstance()
    assert np.allclose(start, q0, atol=1e-12), "the reference starts at the measured pose"
    assert moved > 0.05, f"the null-space reciprocation moved the joints by only {moved} rad"
    assert drift < 1e-3, f"the end effector of the reference moved by {drift * 1e3:.3f} mm"
