"""Declared ranges (issue 16): every Real and Integer parameter and input of the three FMUs
declares min and max (and a unit where it is a physical quantity) in its modelDescription,
and the FMU enforces them: a value just outside is refused with fmi2Error and a message
naming the variable and the bound; a value at a bound is accepted. The inputs where
saturation is the physics -- the plant's current command i_cmd beyond the drive's
max_current, joint_dob's feed-forward torque tau_ff beyond the drive's N K_t i_max -- are
saturated within their declared range, with one warning naming the variable and the bound.
"""

from __future__ import annotations

import math

import pytest

from support.bounded import run_bounded
from support.fmi import Dut, ERROR, ExtractedFmu, OK, WARNING

NAMES = ["flex_arm_plant", "joint_dob", "nn_adaptive_ctrl"]

# Real parameters without a unit, by base name: ratios and counts, or (Ki) a unit the
# layer's unit syntax cannot write (N m/(rad s)).
DIMENSIONLESS = {
    "flex_arm_plant": {"modal_damping", "rtol", "atol"},  # atol: the state's mixed units
    "joint_dob": {"N", "cancelation_radius", "servo_damping"},
    "nn_adaptive_ctrl": {"adaptation_rate", "Ki"},
}

# Strictly positive with a declared min of 0: the bound itself is refused by the check.
POSITIVE_WITH_MIN_ZERO = {"cancelation_radius"}

SETTERS = {"Real": "set_real", "Integer": "set_integer"}
I32 = (-(2**31), 2**31 - 1)


def ranged(fmu: ExtractedFmu) -> list:
    return [v for v in fmu.md.modelVariables
            if v.causality in ("parameter", "input") and v.type in ("Real", "Integer")]


def base(name: str) -> str:
    return name.split("[")[0]


def number(v, text):
    return float(text) if v.type == "Real" else int(text)


def just_outside(v) -> list[tuple[float | int, str]]:
    low, high = number(v, v.min), number(v, v.max)
    if v.type == "Real":
        return [(math.nextafter(low, -math.inf), "below the minimum"),
                (math.nextafter(high, math.inf), "above the maximum")]
    cases = []
    if low - 1 >= I32[0]:
        cases.append((low - 1, "below the minimum"))
    if high + 1 <= I32[1]:
        cases.append((high + 1, "above the maximum"))
    return cases


@pytest.mark.parametrize("name", NAMES)
def test_every_parameter_and_input_declares_its_range_and_unit(fmus, name):
    missing, units, starts = [], [], []
    for v in ranged(fmus[name]):
        if v.min is None or v.max is None:
            missing.append(f"{v.name} (min {v.min}, max {v.max})")
            continue
        low, high = number(v, v.min), number(v, v.max)
        if v.start is not None and not low <= number(v, v.start) <= high:
            starts.append(f"{v.name}: start {v.start} outside [{low}, {high}]")
        if v.type == "Real" and not v.unit and base(v.name) not in DIMENSIONLESS[name]:
            units.append(v.name)
    assert not missing, f"{name}: no declared range: {missing}"
    assert not starts, f"{name}: {starts}"
    assert not units, f"{name}: no unit: {units}"


@pytest.mark.parametrize("name", NAMES)
def test_a_value_just_outside_the_range_is_refused_naming_the_variable_and_the_bound(make, fmus, name):
    """Each Real/Integer parameter and input, set to the next double (integer) beyond its min
    and its max in the instantiated state: fmi2Error, an fmi2Error message naming the variable
    and the bound crossed; the instance is reset after each. The bounds themselves pass."""
    d = make(name)
    refused_wrongly, accepted_wrongly = [], []
    for v in ranged(fmus[name]):
        setter = getattr(d, SETTERS[v.type])
        for value, reason in just_outside(v):
            mark = d.mark()
            status = setter([v.valueReference], [value])
            if status != ERROR or not d.find(mark, ERROR, f"fmi2Set{v.type}", f"'{v.name}'", reason):
                accepted_wrongly.append(f"{v.name} = {value!r}: status {status}, log {d.messages(mark)!r}")
            d.must(d.reset(), "fmi2Reset")
        for bound in (v.min, v.max):
            value = number(v, bound)
            status = setter([v.valueReference], [value])
            if base(v.name) in POSITIVE_WITH_MIN_ZERO and value == 0:
                assert status == ERROR, f"{v.name} = 0 must be refused (strictly positive)"
                d.must(d.reset(), "fmi2Reset")
            elif status != OK:
                refused_wrongly.append(f"{v.name} = {value!r}: status {status}")
        d.must(d.reset(), "fmi2Reset")
    assert not accepted_wrongly, "\n".join(accepted_wrongly)
    assert not refused_wrongly, "\n".join(refused_wrongly)


