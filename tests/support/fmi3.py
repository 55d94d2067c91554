"""The FMI 3.0 twin of an FMU driven with ``Dut``'s interface (``Dut3``), so that one test
runs against both standards (the fixtures of conftest.py are parametrised over
``standard``).

The tests speak FMI 2.0: value references of the FMI 2.0 modelDescription, ``setup()`` then
``enter_init()``, FMI 2.0 function names in the expected messages. ``Dut3`` translates:

- an FMI 2.0 value reference is an element of an FMI 3.0 variable: ``x[3]`` is element 2 of
  the array ``x``, a scalar is element 0 of the variable of the same name. A get of elements
  reads their whole arrays and picks; a set of elements reads the current arrays, replaces
  the elements and sets the whole arrays (one fmi3Set call, so it is all-or-nothing as the
  FMI 2.0 call is);
- ``setup()`` only records the experiment; ``enter_init()`` passes it to
  fmi3EnterInitializationMode (FMI 3.0 has no fmi3SetupExperiment, section 4.2.1);
- ``fragment3()`` gives an expected fragment of an FMI 2.0 message as the FMI 3.0 message
  has it (the FMI 3.0 function, state and argument names); ``find`` and ``assert_logged``
  apply it, so a test names what it expects once, in FMI 2.0 terms;
- ``call`` takes FMI 3.0 functions, FMI 2.0 ones whose FMI 3.0 counterpart has the same
  arguments (the FMU-state functions, ...), and the raw arguments of an FMI 2.0 getter or
  setter for the tests of pointers and counts (value references passed as given);
- fmi3DoStep's out-arguments are kept in ``last_step`` (FMI 3.0 has no fmi3Get*Status).

The engine's states are the same (support.states.STATES): ``core()`` reads them from the
serialized FMU state as for FMI 2.0, the error state being FMI 3.0's Terminated after an
fmi3Error (section 2.3.1).

The FMU is loaded with fmpy's ``FMU3Slave`` for the library and the ctypes signatures; the
raw functions in ``slave._functions`` are called so that statuses are returned.
"""

from __future__ import annotations

import ctypes as C
import pathlib
import urllib.parse
from dataclasses import dataclass
from typing import Sequence

import fmpy
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

from support.fmi import OK, Dut, ExtractedFmu, Fmu, _cstr
from fmi_logger import LOGS, Log, LogRecord, text

STATUS_NAMES = ["fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal"]

# FMI 2.0 function -> the FMI 3.0 function that does its work (fmi2SetupExperiment's
# arguments are fmi3EnterInitializationMode's, section 4.2.1).
FMI3_NAMES = {
    "fmi2Instantiate": "fmi3InstantiateCoSimulation",
    "fmi2SetupExperiment": "fmi3EnterInitializationMode",
    "fmi2GetReal": "fmi3GetFloat64",
    "fmi2SetReal": "fmi3SetFloat64",
    "fmi2GetInteger": "fmi3GetInt32",
    "fmi2SetInteger": "fmi3SetInt32",
    "fmi2GetFMUstate": "fmi3GetFMUState",
    "fmi2SetFMUstate": "fmi3SetFMUState",
    "fmi2FreeFMUstate": "fmi3FreeFMUState",
    "fmi2SerializedFMUstateSize": "fmi3SerializedFMUStateSize",
    "fmi2SerializeFMUstate": "fmi3SerializeFMUState",
    "fmi2DeSerializeFMUstate": "fmi3DeserializeFMUState",
}

# FMI 2.0 functions whose FMI 3.0 counterpart takes the same arguments (pointers and sizes),
# so that ``call`` can forward raw arguments unchanged.
SAME_ARGUMENTS = {
    "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "fmi2Reset", "fmi2Terminate",
    "fmi2ExitInitializationMode", "fmi2SetDebugLogging",
}

