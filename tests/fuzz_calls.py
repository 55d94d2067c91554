"""A seeded campaign of careless and hostile FMI call sequences against the packaged FMUs
(issue 16), each case in its own process with a time limit and a memory cap.

A case is a sequence of calls drawn from a seeded generator: the life-cycle functions in any
order, fmi2SetReal of a parameter or input with a value from normal to absurd (zero,
negative, 1e308, NaN, inf, 5e-324), fmi2DoStep with steps from normal to absurd,
fmi2GetReal of every output, fmi2GetFMUstate/fmi2SetFMUstate, fmi2Reset. The oracle:

- every call returns within the case's time limit, and the process neither aborts nor
  exceeds the memory cap;
- a call the standard's state table (FMI 2.0, section 4.2.4, co-simulation) does not allow
  in the instance's state is refused with fmi2Error; an allowed call returns a legal status,
  and the state the oracle tracks follows it (fmi2Error: the error state, fmi2Fatal: done);
- no call returns fmi2OK (or fmi2Warning) with a non-finite output: after every successful
  fmi2ExitInitializationMode and fmi2DoStep all Real outputs are read and must be finite.

    python tests/fuzz_calls.py [--cases N] [--seed S] [--fmus a,b] [--timeout SECONDS]

prints one line per failing case (its seed and the calls up to the failure) and a summary;
exits 1 if a case failed. scripts/fuzz runs a long campaign; tests/test_fuzz.py a short one.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import random
import resource
import sys
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
FMUS = ["dahlquist", "joint_dob", "nn_adaptive_ctrl", "flex_arm_plant"]
MEMORY_CAP = 4 << 30  # bytes of address space per case
CALLS_PER_CASE = 40

# The states of an FMI 2.0 co-simulation instance (section 4.2.4) and, per function, the
# states in which the standard allows it.
SETTABLE_BEFORE_INIT = {"instantiated", "initializationMode"}
ANY_LIVE = {"instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated", "error"}
ALLOWED = {
    "setup": {"instantiated"},
    "enter_init": {"instantiated"},
    "exit_init": {"initializationMode"},
    "step": {"stepComplete"},
    "terminate": {"stepComplete", "stepFailed"},
    "reset": ANY_LIVE,
    "set_real": {"instantiated", "initializationMode", "stepComplete"},
    "get_real": {"initializationMode", "stepComplete", "stepFailed", "terminated", "error"},
    "get_state": ANY_LIVE,
    "set_state": ANY_LIVE,
}

# The calls without arguments and the state each leads to when it succeeds.
TRANSITIONS = {"enter_init": "initializationMode", "exit_init": "stepComplete", "terminate": "terminated",
               "reset": "instantiated"}
# What a master does next in each state most of the time (a careless master follows the life
# cycle and now and then does something else), so that the cases reach every state.
NEXT = {
    "instantiated": ["setup", "enter_init", "set_real"],
    "initializationMode": ["exit_init", "exit_init", "set_real"],
    "stepComplete": ["step", "step", "step", "step", "set_real", "get_real", "get_state"],
    "stepFailed": ["terminate", "reset", "set_state"],
    "terminated": ["reset", "get_real"],
    "error": ["reset", "set_state"],
}
FOLLOWS_LIFE_CYCLE = 0.75
HOSTILE_VALUE = 0.3

VALUES = [0.0, 1.0, -1.0, 0.5, 1e-3, 2.0, 10.0, 1e3, -1e3, 1e9, -1e9, 1e100, 1e308, -1e308,
          5e-324, 1e-12, math.nan, math.inf, -math.inf]
STEPS = [1e-3, 1e-3, 1e-3, 2e-3, 5e-4, 1e-4, 0.01, 0.1, 1.0, 1e6, 1e300, 5e-324, 1e-13, 0.0, -1e-3,
         math.nan, math.inf]


_EXTRACTED: dict = {}


def _fmu(name: str):
    """The extracted FMU `name` (the project's FMUs from FLEXARM_FMUS or build/fmus, the test
    model from FLEXARM_TEST_FMUS or build/test-fmus), extracted once per campaign: the cases'
    processes are forks that inherit it."""
    if name not in _EXTRACTED:
        import tempfile

        import fmpy
        from support.fmi import ExtractedFmu

        from support import paths

        path = (paths.TEST_FMUS if name == "dahlquist" else paths.FMUS) / f"{name}.fmu"
        unzipped = fmpy.extract(str(path), unzipdir=tempfile.mkdtemp(prefix=f"flexarm-fuzz-{name}-"))
        _EXTRACTED[name] = ExtractedFmu(unzipped, fmpy.read_model_description(str(path)))
    return _EXTRACTED[name]


def run_case(name: str, seed: int) -> list[str]:
    """One case; returns the calls made. Raises AssertionError where the oracle fails."""
    from support.fmi import Dut

    rng = random.Random(seed)
    fmu = _fmu(name)
    reals = [v for v in fmu.md.modelVariables if v.type == "Real"]
    settable = [v for v in reals if v.causality in ("parameter", "input")]
    outputs = [v.valueReference for v in reals if v.causality == "output"]
    d = Dut(fmu, slave=fmu.slave())
    state, t, saved, calls = "instantiated", 0.0, [], []

    def check_outputs(after: str):
        status, values = d.get_real(outputs)
        assert status in (OK, WARNING), f"fmi2GetReal of the outputs after {after}: status {status}"
        bad = [v.name for v, x in zip([v for v in reals if v.causality == "output"], values) if not math.isfinite(x)]
        assert not bad, f"{after} returned OK with non-finite outputs {bad[:5]}"

    try:
        for _ in range(CALLS_PER_CASE):
            if rng.random() < FOLLOWS_LIFE_CYCLE:
                function = rng.choice(NEXT[state])
            else:
                function = rng.choice(list(ALLOWED))
            allowed = state in ALLOWED[function]
            if function == "setup":
                start = rng.choice([0.0, 0.0, 1.0, 2.0 ** 53, -1.0])
                calls.append(f"setup({start})")
                status = d.setup(start)
                new = "instantiated"
                if status in (OK, WARNING):
                    t = start
            elif function in TRANSITIONS:
                calls.append(f"{function}()")
                status, new = getattr(d, function)(), TRANSITIONS[function]
                if function == "reset" and status == OK:
                    t = 0.0
            elif function == "step":
                h = rng.choice(STEPS) if rng.random() < HOSTILE_VALUE else 1e-3
                calls.append(f"step({t!r}, {h!r})")
                status = d.step(t, h)
                new = {OK: "stepComplete", WARNING: "stepComplete", DISCARD: "stepFailed"}.get(status, state)
                if status in (OK, WARNING):
                    t = t + h
            elif function == "set_real":
                v = rng.choice(settable)
                start = float(v.start) if v.start is not None else 1.0
                x = rng.choice(VALUES) if rng.random() < HOSTILE_VALUE else start * rng.choice([1.0, 0.5, 2.0, -1.0])
                calls.append(f"set_real({v.name}, {x!r})")
                status, new = d.set_real([v.valueReference], [x]), state
                # The variable's causality and variability refine the table (section 4.2.4:
                # after initialization only inputs and tunable parameters): a variable that
                # cannot be set now is a call that is not allowed.
                allowed = allowed and (state != "stepComplete" or v.causality == "input"
                                       or v.variability == "tunable")
            elif function == "get_real":
                calls.append("get_real(outputs)")
                status, _ = d.get_real(outputs)
                new = state
            elif function == "get_state":
                calls.append("get_state()")
                status, p = d.get_state()
                new = state
                if status == OK:
                    saved.append((p, state, t))
            else:  # set_state
                if not saved:
                    continue
                p, saved_state, saved_t = rng.choice(saved)
                calls.append("set_state(saved)")
                status = d.set_state(p)
                new = saved_state if status == OK else state
                if status == OK:
                    t = saved_t
            if allowed is False:
                # refused, and nothing changes (not even the state)
                assert status == ERROR, f"{calls[-1]} in state {state}: not allowed, returned {status}"
                continue
            assert status in (OK, WARNING, DISCARD, ERROR, FATAL), f"{calls[-1]}: status {status}"
            if status == FATAL:
                raise AssertionError(f"{calls[-1]} returned fmi2Fatal")
            if status == ERROR:
                state = "error"
                continue
            state = new
            if function in ("exit_init", "step") and status in (OK, WARNING):
                check_outputs(calls[-1])
    except AssertionError as e:
        raise AssertionError(f"{e}\n  calls: " + "; ".join(calls)) from None
    finally:
        d.free()
    return calls


def _child(name: str, seed: int, queue):
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))
    try:
        run_case(name, seed)
        queue.put(None)
    except BaseException:
        queue.put(traceback.format_exc(limit=1))


def campaign(cases: int, seed: int, fmus: list[str], timeout: float) -> list[str]:
    """Runs `cases` cases round-robin over `fmus`; the failures' reports."""
    context = multiprocessing.get_context("fork")
    for name in fmus:
        _fmu(name)
    failures = []
    for k in range(cases):
        name, case_seed = fmus[k % len(fmus)], seed * 1_000_003 + k
        queue = context.Queue()
        p = context.Process(target=_child, args=(name, case_seed, queue))
        p.start()
        p.join(timeout)
        if p.is_alive():
            p.kill()
            p.join()
            failures.append(f"{name} seed {case_seed}: did not finish within {timeout} s")
            continue
        if p.exitcode != 0:
            failures.append(f"{name} seed {case_seed}: the process ended with code {p.exitcode}")
            continue
        report = queue.get()
        if report is not None:
            failures.append(f"{name} seed {case_seed}: {report.strip().splitlines()[-1]}")
    return failures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=400)
    parser.add_argument("--seed", type=int, default=16)
    parser.add_argument("--fmus", default=",".join(FMUS))
    parser.add_argument("--timeout", type=float, default=60.0)
    args = parser.parse_args(argv)
    failures = campaign(args.cases, args.seed, args.fmus.split(","), args.timeout)
    for f in failures:
        print(f)
    print(f"{args.cases} cases, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
