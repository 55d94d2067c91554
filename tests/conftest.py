"""Shared fixtures and helpers for the tests of the FMI 2.0 Co-Simulation layer, run on the
packaged test model ``dahlquist.fmu``.

The FMU is loaded with fmpy's ``FMU2Slave`` (for the shared library and the ctypes
signatures of the 2.0 API), but every FMI function is called through the raw ctypes
function objects in ``slave._functions`` so that the status code is *returned*, not raised
as ``fmpy.fmi2.FMICallException``, and so that NULL pointers can be passed.

Log capture: the FMU calls the variadic ``fmi2CallbackLogger``; ctypes cannot read
variadic arguments, so fmpy's native ``addLoggerProxy`` is installed in front of our
Python callback. The proxy formats ``message`` with ``vsnprintf`` and forwards the result.
It keeps the Python callback in ONE process-global slot, so all instances share a single
dispatcher (``_dispatch``) that routes each message by its ``componentEnvironment``, which
is a unique integer per instance. (A second, raw callback in ``RAW_LOGGER`` reads the
format string and the first variadic argument directly; see ``test_logging.py``.)
"""

from __future__ import annotations

import ctypes as C
import itertools
import json
import os
import pathlib
import resource
import struct
import subprocess
import sys
import textwrap
import tomllib
import zlib
from dataclasses import dataclass, field
from typing import Callable, Sequence

import fmpy
import numpy as np
import pytest
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
)
from fmpy.logging import addLoggerProxy

# --------------------------------------------------------------------------------------
# Constants

FMU_DIR_ENV = "FLEXARM_TEST_FMUS"
DEFAULT_FMU_DIR = "/work/main/build/test-fmus"
BUILD_COMMAND = "cd /work/main && cargo run --release -p fmu_pack -- --test-models build/test-fmus"

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ["fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"]

DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = range(4)

# Order of the layer's `State` enum (fmus/fmi2/src/state.rs); the first byte of the
# postcard payload of a serialized FMU state is this index.
STATES = [
    "instantiated",
    "initializationMode",
    "stepComplete",
    "stepFailed",
    "terminated",
    "error",
    "fatal",
]

STATE_MAGIC = b"FXFMUST\0"

# --------------------------------------------------------------------------------------
# Logging


@dataclass(frozen=True)
class LogRecord:
    status: int
    category: str
    message: str
    instance: str


_LOGS: dict[int, list] = {}
_ENV_IDS = itertools.count(1)


def _text(p: bytes | None) -> str:
    return "<NULL>" if p is None else p.decode("utf-8", "surrogateescape")


def _dispatch(env, instance_name, status, category, message):
    sink = _LOGS.get(env)
    if sink is not None:
        sink.append(LogRecord(status, _text(category), _text(message), _text(instance_name)))


# Kept alive for the whole session: the proxy stores this function pointer.
PROXY_TARGET = fmi2CallbackLoggerTYPE(_dispatch)


# A logger that sees the raw call: (env, instanceName, status, category, format, first
# variadic argument). On x86-64 SysV (the only platform the FMU is built for) the first
# variadic pointer argument is passed exactly like a sixth fixed pointer argument, so it
# can be read, but only dereferenced once the format is known to be "%s".
RAW_LOGGER_TYPE = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.c_void_p)


@dataclass(frozen=True)
class RawLogRecord:
    status: int
    category: str
    format: bytes
    argument: bytes | None  # the string behind the first variadic argument, if format is "%s"
    instance: str

    @property
    def message(self) -> str:
        return "" if self.argument is None else self.argument.decode("utf-8", "surrogateescape")


def _raw_dispatch(env, instance_name, status, category, fmt, arg):
    sink = _LOGS.get(env)
    if sink is not None:
        text = C.string_at(arg) if (fmt == b"%s" and arg) else None
        sink.append(RawLogRecord(status, _text(category), fmt, text, _text(instance_name)))


RAW_LOGGER = RAW_LOGGER_TYPE(_raw_dispatch)
_CALLOC = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


