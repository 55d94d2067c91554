"""The pytest fixtures of the tests; what they share besides is in tests/support/ (paths,
fmi, states, scenario, bounded, arms)."""

from __future__ import annotations

import pathlib

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave

from support.fmi import Dut, ExtractedFmu, Fmu, extract
from support.fmi3 import extract3, open_dut
from support.paths import layer_test_fmu, packaged_fmu
from support.scenario import PHASES, Reference, assert_refused_with_error_state, scenario_actions


def pytest_configure(config):
    config.addinivalue_line("markers", "fmi2_only(reason): skipped for FMI 3.0 (see pytest_generate_tests)")
    config.addinivalue_line("markers", "fmi3_xfail(reason): strict xfail for FMI 3.0 (see pytest_generate_tests)")
    # The tests of third-party tools (test_third_party.py) skip where the tools are not
    # installed, as in a fresh clone: the summary says why, not only "s".
    if not any(c in config.option.reportchars for c in "sSaA"):
        config.option.reportchars += "s"


def pytest_generate_tests(metafunc):
    """A module that sets ``STANDARDS = ("fmi2", "fmi3")`` runs each of its tests that uses
    the test model (the fixtures ``fmu``, ``dut``, ``make_dut``, ``reference``, ...) once per
    standard, with ids ``[fmi2]`` / ``[fmi3]``. A test marked ``fmi2_only(reason)`` is skipped
    for FMI 3.0 with that reason; one marked ``fmi3_xfail(reason)`` (an FMI 3.0 behaviour of
    the FMUs that contradicts the standard) is a strict xfail for FMI 3.0."""
    standards = getattr(metafunc.module, "STANDARDS", None)
    if standards is None or "standard" not in metafunc.fixturenames:
        return
    params = []
    for standard in standards:
        marks = []
        if standard == "fmi3":
            if (m := metafunc.definition.get_closest_marker("fmi2_only")) is not None:
                marks.append(pytest.mark.skip(reason="FMI 2.0 only: " + m.args[0]))
            if (m := metafunc.definition.get_closest_marker("fmi3_xfail")) is not None:
                marks.append(pytest.mark.xfail(strict=True, reason=m.args[0]))
        params.append(pytest.param(standard, marks=marks, id=standard))
    metafunc.parametrize("standard", params, indirect=True, scope="session")


@pytest.fixture(scope="session")
def standard(request) -> str:
    """The FMI version the test model is driven through: "fmi2" unless the module asks for
    both (``STANDARDS``, see pytest_generate_tests)."""
    return getattr(request, "param", "fmi2")


@pytest.fixture(scope="session")
def fmu_path() -> pathlib.Path:
    return layer_test_fmu("dahlquist.fmu")


@pytest.fixture(scope="session")
def model_description(fmu_path):
    return fmpy.read_model_description(str(fmu_path))


@pytest.fixture(scope="session")
def extracted(fmu_path, tmp_path_factory) -> pathlib.Path:
    """A private extracted copy of the FMU (never modified by the tests)."""
    target = tmp_path_factory.mktemp("dahlquist_extracted")
    return pathlib.Path(fmpy.extract(str(fmu_path), unzipdir=str(target)))


@pytest.fixture(scope="session")
def fmu(standard, extracted, model_description, fmu_path, tmp_path_factory) -> Fmu:
    """The test model in ``standard``: the FMI 2.0 FMU or its FMI 3.0 twin (an Fmu3, which
    speaks the FMI 2.0 value references, see support.fmi3)."""
    if standard == "fmi3":
        return extract3(fmu_path, layer_test_fmu("fmi3/dahlquist.fmu"), tmp_path_factory.mktemp("dahlquist3"))
    return Fmu(extracted, model_description)


@pytest.fixture(scope="session")
def shared_slave(fmu) -> FMU2Slave:  # or an FMU3Slave
    """The loaded library, shared by all instances made with ``make_dut``."""
    return fmu.slave()


@pytest.fixture
def make_dut(fmu, shared_slave):
    """Factory: ``make_dut(**Dut kwargs)``; every instance is freed after the test."""
    made: list[Dut] = []

    def make(**kwargs) -> Dut:
        kwargs.setdefault("slave", shared_slave)
        target = kwargs.pop("fmu", fmu)
        d = open_dut(target, **kwargs)
        made.append(d)
        return d

    yield make
    for d in made:
        d.free()


@pytest.fixture
def dut(make_dut) -> Dut:
    d = make_dut()
    assert d.instantiated, "instantiation failed:\n" + d.messages()
    return d


@pytest.fixture(scope="session")
def reference(fmu, shared_slave) -> Reference:
    """The reference run's records, made once on a fresh instance."""
    d = open_dut(fmu, slave=shared_slave, name="reference")
    assert d.instantiated, d.messages()
    acts = scenario_actions(fmu)
    records = []
    split = {}
    for i, (_, fn) in enumerate(acts):
        for phase, at in PHASES.items():
            if at == i:
                split[phase] = len(records)
        r = fn(d)
        if r is not None:
            records.append(r)
    d.free()
    return Reference(records, split)


@pytest.fixture(params=["fmu_state", "reset"])
def recovery(request):
    """How an instance refused into the error state is recovered (see
    support.scenario.assert_refused_with_error_state)."""
    return request.param


@pytest.fixture
def refused(make_dut, fmu, reference, recovery):
    """``refused(phase, bad_call, function, *fragments)`` -> the Dut after the checks of
    support.scenario.assert_refused_with_error_state, once per recovery."""

    def check(phase, bad_call, function, *fragments):
        return assert_refused_with_error_state(make_dut, fmu, reference, phase, recovery, bad_call, function,
                                               *fragments)

    return check


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, ExtractedFmu]:
    """The project's three FMUs (FLEXARM_FMUS, build/fmus), extracted once per module."""
    return {name: extract(packaged_fmu(f"{name}.fmu"), tmp_path_factory.mktemp(name))
            for name in ("flex_arm_plant", "joint_dob", "nn_adaptive_ctrl")}


@pytest.fixture
def make(fmus):
    """make(fmu name, logging_on=...) -> an instantiated Dut of a project FMU, freed after
    the test."""
    made: list[Dut] = []

    def instance(name: str, logging_on=True) -> Dut:
        d = Dut(fmus[name], slave=fmus[name].slave(), logging_on=logging_on)
        assert d.instantiated, d.messages()
        made.append(d)
        return d

    yield instance
    for d in made:
        d.free()