# The getters and setters: FMI 2.0's (vr, nvr, value) is FMI 3.0's (valueReferences,
# nValueReferences, values, nValues).
VALUE_FUNCTIONS = {f"fmi2{d}{t}" for d in ("Get", "Set") for t in ("Real", "Integer", "Boolean", "String")}

# Fragments of FMI 2.0 messages and their FMI 3.0 text (the argument names of FMI 3.0).
FRAGMENTS = {
    "vr[] is NULL": "valueReferences[] is NULL",
    "value[] is NULL": "values[] is NULL",
    "value[0] is NULL": "values[0] is NULL",
    "value[0]": "values[0]",
    "fmuGUID is NULL": "instantiationToken is NULL",
    "GUID": "instantiationToken",
}


# The engine's states (support.states.STATES) as FMI 3.0 names them in messages
# (fmi/fmi3/src/state.rs): stepComplete is Step Mode, the error state is Terminated after
# an fmi3Error (section 2.3.1).
STATE_NAMES = {
    "instantiated": "Instantiated",
    "initializationMode": "Initialization Mode",
    "stepComplete": "Step Mode",
    "terminated": "Terminated",
    "error": "Terminated (after fmi3Error)",
    "fatal": "Fatal",
}


def fragment3(fragment: str) -> str:
    """An expected fragment of an FMI 2.0 message as the FMI 3.0 message has it: the
    function's FMI 3.0 name, ``state <name>`` with the FMI 3.0 name of the state."""
    if fragment.startswith("state ") and fragment[6:] in STATE_NAMES:
        return "state " + STATE_NAMES[fragment[6:]]
    if fragment in STATE_NAMES:
        return STATE_NAMES[fragment]
    return FRAGMENTS.get(fragment, fmi_name(fragment))


def fragments3(fragments) -> list[str]:
    """``fragment3`` of each, with FMI 2.0's count ``nvr = N`` as the FMI 3.0 argument that
    counts the array the message is about: nValueReferences for the value references,
    nValues for the values (FMI 3.0, section 2.2.6.2)."""
    count = "nValueReferences" if "vr[] is NULL" in fragments else "nValues"
    return [count + f[3:] if f.startswith("nvr = ") else fragment3(f) for f in fragments]


def fmi_name(fname: str) -> str:
    """The FMI 3.0 name of the FMI 2.0 function ``fname`` (other text unchanged)."""
    if fname in FMI3_NAMES:
        return FMI3_NAMES[fname]
    return "fmi3" + fname[4:] if fname.startswith("fmi2") else fname


# --------------------------------------------------------------------------------------
# Logger: FMI 3.0's callback is not variadic and has no instance name; the environment is
# the Log's id, as componentEnvironment is for FMI 2.0, so messages land in the same lists.

_NAMES: dict[int, str] = {}  # env -> instance name, for LogRecord.instance


def _dispatch3(env, status, category, message):
    sink = LOGS.get(env or 0)
    if sink is not None:
        sink.append(LogRecord(status, text(category), text(message), _NAMES.get(env, "")))


LOGGER3 = fmi3LogMessageCallback(_dispatch3)


# --------------------------------------------------------------------------------------
# The FMU


def _elements(fmu, md3) -> None:
    """Sets ``fmu``'s FMI 3.0 tables: ``element`` (FMI 2.0 value reference -> (FMI 3.0 value
    reference, element index)) and ``size3`` (the number of values of each FMI 3.0 variable)."""
    var3 = {v.name: v for v in md3.modelVariables}
    fmu.element = {}
    for v in fmu.md.modelVariables:
        base, _, rest = v.name.partition("[")
        fmu.element[v.valueReference] = (var3[base].valueReference, int(rest[:-1]) - 1 if rest else 0)
    fmu.size3 = {v.valueReference: (int(v.dimensions[0].start) if v.dimensions else 1) for v in md3.modelVariables}


def _slave3(fmu, name) -> FMU3Slave:
    return FMU3Slave(
        guid=fmu.md3.instantiationToken,
        modelIdentifier=fmu.md3.coSimulation.modelIdentifier,
        unzipDirectory=str(fmu.unzipdir),
        instanceName=name,
    )