def run(d: Dut, values: dict, steps: int, h: float = 1e-3) -> list[float]:
    """Sets `values` (Real or Boolean), initialises at t = 0 and makes `steps` steps of `h`;
    returns every Real output after them."""
    for key, value in values.items():
        v = d.fmu.var[key]
        setter = d.set_boolean if v.type == "Boolean" else d.set_real
        d.must(setter([v.valueReference], [value]), f"set {key}")
    d.must(d.setup(0.0), "setup")
    d.must(d.enter_init(), "enter")
    assert d.exit_init() in (OK, WARNING), d.messages()
    for k in range(steps):
        assert d.step(k * h, h) in (OK, WARNING), d.messages()
    outputs = [v.valueReference for v in d.fmu.md.modelVariables if v.causality == "output" and v.type == "Real"]
    status, values = d.get_real(outputs)
    assert status == OK
    return values


def test_the_plant_saturates_a_current_beyond_the_drive_with_one_warning(make):
    """lab9's joint 2 drive gives 6 A: a command of 1e3 A (the declared max) moves the arm
    exactly as 6 A does, and is reported once, naming i_cmd[2] and max_current."""
    at_limit, beyond = make("flex_arm_plant"), make("flex_arm_plant")
    assert float(beyond.fmu.var["i_cmd[2]"].max) == 1e3
    expected = run(at_limit, {"i_cmd[2]": 6.0}, steps=5)
    got = run(beyond, {"i_cmd[2]": 1e3}, steps=5)
    assert got == expected, "a command beyond max_current is not the saturated one"
    assert not at_limit.find(0, WARNING, "i_cmd"), at_limit.messages()
    warnings = beyond.find(0, WARNING, "i_cmd[2]", "max_current 6 A")
    assert len(warnings) == 1, beyond.messages()
    assert not beyond.find(0, WARNING, "i_cmd[1]"), beyond.messages()


def test_joint_dob_saturates_a_feed_forward_beyond_the_drive_with_one_warning(make):
    """Servo and observer off, channel 1's current is the feed-forward tau_ff / (N K_t)
    saturated at i_max: lab9's shoulder gives N K_t i_max = 160 x 0.1 x 6 = 96 N m. A
    feed-forward of 1e5 N m (the declared max) gives i_cmd[1] = 6 A as 96 N m does, with one
    warning naming tau_ff[1] and the bound."""
    off = {"enable_servo": False, "enable_dob": False}
    at_limit, beyond = make("joint_dob"), make("joint_dob")
    assert float(beyond.fmu.var["tau_ff[1]"].max) == 1e5
    run(at_limit, off | {"tau_ff[1]": 96.0}, steps=3)
    run(beyond, off | {"tau_ff[1]": -1e5}, steps=3)
    i_cmd = [v.valueReference for v in beyond.fmu.md.modelVariables if v.name == "i_cmd[1]"]
    assert beyond.get_real(i_cmd)[1] == [-6.0]
    assert at_limit.get_real(i_cmd)[1] == [6.0]
    assert not at_limit.find(0, WARNING, "tau_ff"), at_limit.messages()
    warnings = beyond.find(0, WARNING, "tau_ff[1]", "N K_t i_max = 96 N m", "i_max[1] = 6 A")
    assert len(warnings) == 1, beyond.messages()


@pytest.mark.parametrize("name", NAMES)
def test_no_parameter_or_input_at_a_bound_makes_a_call_hang(fmus, name):
    """Each Real/Integer parameter and input (of the first joint or channel, and the global
    ones) at its min and at its max, alone, in a process with a timeout: initialisation and
    three 1 ms steps return (a refusal naming why is allowed; a call that does not return
    fails the test)."""
    first = [v for v in ranged(fmus[name]) if "[" not in v.name or v.name.endswith("[1]")]
    cases = [(v.name, v.type, number(v, bound)) for v in first for bound in (v.min, v.max)
             if not (base(v.name) in POSITIVE_WITH_MIN_ZERO and number(v, bound) == 0)]
    result = run_bounded(fmus[name].unzipdir, f"""
        import math
        dut.free()
        statuses = []
        for name, kind, value in {cases!r}:
            d = Dut(fmu, slave=fmu.slave(), logging_on=True)
            setter = d.set_real if kind == "Real" else d.set_integer
            s = [setter([fmu.vr[name]], [value]), d.setup(0.0), d.enter_init(), d.exit_init()]
            if s[-1] in (0, 1):
                s += [d.step(k * 1e-3, 1e-3) for k in range(3)]
            statuses.append((name, value, s))
            d.free()
        result["statuses"] = statuses
    """, timeout=600)
    assert len(result["statuses"]) == len(cases)
    for case, value, statuses in result["statuses"]:
        assert statuses[0] == OK, (case, value, statuses)
        assert all(s in (OK, WARNING, 2, ERROR) for s in statuses), (case, value, statuses)
