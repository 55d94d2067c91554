"""The life cycle around the steps: fmi2Reset, the discarded step (stepFailed), the status
functions, fmi2Terminate, fmi2FreeInstance in every state."""

import math
import struct

import pytest

from support.fmi import DISCARD, DO_STEP_STATUS, ERROR, FATAL, LAST_SUCCESSFUL_TIME, OK, PENDING_STATUS, TERMINATED
from support.scenario import run_actions, scenario_actions


def test_version_and_platform(shared_slave):
    assert shared_slave._functions["fmi2GetVersion"]() == b"2.0"
    assert shared_slave._functions["fmi2GetTypesPlatform"]() == b"default"


# --------------------------------------------------------------------------------------
# fmi2Reset


def _drive_to(d, fmu, where):
    acts = scenario_actions(fmu)
    if where == "instantiated":
        run_actions(d, acts[:1])
    elif where == "initializationMode":
        run_actions(d, acts[:4])
    elif where == "stepComplete":
        run_actions(d, acts)
    elif where == "terminated":
        run_actions(d, acts)
        d.must(d.terminate())
    elif where == "error":
        run_actions(d, acts[:6])
        assert d.set_real([fmu.U[0]], [math.nan]) == ERROR
    elif where == "stepFailed":
        run_actions(d, acts[:6])
        d.must(d.set_real([fmu.X_MAX], [1e-3]))
        assert d.step(0.05, 0.05) == DISCARD
    elif where == "started-at-5":
        d.must(d.setup(5.0, 9.0))
        d.must(d.enter_init())
        d.must(d.exit_init())
        d.must(d.step(5.0, 0.5))
    else:
        raise ValueError(where)


@pytest.mark.parametrize(
    "where", ["instantiated", "initializationMode", "stepComplete", "terminated", "error", "stepFailed", "started-at-5"]
)
def test_reset_equals_fresh_instance(make_dut, fmu, reference, where):
    dut = make_dut()
    fresh = make_dut(name="fresh")
    _drive_to(dut, fmu, where)
    assert dut.reset() == OK, dut.messages()
    # Bit for bit the instance as fmi2Instantiate returned it: time 0, no stop time,
    # every parameter at its start value ...
    assert dut.core() == fresh.core()
    # ... and a complete run equals the reference (made on a fresh instance).
    assert run_actions(dut, scenario_actions(fmu)) == reference.records


def test_reset_twice_and_repeated_runs(dut, fmu, reference):
    for _ in range(3):
        assert run_actions(dut, scenario_actions(fmu)) == reference.records
        dut.must(dut.reset())
        dut.must(dut.reset())


def test_reset_restores_start_values_from_resource_file(dut, fmu):
    dut.must(dut.set_real([fmu.K], [4.0]))
    dut.must(dut.reset())
    dut.must(dut.setup())
    dut.must(dut.enter_init())
    assert dut.get_real([fmu.K]) == (OK, [float(fmu.var["k"].start)])
    assert dut.get_string([fmu.INTEGRATOR]) == (OK, ["exact"])
    assert dut.get_integer([fmu.SUBSTEPS]) == (OK, [1])


# --------------------------------------------------------------------------------------
# A discarded step: x would exceed x_max


def _discard_setup(d, fmu, x_max):
    """u[1] = 100, k = 0.8: x[1] rises from 1 towards 125 and crosses 50 at t = 0.628."""
    d.must(d.set_real([fmu.K, fmu.X_MAX], [0.8, x_max]))
    d.must(d.set_real([fmu.U[0]], [100.0]))
    d.must(d.setup(0.0, 2.0))
    d.must(d.enter_init())
    d.must(d.exit_init())


def _steps(d, fmu, t0_index, n, h=0.1):
    out = []
    for i in range(t0_index, t0_index + n):
        d.must(d.step(i * h, h), f"step {i}")
        out.append(d.get_real_bytes(fmu.X)[1])
    return out