class ExtractedFmu3(ExtractedFmu):
    """The FMI 3.0 twin of a project FMU: ``md`` (and ``vr``) is the FMI 2.0 FMU's
    modelDescription the tests speak, ``md3`` the twin's own, ``unzipdir`` the twin's files."""

    standard = "fmi3"

    def __init__(self, unzipdir, md, md3):
        super().__init__(unzipdir, md)
        self.md3 = md3
        _elements(self, md3)

    def slave(self, name="dut") -> FMU3Slave:
        return _slave3(self, name)


@dataclass
class Fmu3(Fmu):
    """The FMI 3.0 twin of dahlquist.fmu, as ExtractedFmu3 is of a project FMU."""

    md3: object = None
    standard = "fmi3"

    def __post_init__(self):
        super().__post_init__()
        _elements(self, self.md3)

    def slave(self, name="dut") -> FMU3Slave:
        return _slave3(self, name)


def resource_path(uri: str | None) -> str | None:
    """FMI 3.0 takes the resource folder as an absolute path with a trailing separator
    (section 2.3.1), FMI 2.0 as a file URI: the path a ``file:///`` URI names; anything else
    (no FMI 3.0 counterpart) is refused here."""
    if uri is None:
        return None
    parsed = urllib.parse.urlparse(uri)
    if parsed.scheme != "file" or parsed.netloc not in ("", "localhost"):
        raise ValueError(f"{uri!r} names no local path: FMI 3.0 takes a path")
    return urllib.parse.unquote(parsed.path).rstrip("/") + "/"


_DEFAULT = object()

_CTYPES = {"Float64": C.c_double, "Int32": C.c_int32, "Boolean": C.c_bool, "String": C.c_char_p}


@dataclass
class StepFlags:
    event_handling_needed: bool
    terminate_simulation: bool
    early_return: bool
    last_successful_time: float


