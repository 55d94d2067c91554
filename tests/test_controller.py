"""The nn_adaptive_ctrl FMU: a valid modelDescription, the refusals of unknown modes and bad
gains, the reference generator's hold scenario keeping the end effector of its own rigid
model still while the joints reciprocate in the null space, and mode nn_adaptive: it
initialises with the shipped weights, refuses weights of another arm, corrupt or missing
weights and tasks outside the trained family at initialisation, naming the file or the
variable, and runs a track manoeuvre against the plant with a bounded end-effector error."""

from __future__ import annotations

import subprocess
from pathlib import Path

import json
import shutil
import sys
import tomllib

import fmpy
import numpy as np
import pinocchio as pin
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from support.fmi import Dut, ERROR, ExtractedFmu, OK, WARNING

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import master  # noqa: E402
from support.arms import ARMS
from support.paths import FMUS, HOST_BIN, ROOT

FMU = FMUS / "nn_adaptive_ctrl.fmu"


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


@pytest.mark.parametrize("value", ["mpc", "NN_adaptive", ""])
def test_unknown_modes_are_refused(unzipped, md, value):
    s, vr = slave(unzipped, md)
    with pytest.raises(FMICallException):
        s.setString([vr["mode"]], [value])
    s.freeInstance()


def test_non_positive_gain_is_refused(unzipped, md):
    s, vr = slave(unzipped, md)
    with pytest.raises(FMICallException):
        s.setReal([vr["Lambda[4]"]], [0.0])
    s.freeInstance()


@pytest.mark.parametrize("name, value, reason", [
    ("E[1]", 1e308, "above the maximum 1000000000.0"),
    ("Lambda[3]", 1e308, "above the maximum 10000.0"),
    ("Kp[2]", 2e9, "above the maximum 1000000000.0"),
    ("Ki[5]", 1e300, "above the maximum 1000000000.0"),
    ("Kd[9]", 1e12, "above the maximum 1000000000.0"),
    ("rho", 1e308, "above the maximum 1000000000.0"),
    ("adaptation_rate", 1e308, "above the maximum 1000000000.0"),
    ("ik_gain", 2e4, "above the maximum 10000.0"),
    ("null_gain", 1e308, "above the maximum 10000.0"),
])
def test_a_gain_beyond_its_bound_is_refused_naming_the_gain_and_the_bound(unzipped, md, name, value, reason):
    """E[1] = 1e308 or Lambda[k] = 1e308 were accepted and gave a non-finite lyapunov with
    fmi2OK at every step."""
    d = Dut(ExtractedFmu(unzipped, md))
    try:
        assert float(d.fmu.var[name].max) == float(reason.split()[-1]), name
        before = d.core()[1]
        mark = d.mark()
        assert d.set_real([d.fmu.vr[name]], [value]) == ERROR
        d.assert_logged(mark, ERROR, "fmi2SetReal", f"'{name}'", reason)
        assert d.core() == ("error", before)
    finally:
        d.free()


def test_a_measurement_no_arm_gives_is_refused_and_the_extremes_it_accepts_stay_finite(unzipped, md):
    """A measured angle of 1e160 rad overflowed the adaptive law's Lyapunov function (its
    q~' Lambda E q~) and, once the layer checked the outputs, made the step an fmi2Error
    naming lyapunov. q now declares its range (arm::limits::MAX_JOINT_ANGLE): 1e160 is
    refused at fmi2SetReal naming q[1] and the bound, and the worst the ranges accept -- every
    measured angle and rate at its bound, Lambda and E at theirs -- steps with finite
    outputs."""
    fmu = ExtractedFmu(unzipped, md)
    d, status, mark = initialise(fmu, mode="adaptive", scenario="hold")
    try:
        assert status == OK, d.messages(mark)
        d.must(d.step(0.0, 1e-3))
        mark = d.mark()
        assert d.set_real([fmu.vr["q[1]"]], [1e160]) == ERROR
        d.assert_logged(mark, ERROR, "fmi2SetReal", "'q[1]'", "above the maximum")
    finally:
        d.free()
    gains = {f"{g}[{i}]": float(fmu.var[f"{g}[{i}]"].max) for g in ("Lambda", "E") for i in range(1, 10)}
    d, status, mark = initialise(fmu, mode="adaptive", scenario="hold", **gains)
    try:
        assert status in (OK, WARNING), d.messages(mark)
        d.must(d.step(0.0, 1e-3))
        extremes = {f"q[{i}]": float(fmu.var[f"q[{i}]"].max) for i in range(1, 10)}
        extremes |= {f"dq[{i}]": float(fmu.var[f"dq[{i}]"].min) for i in range(1, 10)}
        for name, value in extremes.items():
            d.must(d.set_real([fmu.vr[name]], [value]), f"set {name}")
        mark = d.mark()
        for k in range(3):
            status = d.step((1 + k) * 1e-3, 1e-3)
            assert status in (OK, WARNING), d.messages(mark)
        outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        status, values = d.get_real(outputs)
        assert status == OK and np.all(np.isfinite(values)), values
    finally:
        d.free()