def make_callbacks(env_id: int, logger: str = "proxy") -> fmi2CallbackFunctions:
    """An fmi2CallbackFunctions whose messages land in ``_LOGS[env_id]``."""
    cb = fmi2CallbackFunctions()
    cb.allocateMemory = _CALLOC
    cb.freeMemory = _FREE
    cb.componentEnvironment = env_id
    if logger == "proxy":
        cb.logger = PROXY_TARGET
        addLoggerProxy(C.byref(cb))  # cb.logger := native proxy, proxy target := _dispatch
    elif logger == "raw":
        cb.logger = C.cast(RAW_LOGGER, fmi2CallbackLoggerTYPE)
    elif logger is None:
        pass  # logger stays NULL
    else:
        raise ValueError(logger)
    return cb


# --------------------------------------------------------------------------------------
# The FMU


class ExtractedFmu:
    """An extracted FMU with the part of `Fmu`'s interface that `Dut` uses (the project's
    FMUs other than the test model)."""

    def __init__(self, unzipdir, md):
        self.unzipdir = pathlib.Path(unzipdir)
        self.md = md
        self.guid = md.guid
        self.var = {v.name: v for v in md.modelVariables}
        self.vr = {v.name: v.valueReference for v in md.modelVariables}

    @property
    def resources(self) -> pathlib.Path:
        return self.unzipdir / "resources"

    def slave(self, name="dut") -> FMU2Slave:
        return FMU2Slave(
            guid=self.md.guid,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            unzipDirectory=str(self.unzipdir),
            instanceName=name,
        )