def test_discarded_step_leaves_model_unchanged_and_recovers(make_dut, fmu):
    # Reference: x_max raised before the step that would fail.
    ref = make_dut(name="ref")
    _discard_setup(ref, fmu, 50.0)
    head = _steps(ref, fmu, 0, 6)
    ref.must(ref.set_real([fmu.X_MAX], [1e3]))
    tail = _steps(ref, fmu, 6, 10)

    d = make_dut(logging_on=True)
    _discard_setup(d, fmu, 50.0)
    assert _steps(d, fmu, 0, 6) == head
    saved = d.saved()
    before = d.core()
    _, x_before = d.get_real_bytes(fmu.X)

    (t_now,) = struct.unpack_from("<d", before[1], 0)  # the FMU's own time (first field)
    assert t_now == pytest.approx(0.6, abs=1e-12)

    mark = d.mark()
    assert d.step(t_now, 0.1) == DISCARD
    d.assert_logged(mark, DISCARD, "fmi2DoStep", "discarded", "x[1]", "x_max")
    state, rest = d.core()
    assert state == "stepFailed"
    assert rest == before[1], "the discarded step changed the model data or the time"
    assert d.get_real_bytes(fmu.X) == (OK, x_before)
    assert d.get_integer([fmu.STEPS]) == (OK, [6])

    # What the master may ask now.
    s, t = d.get_real_status(LAST_SUCCESSFUL_TIME)
    assert s == OK and t == pytest.approx(0.6, abs=1e-12)
    assert d.get_boolean_status(TERMINATED) == (OK, 0)
    assert d.get_status(DO_STEP_STATUS)[0] == DISCARD

    # Not allowed in stepFailed: another step or a set.
    mark = d.mark()
    assert d.step(0.6, 0.05) == ERROR
    d.assert_logged(mark, ERROR, "fmi2DoStep", "illegal call sequence", "stepFailed")
    assert d.set_real([fmu.X_MAX], [1e3]) == ERROR
    d.assert_logged(mark, ERROR, "fmi2SetReal", "illegal call sequence")
    assert d.core()[0] == "stepFailed"

    # Recovery: back to the state before the step, raise x_max, continue.
    d.must(d.set_state(saved))
    d.must(d.set_real([fmu.X_MAX], [1e3]))
    assert _steps(d, fmu, 6, 10) == tail


def test_discard_then_terminate(dut, fmu):
    _discard_setup(dut, fmu, 50.0)
    _steps(dut, fmu, 0, 6)
    assert dut.step(0.6, 0.1) == DISCARD
    dut.must(dut.terminate())
    assert dut.core()[0] == "terminated"
    s, t = dut.get_real_status(LAST_SUCCESSFUL_TIME)
    assert s == OK and t == pytest.approx(0.6, abs=1e-12)
    assert dut.get_boolean_status(TERMINATED) == (OK, 0)


def test_discard_at_first_step_reports_start_time(dut, fmu):
    dut.must(dut.set_real([fmu.U[0]], [1e9]))
    dut.must(dut.setup(2.5, None))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    assert dut.step(2.5, 1.0) == DISCARD
    assert dut.get_real_status(LAST_SUCCESSFUL_TIME) == (OK, 2.5)


# --------------------------------------------------------------------------------------
# Status functions in stepComplete


def test_status_functions_in_step_complete(dut, fmu, reference):
    acts = scenario_actions(fmu)
    before = run_actions(dut, acts[:9])
    core = dut.core()
    assert dut.get_boolean_status(TERMINATED) == (OK, 0), "fmi2Terminated is false in stepComplete"
    s, t = dut.get_real_status(LAST_SUCCESSFUL_TIME)
    assert s == OK and t == pytest.approx(0.2, abs=1e-12)
    # No asynchronous steps: fmi2DoStepStatus / fmi2PendingStatus are not available.
    assert dut.get_status(DO_STEP_STATUS)[0] == DISCARD
    assert dut.get_status(PENDING_STATUS)[0] == DISCARD
    assert dut.get_integer_status(DO_STEP_STATUS)[0] == DISCARD
    assert dut.get_string_status(PENDING_STATUS)[0] == DISCARD
    assert dut.get_real_status(DO_STEP_STATUS)[0] == DISCARD
    assert dut.get_boolean_status(LAST_SUCCESSFUL_TIME)[0] == DISCARD
    # None of this changed anything.
    assert dut.core() == core
    assert before + run_actions(dut, acts[9:]) == reference.records