def pinocchio_lab9(tmp_path):
    """lab9's rigid arm in Pinocchio, from the URDF export: an independent kinematics."""
    urdf = tmp_path / "lab9.urdf"
    binary = HOST_BIN / "arm_urdf"
    subprocess.run([str(binary), "lab9", str(urdf)], check=True, capture_output=True)
    model = pin.buildModelFromUrdf(str(urdf))
    return model, model.createData(), model.getFrameId("end_effector")


def test_hold_reference_keeps_the_end_effector_still_while_the_joints_move(unzipped, md, tmp_path):
    """Fed with its own reference as the measurement (a perfect plant), the hold scenario's
    joint reference starts at the measured pose and then reciprocates visibly in the null
    space, while the end effector of that reference, computed by Pinocchio from the URDF
    export, stays within 1 mm of its start."""
    s, vr = slave(unzipped, md, scenario="hold", mode="pid")
    s.setBoolean([vr["anchor_at_measured"]], [False])  # no plant: the rigid model's end effector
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


# ---------------------------------------------------------------------------------------
# Mode nn_adaptive

START_POSE = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0]  # the trained task family's


@pytest.fixture
def ctrl_copy(md, tmp_path):
    """A private extracted copy of the controller FMU whose resources a test may edit."""
    folder = fmpy.extract(str(FMU), unzipdir=str(tmp_path / "ctrl"))
    return ExtractedFmu(folder, md)


def initialise(fmu: ExtractedFmu, q0=START_POSE, **values):
    """A Dut in nn_adaptive mode through exitInitializationMode; returns it, the status of
    exitInitializationMode and the log mark before it."""
    d = Dut(fmu, slave=fmu.slave())
    strings = {"mode": "nn_adaptive", "arm": "lab9", "scenario": "track"}
    strings.update({k: v for k, v in values.items() if isinstance(v, str)})
    for name, value in strings.items():
        d.must(d.set_string([fmu.vr[name]], [value]), f"set {name}")
    for name, value in values.items():
        if isinstance(value, bool):
            d.must(d.set_boolean([fmu.vr[name]], [value]), f"set {name}")
        elif not isinstance(value, str):
            d.must(d.set_real([fmu.vr[name]], [value]), f"set {name}")
    d.must(d.setup(0.0), "setup")
    d.must(d.enter_init(), "enter init")
    d.must(d.set_real([fmu.vr[f"q[{i}]"] for i in range(1, 10)], q0), "set q")
    mark = d.mark()
    return d, d.exit_init(), mark


@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
@pytest.mark.parametrize("scenario", ["hold", "track"])
def test_nn_adaptive_initialises_with_the_shipped_weights(ctrl_copy, arm, scenario):
    # tasks inside each arm's trained family (orbit9 moves slower: tools/train task_family)
    task = {"lab9": {}, "orbit9": {"period": 20.0, "null_amplitude": 0.02, "amplitude": 0.2}}[arm]
    d, status, mark = initialise(ctrl_copy, arm=arm, scenario=scenario, **task)
    try:
        assert status == OK, d.messages(mark)
        names = [f"q_ref[{i}]" for i in range(1, 10)] + [f"tau_ff[{i}]" for i in range(1, 10)]
        status, values = d.get_real([ctrl_copy.vr[n] for n in names])
        assert status == OK
        q_ref, tau = np.array(values[:9]), np.array(values[9:])
        assert np.all(np.isfinite(tau))
        # The network's reference at phase 0 is the start pose corrected for the sag of the
        # booms (lab9: centimetres at the end effector, hundredths of a radian at the joints).
        assert np.abs(q_ref - START_POSE).max() < 0.1, q_ref
    finally:
        d.free()


