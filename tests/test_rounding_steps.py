"""Rounding-tolerant communication steps (issue #10), on the three packaged FMUs through
fmpy's ``FMU2Slave``.

A master that accumulates its time (``t += h``) is not at 10 s after 10^4 steps of 1 ms:
IEEE 754 arithmetic gives t = 9.999999999999897, and such a master (OMSimulator 3.0, see
../shared/tools/README.md) ends with ``fmi2DoStep(9.999999999999897, 1.03e-13)``. The layer
(fmi/fmi2, ROUNDING_STEP_FRACTION) completes a step of at most 1e-9 of the FMU's
communication step without the model: fmi2OK, the FMU's time becomes the master's t + h, and
nothing else changes. Steps within 1e-9 (relative) of the nominal one are ordinary steps,
also for joint_dob, which only runs whole samples.
"""

from __future__ import annotations

import ctypes as C
import shutil

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave, fmi2LastSuccessfulTime

from support.paths import packaged_fmu

H = 1e-3
STOP = 10.0
FMUS = ["flex_arm_plant", "joint_dob", "nn_adaptive_ctrl"]


class Slave:
    """One instance of a packaged FMU with the values of its outputs at hand."""

    def __init__(self, name: str, folder, start: dict[str, float | bool] | None = None):
        path = packaged_fmu(f"{name}.fmu")
        # A folder of its own: extracting over a loaded shared library would corrupt it.
        self.unzipdir = fmpy.extract(str(path), unzipdir=str(folder))
        self.md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = [v.valueReference for v in self.md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.fmu = FMU2Slave(guid=self.md.guid, modelIdentifier=self.md.coSimulation.modelIdentifier,
                             unzipDirectory=self.unzipdir, instanceName=name)
        self.fmu.instantiate()
        self.start = start or {}

    def initialize(self, stop: float | None):
        self.fmu.setupExperiment(startTime=0.0, stopTime=stop)
        self.fmu.enterInitializationMode()
        for name, value in self.start.items():
            if isinstance(value, bool):
                self.fmu.setBoolean([self.vr[name]], [value])
            else:
                self.fmu.setReal([self.vr[name]], [value])
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> int:
        # The raw function returns the status instead of raising on it.
        return self.fmu._functions["fmi2DoStep"](self.fmu.component, t, h, 1)

    def values(self) -> bytes:
        return np.array(self.fmu.getReal(self.outputs)).tobytes()

    def time(self) -> float:
        value = C.c_double()
        status = self.fmu._functions["fmi2GetRealStatus"](self.fmu.component, fmi2LastSuccessfulTime, C.byref(value))
        assert status == 0
        return value.value

    def close(self):
        # fmi2FreeInstance is allowed in every state, fmi2Terminate not in the error state.
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


@pytest.fixture
def slaves(tmp_path):
    made: list[Slave] = []

    def make(name, start=None) -> Slave:
        s = Slave(name, tmp_path / f"{name}-{len(made)}", start)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


# joint_dob with a load, so that its outputs move and a sample more or less would show.
DOB_INPUTS = {"tau_ff[2]": 20.0, "q_ref[2]": 0.01, "tau_ff[7]": -1.0, "q_ref[7]": -0.02}


def accumulate(s: Slave, name: str, h: float, count: int) -> float:
    """`count` steps of h from 0, the time accumulated by repeated addition as a master
    does; each must return fmi2OK. Returns the accumulated time."""
    t = 0.0
    for n in range(count):
        status = s.step(t, h)
        assert status == 0, f"{name}: fmi2DoStep({t!r}, {h!r}) number {n} returned {status}"
        t += h
    return t


@pytest.mark.parametrize("name", FMUS)
def test_an_accumulating_master_reaches_the_stop_time(slaves, name):
    s = slaves(name, DOB_INPUTS if name == "joint_dob" else None)
    s.initialize(STOP)
    t = accumulate(s, name, H, 10_000)
    # What the test is about: the accumulated time is short of the stop time by rounding.
    assert t == 9.999999999999897
    h = STOP - t
    assert 0.0 < h < 1e-9 * H
    before = s.values()
    status = s.step(t, h)
    assert status == 0, f"{name}: the rounding step fmi2DoStep({t!r}, {h!r}) returned {status}"
    assert s.time() == t + h == STOP, "the FMU's time after the rounding step is not the master's t + h"
    assert s.values() == before, f"{name}: the rounding step changed the outputs"


@pytest.mark.parametrize("name", FMUS)
def test_steps_within_1e_9_of_the_nominal_step_are_steps(slaves, name):
    h = H * (1.0 + 1e-10)
    s = slaves(name, DOB_INPUTS if name == "joint_dob" else None)
    s.initialize(None)
    t = accumulate(s, name, h, 1000)
    if name == "joint_dob":
        # Each such step is one sample: the run equals the one with exact 1 ms steps bit for bit.
        exact = slaves(name, DOB_INPUTS)
        exact.initialize(None)
        for n in range(1000):
            assert exact.step(n * H, H) == 0
        assert s.values() == exact.values()
        assert np.abs(np.frombuffer(s.values())).max() > 0.1, "the DOB's outputs did not move"


@pytest.mark.parametrize("name", ["flex_arm_plant", "nn_adaptive_ctrl"])
def test_a_step_just_above_rounding_is_taken_by_the_model(slaves, name):
    """10 ps after 1 ms steps: ten times the layer's threshold, so the model takes it, and
    neither the plant's integrator nor the controller's laws may fail or blow up on it. The
    plant's state moves by 10 ps of motion; the controller's outputs are its law evaluated
    at the step's start (held measurements), so they may move by one sample's change."""
    s = slaves(name)
    s.initialize(None)
    t = 0.0
    for _ in range(10):
        assert s.step(t, H) == 0
        t += H
    before = np.frombuffer(s.values()).copy()
    assert s.step(t, 1e-11) == 0
    after = np.frombuffer(s.values())
    assert np.all(np.isfinite(after))
    assert s.time() == t + 1e-11
    assert s.step(t + 1e-11, H) == 0
    if name == "flex_arm_plant":
        scale = np.maximum(np.abs(before), 1.0)
        assert np.max(np.abs(after - before) / scale) < 1e-6, "a 10 ps step moved the plant visibly"


def test_joint_dob_treats_rounding_of_its_own_sample_time_as_no_step(slaves):
    """With T_s = 10 ms a step of 5 ps is above the layer's threshold (1e-9 of the FMU's
    1 ms default step) but below 1e-9 of T_s: the DOB runs no sample and says fmi2OK. Half a
    sample is still refused."""
    # (at a 10 ms sample the lab9 tuning keeps no margins: not what this test is about)
    s = slaves("joint_dob", {**DOB_INPUTS, "T_s": 0.01, "enforce_margins": False})
    s.initialize(None)
    t = 0.0
    for _ in range(20):
        assert s.step(t, 0.01) == 0
        t += 0.01
    before = s.values()
    assert s.step(t, 5e-12) == 0
    assert s.values() == before
    assert s.step(t + 5e-12, 0.01 * (1 - 1e-10)) == 0, "a step within 1e-9 of one sample was refused"
    assert s.values() != before
    assert s.step(s.time(), 0.005) == 3, "half a sample was accepted"