# --------------------------------------------------------------------------------------
# fmi2Terminate and fmi2FreeInstance


def test_terminated_state(dut, fmu):
    run_actions(dut, scenario_actions(fmu))
    _, x = dut.get_real_bytes(fmu.X)
    dut.must(dut.terminate())
    assert dut.get_real_bytes(fmu.X) == (OK, x), "outputs stay readable after fmi2Terminate"
    for call, function in [
        (lambda: dut.step(0.6, 0.05), "fmi2DoStep"),
        (lambda: dut.set_real([fmu.U[0]], [1.0]), "fmi2SetReal"),
        (lambda: dut.terminate(), "fmi2Terminate"),
    ]:
        mark = dut.mark()
        assert call() == ERROR
        dut.assert_logged(mark, ERROR, function, "illegal call sequence", "terminated")
    assert dut.core()[0] == "terminated"


@pytest.mark.parametrize(
    "where", ["instantiated", "initializationMode", "stepComplete", "terminated", "error", "stepFailed"]
)
def test_free_instance_in_every_state(make_dut, fmu, where):
    d = make_dut()
    _drive_to(d, fmu, where)
    d.saved()  # an FMU state still owned by the instance is freed with it
    d.free()
    assert d.c is None


# --------------------------------------------------------------------------------------
# Model behaviour through the layer: hold, steps_taken, exact update


def test_hold_freezes_states_and_steps_are_counted(dut, fmu):
    dut.must(dut.set_real(fmu.U, [1.0] * 10))
    dut.must(dut.setup(0.0, None))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    dut.must(dut.step(0.0, 0.1))
    _, x1 = dut.get_real_bytes(fmu.X)
    dut.must(dut.set_boolean([fmu.HOLD], [True]))
    assert dut.get_boolean([fmu.HOLD]) == (OK, [1])
    for i in range(1, 4):
        dut.must(dut.step(i * 0.1, 0.1))
    assert dut.get_real_bytes(fmu.X) == (OK, x1)
    assert dut.get_integer([fmu.STEPS]) == (OK, [4])
    dut.must(dut.set_boolean([fmu.HOLD], [False]))
    dut.must(dut.step(0.4, 0.1))
    assert dut.get_real_bytes(fmu.X)[1] != x1


def test_variable_step_sizes_follow_the_exact_solution(dut, fmu):
    k = float(fmu.var["k"].start)
    dut.must(dut.set_real(fmu.U, [0.5 * i for i in range(10)]))
    dut.must(dut.setup(0.0, None))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    t = 0.0
    for h in [0.001, 0.5, 0.013, 0.2, 1e-6, 0.3]:
        dut.must(dut.step(t, h))
        t += h
    s, x = dut.get_real(fmu.X)
    assert s == OK
    for i in range(10):
        x0, u = i + 1.0, 0.5 * i
        exact = x0 * math.exp(-k * t) + u / k * (1 - math.exp(-k * t))
        assert x[i] == pytest.approx(exact, rel=1e-12)


def test_a_panic_in_the_model_becomes_fmi2Fatal_and_harms_no_other_instance(make_dut, fmu):
    """The test model panics inside fmi2DoStep while panic_on_step is set: the layer catches
    it, logs it on logStatusFatal and returns fmi2Fatal; the instance then refuses every call
    but fmi2FreeInstance, and a second instance in the same process runs on unharmed."""
    panicking, bystander = make_dut(), make_dut()
    for d in (panicking, bystander):
        d.must(d.setup())
        d.must(d.enter_init())
        d.must(d.exit_init())
    mark = panicking.mark()
    panicking.must(panicking.set_boolean([fmu.vr["panic_on_step"]], [1]))
    assert panicking.step(0.0, 0.1) == FATAL
    record = panicking.assert_logged(mark, FATAL, "fmi2DoStep", "internal error", "panic_on_step is set")
    assert record.category == "logStatusFatal"
    assert panicking.step(0.0, 0.1) == ERROR
    assert panicking.get_real([fmu.X[0]])[0] == ERROR
    assert panicking.reset() == ERROR
    bystander.must(bystander.step(0.0, 0.1))
    status, x = bystander.get_real([fmu.X[0]])
    assert status == OK and x[0] != 0.0
    panicking.free()