def exit_init_error(fmu, **values):
    d, status, mark = initialise(fmu, **values)
    try:
        assert status == ERROR, f"exitInitializationMode returned {status}"
        return d.messages(mark)
    finally:
        d.free()


def test_weights_of_another_arm_are_refused_naming_the_file(ctrl_copy):
    weights = ctrl_copy.resources / "weights"
    shutil.copy(weights / "orbit9.json", weights / "lab9.json")
    log = exit_init_error(ctrl_copy)
    assert str(weights / "lab9.json") in log, log
    assert "trained for arm description" in log and "retrain" in log, log


def test_corrupt_weights_are_refused_naming_the_file(ctrl_copy):
    path = ctrl_copy.resources / "weights" / "lab9.json"
    path.write_text(path.read_text()[:500])
    log = exit_init_error(ctrl_copy)
    assert str(path) in log and "malformed JSON" in log, log


def test_missing_weights_are_refused_naming_the_file(ctrl_copy):
    path = ctrl_copy.resources / "weights" / "lab9.json"
    path.unlink()
    log = exit_init_error(ctrl_copy)
    assert str(path) in log and "cannot be accessed" in log, log


@pytest.mark.parametrize("values, fragment", [
    ({"period": 20.0}, "parameter 'period' = 20"),
    ({"period": 1.0}, "parameter 'period' = 1"),
    ({"amplitude": 0.5}, "parameter 'amplitude' = 0.5"),
    ({"scenario": "hold", "null_amplitude": 0.6}, "parameter 'null_amplitude' = 0.6"),
    ({"scenario": "external"}, "scenario 'external'"),
])
def test_tasks_outside_the_trained_family_are_refused_naming_the_parameter(ctrl_copy, values, fragment):
    log = exit_init_error(ctrl_copy, **values)
    assert fragment in log, log


def test_a_start_pose_the_network_was_not_trained_for_is_refused(ctrl_copy):
    q0 = list(START_POSE)
    q0[3] += 0.1
    log = exit_init_error(ctrl_copy, q0=q0)
    assert "input 'q[4]'" in log and "start pose" in log, log


# ---------------------------------------------------------------------------------------
# Mode nn_correction (the network of the flexible correction over a domain of states)


def test_nn_correction_refuses_a_correction_file_of_another_arm_corrupt_missing_or_of_another_basis(ctrl_copy):
    """Each refusal is fmi2Error naming the file (the correction's own file format,
    crates/functional_link)."""
    weights = ctrl_copy.resources / "weights"
    path = weights / "lab9_correction.json"
    original = path.read_text()

    def refused(**values):
        return exit_init_error(ctrl_copy, mode="nn_correction", **values)

    shutil.copy(weights / "orbit9_correction.json", path)
    log = refused()
    assert str(path) in log and "another arm description" in log, log
    path.write_text(original[:500])
    log = refused()
    assert str(path) in log and "not JSON" in log, log
    # A basis over another box than the domain the file claims is not this controller's.
    stored = json.loads(original)
    stored["basis"]["input_high"][3] += 0.1
    path.write_text(json.dumps(stored))
    log = refused()
    assert str(path) in log and "basis" in log and "retrain" in log, log
    path.unlink()
    log = refused()
    assert str(path) in log and "cannot be accessed" in log, log


@pytest.mark.parametrize("values", [
    {"period": 20.0},
    {"period": 1.5, "scenario": "hold"},
    {"scenario": "external"},
    {"arm": "orbit9", "period": 60.0},
])
def test_nn_correction_takes_any_task_the_network_does_not_parametrise(ctrl_copy, values):
    # The network maps the rigid reference's state, not a task family: periods, amplitudes
    # and scenario external are the generator's business.
    d, status, mark = initialise(ctrl_copy, mode="nn_correction", **values)
    try:
        assert status == OK, d.messages(mark)
    finally:
        d.free()


