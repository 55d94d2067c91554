"""The packaged FMU as a tool sees it: fmpy's validation, the modelDescription's content,
and simulations with fmpy.simulate_fmu against the exact solution."""

import math
import zipfile

import fmpy
import fmpy.validation
import numpy as np
import pytest

T_END = 2.0
DT = 0.01


def exact(t, k, x0, u):
    e = np.exp(-k * t)
    return x0 * e + u / k * (1.0 - e)


# --------------------------------------------------------------------------------------
# Static checks


def test_fmpy_validation_passes(fmu_path):
    problems = fmpy.validation.validate_fmu(str(fmu_path))
    assert problems == []


def test_archive_layout(fmu_path):
    names = set(zipfile.ZipFile(fmu_path).namelist())
    assert {"modelDescription.xml", "binaries/linux64/dahlquist.so", "resources/default_decay_rate.txt"} <= names


def test_every_variable_is_described(model_description):
    variables = model_description.modelVariables
    assert [v.valueReference for v in variables] == list(range(len(variables))), "vr = declaration index"
    assert len({v.name for v in variables}) == len(variables)
    for v in variables:
        assert v.description and v.description.strip(), f"{v.name} has no description"
    names = [v.name for v in variables]
    expected = (
        ["k"]
        + [f"x0[{i}]" for i in range(1, 11)]
        + ["x_max", "integrator", "euler_substeps"]
        + [f"u[{i}]" for i in range(1, 11)]
        + ["hold", "panic_on_step"]
        + [f"x[{i}]" for i in range(1, 11)]
        + ["steps_taken"]
    )
    assert names == expected


def test_variable_attributes(model_description):
    var = {v.name: v for v in model_description.modelVariables}
    assert (var["k"].causality, var["k"].variability, var["k"].initial, var["k"].type) == (
        "parameter",
        "fixed",
        "exact",
        "Real",
    )
    assert var["x_max"].variability == "tunable"
    assert var["integrator"].type == "String" and var["integrator"].start == "exact"
    assert var["euler_substeps"].type == "Integer"
    assert (var["euler_substeps"].min, var["euler_substeps"].start) == ("1", "1")
    assert var["hold"].type == "Boolean" and var["hold"].causality == "input"
    for i in range(1, 11):
        assert float(var[f"x0[{i}]"].start) == i
        assert var[f"u[{i}]"].causality == "input" and float(var[f"u[{i}]"].start) == 0.0
        x = var[f"x[{i}]"]
        assert (x.causality, x.initial, x.start) == ("output", "calculated", None)
    assert var["steps_taken"].causality == "output" and var["steps_taken"].type == "Integer"


def test_units_are_defined(model_description):
    defined = {u.name for u in model_description.unitDefinitions}
    used = {v.unit for v in model_description.modelVariables if v.unit is not None}
    assert "1/s" in used
    assert used <= defined, f"units used but not defined: {used - defined}"
    (unit,) = [u for u in model_description.unitDefinitions if u.name == "1/s"]
    assert unit.baseUnit is not None and unit.baseUnit.s == -1


def test_log_categories(model_description):
    names = [c.name for c in model_description.logCategories]
    for required in ["logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"]:
        assert required in names
    assert "logEvents" in names
    for c in model_description.logCategories:
        assert c.description


def test_co_simulation_capabilities(model_description):
    cs = model_description.coSimulation
    assert model_description.modelExchange is None
    assert cs.modelIdentifier == "dahlquist"
    assert cs.canHandleVariableCommunicationStepSize is True
    assert cs.canGetAndSetFMUstate is True
    assert cs.canSerializeFMUstate is True
    assert cs.needsExecutionTool is False
    assert cs.canBeInstantiatedOnlyOncePerProcess is False


def test_model_structure(model_description):
    var = {v.name: v for v in model_description.modelVariables}
    outputs = [u.variable.name for u in model_description.outputs]
    assert outputs == [f"x[{i}]" for i in range(1, 11)] + ["steps_taken"]
    for u in model_description.outputs:
        assert u.dependencies == [], f"{u.variable.name} has no direct feedthrough"
    initial = {u.variable.name: [d.name for d in u.dependencies] for u in model_description.initialUnknowns}
    for i in range(1, 11):
        assert initial[f"x[{i}]"] == [f"x0[{i}]"]
    assert var["k"].valueReference == 0


def test_default_experiment_and_start_of_k(model_description, fmu_path):
    de = model_description.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 2.0, 0.01)
    rate = zipfile.ZipFile(fmu_path).read("resources/default_decay_rate.txt").decode().strip()
    k = next(v for v in model_description.modelVariables if v.name == "k")
    assert float(k.start) == float(rate)


# --------------------------------------------------------------------------------------
# Simulation against the exact solution


