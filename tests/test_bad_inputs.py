"""Refused calls: bad arguments (fmi2Error, the instance enters the error state, the model
data stay as they were, fmi2SetFMUstate or fmi2Reset recover) and calls the state table
does not allow (fmi2Error, nothing changes at all), plus fmi2Instantiate's refusals.

Every bad-argument test runs the reference scenario (support.scenario.scenario_actions) up to an
injection point, makes the bad call and then checks, with
``support.scenario.assert_refused_with_error_state``, status, message, unchanged data, error state
and a bit-identical continuation after each of the two recoveries.
"""

import ctypes as C
import math
import mmap
import os
import signal
import struct
import traceback

import numpy as np
import pytest
from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

from support.fmi import ERROR, LAST_SUCCESSFUL_TIME, OK
from support.fmi3 import fragment3
from support.scenario import (assert_refused_without_change, H, PHASES, run_actions, scenario_actions, step_time,
                              STOP)

# Both the FMI 2.0 FMU and its FMI 3.0 twin (conftest.pytest_generate_tests); the tests of
# FMI 2.0 functions and arguments FMI 3.0 does not have are marked fmi2_only.
STANDARDS = ("fmi2", "fmi3")

# The time of the instance at each injection point of the scenario.
TIME_AT = {"instantiated": 0.0, "initializationMode": 0.0, "stepComplete": step_time(4)}


@pytest.fixture
def illegal(make_dut, fmu, reference):
    def check(phase, bad_call, function, *fragments):
        return assert_refused_without_change(make_dut, fmu, reference, phase, bad_call, function, *fragments)

    return check


def u32(*v):
    return (C.c_uint * len(v))(*v)


# --------------------------------------------------------------------------------------
# NULL arrays with nvr > 0

VALUE_TYPES = {
    # function: (ctype of one value, a value reference of that type valid in stepComplete)
    "fmi2GetReal": (C.c_double, "x[1]"),
    "fmi2SetReal": (C.c_double, "u[1]"),
    "fmi2GetInteger": (C.c_int, "steps_taken"),
    "fmi2SetInteger": (C.c_int, "euler_substeps"),
    "fmi2GetBoolean": (C.c_int, "hold"),
    "fmi2SetBoolean": (C.c_int, "hold"),
    "fmi2GetString": (C.c_char_p, "integrator"),
    "fmi2SetString": (C.c_char_p, "integrator"),
}


def _values(function, ctype, n):
    if ctype is C.c_char_p:
        return (C.c_char_p * n)(*([b"exact"] * n))
    if ctype is C.c_double:
        return (C.c_double * n)(*([0.5] * n))
    return (C.c_int * n)(*([1] * n))


@pytest.mark.parametrize("function", sorted(VALUE_TYPES))
def test_null_value_reference_array(refused, fmu, function):
    ctype, _ = VALUE_TYPES[function]
    refused(
        "stepComplete",
        lambda d: d.call(function, None, 2, _values(function, ctype, 2)),
        function,
        "vr[] is NULL",
        "nvr = 2",
    )


@pytest.mark.parametrize("function", sorted(VALUE_TYPES))
def test_null_value_array(refused, fmu, function):
    _, name = VALUE_TYPES[function]
    vr = fmu.vr[name]
    refused(
        "stepComplete",
        lambda d: d.call(function, u32(vr, vr), 2, None),
        function,
        "value[] is NULL",
        "nvr = 2",
    )


def test_null_string_element_in_set_string(refused, fmu):
    refused(
        "instantiated",
        lambda d: d.call("fmi2SetString", u32(fmu.INTEGRATOR), 1, (C.c_char_p * 1)(None)),
        "fmi2SetString",
        "value[0] is NULL",
    )


def test_null_arrays_with_nvr_zero_are_accepted(dut, fmu):
    """nvr = 0 with NULL arrays is a valid empty call (the standard allows it)."""
    dut.must(dut.setup(0.0, STOP))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    before = dut.core()
    for function in VALUE_TYPES:
        assert dut.call(function, None, 0, None) == 0, function
    assert dut.core() == before


# --------------------------------------------------------------------------------------
# Counts far beyond any model: refused before the arrays are read or anything is allocated

MAX_VALUES_PER_CALL = 1 << 20  # fmi/fmi2/src/instance.rs
HUGE_NVR = 1 << 36
# Linux's value; the mmap module of Python 3.11 does not name it.
MAP_NORESERVE = getattr(mmap, "MAP_NORESERVE", 0x4000)


def lazily_mapped(ctype, n):
    """A writable array of ``n`` values that takes memory only for the pages touched
    (MAP_NORESERVE: 2^36 values, 512 GiB, map on a machine with far less)."""
    buffer = mmap.mmap(-1, n * C.sizeof(ctype), flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | MAP_NORESERVE)
    return (ctype * n).from_buffer(buffer)