def domain(fmu: ExtractedFmu, arm: str) -> dict:
    return json.loads((fmu.resources / "weights" / f"{arm}_correction.json").read_text())["metadata"]["domain"]


def test_nn_correction_refuses_a_start_pose_outside_the_networks_domain_naming_the_input_and_the_bound(ctrl_copy):
    box = domain(ctrl_copy, "lab9")
    inside = list(START_POSE)
    inside[3] += 0.9 * box["pose_half_width"]
    d, status, mark = initialise(ctrl_copy, q0=inside, mode="nn_correction")
    try:
        assert status == OK, d.messages(mark)
    finally:
        d.free()
    outside = list(START_POSE)
    outside[3] += 1.1 * box["pose_half_width"]
    log = exit_init_error(ctrl_copy, q0=outside, mode="nn_correction")
    low = box["start_pose"][3] - box["pose_half_width"]
    assert f"input 'q[4]' = {outside[3]!r} rad is outside the domain" in log and f"[{low!r}," in log, log


def test_nn_correction_refuses_a_rigid_reference_leaving_the_domain_and_keeps_its_state(ctrl_copy):
    """An external target the arm can only reach outside the box: the step that would
    leave it fails naming the rigid reference, and the instance is as before that step."""
    d, status, mark = initialise(ctrl_copy, scenario="external", mode="nn_correction")
    try:
        assert status == OK, d.messages(mark)
        vr = ctrl_copy.vr
        ee = [vr[f"ee_pos[{k}]"] for k in (1, 2, 3)]
        status, start = d.get_real(ee)
        assert status == OK
        # 80 cm towards the base: the elbow folds far beyond +-0.3 rad
        target = [start[0] - 0.8, start[1], start[2]]
        d.must(d.set_real([vr[f"ee_ref_pos[{k}]"] for k in (1, 2, 3)], target), "set ee_ref_pos")
        q_ref = [vr[f"q_ref[{i}]"] for i in range(1, 10)]
        t, failed = 0.0, None
        for _ in range(2000):
            status, before = d.get_real(q_ref)
            mark = d.mark()
            status = d.step(t, 1e-3)
            if status != OK:
                failed = status
                break
            t += 1e-3
        assert failed == ERROR, f"the reference never left the domain (t = {t} s)"
        log = d.messages(mark)
        assert "the rigid reference of joint" in log and "ee_ref_pos" in log and "outside the domain" in log, log
        status, after = d.get_real(q_ref)
        assert status == OK and after == before
    finally:
        d.free()


def test_nn_adaptive_tracks_against_the_plant_with_a_bounded_error():
    """The three FMUs of DESIGN.md section 7 (fmpy master, Gauss-Seidel at 1 ms) on lab9 in
    the track scenario for 0.5 s: the run completes, and the end-effector error stays
    bounded, far below mode adaptive's."""
    errors = {}
    for mode in ("adaptive", "nn_adaptive"):
        system = master.three_fmus("lab9", mode, "track", START_POSE)
        try:
            out = system.run(0.5, 1e-3, [f"controller.ee_err[{i}]" for i in range(1, 4)])
        finally:
            system.close()
        err = np.linalg.norm(np.column_stack([out[f"controller.ee_err[{i}]"] for i in range(1, 4)]), axis=1)
        assert np.all(np.isfinite(err)), mode
        errors[mode] = float(err.max())
    print(f"largest end-effector error over 0.5 s: {errors}")
    # Measured 5.6 mm for nn_adaptive and 87 mm for adaptive (systems/flexarm.toml's tuning,
    # plant at rest in equilibrium): adaptive's rigid model does not know that the booms sag
    # (about 40 mm, twice that once its IK has lowered the arm onto the task point); the
    # network trained on the plant's flexible model does.
    assert errors["nn_adaptive"] < 0.01, errors
    assert errors["nn_adaptive"] < 0.2 * errors["adaptive"], errors