CASES = [
    # (k, x0 (per channel), u (per channel))
    (1.5, [float(i) for i in range(1, 11)], [0.0] * 10),
    (0.3, [float(i) for i in range(1, 11)], [0.5 * i for i in range(10)]),
    (4.0, [-2.0, 0.0, 1e-3, 7.5, -10.0, 3.0, 100.0, -0.25, 2.0, 1.0], [1.0, -3.0, 0.0, 8.0, 2.0, -1.0, 0.1, 5.0, -2.5, 40.0]),
    (12.0, [1.0] * 10, [float(-i) for i in range(10)]),
]


def _check_exact(result, k, x0, u):
    t = result["time"]
    assert len(t) == int(round(T_END / DT)) + 1
    assert t[-1] == pytest.approx(T_END)
    for i in range(10):
        want = exact(t, k, x0[i], u[i])
        scale = max(abs(x0[i]), abs(u[i] / k), 1e-300)
        # relative to the scale of the solution, so that zero crossings do not dominate
        np.testing.assert_allclose(result[f"x[{i + 1}]"], want, rtol=1e-12, atol=1e-12 * scale, err_msg=f"x[{i + 1}]")
    np.testing.assert_array_equal(result["steps_taken"], np.arange(len(t)))


@pytest.mark.parametrize("k, x0, u", CASES)
def test_simulate_with_start_values(fmu_path, k, x0, u):
    start = {"k": k}
    start.update({f"x0[{i + 1}]": x0[i] for i in range(10)})
    start.update({f"u[{i + 1}]": u[i] for i in range(10)})
    result = fmpy.simulate_fmu(
        str(fmu_path), fmi_type="CoSimulation", stop_time=T_END, output_interval=DT, start_values=start
    )
    _check_exact(result, k, x0, u)


@pytest.mark.parametrize("k, x0, u", CASES[1:3])
def test_simulate_with_input_signal(fmu_path, k, x0, u):
    dtype = [("time", np.float64)] + [(f"u[{i + 1}]", np.float64) for i in range(10)]
    signal = np.array([(0.0, *u), (T_END, *u)], dtype=dtype)
    start = {"k": k}
    start.update({f"x0[{i + 1}]": x0[i] for i in range(10)})
    result = fmpy.simulate_fmu(
        str(fmu_path), fmi_type="CoSimulation", stop_time=T_END, output_interval=DT, start_values=start, input=signal
    )
    _check_exact(result, k, x0, u)


def test_simulate_default_start_values(fmu_path, model_description):
    k = float(next(v.start for v in model_description.modelVariables if v.name == "k"))
    result = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=T_END, output_interval=DT)
    _check_exact(result, k, [float(i) for i in range(1, 11)], [0.0] * 10)


# --------------------------------------------------------------------------------------
# Explicit Euler: first order


def _euler_error(fmu_path, k, x0, u, substeps, dt):
    start = {"k": k, "integrator": "euler", "euler_substeps": substeps, "x0[1]": x0, "u[1]": u}
    r = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=T_END, output_interval=dt, start_values=start)
    assert r["time"][-1] == pytest.approx(T_END)
    return r["x[1]"][-1] - exact(T_END, k, x0, u)


@pytest.mark.parametrize("k, x0, u", [(1.5, 1.0, 0.0), (3.0, 2.0, 1.5), (0.7, -4.0, 2.0)])
def test_euler_is_first_order_in_substeps(fmu_path, k, x0, u):
    errors = [_euler_error(fmu_path, k, x0, u, m, DT) for m in (1, 2, 4, 8)]
    # leading term of the global error of explicit Euler for dx/dt = -k x + u:
    # x_n - x(T) = -(x0 - u/k) e^{-kT} k^2 T h / 2 + O(h^2), with h = DT / substeps
    for m, err in zip((1, 2, 4, 8), errors):
        h = DT / m
        predicted = -(x0 - u / k) * math.exp(-k * T_END) * k * k * T_END * h / 2
        assert err == pytest.approx(predicted, rel=0.05), f"substeps {m}"
    for coarse, fine in zip(errors, errors[1:]):
        assert coarse / fine == pytest.approx(2.0, rel=0.05), errors


def test_euler_error_halves_with_the_communication_step(fmu_path):
    e_coarse = _euler_error(fmu_path, 2.0, 1.0, 0.5, 1, 0.02)
    e_fine = _euler_error(fmu_path, 2.0, 1.0, 0.5, 1, 0.01)
    assert e_coarse / e_fine == pytest.approx(2.0, rel=0.05)
    # and the same total number of Euler steps gives the same result
    assert _euler_error(fmu_path, 2.0, 1.0, 0.5, 2, 0.02) == pytest.approx(e_fine, rel=1e-9)


def test_euler_with_one_substep_is_the_euler_formula(fmu_path):
    k, x0, u, h = 2.0, 1.0, 0.5, 0.01
    x = x0
    for _ in range(int(round(T_END / h))):
        x += h * (-k * x + u)
    err = _euler_error(fmu_path, k, x0, u, 1, h)
    assert exact(T_END, k, x0, u) + err == pytest.approx(x, rel=1e-13)