class Dut3(Dut):
    """One instance of the FMI 3.0 twin, with ``Dut``'s interface (see the module docstring)."""

    standard = "fmi3"
    FREE_INSTANCE = "fmi3FreeInstance"

    def __init__(self, fmu: Fmu3, name="dut", logging_on=False, guid=_DEFAULT, resource_uri=_DEFAULT,
                 logger="proxy", slave: FMU3Slave | None = None, **unused):
        if unused:
            raise TypeError(f"no FMI 3.0 counterpart of {sorted(unused)}")
        if logger != "proxy":
            raise ValueError("FMI 3.0's logger is not variadic: there is only the one callback")
        self.fmu = fmu
        self.slave = slave if slave is not None else fmu.slave(name if isinstance(name, str) else "dut")
        self.f = self.slave._functions
        self._log = Log()
        self.env = self._log.env
        self.log: list = self._log.records
        _NAMES[self.env] = name.decode() if isinstance(name, bytes) else (name or "")
        self.experiment = (None, 0.0, None)  # tolerance, start, stop of setup()
        self.last_step: StepFlags | None = None
        path = fmu.resources.as_uri() if resource_uri is _DEFAULT else resource_uri
        self.c = self.f["fmi3InstantiateCoSimulation"](
            _cstr(name),
            _cstr(fmu.guid if guid is _DEFAULT else guid),
            _cstr(resource_path(path)),
            False,  # visible
            bool(logging_on),
            False,  # eventModeUsed
            False,  # earlyReturnAllowed
            None,
            0,
            C.c_void_p(self.env),
            LOGGER3,
            fmi3IntermediateUpdateCallback(),  # NULL: no intermediate update
        )

    # ---- plumbing

    def call(self, fname: str, *args) -> int:
        """An FMI 3.0 function by its name, or an FMI 2.0 one whose FMI 3.0 counterpart takes
        the same arguments."""
        if fname in VALUE_FUNCTIONS:
            # Raw arguments of a getter or setter, for the tests of pointers and counts: the
            # value references as given (not translated), nValues = nvr, the values array as
            # the FMI 3.0 type's pointer (an FMI 2.0 Boolean array is read bytewise).
            vrs, nvr, values = args
            fname = fmi_name(fname)
            target = self.f[fname].argtypes[3]
            if values is not None and not isinstance(values, target):
                values = C.cast(values, target)
            args = (vrs, nvr, values, nvr)
        elif fname.startswith("fmi2"):
            if fname not in SAME_ARGUMENTS:
                raise NotImplementedError(f"{fname}'s raw arguments have no FMI 3.0 form here")
            fname = fmi_name(fname)
        # fmi3Byte* where FMI 2.0 has fmi2Byte* (char): the same bytes
        args = [C.cast(a, C.POINTER(C.c_ubyte)) if isinstance(a, C.Array) and a._type_ is C.c_char else a
                for a in args]
        return self.f[fname](self.c, *args)

    def free(self):
        super().free()
        _NAMES.pop(self.env, None)

    def messages(self, mark: int = 0) -> str:
        return "\n".join(
            f"  [{STATUS_NAMES[r.status] if 0 <= r.status < 5 else r.status}|{r.category}] {r.message}"
            for r in self.log[mark:]
        )

    def find(self, mark: int, status: int, *fragments: str) -> list:
        return super().find(mark, status, *fragments3(fragments))

    def assert_logged(self, mark: int, status: int, *fragments: str) -> LogRecord:
        hits = self.find(mark, status, *fragments)
        assert hits, (
            f"no {STATUS_NAMES[status]} message containing {fragments3(fragments)!r}; logged since "
            "the call:\n" + (self.messages(mark) or "  (nothing)")
        )
        return hits[0]

    # ---- lifecycle

    def setup(self, start=0.0, stop=None, tolerance=None) -> int:
        """Records the experiment for fmi3EnterInitializationMode; calls nothing."""
        self.experiment = (tolerance, start, stop)
        return OK

    def enter_init(self) -> int:
        tolerance, start, stop = self.experiment
        return self.call("fmi3EnterInitializationMode", tolerance is not None,
                         0.0 if tolerance is None else tolerance, start, stop is not None,
                         0.0 if stop is None else stop)

    def exit_init(self) -> int:
        return self.call("fmi3ExitInitializationMode")

    def step(self, t: float, h: float, no_prior=1) -> int:
        flags = [C.c_bool(), C.c_bool(), C.c_bool(), C.c_double(float("nan"))]
        s = self.call("fmi3DoStep", t, h, bool(no_prior), *[C.byref(v) for v in flags])
        self.last_step = StepFlags(*[v.value for v in flags])
        return s

    def terminate(self) -> int:
        return self.call("fmi3Terminate")

    def reset(self) -> int:
        return self.call("fmi3Reset")

    def cancel_step(self) -> int:
        raise NotImplementedError("FMI 3.0 has no fmi3CancelStep")

    def set_debug_logging(self, on: bool, categories: Sequence[str] = ()) -> int:
        arr = (C.c_char_p * max(1, len(categories)))(*[_cstr(c) for c in categories])
        return self.call("fmi3SetDebugLogging", bool(on), len(categories), arr if categories else None)

    # ---- variables: FMI 2.0 value references as elements of the FMI 3.0 arrays

    def _arrays(self, vrs: Sequence[int]) -> list[int]:
        """The FMI 3.0 variables that hold the elements ``vrs``, each once, in order."""
        return list(dict.fromkeys(self.fmu.element[vr][0] for vr in vrs))

    def _get3(self, kind: str, vrs3: Sequence[int]):
        n = sum(self.fmu.size3[v] for v in vrs3)
        out = (_CTYPES[kind] * n)()
        s = self.f[f"fmi3Get{kind}"](self.c, (C.c_uint * len(vrs3))(*vrs3), len(vrs3), out, n)
        values, at = {}, 0
        for v in vrs3:
            values[v] = list(out[at:at + self.fmu.size3[v]])
            at += self.fmu.size3[v]
        return s, values, out

    def _get(self, kind: str, vrs: Sequence[int]) -> tuple[int, list]:
        s, arrays, _ = self._get3(kind, self._arrays(vrs))
        if s not in (OK, 1):
            return s, [_CTYPES[kind]().value] * len(vrs)
        return s, [arrays[v][i] for v, i in (self.fmu.element[vr] for vr in vrs)]

    def _set(self, kind: str, vrs: Sequence[int], values: Sequence) -> int:
        vrs3 = self._arrays(vrs)
        s, arrays, _ = self._get3(kind, vrs3)
        if s != OK:
            return s
        for vr, value in zip(vrs, values, strict=True):
            v, i = self.fmu.element[vr]
            arrays[v][i] = value
        flat = [x for v in vrs3 for x in arrays[v]]
        return self.f[f"fmi3Set{kind}"](self.c, (C.c_uint * len(vrs3))(*vrs3), len(vrs3),
                                        (_CTYPES[kind] * len(flat))(*flat), len(flat))

    def set_real(self, vrs, values) -> int:
        return self._set("Float64", vrs, [float(v) for v in values])

    def get_real(self, vrs) -> tuple[int, list[float]]:
        return self._get("Float64", vrs)

    def get_real_bytes(self, vrs) -> tuple[int, bytes]:
        s, values = self.get_real(vrs)
        return s, bytes((C.c_double * len(values))(*values))

    def set_integer(self, vrs, values) -> int:
        return self._set("Int32", vrs, [int(v) for v in values])

    def get_integer(self, vrs) -> tuple[int, list[int]]:
        return self._get("Int32", vrs)

    def set_boolean(self, vrs, values) -> int:
        return self._set("Boolean", vrs, [bool(v) for v in values])

    def get_boolean(self, vrs) -> tuple[int, list[int]]:
        s, values = self._get("Boolean", vrs)
        return s, [int(v) for v in values]

    def set_string(self, vrs, values) -> int:
        return self._set("String", vrs, [_cstr(v) for v in values])

    def get_string(self, vrs) -> tuple[int, list]:
        s, values = self._get("String", vrs)
        return s, [None if v is None else v.decode("utf-8") for v in values]

    # ---- FMU states: the functions of FMI 2.0 under their FMI 3.0 names (same arguments);
    # Dut's get_state ... core call them through ``call``.

    # ---- status functions: none in FMI 3.0 (fmi3DoStep's out-arguments are in last_step)

    def _status(self, fname: str, v, kind):
        raise NotImplementedError(f"FMI 3.0 has no counterpart of {fname}")


