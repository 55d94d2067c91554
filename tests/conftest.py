"""The pytest fixtures of the tests; what they share besides is in tests/support/ (paths,
fmi, states, scenario, bounded, arms)."""

from __future__ import annotations

import pathlib

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave

from support.fmi import Dut, ExtractedFmu, Fmu, extract
from support.paths import layer_test_fmu, packaged_fmu
from support.scenario import PHASES, Reference, assert_refused_with_error_state, scenario_actions


def pytest_configure(config):
    # The tests of third-party tools (test_third_party.py) skip where the tools are not
    # installed, as in a fresh clone: the summary says why, not only "s".
    if not any(c in config.option.reportchars for c in "sSaA"):
        config.option.reportchars += "s"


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
def fmu(extracted, model_description) -> Fmu:
    return Fmu(extracted, model_description)


@pytest.fixture(scope="session")
def shared_slave(fmu) -> FMU2Slave:
    """The loaded library, shared by all instances made with ``make_dut``."""
    return fmu.slave()


@pytest.fixture
def make_dut(fmu, shared_slave):
    """Factory: ``make_dut(**Dut kwargs)``; every instance is freed after the test."""
    made: list[Dut] = []

    def make(**kwargs) -> Dut:
        kwargs.setdefault("slave", shared_slave)
        target = kwargs.pop("fmu", fmu)
        d = Dut(target, **kwargs)
        made.append(d)
        return d

    yield make
    for d in made:
        d.free()


@pytest.fixture
def dut(make_dut) -> Dut:
    d = make_dut()
    assert d.instantiated, "fmi2Instantiate failed:\n" + d.messages()
    return d


@pytest.fixture(scope="session")
def reference(fmu, shared_slave) -> Reference:
    """The reference run's records, made once on a fresh instance."""
    d = Dut(fmu, slave=shared_slave, name="reference")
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