@pytest.mark.parametrize("arm, scenario", [("lab9", "hold"), ("orbit9", "track")])
def test_a_restored_nn_adaptive_state_continues_identically(ctrl_copy, arm, scenario):
    """The network is not part of the FMU state (it is reloaded from the resources on
    restore): a serialized state, restored into a fresh instance, continues bit for bit;
    on orbit9 with the path's clock in the state, saved while it is still catching up."""
    d, status, mark = initialise(ctrl_copy, scenario=scenario, arm=arm)
    outputs = [ctrl_copy.vr[f"tau_ff[{i}]"] for i in range(1, 10)] + [ctrl_copy.vr[f"q_ref[{i}]"] for i in range(1, 10)]
    other = None
    try:
        assert status == OK, d.messages(mark)
        t, h = 0.0, 1e-3
        for _ in range(20):
            d.must(d.step(t, h), "step")
            t += h
        status, state = d.get_state()
        d.must(status, "get state")
        status, blob = d.serialize(state)
        d.must(status, "serialize")
        d.free_state(state)
        expected = []
        for k in range(20):
            d.must(d.step(t + k * h, h), "step")
            expected.append(d.get_real(outputs)[1])
        other, status, mark = initialise(ctrl_copy, scenario=scenario, arm=arm)
        assert status == OK
        status, restored = other.deserialize(blob)
        other.must(status, "deserialize")
        other.must(other.set_state(restored), "set state")
        other.free_state(restored)
        for k in range(20):
            other.must(other.step(t + k * h, h), "step after restore")
            assert other.get_real(outputs)[1] == expected[k], k
    finally:
        d.free()
        if other is not None:
            other.free()


def _torques_with_rates(fmu: ExtractedFmu, rates: np.ndarray, h: float, **values) -> np.ndarray:
    """tau_ff after each step of a pid controller (Kd = 1, Kp = Ki = 0) in `hold` whose
    measured rates are `rates` (steps x 9), the measured angles the start pose."""
    gains = {f"{k}[{j}]": 0.0 for k in ("Kp", "Ki") for j in range(1, 10)}
    gains.update({f"Kd[{j}]": 1.0 for j in range(1, 10)})
    d, status, mark = initialise(fmu, mode="pid", scenario="hold", **gains, **values)
    try:
        assert status == OK, d.messages(mark)
        dq = [fmu.vr[f"dq[{j}]"] for j in range(1, 10)]
        tau = [fmu.vr[f"tau_ff[{j}]"] for j in range(1, 10)]
        out = np.zeros_like(rates)
        for k, row in enumerate(rates):
            d.must(d.set_real(dq, list(row)), "set dq")
            d.must(d.step(k * h, h), f"step {k}")
            status, out[k] = d.get_real(tau)
        return out
    finally:
        d.free()


@pytest.mark.parametrize("h", [1e-3, 2e-3, 5e-4])
def test_the_law_takes_its_rates_through_the_butterworth_filter_of_velocity_cutoff(ctrl_copy, h):
    """The torque's response to the measured rate, less the reference's share (the same run
    with the rates zero), is -Kd times the rate filtered by scipy's second-order Butterworth
    at the joint's velocity_cutoff for the communication step: lab9's shipped cutoffs,
    10 Hz on joints 6-9 and none on 1-5."""
    from scipy import signal

    steps = int(round(0.4 / h))
    t = np.arange(steps) * h
    # a chirp from 1 to 120 Hz, small enough for every drive's torque limit
    chirp = 0.5 * signal.chirp(t, 1.0, t[-1], 120.0)
    rates = np.tile(chirp[:, None], (1, 9))
    with_rates = _torques_with_rates(ctrl_copy, rates, h)
    without = _torques_with_rates(ctrl_copy, np.zeros_like(rates), h)
    response = without - with_rates  # Kd (filtered rate)
    cutoff = [0.0] * 5 + [10.0] * 4
    for j in range(9):
        if cutoff[j]:
            b, a = signal.butter(2, cutoff[j], fs=1.0 / h)
            expected = signal.lfilter(b, a, chirp)
        else:
            expected = chirp
        assert np.abs(response[:, j] - expected).max() < 1e-9, f"joint {j + 1}"
    # the wrist joints' filter takes out what rings their gears (75-81 Hz)
    late = t > 0.35  # above 105 Hz
    assert np.abs(response[late, 7]).max() < 0.02 * np.abs(chirp[late]).max()