def in_child(check):
    """Runs ``check()`` in a forked copy of this process: an FMU that aborts the process (as
    Rust does when an allocation fails) fails the test instead of ending pytest, and an
    assertion in the child fails it with the child's traceback."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        code = 0
        try:
            check()
        except BaseException:
            os.write(write, traceback.format_exc().encode())
            code = 1
        os._exit(code)
    os.close(write)
    with os.fdopen(read, "rb") as f:
        report = f.read().decode()
    _, status = os.waitpid(pid, 0)
    assert not os.WIFSIGNALED(status), (
        f"the process was killed by {signal.Signals(os.WTERMSIG(status)).name} (see its stderr)"
    )
    assert os.WEXITSTATUS(status) == 0, report


@pytest.mark.parametrize("function", sorted(VALUE_TYPES))
def test_huge_nvr_is_refused_before_any_allocation(refused, function):
    """nvr = 2^36 with arrays that hold that many values: refused for the count, before
    anything is allocated for the values (the Boolean and String functions used to allocate
    nvr-sized buffers first, and the failed allocation aborted the process)."""
    ctype, _ = VALUE_TYPES[function]

    def bad(d):
        vr = lazily_mapped(C.c_uint, HUGE_NVR)
        # Unknown: a layer that reads the value references before it checks the count stops
        # at the first one, instead of reading 2^36 and writing 512 GiB of values.
        vr[0] = 4_000_000_000
        return d.call(function, vr, HUGE_NVR, lazily_mapped(ctype, HUGE_NVR))

    in_child(lambda: refused("stepComplete", bad, function, f"nvr = {HUGE_NVR}", f"limit of {MAX_VALUES_PER_CALL}"))


@pytest.mark.fmi2_only("x[1] and u[1] are elements of 10-element FMI 3.0 arrays: 2^20 references to them"
                      " are 10 x 2^20 values, over the limit; FMI 3.0's limit is test_huge_nvr's")
def test_nvr_at_the_limit_is_an_ordinary_call(dut, fmu):
    """The limit refuses only counts no master sends: a call for exactly
    MAX_VALUES_PER_CALL values (a value reference may repeat) works. (numpy arrays: ctypes
    takes seconds to build or read 2^20 values one by one.)"""
    dut.must(dut.setup(0.0, STOP))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    n = MAX_VALUES_PER_CALL

    def array(value, dtype):
        return np.ctypeslib.as_ctypes(np.full(n, value, dtype=dtype))

    def vrs(name):
        return array(fmu.vr[name], np.uint32)

    for function, name, dtype, get in [
        ("fmi2GetReal", "x[1]", np.float64, dut.get_real),
        ("fmi2GetInteger", "steps_taken", np.int32, dut.get_integer),
        ("fmi2GetBoolean", "hold", np.int32, dut.get_boolean),
    ]:
        values = np.zeros(n, dtype=dtype)
        dut.must(dut.call(function, vrs(name), n, np.ctypeslib.as_ctypes(values)), f"{function} of {n} values")
        s, (one,) = get([fmu.vr[name]])
        assert s == OK and (values == one).all(), function
    strings = (C.c_char_p * n)()
    dut.must(dut.call("fmi2GetString", vrs("integrator"), n, strings), f"fmi2GetString of {n} values")
    first, last = strings[0], strings[n - 1]  # valid until the next call
    assert dut.get_string([fmu.INTEGRATOR]) == (OK, [first.decode()]) and last == first

    dut.must(dut.call("fmi2SetBoolean", vrs("hold"), n, array(1, np.int32)), f"fmi2SetBoolean of {n} values")
    dut.must(dut.call("fmi2SetReal", vrs("u[1]"), n, array(0.5, np.float64)), f"fmi2SetReal of {n} values")
    assert dut.get_boolean([fmu.HOLD]) == (OK, [1])
    assert dut.get_real([fmu.U[0]]) == (OK, [0.5])


# --------------------------------------------------------------------------------------
# Unknown value references and wrong types


@pytest.mark.parametrize(
    "function, ctype",
    [
        ("fmi2SetReal", C.c_double),
        ("fmi2GetReal", C.c_double),
        ("fmi2GetInteger", C.c_int),
        ("fmi2SetBoolean", C.c_int),
        ("fmi2GetString", C.c_char_p),
    ],
)
def test_unknown_value_reference(refused, fmu, function, ctype):
    n_vars = len(fmu.md.modelVariables)
    unknown = n_vars + 9990
    refused(
        "stepComplete",
        lambda d: d.call(function, u32(unknown), 1, _values(function, ctype, 1)),
        function,
        f"unknown value reference {unknown}",
    )


def test_unknown_value_reference_after_valid_one_applies_nothing(refused, fmu, standard):
    """[u[1] (valid), unknown]: u[1] must not be set (checked via the unchanged FMU state)."""
    unknown = 4_000_000_000
    if standard == "fmi3":
        u, n = fmu.element[fmu.U[0]][0], fmu.size3[fmu.element[fmu.U[0]][0]]  # the array u, all of it
        refused(
            "stepComplete",
            lambda d: d.f["fmi3SetFloat64"](d.c, u32(u, unknown), 2, (C.c_double * (n + 1))(*[123.0] * (n + 1)), n + 1),
            "fmi3SetFloat64",
            f"unknown value reference {unknown}",
        )
        return
    refused(
        "stepComplete",
        lambda d: d.call("fmi2SetReal", u32(fmu.U[0], unknown), 2, (C.c_double * 2)(123.0, 1.0)),
        "fmi2SetReal",
        f"unknown value reference {unknown}",
    )


@pytest.mark.parametrize(
    "function, ctype, name, actual_type",
    [
        ("fmi2GetInteger", C.c_int, "k", "Real"),
        ("fmi2GetReal", C.c_double, "steps_taken", "Integer"),
        ("fmi2GetBoolean", C.c_int, "x[3]", "Real"),
        ("fmi2GetString", C.c_char_p, "hold", "Boolean"),
        ("fmi2SetReal", C.c_double, "integrator", "String"),
        ("fmi2SetInteger", C.c_int, "u[2]", "Real"),
        ("fmi2SetBoolean", C.c_int, "euler_substeps", "Integer"),
        ("fmi2SetString", C.c_char_p, "x_max", "Real"),
    ],
)
def test_wrong_type(refused, fmu, standard, function, ctype, name, actual_type):
    vr = fmu.vr[name]
    if standard == "fmi3":
        # The FMI 3.0 variable that holds the element, named by its FMI 3.0 value reference
        # and name, with all its values (nValues, section 2.2.6.2), typed as FMI 3.0 does.
        vr, _ = fmu.element[vr]
        n = fmu.size3[vr]
        name = name.partition("[")[0]
        actual_type = {"Real": "Float64", "Integer": "Int32"}.get(actual_type, actual_type)
        refused(
            "stepComplete",
            lambda d: d.f[fragment3(function)](d.c, u32(vr), 1, C.cast(_values(function, ctype, n),
                                                                      d.f[fragment3(function)].argtypes[3]), n),
            function,
            f"value reference {vr} is '{name}', a {actual_type} variable",
        )
        return
    refused(
        "stepComplete",
        lambda d: d.call(function, u32(vr), 1, _values(function, ctype, 1)),
        function,
        f"value reference {vr}",
        f"'{name}'",
        actual_type,
    )


# --------------------------------------------------------------------------------------
# Values that are never accepted, out of range, or refused by the model's checks


@pytest.mark.parametrize("value, reason", [(math.nan, "NaN"), (math.inf, "infinite"), (-math.inf, "infinite")])
@pytest.mark.parametrize(
    "phase, name",
    [("instantiated", "k"), ("initializationMode", "x0[3]"), ("stepComplete", "u[1]"), ("stepComplete", "x_max")],
)
def test_non_finite_real(refused, fmu, phase, name, value, reason):
    vr = fmu.vr[name]
    refused(phase, lambda d: d.set_real([vr], [value]), "fmi2SetReal", f"'{name}'", reason)


@pytest.mark.parametrize(
    "names, values",
    [
        (["x_max", "u[1]"], [123.0, math.nan]),
        (["u[1]", "u[2]", "u[3]"], [7.0, 8.0, math.inf]),
        (["u[4]", "x_max"], [1.0, -5.0]),
    ],
    ids=["valid-then-NaN", "two-valid-then-inf", "valid-then-negative-x_max"],
)
def test_multi_value_set_real_with_one_bad_value_applies_none(refused, fmu, names, values):
    vrs = [fmu.vr[n] for n in names]
    refused("stepComplete", lambda d: d.set_real(vrs, values), "fmi2SetReal", f"'{names[-1]}'")


@pytest.mark.parametrize("phase", ["instantiated", "initializationMode"])
@pytest.mark.parametrize("value", [-1.0, 0.0, -0.0, -1e-300])
def test_decay_rate_must_be_positive(refused, fmu, phase, value):
    refused(phase, lambda d: d.set_real([fmu.K], [value]), "fmi2SetReal", "'k'", "must be positive")


def test_x_max_must_be_positive(refused, fmu):
    refused("stepComplete", lambda d: d.set_real([fmu.X_MAX], [0.0]), "fmi2SetReal", "'x_max'", "must be positive")


@pytest.mark.parametrize(
    "value, reason", [(0, "below the minimum 1"), (-3, "below the minimum 1"), (1_000_001, "above the maximum 1000000")]
)
def test_euler_substeps_out_of_range(refused, fmu, value, reason):
    refused(
        "instantiated", lambda d: d.set_integer([fmu.SUBSTEPS], [value]), "fmi2SetInteger", "'euler_substeps'", reason
    )


@pytest.mark.parametrize("value", ["rk4", "", "Exact", "exact "])
def test_bad_integrator_string(refused, fmu, value):
    refused(
        "initializationMode",
        lambda d: d.set_string([fmu.INTEGRATOR], [value]),
        "fmi2SetString",
        "'integrator'",
        f"'{value}' is not one of",
    )


def test_non_utf8_string(refused, fmu):
    refused(
        "instantiated",
        lambda d: d.call("fmi2SetString", u32(fmu.INTEGRATOR), 1, (C.c_char_p * 1)(b"\xff\xfeexact")),
        "fmi2SetString",
        "value[0]",
        "UTF-8",
    )


# --------------------------------------------------------------------------------------
# fmi2DoStep arguments


@pytest.mark.parametrize("h", [0.0, -0.01, -0.0, math.nan, math.inf])
def test_non_positive_or_non_finite_step_size(refused, h):
    refused("stepComplete", lambda d: d.step(TIME_AT["stepComplete"], h), "fmi2DoStep", "communicationStepSize")


@pytest.mark.parametrize("h", [5e-324, 1e-310, math.nextafter(2.2250738585072014e-308, 0.0)])
def test_subnormal_step_size(refused, h):
    refused(
        "stepComplete",
        lambda d: d.step(TIME_AT["stepComplete"], h),
        "fmi2DoStep",
        f"communicationStepSize = {h!r}",
        "subnormal",
        "2.2250738585072014e-308",
    )


def test_rounding_sized_step_that_cannot_move_the_time(refused):
    """1e-17 s is below half the spacing of the doubles at 0.2 s (1.4e-17 s): t + h is t.
    (A rounding-sized step that moves the time is completed: test_rounding_steps.py.)"""
    t, h = TIME_AT["stepComplete"], 1e-17
    assert t + h == t
    refused(
        "stepComplete",
        lambda d: d.step(t, h),
        "fmi2DoStep",
        f"currentCommunicationPoint = {t!r}",
        f"communicationStepSize = {h!r}",
        "too small to advance the time",
    )


def refused_step(make_dut, recovery, start, bad_step, *fragments, explain=None):
    """``refused`` for an instance that ``start`` brings to a time of its own, outside the
    scenario: ``bad_step(d)`` returns fmi2Error and logs a message naming fmi2DoStep and
    every one of ``fragments``, nothing but the state changes, and ``recovery``
    (fmi2SetFMUstate of a state saved before, or fmi2Reset and ``start`` again) brings the
    instance back to where it was; returns it. ``explain(d, status)``: the failure message
    if the step was not refused."""
    d = make_dut()
    start(d)
    saved = d.saved()
    before = d.core()
    mark = d.mark()
    status = bad_step(d)
    assert status == ERROR, (
        explain(d, status) if explain else f"fmi2DoStep returned {status}; log:\n{d.messages(mark)}"
    )
    d.assert_logged(mark, ERROR, "fmi2DoStep", *fragments)
    assert d.core() == ("error", before[1])
    if recovery == "fmu_state":
        d.must(d.set_state(saved))
    else:
        d.must(d.reset())
        start(d)
    assert d.core() == before
    return d


def test_step_that_cannot_move_the_time_at_2_to_the_53(make_dut, fmu, recovery):
    """startTime = 2^53 s: the doubles there are 2 s apart, so t + 1 ms is t. Such a step
    used to return fmi2OK and step the model while the FMU's time and fmi2LastSuccessfulTime
    stayed, with nothing logged."""
    t0, h = 2.0**53, 1e-3
    assert t0 + h == t0

    def start(d):
        d.must(d.setup(t0, None))
        d.must(d.enter_init())
        d.must(d.exit_init())

    d = refused_step(
        make_dut,
        recovery,
        start,
        lambda d: d.step(t0, h),
        "currentCommunicationPoint = 9007199254740992.0",
        "communicationStepSize = 0.001",
        "too small to advance the time",
    )
    # A step the doubles can hold at that time is an ordinary one.
    d.must(d.step(t0, 2.0))
    assert d.get_integer([fmu.STEPS]) == (OK, [1])
    if d.standard == "fmi3":
        assert d.last_step.last_successful_time == t0 + 2.0  # fmi3DoStep's out-argument
    else:
        assert d.get_real_status(LAST_SUCCESSFUL_TIME) == (OK, t0 + 2.0)


@pytest.mark.parametrize(
    "offset", [1e-3, -1e-3, -H, 1.0, math.nan], ids=["ahead", "behind", "one-step-back", "far-ahead", "NaN"]
)
def test_communication_point_is_not_the_current_time(refused, offset):
    t = TIME_AT["stepComplete"] + offset
    refused("stepComplete", lambda d: d.step(t, H), "fmi2DoStep", "currentCommunicationPoint", "current time")


@pytest.mark.parametrize(
    "t0, h, off",
    [(1e5, 1e-5, -1), (1e5, 1e-5, +1), (172800.0, 1e-4, -1), (172800.0, 1e-4, +1)],
    ids=["1e5s-10us-behind", "1e5s-10us-ahead", "2days-100us-behind", "2days-100us-ahead"],
)
def test_communication_point_one_step_off_at_large_time(make_dut, fmu, recovery, t0, h, off):
    """A communication point a whole step away from the FMU's time is a mismatch at any
    time: accepting it advances the model by h while the FMU's time stays where the master
    says, so time and state silently drift apart. (These are ordinary step sizes at times
    of a day or so: 10 kHz / 100 kHz, far above the 1e-11 s resolution of a double there.)"""

    def start(d):
        d.must(d.setup(t0, None))
        d.must(d.enter_init())
        d.must(d.exit_init())
        d.must(d.step(t0, h))

    def steps(d, n):
        out = []
        for i in range(1, n + 1):
            d.must(d.step(t0 + i * h, h), f"step at t0 + {i} h")
            out.append((d.get_real_bytes(fmu.X)[1], d.get_integer([fmu.STEPS])[1]))
        return out

    ref = make_dut(name="ref")
    start(ref)
    want = steps(ref, 3)

    def explain(d, status):
        return (
            f"fmi2DoStep(currentCommunicationPoint = FMU time {'+' if off > 0 else '-'} h) with h = {h} at "
            f"t = {t0} returned {status}: steps_taken is now {d.get_integer([fmu.STEPS])[1]} while the "
            f"FMU's time moved by {struct.unpack_from('<d', d.core()[1], 0)[0] - t0 - h:+.3g} s"
        )

    d = refused_step(
        make_dut, recovery, start, lambda d: d.step(t0 + (1 + off) * h, h), "currentCommunicationPoint", explain=explain
    )
    assert steps(d, 3) == want


def test_step_past_stop_time(refused):
    t = TIME_AT["stepComplete"]
    refused("stepComplete", lambda d: d.step(t, STOP), "fmi2DoStep", "passes the stop time", "fmi2SetupExperiment")


def test_step_exactly_to_stop_time_is_accepted(dut, fmu):
    """Counterpart of test_step_past_stop_time: reaching stopTime (up to rounding) is fine."""
    dut.must(dut.setup(0.0, 0.3))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    t = 0.0
    for _ in range(3):
        dut.must(dut.step(t, 0.1))
        t += 0.1  # 0.30000000000000004 after three steps: within the tolerance
    assert dut.step(t, 0.1) == ERROR


# --------------------------------------------------------------------------------------
# fmi2SetupExperiment arguments


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(start=0.0, stop=-1.0), "stopTime"),
        (dict(start=0.0, stop=math.nan), "stopTime"),
        (dict(start=math.nan, stop=None), "startTime"),
        (dict(start=math.inf, stop=None), "startTime"),
        (dict(start=0.0, stop=None, tolerance=-1e-6), "tolerance"),
        (dict(start=0.0, stop=None, tolerance=0.0), "tolerance"),
    ],
)
def test_bad_setup_experiment_arguments(refused, standard, kwargs, fragment):
    if standard == "fmi3":
        # FMI 3.0 has the experiment's arguments in fmi3EnterInitializationMode (section
        # 4.2.1): Dut3.setup records them, and fmi3EnterInitializationMode refuses them.
        def bad(d):
            d.must(d.setup(**kwargs))
            return d.enter_init()

        refused("instantiated", bad, "fmi3EnterInitializationMode", fragment)
        return
    refused("instantiated", lambda d: d.setup(**kwargs), "fmi2SetupExperiment", fragment)


# --------------------------------------------------------------------------------------
# fmi2SetDebugLogging arguments


@pytest.mark.parametrize("categories", [["logBogus"], ["logEvents", "logBogus"], ["logall"]])
def test_unknown_log_category(refused, categories):
    refused(
        "stepComplete",
        lambda d: d.set_debug_logging(True, categories),
        "fmi2SetDebugLogging",
        f"unknown log category '{categories[-1]}'",
    )


def test_huge_category_count_is_refused_at_its_first_bad_name(refused):
    """nCategories = 2^36 over a mapped array of NULL pointers: refused at categories[0],
    without reserving room for 2^36 names first (which aborted the process)."""

    def bad(d):
        return d.call("fmi2SetDebugLogging", 1, HUGE_NVR, lazily_mapped(C.c_char_p, HUGE_NVR))

    in_child(lambda: refused("stepComplete", bad, "fmi2SetDebugLogging", "categories[0]"))


def test_null_category_array(refused):
    refused(
        "stepComplete",
        lambda d: d.call("fmi2SetDebugLogging", 1, 2, None),
        "fmi2SetDebugLogging",
        "categories[] is NULL",
    )


# --------------------------------------------------------------------------------------
# Out-pointers of the FMU-state and status functions


def test_get_fmu_state_null_out_pointer(refused):
    refused("stepComplete", lambda d: d.call("fmi2GetFMUstate", None), "fmi2GetFMUstate", "FMUstate is NULL")


def test_serialized_size_null_out_pointer(refused):
    def bad(d):
        p = d.saved()
        return d.call("fmi2SerializedFMUstateSize", p, None)

    refused("stepComplete", bad, "fmi2SerializedFMUstateSize", "size is NULL")


@pytest.mark.parametrize("delta", [-1, 1])
def test_serialize_with_wrong_buffer_size(refused, delta):
    def bad(d):
        p = d.saved()
        s, n = d.serialized_size(p)
        d.must(s)
        buf = C.create_string_buffer(n + 1)
        return d.call("fmi2SerializeFMUstate", p, buf, n + delta)

    refused("stepComplete", bad, "fmi2SerializeFMUstate", "size =", "bytes")


# --------------------------------------------------------------------------------------
# Calls the state table does not allow now: fmi2Error, a message, and nothing changes


def _set(kind, name, value):
    def call(fmu):
        vr = fmu.vr[name]
        return lambda d: getattr(d, f"set_{kind}")([vr], [value])

    return call


def _plain(method, *args):
    return lambda fmu: (lambda d: getattr(d, method)(*args))


def _get(kind, name):
    return lambda fmu: (lambda d: getattr(d, f"get_{kind}")([fmu.vr[name]])[0])


def _status(method, kind):
    return lambda fmu: (lambda d: getattr(d, method)(kind)[0])


ILLEGAL = [
    # (phase, call factory, function, fragments)
    ("instantiated", _plain("step", 0.0, H), "fmi2DoStep", ["state instantiated"]),
    ("initializationMode", _plain("step", 0.0, H), "fmi2DoStep", ["state initializationMode"]),
    ("instantiated", _get("real", "x[1]"), "fmi2GetReal", ["state instantiated"]),
    ("instantiated", _get("integer", "steps_taken"), "fmi2GetInteger", ["state instantiated"]),
    ("instantiated", _get("boolean", "hold"), "fmi2GetBoolean", ["state instantiated"]),
    ("instantiated", _get("string", "integrator"), "fmi2GetString", ["state instantiated"]),
    ("initializationMode", _plain("setup", 0.0, STOP), "fmi2SetupExperiment", ["state initializationMode"]),
    ("stepComplete", _plain("setup", 0.0, STOP), "fmi2SetupExperiment", ["state stepComplete"]),
    ("initializationMode", _plain("enter_init"), "fmi2EnterInitializationMode", ["state initializationMode"]),
    ("stepComplete", _plain("enter_init"), "fmi2EnterInitializationMode", ["state stepComplete"]),
    ("instantiated", _plain("exit_init"), "fmi2ExitInitializationMode", ["state instantiated"]),
    ("stepComplete", _plain("exit_init"), "fmi2ExitInitializationMode", ["state stepComplete"]),
    ("instantiated", _plain("cancel_step"), "fmi2CancelStep", ["state instantiated"]),
    ("initializationMode", _plain("cancel_step"), "fmi2CancelStep", ["state initializationMode"]),
    ("stepComplete", _plain("cancel_step"), "fmi2CancelStep", ["state stepComplete"]),
    ("instantiated", _plain("terminate"), "fmi2Terminate", ["state instantiated"]),
    ("initializationMode", _plain("terminate"), "fmi2Terminate", ["state initializationMode"]),
    ("stepComplete", _set("real", "k", 2.0), "fmi2SetReal", ["'k'", "fixed", "stepComplete"]),
    ("stepComplete", _set("real", "x0[1]", 2.0), "fmi2SetReal", ["'x0[1]'", "stepComplete"]),
    ("stepComplete", _set("integer", "euler_substeps", 4), "fmi2SetInteger", ["'euler_substeps'", "stepComplete"]),
    ("stepComplete", _set("string", "integrator", "euler"), "fmi2SetString", ["'integrator'", "stepComplete"]),
    ("instantiated", _set("real", "x[1]", 2.0), "fmi2SetReal", ["'x[1]'", "output"]),
    ("initializationMode", _set("real", "x[2]", 2.0), "fmi2SetReal", ["'x[2]'", "output"]),
    ("stepComplete", _set("real", "x[10]", 2.0), "fmi2SetReal", ["'x[10]'", "output"]),
    ("stepComplete", _set("integer", "steps_taken", 3), "fmi2SetInteger", ["'steps_taken'", "output"]),
    ("instantiated", _status("get_status", 0), "fmi2GetStatus", ["state instantiated"]),
    ("initializationMode", _status("get_real_status", 2), "fmi2GetRealStatus", ["state initializationMode"]),
    ("initializationMode", _status("get_boolean_status", 3), "fmi2GetBooleanStatus", ["state initializationMode"]),
    ("instantiated", _status("get_integer_status", 0), "fmi2GetIntegerStatus", ["state instantiated"]),
    ("instantiated", _status("get_string_status", 0), "fmi2GetStringStatus", ["state instantiated"]),
]


def _illegal_id(case):
    phase, _, function, fragments = case
    return f"{function}-in-{phase}-{fragments[0]}"


# Functions of FMI 2.0 only: FMI 3.0 has no fmi3SetupExperiment (its arguments are
# fmi3EnterInitializationMode's), no fmi3CancelStep and no fmi3Get*Status (section 4.2.1:
# fmi3DoStep returns the status through its out-arguments).
FMI2_ONLY = {"fmi2SetupExperiment", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
             "fmi2GetBooleanStatus", "fmi2GetStringStatus"}
# FMI 3.0, section 2.3.2 (state Instantiated): "Get variable start values as defined in
# modelDescription.xml", fmi3Get{VariableType} is allowed there.
FMI3_GET_IN_INSTANTIATED = {"fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString"}
# Dut3 sets an element by setting its whole FMI 3.0 array: the refusal names the array's
# first element, which is refused first.
FMI3_FRAGMENT = {"'x[2]'": "'x[1]'", "'x[10]'": "'x[1]'"}


@pytest.mark.parametrize("case", ILLEGAL, ids=[_illegal_id(c) for c in ILLEGAL])
def test_illegal_call_sequence(illegal, make_dut, fmu, reference, standard, case):
    phase, factory, function, fragments = case
    if standard == "fmi3":
        if function in FMI2_ONLY:
            pytest.skip(f"FMI 2.0 only: FMI 3.0 has no counterpart of {function}")
        if phase == "instantiated" and function in FMI3_GET_IN_INSTANTIATED:
            # Not an illegal call in FMI 3.0: fmi3OK, nothing changes, the run goes on.
            acts = scenario_actions(fmu)
            d = make_dut()
            before = run_actions(d, acts[: PHASES[phase]])
            core = d.core()
            mark = d.mark()
            assert factory(fmu)(d) == OK, d.messages(mark)
            assert d.core() == core
            assert before + run_actions(d, acts[PHASES[phase]:]) == reference.records
            return
        fragments = [FMI3_FRAGMENT.get(f, f) for f in fragments]
    illegal(phase, factory(fmu), function, "illegal call sequence", *fragments)


def test_illegal_set_in_a_multi_value_call_applies_nothing(illegal, fmu):
    """[u[1] (settable), k (fixed after initialization)]: u[1] must not change either."""
    illegal(
        "stepComplete",
        lambda d: d.set_real([fmu.U[0], fmu.K], [99.0, 2.0]),
        "fmi2SetReal",
        "illegal call sequence",
        "'k'",
    )


# The capability flags are false: the functions exist and refuse without changing anything.
UNSUPPORTED = {
    "fmi2GetDirectionalDerivative": lambda fmu: (
        lambda d: d.call(
            "fmi2GetDirectionalDerivative",
            u32(fmu.X[0]),
            1,
            u32(fmu.U[0]),
            1,
            (C.c_double * 1)(1.0),
            (C.c_double * 1)(),
        )
    ),
    "fmi2SetRealInputDerivatives": lambda fmu: (
        lambda d: d.call(
            "fmi2SetRealInputDerivatives", u32(fmu.U[0]), 1, (C.c_int * 1)(1), (C.c_double * 1)(1.0)
        )
    ),
    "fmi2GetRealOutputDerivatives": lambda fmu: (
        lambda d: d.call(
            "fmi2GetRealOutputDerivatives", u32(fmu.X[0]), 1, (C.c_int * 1)(1), (C.c_double * 1)()
        )
    ),
}


# Their FMI 3.0 counterparts (FMI 3.0 has no input derivatives for Co-Simulation), with the
# FMI 3.0 value references of x and u: FMI 2.0 name -> (FMI 3.0 name, call factory).
UNSUPPORTED3 = {
    "fmi2GetDirectionalDerivative": ("fmi3GetDirectionalDerivative", lambda fmu: (
        lambda d: d.f["fmi3GetDirectionalDerivative"](
            d.c, u32(fmu.element[fmu.X[0]][0]), 1, u32(fmu.element[fmu.U[0]][0]), 1, (C.c_double * 10)(*[1.0] * 10),
            10, (C.c_double * 10)(), 10,
        )
    )),
    "fmi2GetRealOutputDerivatives": ("fmi3GetOutputDerivatives", lambda fmu: (
        lambda d: d.f["fmi3GetOutputDerivatives"](
            d.c, u32(fmu.element[fmu.X[0]][0]), 1, (C.c_int * 10)(*[1] * 10), (C.c_double * 10)(), 10
        )
    )),
}


@pytest.mark.parametrize("function", sorted(UNSUPPORTED))
def test_unsupported_function_is_refused_without_change(illegal, fmu, standard, function):
    if standard == "fmi3":
        if function not in UNSUPPORTED3:
            pytest.skip(f"FMI 2.0 only: FMI 3.0 has no counterpart of {function}")
        name, factory = UNSUPPORTED3[function]
        illegal("stepComplete", factory(fmu), name, "not supported")
        return
    illegal("stepComplete", UNSUPPORTED[function](fmu), function, "not supported")


def test_unsupported_function_declared_false_in_model_description(model_description):
    cs = model_description.coSimulation
    assert cs.providesDirectionalDerivative is False
    assert cs.canInterpolateInputs is False
    assert cs.maxOutputDerivativeOrder == 0
    assert cs.canRunAsynchronuously is False


# --------------------------------------------------------------------------------------
# fmi2Instantiate refusals: NULL and a logged reason


def _instantiate_refused(make_dut, fragments, **kwargs):
    d = make_dut(**kwargs)
    assert not d.instantiated, "fmi2Instantiate should have returned NULL"
    hits = d.find(0, ERROR, "fmi2Instantiate", *fragments)
    assert hits, "no error message with " + repr(fragments) + "; logged:\n" + (d.messages() or "  (nothing)")
    # Nothing was broken: a correct instantiation right after works.
    ok = make_dut()
    assert ok.instantiated, ok.messages()
    return hits[0]


def test_instantiate_wrong_guid(make_dut, fmu):
    wrong = fmu.guid[:-3] + ("0" if fmu.guid[-3] != "0" else "1") + fmu.guid[-2:]
    assert wrong != fmu.guid
    _instantiate_refused(make_dut, ["GUID", wrong, fmu.guid], guid=wrong)


def test_instantiate_empty_guid(make_dut):
    _instantiate_refused(make_dut, ["GUID"], guid="")


def test_instantiate_null_guid(make_dut):
    _instantiate_refused(make_dut, ["fmuGUID is NULL"], guid=None)


@pytest.mark.fmi2_only("fmuType is an argument of fmi2Instantiate; FMI 3.0 has one instantiate function per"
                      " interface (section 2.3.1)")
@pytest.mark.parametrize("fmu_type", [0, 2, -1])
def test_instantiate_not_co_simulation(make_dut, fmu_type):
    _instantiate_refused(make_dut, [f"fmuType = {fmu_type}", "Co-Simulation"], fmu_type=fmu_type)


@pytest.mark.parametrize(
    "uri, fragments",
    [
        ("http://example.org/dahlquist/resources", ["not a file URI", "http://example.org/dahlquist/resources"]),
        ("/plain/path/resources", ["not a file URI", "/plain/path/resources"]),
        ("file://fileserver/share/resources", ["host 'fileserver'", "file://fileserver/share/resources"]),
        ("file:relative/resources", ["no absolute path", "file:relative/resources"]),
        ("file:///tmp/bad%2", ["percent escape", "/tmp/bad%2"]),
        ("file:///tmp/%C3%28", ["UTF-8", "/tmp/%C3%28"]),
    ],
)
@pytest.mark.fmi2_only("FMI 3.0's resourcePath is a path, not a URI (section 2.3.1)")
def test_instantiate_bad_resource_uri(make_dut, uri, fragments):
    _instantiate_refused(make_dut, fragments, resource_uri=uri)


def test_instantiate_resource_folder_without_rate_file(make_dut, tmp_path):
    rec = _instantiate_refused(make_dut, ["cannot read", "default_decay_rate.txt"], resource_uri=tmp_path.as_uri())
    assert str(tmp_path / "default_decay_rate.txt") in rec.message


def test_instantiate_rate_file_that_is_a_fifo_is_refused_at_once(make_dut, tmp_path):
    """The rate file is read through regular_file: a FIFO is refused from its metadata,
    not opened (opening one blocks until a writer comes)."""
    os.mkfifo(tmp_path / "default_decay_rate.txt")
    rec = _instantiate_refused(make_dut, ["cannot read", "FIFO", "not opened"], resource_uri=tmp_path.as_uri())
    assert str(tmp_path / "default_decay_rate.txt") in rec.message


def test_instantiate_without_resource_location(make_dut):
    _instantiate_refused(make_dut, ["no resource location"], resource_uri=None)


def test_instantiate_null_instance_name(make_dut):
    _instantiate_refused(make_dut, ["instanceName is NULL"], name=None)


def test_instantiate_null_callbacks_returns_null(fmu, shared_slave, standard):
    if standard == "fmi3":
        # FMI 3.0 has no callback struct, and section 2.3.1 lets every callback be NULL ("Each
        # of these pointers can be NULL to indicate missing support"): the instance is made,
        # and works without a logger, also where it refuses a call.
        f = shared_slave._functions
        c = f["fmi3InstantiateCoSimulation"](b"x", fmu.guid.encode(), str(fmu.resources).encode() + b"/", False,
                                             False, False, False, None, 0, None, fmi3LogMessageCallback(),
                                             fmi3IntermediateUpdateCallback())
        assert c is not None
        try:
            assert f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, False, 0.0) == OK
            assert f["fmi3ExitInitializationMode"](c) == OK
            assert f["fmi3SetFloat64"](c, u32(fmu.element[fmu.K][0]), 1, (C.c_double * 1)(2.0), 1) == ERROR
        finally:
            f["fmi3FreeInstance"](c)
        return
    c = shared_slave._functions["fmi2Instantiate"](
        b"x", 1, fmu.guid.encode(), fmu.resources.as_uri().encode(), None, 0, 0
    )
    assert c is None


def test_null_instance_is_refused(shared_slave, standard):
    f = shared_slave._functions
    if standard == "fmi3":
        flags = [C.byref(C.c_bool()), C.byref(C.c_bool()), C.byref(C.c_bool()), C.byref(C.c_double())]
        assert f["fmi3DoStep"](None, 0.0, 0.1, True, *flags) == ERROR
        assert f["fmi3Reset"](None) == ERROR
        assert f["fmi3GetFloat64"](None, None, 0, None, 0) == ERROR
        f["fmi3FreeInstance"](None)  # must not crash
        return
    assert f["fmi2DoStep"](None, 0.0, 0.1, 1) == ERROR
    assert f["fmi2Reset"](None) == ERROR
    assert f["fmi2GetReal"](None, None, 0, None) == ERROR
    f["fmi2FreeInstance"](None)  # must not crash

