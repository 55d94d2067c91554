"""The test model's reference run: one run through every phase, with records to compare
bit for bit, and the checks of refused calls built on it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from support.fmi import ERROR, OK, Dut, Fmu


K = 0.8
X0 = [1.0, -2.0, 3.5, 0.0, 10.0, -7.25, 1e-3, 42.0, -0.5, 6.0]
U_A = [0.0, 1.0, -1.0, 2.5, 0.0, 3.0, -0.25, 0.0, 5.0, -4.0]
U_B = [0.3, -1.0, 0.0, 1.5, 2.0, -3.0, 0.75, 8.0, 0.0, 0.1]
X_MAX = 1.0e3
H = 0.05
N_STEPS = 12
STOP = 1.0


def step_time(i: int) -> float:
    return i * H


def _record(dut: Dut, label) -> tuple:
    s, xb = dut.get_real_bytes(dut.fmu.X)
    dut.must(s, f"fmi2GetReal after {label}")
    s, (n,) = dut.get_integer([dut.fmu.STEPS])
    dut.must(s, f"fmi2GetInteger after {label}")
    return (label, xb, n)


def scenario_actions(fmu: Fmu) -> list[tuple[str, Callable[[Dut], tuple | None]]]:
    """The actions of the reference run. Each returns a record (compared bit for bit) or None."""
    acts: list = []

    def params(d: Dut):
        d.must(d.set_real([fmu.K] + fmu.X0 + [fmu.X_MAX], [K] + X0 + [X_MAX]), "set parameters")
        d.must(d.set_string([fmu.INTEGRATOR], ["exact"]), "set integrator")

    def setup(d: Dut):
        d.must(d.setup(0.0, STOP), "fmi2SetupExperiment")

    def enter(d: Dut):
        d.must(d.enter_init(), "fmi2EnterInitializationMode")

    def inputs(d: Dut):
        d.must(d.set_real(fmu.U, U_A), "set inputs")
        d.must(d.set_boolean([fmu.HOLD], [False]), "set hold")
        return _record(d, "initial outputs")

    def exit_(d: Dut):
        d.must(d.exit_init(), "fmi2ExitInitializationMode")
        return _record(d, "after initialization")

    def stepper(i):
        def do(d: Dut):
            d.must(d.step(step_time(i - 1), H), f"fmi2DoStep #{i}")
            return _record(d, f"step {i}")

        return do

    def tune(d: Dut):
        d.must(d.set_real(fmu.U + [fmu.X_MAX], U_B + [X_MAX / 2]), "retune")

    acts += [("params", params), ("setup", setup), ("enter", enter), ("inputs", inputs), ("exit", exit_)]
    acts += [(f"step {i}", stepper(i)) for i in range(1, 5)]
    acts += [("tune", tune)]
    acts += [(f"step {i}", stepper(i)) for i in range(5, N_STEPS + 1)]
    return acts


# Where a call can be injected into the scenario: before action number ...
PHASES = {
    "instantiated": 1,  # parameters set, before fmi2SetupExperiment
    "initializationMode": 4,  # inputs set in initialization mode
    "stepComplete": 9,  # after 4 steps, before the retune
}


def run_actions(dut: Dut, actions) -> list:
    return [r for r in (fn(dut) for _, fn in actions) if r is not None]


@dataclass
class Reference:
    records: list
    # records[:split[phase]] were made before that injection point
    split: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------
# The check shared by all bad-argument tests


def assert_refused_with_error_state(
    make_dut,
    fmu: Fmu,
    reference: Reference,
    phase: str,
    recovery: str,
    bad_call: Callable[[Dut], int],
    function: str,
    *fragments: str,
) -> Dut:
    """Runs the scenario up to ``phase``, makes ``bad_call`` and checks that

    - it returns fmi2Error and logs an fmi2Error message naming ``function`` and containing
      every one of ``fragments`` (the variable / argument and the reason);
    - every model datum, the time and the stop time are exactly as before the call, and the
      instance is in the standard's error state (a following fmi2DoStep is refused as an
      illegal call sequence and changes nothing);
    - ``recovery`` ("fmu_state": fmi2SetFMUstate of a state saved before the call, or
      "reset": fmi2Reset and a complete new run) continues bit-identically to the reference
      run that never made the bad call.
    """
    acts = scenario_actions(fmu)
    at = PHASES[phase]
    dut = make_dut()
    assert dut.instantiated, dut.messages()
    before_records = run_actions(dut, acts[:at])
    assert before_records == reference.records[: reference.split[phase]]
    saved = dut.saved()
    state_before, core_before = dut.core()
    assert state_before == phase

    mark = dut.mark()
    status = bad_call(dut)
    assert status == ERROR, f"{function} returned {status}, expected fmi2Error; log:\n{dut.messages(mark)}"
    dut.assert_logged(mark, ERROR, function, *fragments)

    state_after, core_after = dut.core()
    assert state_after == "error", f"after a refused argument the instance is in state {state_after}"
    assert core_after == core_before, "the refused call changed the model data, the time or the stop time"
    # fmi2Get* is allowed in the error state (for debugging): the parameters read as before.
    s, values = dut.get_real([fmu.K, fmu.X_MAX] + fmu.X0)
    assert s == OK and values == [K, X_MAX] + X0, values

    mark = dut.mark()
    assert dut.step(step_time(0), H) == ERROR
    dut.assert_logged(mark, ERROR, "fmi2DoStep", "illegal call sequence", "state error")
    assert dut.core() == ("error", core_before)

    if recovery == "fmu_state":
        dut.must(dut.set_state(saved), "fmi2SetFMUstate")
        assert dut.core() == (phase, core_before)
        after = run_actions(dut, acts[at:])
        assert before_records + after == reference.records, "continuation after fmi2SetFMUstate differs"
    elif recovery == "reset":
        dut.must(dut.reset(), "fmi2Reset")
        assert dut.core()[0] == "instantiated"
        assert run_actions(dut, acts) == reference.records, "run after fmi2Reset differs from a fresh run"
    else:
        raise ValueError(recovery)
    return dut


def assert_refused_without_change(
    make_dut,
    fmu: Fmu,
    reference: Reference,
    phase: str,
    bad_call: Callable[[Dut], int],
    function: str,
    *fragments: str,
) -> Dut:
    """Like ``assert_refused_with_error_state`` for calls the standard's state table does not
    allow now: fmi2Error and a message, but NOTHING changes, not even the state machine's
    state, and the run continues with the next legal call as if the call had not been made.
    (FMI 3.0: the error state, see below.)"""
    acts = scenario_actions(fmu)
    at = PHASES[phase]
    dut = make_dut()
    assert dut.instantiated, dut.messages()
    before_records = run_actions(dut, acts[:at])
    before = dut.core()
    assert before[0] == phase
    saved = dut.saved()
    mark = dut.mark()
    status = bad_call(dut)
    assert status == ERROR, f"{function} returned {status}, expected fmi2Error; log:\n{dut.messages(mark)}"
    dut.assert_logged(mark, ERROR, function, *fragments)
    if dut.standard == "fmi3":
        # FMI 3.0, section 2.3.1: "If any function called in super state FMU State Settable
        # returns fmi3Error, the FMU enters state Terminated", an illegal call sequence too:
        # the data stay, the state is the error state, and a state saved before the call
        # continues the run as if the call had not been made.
        assert dut.core() == ("error", before[1]), "a call refused for the call sequence changed the data"
        dut.must(dut.set_state(saved), "fmi3SetFMUState")
    assert dut.core() == before, "a call refused for the call sequence changed the instance"
    after = run_actions(dut, acts[at:])
    assert before_records + after == reference.records
    return dut