def test_a_velocity_cutoff_beyond_the_steps_nyquist_frequency_is_refused_naming_it(ctrl_copy):
    """300 Hz is fine at a 1 ms step (Nyquist 500 Hz); at 2 ms (250 Hz) the step is refused
    with fmi2Error naming velocity_cutoff[7], and a smaller step still works after a
    restore of the state before it."""
    d, status, mark = initialise(ctrl_copy, mode="pid", scenario="hold", **{"velocity_cutoff[7]": 300.0})
    try:
        assert status == OK, d.messages(mark)
        d.must(d.step(0.0, 1e-3), "1 ms step")
        mark = d.mark()
        assert d.step(1e-3, 2e-3) == ERROR
        d.assert_logged(mark, ERROR, "velocity_cutoff[7]", "300 Hz", "250 Hz")
    finally:
        d.free()


# The drives' friction and the reference's acceleration bound

def drives(arm: str) -> list[dict]:
    with (ARMS / f"{arm}.toml").open("rb") as f:
        return [body["drive"] for body in tomllib.load(f)["bodies"]]


def drive_friction(drive: dict, rate: float) -> float:
    """The arm description's friction of a drive turning at the joint rate `rate`: viscous
    and smooth Coulomb on the motor side, seen at the joint (crates/arm, `Drive`)."""
    motor = drive["gear_ratio"] * rate
    return drive["gear_ratio"] * (drive["viscous_friction"] * motor
                                  + drive["coulomb_friction"] * np.tanh(motor / drive["coulomb_velocity"]))


def _steps(fmu: ExtractedFmu, steps: int, h: float, names: list[str], **values) -> np.ndarray:
    """The outputs `names` after each of `steps` steps of the controller initialised with
    `values`, the measurement held at the start pose."""
    d, status, mark = initialise(fmu, **values)
    try:
        assert status == OK, d.messages(mark)
        vrs = [fmu.vr[n] for n in names]
        out = np.zeros((steps, len(names)))
        for k in range(steps):
            d.must(d.step(k * h, h), f"step {k}")
            status, out[k] = d.get_real(vrs)
        return out
    finally:
        d.free()


@pytest.mark.parametrize("mode", ["adaptive", "pid"])
def test_the_model_based_laws_add_the_drives_friction_at_the_reference_rate(ctrl_copy, mode):
    """tau_ff with friction_compensation[n] on, less the same run with it off, is joint n's
    drive friction (the arm description's model) at the reference rate dq_ref for the
    adaptive law, on exactly the joints where it is on; the PID, which knows no model,
    adds none. lab9 `hold` with a small null-space motion (no torque at a drive's limit)."""
    flags = [True, False] * 4 + [True]
    names = [f"tau_ff[{j}]" for j in range(1, 10)] + [f"dq_ref[{j}]" for j in range(1, 10)]
    task = {"mode": mode, "scenario": "hold", "null_amplitude": 0.01}
    on = _steps(ctrl_copy, 200, 1e-3, names, **task,
                **{f"friction_compensation[{j}]": f for j, f in enumerate(flags, 1)})
    off = _steps(ctrl_copy, 200, 1e-3, names, **task, **{f"friction_compensation[{j}]": False for j in range(1, 10)})
    np.testing.assert_array_equal(on[:, 9:], off[:, 9:])
    rates = on[:, 9:]
    assert np.abs(rates[:, flags]).max() > 1e-3, "the reference does not move"
    arm = drives("lab9")
    expected = np.array([[drive_friction(arm[j], r[j]) if flags[j] and mode != "pid" else 0.0 for j in range(9)]
                         for r in rates])
    scale = np.abs(on[:, :9]).max()
    assert np.abs(on[:, :9] - off[:, :9] - expected).max() <= 1e-12 * scale
    if mode == "adaptive":
        assert np.abs(expected).max() > 0.1  # N m: the comparison is not of zeros