def extract3(fmu2_path: pathlib.Path, fmu3_path: pathlib.Path, folder: pathlib.Path) -> Fmu3:
    """The FMI 3.0 twin at ``fmu3_path`` extracted into ``folder``, speaking the value
    references of the FMI 2.0 FMU at ``fmu2_path``."""
    return Fmu3(pathlib.Path(fmpy.extract(str(fmu3_path), unzipdir=str(folder))),
                fmpy.read_model_description(str(fmu2_path)), fmpy.read_model_description(str(fmu3_path)))


def extract_twin(fmu2_path: pathlib.Path, fmu3_path: pathlib.Path, folder: pathlib.Path) -> ExtractedFmu3:
    """The FMI 3.0 twin of a project FMU extracted into ``folder``, speaking the value
    references of the FMI 2.0 FMU at ``fmu2_path``."""
    return ExtractedFmu3(fmpy.extract(str(fmu3_path), unzipdir=str(folder)),
                         fmpy.read_model_description(str(fmu2_path)), fmpy.read_model_description(str(fmu3_path)))


def open_dut(fmu: Fmu, **kwargs) -> Dut:
    """A new instance of ``fmu`` through the driver of its standard (``Dut`` or ``Dut3``)."""
    return (Dut3 if fmu.standard == "fmi3" else Dut)(fmu, **kwargs)