@dataclass
class Fmu(ExtractedFmu):
    """An extracted dahlquist.fmu: where it is and what its modelDescription says."""

    unzipdir: pathlib.Path
    md: object  # fmpy.model_description.ModelDescription

    def __post_init__(self):
        self.unzipdir = pathlib.Path(self.unzipdir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.var = {v.name: v for v in self.md.modelVariables}
        self.X = [self.vr[f"x[{i}]"] for i in range(1, 11)]
        self.U = [self.vr[f"u[{i}]"] for i in range(1, 11)]
        self.X0 = [self.vr[f"x0[{i}]"] for i in range(1, 11)]
        self.K = self.vr["k"]
        self.X_MAX = self.vr["x_max"]
        self.INTEGRATOR = self.vr["integrator"]
        self.SUBSTEPS = self.vr["euler_substeps"]
        self.HOLD = self.vr["hold"]
        self.STEPS = self.vr["steps_taken"]
        self.guid = self.md.guid



_DEFAULT = object()


def _cstr(s):
    if s is None:
        return None
    return s if isinstance(s, bytes) else s.encode("utf-8")


class Dut:
    """One FMU instance ("device under test") driven through the raw C functions."""

    def __init__(
        self,
        fmu: Fmu,
        name="dut",
        logging_on=False,
        guid=_DEFAULT,
        fmu_type=fmi2CoSimulation,
        resource_uri=_DEFAULT,
        logger="proxy",
        slave: FMU2Slave | None = None,
    ):
        self.fmu = fmu
        self.slave = slave if slave is not None else fmu.slave(name if isinstance(name, str) else "dut")
        self.f = self.slave._functions
        self.env = next(_ENV_IDS)
        self.log: list = []
        _LOGS[self.env] = self.log
        self.callbacks = make_callbacks(self.env, logger)
        if resource_uri is _DEFAULT:
            resource_uri = fmu.resources.as_uri()
        self.c = self.f["fmi2Instantiate"](
            _cstr(name),
            fmu_type,
            _cstr(fmu.guid if guid is _DEFAULT else guid),
            _cstr(resource_uri),
            C.byref(self.callbacks),
            0,
            1 if logging_on else 0,
        )

    # ---- plumbing

    @property
    def instantiated(self) -> bool:
        return self.c is not None

    def call(self, fname: str, *args) -> int:
        return self.f[fname](self.c, *args)

    def free(self):
        if self.c is not None:
            self.f["fmi2FreeInstance"](self.c)
            self.c = None

    def mark(self) -> int:
        return len(self.log)

    def since(self, mark: int) -> list:
        return self.log[mark:]

    def messages(self, mark: int = 0) -> str:
        return "\n".join(
            f"  [{STATUS_NAMES[r.status] if 0 <= r.status < 6 else r.status}|{r.category}] "
            f"{r.message}"
            for r in self.log[mark:]
        )

    def find(self, mark: int, status: int, *fragments: str) -> list:
        return [
            r for r in self.log[mark:] if r.status == status and all(f in r.message for f in fragments)
        ]

    def assert_logged(self, mark: int, status: int, *fragments: str) -> LogRecord:
        hits = self.find(mark, status, *fragments)
        assert hits, (
            f"no {STATUS_NAMES[status]} message containing {fragments!r}; logged since the call:\n"
            + (self.messages(mark) or "  (nothing)")
        )
        return hits[0]

    def must(self, status: int, what: str = "call") -> None:
        assert status == OK, f"{what} returned {status}; log:\n{self.messages(max(0, len(self.log) - 5))}"

    # ---- lifecycle

    def setup(self, start=0.0, stop=None, tolerance=None) -> int:
        return self.call(
            "fmi2SetupExperiment",
            0 if tolerance is None else 1,
            0.0 if tolerance is None else tolerance,
            start,
            0 if stop is None else 1,
            0.0 if stop is None else stop,
        )

    def enter_init(self) -> int:
        return self.call("fmi2EnterInitializationMode")

    def exit_init(self) -> int:
        return self.call("fmi2ExitInitializationMode")

    def step(self, t: float, h: float, no_prior=1) -> int:
        return self.call("fmi2DoStep", t, h, no_prior)

    def terminate(self) -> int:
        return self.call("fmi2Terminate")

    def reset(self) -> int:
        return self.call("fmi2Reset")

    def cancel_step(self) -> int:
        return self.call("fmi2CancelStep")

    def set_debug_logging(self, on: bool, categories: Sequence[str] = ()) -> int:
        arr = (C.c_char_p * max(1, len(categories)))(*[_cstr(c) for c in categories])
        return self.call("fmi2SetDebugLogging", 1 if on else 0, len(categories), arr if categories else None)

    # ---- variables

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> int:
        return self.call("fmi2SetReal", (C.c_uint * len(vrs))(*vrs), len(vrs), (C.c_double * len(values))(*values))

    def get_real(self, vrs: Sequence[int]) -> tuple[int, list[float]]:
        out = (C.c_double * len(vrs))()
        s = self.call("fmi2GetReal", (C.c_uint * len(vrs))(*vrs), len(vrs), out)
        return s, list(out)

    def get_real_bytes(self, vrs: Sequence[int]) -> tuple[int, bytes]:
        out = (C.c_double * len(vrs))()
        s = self.call("fmi2GetReal", (C.c_uint * len(vrs))(*vrs), len(vrs), out)
        return s, bytes(out)

    def set_integer(self, vrs, values) -> int:
        return self.call("fmi2SetInteger", (C.c_uint * len(vrs))(*vrs), len(vrs), (C.c_int * len(values))(*values))

    def get_integer(self, vrs) -> tuple[int, list[int]]:
        out = (C.c_int * len(vrs))()
        s = self.call("fmi2GetInteger", (C.c_uint * len(vrs))(*vrs), len(vrs), out)
        return s, list(out)

    def set_boolean(self, vrs, values) -> int:
        return self.call(
            "fmi2SetBoolean", (C.c_uint * len(vrs))(*vrs), len(vrs), (C.c_int * len(values))(*[int(v) for v in values])
        )

    def get_boolean(self, vrs) -> tuple[int, list[int]]:
        out = (C.c_int * len(vrs))()
        s = self.call("fmi2GetBoolean", (C.c_uint * len(vrs))(*vrs), len(vrs), out)
        return s, list(out)

    def set_string(self, vrs, values) -> int:
        return self.call(
            "fmi2SetString", (C.c_uint * len(vrs))(*vrs), len(vrs), (C.c_char_p * len(values))(*[_cstr(v) for v in values])
        )

    def get_string(self, vrs) -> tuple[int, list]:
        out = (C.c_char_p * len(vrs))()
        s = self.call("fmi2GetString", (C.c_uint * len(vrs))(*vrs), len(vrs), out)
        return s, [None if v is None else v.decode("utf-8") for v in out]

    # ---- FMU states

    def get_state(self, slot: int | None = None) -> tuple[int, int | None]:
        p = C.c_void_p(slot)
        s = self.call("fmi2GetFMUstate", C.byref(p))
        return s, p.value

    def set_state(self, p) -> int:
        return self.call("fmi2SetFMUstate", p)

    def free_state(self, p) -> tuple[int, int | None]:
        q = C.c_void_p(p)
        s = self.call("fmi2FreeFMUstate", C.byref(q))
        return s, q.value

    def serialized_size(self, p) -> tuple[int, int]:
        n = C.c_size_t(0)
        s = self.call("fmi2SerializedFMUstateSize", p, C.byref(n))
        return s, n.value

    def serialize(self, p) -> tuple[int, bytes]:
        s, n = self.serialized_size(p)
        if s != OK:
            return s, b""
        buf = C.create_string_buffer(n)
        s = self.call("fmi2SerializeFMUstate", p, buf, n)
        return s, buf.raw

    def deserialize(self, data: bytes, slot: int | None = None) -> tuple[int, int | None]:
        buf = C.create_string_buffer(data, len(data)) if data else None
        p = C.c_void_p(slot)
        s = self.call("fmi2DeSerializeFMUstate", buf, len(data), C.byref(p))
        return s, p.value

    def saved(self) -> int:
        """A new FMU state of the instance as it is now (asserts success)."""
        s, p = self.get_state()
        self.must(s, "fmi2GetFMUstate")
        assert p, "fmi2GetFMUstate returned fmi2OK but no state"
        return p

    def state_bytes(self) -> bytes:
        """The serialized form of the instance as it is now."""
        p = self.saved()
        s, data = self.serialize(p)
        self.must(s, "fmi2SerializeFMUstate")
        self.must(self.free_state(p)[0], "fmi2FreeFMUstate")
        return data

    def core(self) -> tuple[str, bytes]:
        """(state-machine state, everything else the FMU state holds: time, stop time,
        last successful time and all model data) of the instance as it is now."""
        payload = parse_state(self.state_bytes()).payload
        return STATES[payload[0]], payload[1:]

    # ---- status functions

    def get_status(self, kind) -> tuple[int, int]:
        v = C.c_int(-1)
        return self.call("fmi2GetStatus", kind, C.byref(v)), v.value

    def get_real_status(self, kind) -> tuple[int, float]:
        v = C.c_double(-1.0)
        return self.call("fmi2GetRealStatus", kind, C.byref(v)), v.value

    def get_integer_status(self, kind) -> tuple[int, int]:
        v = C.c_int(-1)
        return self.call("fmi2GetIntegerStatus", kind, C.byref(v)), v.value

    def get_boolean_status(self, kind) -> tuple[int, int]:
        v = C.c_int(-1)
        return self.call("fmi2GetBooleanStatus", kind, C.byref(v)), v.value

    def get_string_status(self, kind) -> tuple[int, bytes | None]:
        v = C.c_char_p(None)
        return self.call("fmi2GetStringStatus", kind, C.byref(v)), v.value


# --------------------------------------------------------------------------------------
# Serialized FMU states (format in fmus/fmi2/src/snapshot.rs)


@dataclass
class StateBytes:
    magic: bytes
    version: int
    guid: bytes
    payload: bytes
    crc: int
    guid_offset: int
    payload_offset: int


def parse_state(data: bytes) -> StateBytes:
    """Splits `magic | version u32 | guid_len u16 | guid | payload_len u64 | payload | crc32`."""
    magic = data[:8]
    (version,) = struct.unpack_from("<I", data, 8)
    (glen,) = struct.unpack_from("<H", data, 12)
    guid = data[14 : 14 + glen]
    (plen,) = struct.unpack_from("<Q", data, 14 + glen)
    p0 = 22 + glen
    payload = data[p0 : p0 + plen]
    (crc,) = struct.unpack_from("<I", data, p0 + plen)
    assert len(data) == p0 + plen + 4, "unexpected trailing bytes"
    return StateBytes(magic, version, guid, payload, crc, 14, p0)


def build_state(guid: bytes, payload: bytes, version: int = 1, magic: bytes = STATE_MAGIC) -> bytes:
    """Serialized state with a correct CRC-32 (crc32fast and zlib compute the same IEEE CRC)."""
    body = magic + struct.pack("<IH", version, len(guid)) + guid + struct.pack("<Q", len(payload)) + payload
    return body + struct.pack("<I", zlib.crc32(body))


# --------------------------------------------------------------------------------------
# The reference scenario: one run through every phase, with records to compare bit for bit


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
# Fixtures


def pytest_configure(config):
    # The tests of third-party tools (test_third_party.py) skip where the tools are not
    # installed, as in a fresh clone: the summary says why, not only "s".
    if not any(c in config.option.reportchars for c in "sSaA"):
        config.option.reportchars += "s"


@pytest.fixture(scope="session")
def fmu_path() -> pathlib.Path:
    folder = pathlib.Path(os.environ.get(FMU_DIR_ENV, DEFAULT_FMU_DIR))
    path = folder / "dahlquist.fmu"
    if not path.is_file():
        pytest.fail(
            f"The test FMU {path} does not exist. Build it with\n    {BUILD_COMMAND}\n"
            f"(or point {FMU_DIR_ENV} to the folder holding dahlquist.fmu).",
            pytrace=False,
        )
    return path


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
        _LOGS.pop(d.env, None)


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
    _LOGS.pop(d.env, None)
    return Reference(records, split)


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
    dut.assert_logged(mark, ERROR, "fmi2DoStep", "illegal call sequence", "error")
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
    state, and the run continues with the next legal call as if the call had not been made."""
    acts = scenario_actions(fmu)
    at = PHASES[phase]
    dut = make_dut()
    assert dut.instantiated, dut.messages()
    before_records = run_actions(dut, acts[:at])
    before = dut.core()
    assert before[0] == phase
    mark = dut.mark()
    status = bad_call(dut)
    assert status == ERROR, f"{function} returned {status}, expected fmi2Error; log:\n{dut.messages(mark)}"
    dut.assert_logged(mark, ERROR, function, *fragments)
    assert dut.core() == before, "a call refused for the call sequence changed the instance"
    after = run_actions(dut, acts[at:])
    assert before_records + after == reference.records
    return dut


def instances(fmu, slave):
    """Body of a fixture that hands out raw instances of ``fmu`` (``make(**Dut kwargs)``),
    each checked to have instantiated, all freed after the test: ``yield from instances(...)``."""
    made: list[Dut] = []

    def make(**kwargs) -> Dut:
        kwargs.setdefault("slave", slave)
        d = Dut(fmu, **kwargs)
        assert d.instantiated, "fmi2Instantiate failed:\n" + d.messages()
        made.append(d)
        return d

    yield make
    for d in made:
        d.free()


# --------------------------------------------------------------------------------------
# Calls that may not return

# The address space of a bounded run: a call that reads /dev/zero to its end fails there
# instead of taking the machine's memory.
BOUNDED_MEMORY = 4 << 30  # bytes


def run_bounded(unzipdir, body: str, timeout: float = 120.0) -> dict:
    """Runs ``body`` in a new Python process where ``dut`` is a fresh Dut (logging on) of the
    extracted FMU in ``unzipdir`` and conftest's names are defined; ``body`` puts what the test checks into
    the dict ``result`` (JSON values), which is returned. A process still running after
    ``timeout`` seconds is killed and the test fails: a call that does not return fails its
    test instead of hanging the run."""
    folder = str(unzipdir)
    script = textwrap.dedent(f"""\
        import json, sys
        sys.path.insert(0, {str(pathlib.Path(__file__).resolve().parent)!r})
        import fmpy
        from conftest import *
        fmu = ExtractedFmu({folder!r}, fmpy.read_model_description({folder!r}))
        dut = Dut(fmu, logging_on=True)
        result = {{}}
    """) + textwrap.dedent(body) + "\nprint(json.dumps(result))\n"

    def limit_memory():
        resource.setrlimit(resource.RLIMIT_AS, (BOUNDED_MEMORY, BOUNDED_MEMORY))

    try:
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=timeout, preexec_fn=limit_memory)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the calls did not return within {timeout} s:\n{textwrap.dedent(body)}", pytrace=False)
    assert done.returncode == 0, f"the bounded run failed ({done.returncode}):\n{done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------------------
# A test arm shared by the rigid-body suites

ARMS = pathlib.Path(__file__).resolve().parent.parent / "fmus" / "arm" / "arms"


def fmt(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def skewed_arm(path: pathlib.Path) -> pathlib.Path:
    """lab9 with non-zero rpy everywhere, joint axes off the coordinate axes, centres of mass
    off the x-axis, products of inertia, a tilted gravity, a rotated end effector and an
    off-axis payload (used by test_urdf.py and test_rigid_arm.py)."""
    rng = np.random.default_rng(42)
    lines = []
    for line in (ARMS / "lab9.toml").read_text().splitlines():
        if line.startswith('name = "lab9"'):
            line = 'name = "skewed"'
        elif line.startswith("gravity = "):
            line = "gravity = [1.25, -2.5, -9.5]"
        elif line.startswith("joint = {"):
            origin = line[line.index("origin = ") : line.index(", rpy")]
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            line = f"joint = {{ {origin}, rpy = {fmt(rng.uniform(-1.0, 1.0, 3))}, axis = {fmt(axis)} }}"
        elif line.startswith("inertial = {"):
            inertial = tomllib.loads("t = " + line[len("inertial = ") :])["t"]
            com = np.array(inertial["com"]) + rng.uniform(-0.02, 0.02, 3)
            ixx, iyy, izz = inertial["inertia"][:3]
            products = 0.1 * min(ixx, iyy, izz) * rng.uniform(-1.0, 1.0, 3)
            line = (
                f"inertial = {{ mass = {inertial['mass']!r}, com = {fmt(com)}, "
                f"inertia = {fmt([ixx, iyy, izz, *products])} }}"
            )
        elif line.startswith("rpy = "):  # the end effector's
            line = "rpy = [0.3, -0.7, 1.1]"
        elif line.startswith("com = [0.0, 0.0, 0.1]"):  # the payload's
            line = "com = [0.01, -0.02, 0.1]"
        lines.append(line)
    path.write_text("\n".join(lines) + "\n")
    return path


def packaged_fmu(file_name: str) -> pathlib.Path:
    """A project FMU in build/fmus (or FLEXARM_FMUS); fails with the command that builds it."""
    default = pathlib.Path(__file__).resolve().parent.parent / "build" / "fmus"
    path = pathlib.Path(os.environ.get("FLEXARM_FMUS", default)) / file_name
    if not path.is_file():
        pytest.fail(f"{path} missing: run scripts/package", pytrace=False)
    return path


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict:
    """The project's three FMUs (build/fmus or FLEXARM_FMUS), extracted once per module."""
    out = {}
    for name in ("flex_arm_plant", "joint_dob", "nn_adaptive_ctrl"):
        path = packaged_fmu(f"{name}.fmu")
        md = fmpy.read_model_description(str(path))
        out[name] = ExtractedFmu(fmpy.extract(str(path), unzipdir=str(tmp_path_factory.mktemp(name))), md)
    return out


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


def pinocchio_arm(urdf: pathlib.Path, gravity=(0.0, 0.0, 0.0), free_flyer: bool = False):
    """Pinocchio's model of a URDF written by arm_urdf: the rotors' armature from the
    .armature.json beside it, the given gravity, a fixed base or a free-flyer root."""
    import json

    import pinocchio as pin

    model = (pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer()) if free_flyer
             else pin.buildModelFromUrdf(str(urdf)))
    model.gravity.linear = np.array(gravity, dtype=float)
    armature = json.loads(urdf.with_name(urdf.stem + ".armature.json").read_text())
    for j in range(1, 10):
        model.armature[model.joints[model.getJointId(f"joint{j}")].idx_v] = armature[f"joint{j}"]
    return model
