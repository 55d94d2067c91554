"""An FMU instance driven through the raw FMI 2.0 functions (``Dut``), on fmpy.

The FMU is loaded with fmpy's ``FMU2Slave`` (for the shared library and the ctypes
signatures of the 2.0 API), but every FMI function is called through the raw ctypes
function objects in ``slave._functions`` so that the status code is *returned*, not raised
as ``fmpy.fmi2.FMICallException``, and so that NULL pointers can be passed.

Log capture: the process's one logger (scripts/fmi_logger.py, also the master's) routes each
message to its instance's ``Dut.log``. A second, raw callback in ``RAW_LOGGER`` reads the
format string and the first variadic argument directly; see ``test_logging.py``.
"""

from __future__ import annotations

import ctypes as C
import pathlib
from dataclasses import dataclass
from typing import Sequence

import fmpy
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CoSimulation

from support import paths  # noqa: F401  (puts scripts/ on sys.path)
from fmi_logger import LOGS, PROXY_TARGET, Log, LogRecord, text
from fmi_logger import callbacks as _callbacks
from support.states import STATES, parse_state

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ["fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"]

DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = range(4)


# --------------------------------------------------------------------------------------
# Loggers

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
    sink = LOGS.get(env)
    if sink is not None:
        argument = C.string_at(arg) if (fmt == b"%s" and arg) else None
        sink.append(RawLogRecord(status, text(category), fmt, argument, text(instance_name)))


RAW_LOGGER = RAW_LOGGER_TYPE(_raw_dispatch)


def make_callbacks(env_id: int, logger: str | None = "proxy") -> fmi2CallbackFunctions:
    """An fmi2CallbackFunctions whose messages land in ``LOGS[env_id]``: through fmpy's
    proxy ("proxy"), the raw logger ("raw"), or none (None: a NULL logger)."""
    if logger not in ("proxy", "raw", None):
        raise ValueError(logger)
    return _callbacks(env_id, {"proxy": PROXY_TARGET, "raw": RAW_LOGGER, None: None}[logger])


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

    standard = "fmi2"  # support.fmi3.Fmu3: "fmi3"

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

    standard = "fmi2"  # support.fmi3.Dut3: "fmi3"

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
        self._log = Log()
        self.env = self._log.env
        self.log: list = self._log.records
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

    # The function ``free`` calls (Dut3: fmi3FreeInstance).
    FREE_INSTANCE = "fmi2FreeInstance"

    def free(self):
        """fmi2FreeInstance; the messages logged until then stay in ``log``."""
        if self.c is not None:
            self.f[self.FREE_INSTANCE](self.c)
            self.c = None
        self._log.close()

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

    def _set(self, fname: str, ctype, vrs: Sequence[int], values: Sequence) -> int:
        return self.call(fname, (C.c_uint * len(vrs))(*vrs), len(vrs), (ctype * len(values))(*values))

    def _get(self, fname: str, ctype, vrs: Sequence[int]):
        out = (ctype * len(vrs))()
        return self.call(fname, (C.c_uint * len(vrs))(*vrs), len(vrs), out), out

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> int:
        return self._set("fmi2SetReal", C.c_double, vrs, values)

    def get_real(self, vrs: Sequence[int]) -> tuple[int, list[float]]:
        s, out = self._get("fmi2GetReal", C.c_double, vrs)
        return s, list(out)

    def get_real_bytes(self, vrs: Sequence[int]) -> tuple[int, bytes]:
        s, out = self._get("fmi2GetReal", C.c_double, vrs)
        return s, bytes(out)

    def set_integer(self, vrs, values) -> int:
        return self._set("fmi2SetInteger", C.c_int, vrs, values)

    def get_integer(self, vrs) -> tuple[int, list[int]]:
        s, out = self._get("fmi2GetInteger", C.c_int, vrs)
        return s, list(out)

    def set_boolean(self, vrs, values) -> int:
        return self._set("fmi2SetBoolean", C.c_int, vrs, [int(v) for v in values])

    def get_boolean(self, vrs) -> tuple[int, list[int]]:
        s, out = self._get("fmi2GetBoolean", C.c_int, vrs)
        return s, list(out)

    def set_string(self, vrs, values) -> int:
        return self._set("fmi2SetString", C.c_char_p, vrs, [_cstr(v) for v in values])

    def set_value(self, name: str, value) -> int:
        """Sets the variable `name` through the setter of its type (a Real as float, an
        Integer as int, a Boolean as bool, a String as text: str(value), bytes and None as given)."""
        var = self.fmu.var[name]
        vr = [var.valueReference]
        if var.type == "Real":
            return self.set_real(vr, [float(value)])
        if var.type == "Integer":
            return self.set_integer(vr, [int(value)])
        if var.type == "Boolean":
            return self.set_boolean(vr, [bool(value)])
        return self.set_string(vr, [value if value is None or isinstance(value, bytes) else str(value)])

    def set_values(self, values: dict) -> None:
        """name -> value by the variable's type (asserts success)."""
        for name, value in values.items():
            self.must(self.set_value(name, value), f"setting {name} = {value!r}")

    def initialise(self, values: dict | None = None) -> tuple[int, int]:
        """Sets `values` and initialises at t = 0: the status of the initialisation (that of
        the first of fmi2EnterInitializationMode, fmi2ExitInitializationMode that is not
        fmi2OK) and the log mark from before it."""
        self.set_values(values or {})
        self.must(self.setup(0.0), "fmi2SetupExperiment")
        mark = self.mark()
        status = self.enter_init()
        if status == OK:
            status = self.exit_init()
        return status, mark

    def get_string(self, vrs) -> tuple[int, list]:
        s, out = self._get("fmi2GetString", C.c_char_p, vrs)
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

    def _status(self, fname: str, v, kind):
        return self.call(fname, kind, C.byref(v)), v.value

    def get_status(self, kind) -> tuple[int, int]:
        return self._status("fmi2GetStatus", C.c_int(-1), kind)

    def get_real_status(self, kind) -> tuple[int, float]:
        return self._status("fmi2GetRealStatus", C.c_double(-1.0), kind)

    def get_integer_status(self, kind) -> tuple[int, int]:
        return self._status("fmi2GetIntegerStatus", C.c_int(-1), kind)

    def get_boolean_status(self, kind) -> tuple[int, int]:
        return self._status("fmi2GetBooleanStatus", C.c_int(-1), kind)

    def get_string_status(self, kind) -> tuple[int, bytes | None]:
        return self._status("fmi2GetStringStatus", C.c_char_p(None), kind)


# --------------------------------------------------------------------------------------
# Instances for fixtures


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


def extract(path: pathlib.Path, folder: pathlib.Path, kind=None) -> "ExtractedFmu":
    """The FMU at `path` extracted into `folder`, as `kind` (ExtractedFmu or a subclass)."""
    return (kind or ExtractedFmu)(fmpy.extract(str(path), unzipdir=str(folder)),
                                  fmpy.read_model_description(str(path)))
