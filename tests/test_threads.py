"""Instances are independent: 16 instances with different parameters, stepped by 8 Python
threads at once (ctypes releases the GIL during each FMI call, so the FMU code really runs
concurrently), give exactly the results of the same 16 runs made one after another.
The layer has no process-global mutable state; this is what would catch one."""

import threading
from concurrent.futures import ThreadPoolExecutor

from support.fmi import OK
from support.fmi3 import open_dut
from support.scenario import scenario_actions

# Both the FMI 2.0 FMU and its FMI 3.0 twin (conftest.pytest_generate_tests).
STANDARDS = ("fmi2", "fmi3")

N_INSTANCES = 16
N_THREADS = 8
N_STEPS = 300
H = 0.005


def config(i):
    return dict(
        k=0.2 + 0.37 * i,
        x0=[(i + 1) * (j - 4.5) for j in range(10)],
        u=[((i * 7 + j * 3) % 11) - 5.0 for j in range(10)],
        integrator="euler" if i % 2 else "exact",
        substeps=1 + 997 * (i % 4),  # up to ~3000 Euler substeps: real work inside each call
        # the last instances discard at some point (x_max small), exercising that path too
        x_max=1e6 if i < 12 else 30.0 + i,
    )


def run_one(fmu, slave, i, barrier=None):
    c = config(i)
    d = open_dut(fmu, slave=slave, name=f"inst{i}", logging_on=True)
    try:
        assert d.instantiated, d.messages()
        if barrier is not None:
            barrier.wait(timeout=30)
        d.must(d.set_real([fmu.K] + fmu.X0 + [fmu.X_MAX], [c["k"]] + c["x0"] + [c["x_max"]]))
        d.must(d.set_string([fmu.INTEGRATOR], [c["integrator"]]))
        d.must(d.set_integer([fmu.SUBSTEPS], [c["substeps"]]))
        d.must(d.setup(0.0, N_STEPS * H * 2))
        d.must(d.enter_init())
        d.must(d.set_real(fmu.U, c["u"]))
        d.must(d.exit_init())
        trace = []
        t = 0.0
        for n in range(N_STEPS):
            s = d.step(t, H)
            if s != OK:
                trace.append(("status", n, s))
                break
            t += H
            trace.append(d.get_real_bytes(fmu.X)[1])
            if n % 50 == 0:  # change an input now and then
                d.must(d.set_real([fmu.U[n % 10]], [float(n % 7)]))
        trace.append(d.state_bytes())
        log = [(r.status, r.category, r.message, r.instance) for r in d.log]
        return trace, log
    finally:
        d.free()


def test_concurrent_instances_match_sequential_runs(fmu, shared_slave):
    sequential = [run_one(fmu, shared_slave, i) for i in range(N_INSTANCES)]
    barrier = threading.Barrier(N_THREADS)
    with ThreadPoolExecutor(max_workers=N_THREADS) as pool:
        futures = [pool.submit(run_one, fmu, shared_slave, i, barrier) for i in range(N_INSTANCES)]
        concurrent = [f.result(timeout=120) for f in futures]

    for i, (seq, conc) in enumerate(zip(sequential, concurrent)):
        assert seq[0] == conc[0], f"instance {i}: results differ between sequential and threaded runs"
        assert seq[1] == conc[1], f"instance {i}: logged messages differ"
    # The runs really differ from one another (different parameters), and the logs went to
    # the right instance (FMI 3.0's callback has no instance name: Dut3 names a message by
    # the instance whose environment it came with, so there the k of each log is the check).
    assert len({tuple(s[0]) for s in sequential}) == N_INSTANCES
    for i, (_, log) in enumerate(sequential):
        assert log, f"instance {i} logged nothing"
        assert all(inst == f"inst{i}" for *_, inst in log)
        assert any(f"k = {config(i)['k']} 1/s" in msg for _, _, msg, _ in log)
    discarded = [i for i, (trace, _) in enumerate(sequential) if trace[-2][0] == "status"]
    assert discarded, "no instance exercised the discard path"


def test_one_instance_called_from_different_threads(fmu, shared_slave, reference):
    """FMI allows calls from any thread as long as they do not overlap."""
    d = open_dut(fmu, slave=shared_slave, name="wanderer")
    try:
        with ThreadPoolExecutor(max_workers=4) as pool:
            records = []
            for _, action in scenario_actions(fmu):
                r = pool.submit(action, d).result(timeout=30)
                if r is not None:
                    records.append(r)
        assert records == reference.records
    finally:
        d.free()
