"""A second, independent importer: libcosim (through libcosimpy, which uses FMI Library).

Notes on the libcosimpy 0.0.6 API: times and step sizes are integer NANOSECONDS
(``from_step_size(10_000_000)`` is 0.01 s; ``simulate_until(1_000_000_000)`` is 1 s). The
time-series observer stores a sample for step 0 (the initial value) too, but
``time_series_real_samples`` trims its result by counting step numbers equal to 0, so a read
from step 0 loses its last row; the tests read from step 1 (times 0.01 s .. 1 s).
libcosim's fixed-step algorithm is a Jacobi master: connected inputs get the outputs of the
start of the step, and slaves are stepped in parallel worker threads.
"""

import math

import numpy as np
import pytest
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

NS = 1_000_000_000
STEP_NS = 10_000_000  # 0.01 s
END_NS = NS  # 1 s
N = END_NS // STEP_NS

log_output_level(CosimLogLevel.WARNING)


def exact(t, k, x0, u):
    e = math.exp(-k * t)
    return x0 * e + u / k * (1.0 - e)


class Sim:
    def __init__(self):
        self.execution = CosimExecution.from_step_size(step_size=STEP_NS)
        self.last = CosimObserver.create_last_value()
        self.series = CosimObserver.create_time_series()
        assert self.execution.add_observer(self.last)
        assert self.execution.add_observer(self.series)
        self.slaves = []  # keep the CosimLocalSlave objects alive

    def add(self, fmu_path, name):
        slave = CosimLocalSlave(fmu_path=str(fmu_path), instance_name=name)
        self.slaves.append(slave)
        index = self.execution.add_local_slave(slave)
        assert index >= 0, f"libcosim refused {fmu_path}"
        return index


@pytest.fixture
def md(model_description):
    vr = {v.name: v.valueReference for v in model_description.modelVariables}
    vr["X"] = [vr[f"x[{i}]"] for i in range(1, 11)]
    vr["U"] = [vr[f"u[{i}]"] for i in range(1, 11)]
    vr["X0"] = [vr[f"x0[{i}]"] for i in range(1, 11)]
    return vr


K = 2.3
X0 = [1.0, -2.0, 3.0, 0.5, 10.0, -7.0, 0.0, 4.0, -0.25, 6.0]
U = [0.5, 1.0, -1.5, 0.0, 3.0, -2.0, 0.7, 9.0, 0.25, -6.0]


def test_libcosim_matches_the_exact_solution(fmu_path, md):
    sim = Sim()
    i = sim.add(fmu_path, "dahlquist")
    ex = sim.execution
    assert [v.name.decode() for v in ex.slave_variables(i)][:2] == ["k", "x0[1]"]
    assert ex.real_initial_value(i, md["k"], K)
    for j in range(10):
        assert ex.real_initial_value(i, md["X0"][j], X0[j])
        assert ex.real_initial_value(i, md["U"][j], U[j])
    for vr in md["X"]:
        assert sim.series.start_time_series(i, vr, CosimVariableType.REAL)

    assert ex.simulate_until(END_NS), "libcosim simulation failed"
    assert ex.status().current_time == END_NS

    x = sim.last.last_real_values(i, md["X"])
    for j in range(10):
        want = exact(1.0, K, X0[j], U[j])
        assert x[j] == pytest.approx(want, rel=1e-12), f"x[{j + 1}]"
    assert sim.last.last_integer_values(i, [md["steps_taken"]]) == [N]
    assert sim.last.last_real_values(i, [md["k"]]) == [K]

    for j, vr in enumerate(md["X"]):
        times, steps, values = sim.series.time_series_real_samples(i, vr, from_step=1, sample_count=N + 10)
        assert list(steps) == list(range(1, N + 1))
        assert list(times) == [n * STEP_NS for n in range(1, N + 1)]
        want = [exact(n * STEP_NS / NS, K, X0[j], U[j]) for n in range(1, N + 1)]
        scale = max(abs(X0[j]), abs(U[j] / K))
        np.testing.assert_allclose(values, want, rtol=1e-12, atol=1e-12 * scale, err_msg=f"x[{j + 1}]")


def test_libcosim_override_changes_the_input(fmu_path, md):
    """u[1] overridden half way: the exact solution restarts from x(0.5) with the new input."""
    sim = Sim()
    i = sim.add(fmu_path, "d")
    override = CosimManipulator.create_override()
    assert sim.execution.add_manipulator(override)
    assert sim.execution.real_initial_value(i, md["k"], K)
    assert sim.execution.real_initial_value(i, md["U"][0], 1.0)
    assert sim.execution.simulate_until(END_NS // 2)
    assert override.slave_real_values(i, [md["U"][0]], [-4.0])
    assert sim.execution.simulate_until(END_NS)
    (x1,) = sim.last.last_real_values(i, [md["X"][0]])
    half = exact(0.5, K, 1.0, 1.0)
    assert x1 == pytest.approx(exact(0.5, K, half, -4.0), rel=1e-12)


def test_libcosim_two_connected_instances(fmu_path, md):
    """x[1] of A drives u[1] of B; B sees A's output of the start of each step (Jacobi)."""
    sim = Sim()
    a = sim.add(fmu_path, "A")
    b = sim.add(fmu_path, "B")
    ex = sim.execution
    ka, kb = 1.1, 3.7
    assert ex.real_initial_value(a, md["k"], ka)
    assert ex.real_initial_value(b, md["k"], kb)
    assert ex.real_initial_value(a, md["U"][0], 2.0)
    assert ex.real_initial_value(b, md["X0"][0], -1.0)
    assert ex.connect_real_variables(a, md["X"][0], b, md["U"][0]) == 0
    assert ex.simulate_until(END_NS)

    h = STEP_NS / NS
    xa, xb = 1.0, -1.0  # x0[1] of A (start value) and of B
    for _ in range(N):
        ua = xa  # B's input during the step: A's output at its start
        xa = exact(h, ka, xa, 2.0)
        xb = exact(h, kb, xb, ua)
    (got_a,) = sim.last.last_real_values(a, [md["X"][0]])
    (got_b,) = sim.last.last_real_values(b, [md["X"][0]])
    assert got_a == pytest.approx(exact(1.0, ka, 1.0, 2.0), rel=1e-12)
    assert got_a == pytest.approx(xa, rel=1e-12)
    assert got_b == pytest.approx(xb, rel=1e-12)
    # B's other channels are untouched by the connection: x0[i] e^{-kb t}
    others = sim.last.last_real_values(b, md["X"][1:])
    for j, v in enumerate(others, start=2):
        assert v == pytest.approx(j * math.exp(-kb), rel=1e-12)