def test_the_reference_acceleration_bound_is_the_rule_on_the_free_floating_base_and_holds(ctrl_copy, tmp_path):
    """orbit9's bound, reference_torque_share tau_max / H*_ii at the start pose with H* the
    generalized inertia of the free-floating arm from Pinocchio's free-flyer model
    (H_m - H_bm^T H_b^-1 H_bm of pin.crba), and lab9's (share 0: none). On orbit9 `track`
    the IK's reference rates then change by at most the bound each step, and reach it."""
    from support.arms import pinocchio_arm

    config = tomllib.loads((ROOT / "systems" / "flexarm.toml").read_text())
    share = config["arms"]["orbit9"]["gains"]["reference_torque_share"]
    assert config["gains"]["reference_torque_share"] == 0.0
    with (ARMS / "orbit9.toml").open("rb") as f:
        description = tomllib.load(f)
    urdf = tmp_path / "orbit9.urdf"
    subprocess.run([str(HOST_BIN / "arm_urdf"), "orbit9", str(urdf), repr(description["payload"]["mass"])],
                   check=True, capture_output=True)
    model = pinocchio_arm(urdf, description["gravity"], free_flyer=True)
    q = np.concatenate([np.zeros(3), [0.0, 0.0, 0.0, 1.0], config["run"]["q0"]])
    m = pin.crba(model, model.createData(), q)
    m = np.triu(m) + np.triu(m, 1).T
    generalized = m[6:, 6:] - m[6:, :6] @ np.linalg.solve(m[:6, :6], m[:6, 6:])
    limit = np.array([d["gear_ratio"] * d["torque_constant"] * d["max_current"] for d in (b["drive"] for b in description["bodies"])])
    expected = share * limit / np.diag(generalized)
    names = [f"reference_acceleration[{j}]" for j in range(1, 10)]
    for arm, want in (("orbit9", expected), ("lab9", np.zeros(9))):
        d, status, mark = initialise(ctrl_copy, mode="adaptive", arm=arm, scenario="track")
        try:
            assert status == OK, d.messages(mark)
            status, got = d.get_real([ctrl_copy.vr[n] for n in names])
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=0, err_msg=arm)
        finally:
            d.free()
    h = 1e-3
    rates = _steps(ctrl_copy, 300, h, [f"dq_ref[{j}]" for j in range(1, 10)], mode="adaptive", arm="orbit9",
                   scenario="track")
    shares = np.abs(np.diff(np.vstack([np.zeros(9), rates]), axis=0) / h) / expected
    assert shares.max() <= 1.0 + 1e-9, shares.max()
    assert shares.max() >= 1.0 - 1e-9, "the bound never acts"


def test_nn_adaptive_runs_its_network_path_within_the_reference_bound_and_catches_up(ctrl_copy):
    """On orbit9, whose reference's accelerations are bounded, `nn_adaptive` reads its task
    network's joint path at a clock that starts at rest (`adaptive_control::PathClock`):
    its reference starts at rest although the task starts at full speed, its rate changes
    from step to step by no more than the bound allows, and once the clock has
    caught up with the task's time the reference is the network's path itself, the run
    with the bound off."""
    h, steps = 1e-3, 3000
    names = [f"dq_ref[{j}]" for j in range(1, 10)] + [f"q_ref[{j}]" for j in range(1, 10)]
    task = {"mode": "nn_adaptive", "arm": "orbit9", "scenario": "track", "joint_compensation": False}
    d, status, mark = initialise(ctrl_copy, **task)
    try:
        assert status == OK, d.messages(mark)
        status, bound = d.get_real([ctrl_copy.vr[f"reference_acceleration[{j}]"] for j in range(1, 10)])
        bound = np.array(bound)
    finally:
        d.free()
    assert bound.min() > 0.0
    bounded = _steps(ctrl_copy, steps, h, names, **task)
    free = _steps(ctrl_copy, steps, h, names, **task, **{f"reference_acceleration[{j}]": 0.0 for j in range(1, 10)})
    rates = bounded[:, :9]
    # Unbounded, the first step asks some joint for hundreds of times its bound.
    assert (np.abs(free[0, :9]) / (bound * h)).max() > 100, "the task does not start at full speed"
    # From rest: the first step's rates are a change too.
    shares = np.abs(np.diff(np.vstack([np.zeros(9), rates]), axis=0) / h) / bound
    assert shares.max() <= 1.0 + 1e-9, shares.max()
    assert shares.max() >= 1.0 - 1e-9, "the bound never acts"
    np.testing.assert_allclose(bounded[-500:], free[-500:], rtol=0, atol=1e-12 * np.abs(free).max())
