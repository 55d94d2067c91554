"""A co-simulation master on fmpy for the project's FMUs (DESIGN.md section 7).

It loads the packaged FMUs, sets their parameters, wires them with a connection table
("fmu.variable" -> "fmu.variable"), and steps them at a fixed communication step, either
Gauss-Seidel (in the order given: each FMU sees the outputs the previous ones produced at t)
or Jacobi (every FMU sees the outputs of t). It records the named signals at every step and
fails with a MasterError naming the FMU, the call, the time and the FMU's logged messages.

The same system runs through the FMUs' FMI 3.0 twins (build/fmus/fmi3/, `standard="fmi3"`,
class System3): signals keep their FMI 2.0 names, `name[k]` being element k of the FMI 3.0
array `name`; each connection and each recording reads and writes whole arrays.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2Real, fmi2ValueReference
from fmpy.fmi3 import FMU3Slave, fmi3Float64, fmi3LogMessageCallback, fmi3ValueReference
from fmpy.ssp.ssd import read_ssd

from fmi_logger import Log, LogRecord, text

ROOT = Path(__file__).resolve().parent.parent
FMUS = ROOT / "build" / "fmus"

SYSTEMS = ROOT / "build" / "systems"


def read_system(ssp: Path):
    """The system structure of an SSP file (fmpy's reader, checked against the SSP 1.0 schema)."""
    if not ssp.is_file():
        raise MasterError(f"{ssp} does not exist (run scripts/package)")
    return read_ssd(str(ssp)).system


def wiring_from_ssp(ssp: Path) -> list[tuple[str, str]]:
    """The connections of an SSP system file as ("element.connector", "element.connector")
    pairs: the packager writes DESIGN.md section 7's wiring once, into the .ssp files, and
    the master reads it from there."""
    return [(f"{c.startElement}.{c.startConnector}", f"{c.endElement}.{c.endConnector}")
            for c in read_system(ssp).connections]


_CONVERT = {"Real": float, "Integer": int, "Boolean": lambda v: v == "true", "String": str}


def parameters_from_ssp(ssp: Path) -> dict[str, dict]:
    """The start values of each element's parameter sets in an SSP system file, typed."""
    return {component.name: {p.name: _CONVERT[p.type](p.value)
                             for binding in component.parameterBindings
                             for parameter_set in binding.parameterValues
                             for p in parameter_set.parameters if p.type in _CONVERT}
            for component in read_system(ssp).elements}


FMU_FILES = {"plant": "flex_arm_plant.fmu", "dob": "joint_dob.fmu", "controller": "nn_adaptive_ctrl.fmu"}


def _vrs(values: list[int]):
    return (fmi2ValueReference * len(values))(*values)


class MasterError(RuntimeError):
    """A failure of the co-simulation, with what the FMU said about it. Raised by
    System.run, it carries the trajectory up to the failure as `partial`."""

    partial: dict[str, np.ndarray] | None = None


class RunStopped(MasterError):
    """A run ended early because its stop_if condition said so."""


@dataclass
class Unit:
    name: str
    slave: FMU2Slave
    vr: dict[str, int]
    types: dict[str, str]
    log: Log = field(repr=False)
    callbacks: fmi2CallbackFunctions = field(repr=False)
    # where fmpy extracted the FMU: removed on close (a run of the matrix extracts three)
    folder: str = field(default="", repr=False)

    def messages(self) -> str:
        return "\n".join(f"[{r.category}] {r.message}" for r in self.log.records[-20:]) or "(no messages)"

    def call(self, what: str, t: float, f, *args):
        try:
            return f(*args)
        except Exception as e:  # fmpy raises on any status above fmi2Warning
            raise MasterError(f"FMU '{self.name}': {what} failed at t = {t:g} s: {e}\n"
                              f"logged by the FMU:\n{self.messages()}") from None


def load(name: str, path: Path) -> Unit:
    if not path.is_file():
        raise MasterError(f"FMU '{name}': {path} does not exist (run scripts/package)")
    folder = extract(str(path))
    md = read_model_description(folder)
    log = Log()
    callbacks = log.callbacks()
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate(callbacks=callbacks)
    return Unit(name, slave, {v.name: v.valueReference for v in md.modelVariables},
                {v.name: v.type for v in md.modelVariables}, log, callbacks, folder)


class System:
    """FMUs wired by a connection table and stepped at a fixed step."""

    def __init__(self, fmus: dict[str, Path], connections, parameters: dict[str, dict] | None = None,
                 order: list[str] | None = None, scheme: str = "gauss-seidel"):
        if scheme not in ("gauss-seidel", "jacobi"):
            raise MasterError(f"scheme '{scheme}' is not one of: gauss-seidel, jacobi")
        self.scheme = scheme
        self.order = order or list(fmus)
        self.units = {name: self._load(name, Path(path)) for name, path in fmus.items()}
        self.wiring = list(connections)  # as given: ("fmu.variable", "fmu.variable")
        self.connections = [(self._ref(a), self._ref(b)) for a, b in self.wiring]
        self._wire()
        self.t = 0.0
        # wall time spent in each FMU's fmi2DoStep, to tell which one limits a run
        self.step_seconds = {name: 0.0 for name in self.units}
        for name, values in (parameters or {}).items():
            self._set_all(self.units[name], values, "setting parameters")
        self._initialize()

    _load = staticmethod(load)

    def _wire(self):
        grouped: dict[tuple[str, str], tuple[list[int], list[int]]] = {}
        for (src, _, svr), (dst, _, dvr) in self.connections:
            svrs, dvrs = grouped.setdefault((src, dst), ([], []))
            svrs.append(svr)
            dvrs.append(dvr)
        # one fmi2GetReal and one fmi2SetReal per pair of connected FMUs, through one buffer
        self.links = {pair: (_vrs(svrs), _vrs(dvrs), (fmi2Real * len(svrs))())
                      for pair, (svrs, dvrs) in grouped.items()}

    def _initialize(self):
        for u in self.units.values():
            u.call("fmi2SetupExperiment", 0.0, u.slave.setupExperiment, None, 0.0)
            u.call("fmi2EnterInitializationMode", 0.0, u.slave.enterInitializationMode)
        for _ in range(2):  # outputs of initialization mode, then their consumers' outputs
            self._propagate(self.order)
        for u in self.units.values():
            u.call("fmi2ExitInitializationMode", 0.0, u.slave.exitInitializationMode)

    def _unit_of(self, text: str, names) -> tuple:
        """The FMU and the variable of a connection end `unit.variable`, the variable one of
        `names`; refused naming what is missing."""
        unit, _, variable = text.partition(".")
        if unit not in self.units:
            raise MasterError(f"connection '{text}': no FMU named '{unit}' (have {', '.join(self.units)})")
        if variable not in names(self.units[unit]):
            raise MasterError(f"connection '{text}': FMU '{unit}' has no variable '{variable}'")
        return unit, variable, self.units[unit]

    def _ref(self, text: str):
        unit, variable, u = self._unit_of(text, lambda u: u.vr)
        if u.types[variable] != "Real":
            raise MasterError(f"connection '{text}': only Real variables are wired")
        return unit, variable, u.vr[variable]

    def _set_all(self, u: Unit, values: dict, what: str):
        for name, value in values.items():
            if name not in u.vr:
                raise MasterError(f"FMU '{u.name}': {what}: no variable '{name}'")
            setter = {"Real": u.slave.setReal, "Integer": u.slave.setInteger, "Boolean": u.slave.setBoolean,
                      "String": u.slave.setString}[u.types[name]]
            u.call(f"{what}: {name} = {value!r}", self.t, setter, [u.vr[name]], [value])

    def _propagate(self, targets):
        for (src, dst), (svrs, dvrs, buffer) in self.links.items():
            if dst in targets:
                a, b = self.units[src], self.units[dst]
                a.call("fmi2GetReal", self.t, a.slave.fmi2GetReal, a.slave.component, svrs, len(svrs), buffer)
                b.call("fmi2SetReal", self.t, b.slave.fmi2SetReal, b.slave.component, dvrs, len(dvrs), buffer)


    def get(self, signal: str) -> float:
        unit, _, vr = self._ref(signal)
        return self.units[unit].call("fmi2GetReal", self.t, self.units[unit].slave.getReal, [vr])[0]

    def step(self, h: float):
        if self.scheme == "jacobi":
            self._propagate(set(self.units))
            for name in self.order:
                self._do_step(name, h)
        else:
            for name in self.order:
                self._propagate({name})
                self._do_step(name, h)
        self.t += h

    def _do_step(self, name: str, h: float):
        u = self.units[name]
        start = time.perf_counter()
        u.call("fmi2DoStep", self.t, u.slave.doStep, self.t, h)
        self.step_seconds[name] += time.perf_counter() - start

    def run(self, stop: float, step: float, record: list[str], progress=None, stop_if=None) -> dict[str, np.ndarray]:
        """Steps to `stop` and returns the recorded signals by name, with "time".

        stop_if(t, row) is asked after every step with the values just recorded (an array in
        the order of `record`); a message it returns ends the run with a RunStopped. Any MasterError raised
        here carries the trajectory up to the last completed step as `partial`, so that a
        run that fails half way can still be looked at."""
        refs = [self._ref(r) for r in record]
        reads = self._reads(refs)
        n = int(round(stop / step))
        out = np.zeros((n, len(refs)))
        times = np.zeros(n)

        def signals(rows):
            return {"time": times[:rows], **{name: out[:rows, j] for j, name in enumerate(record)}}

        k = 0
        try:
            for k in range(n):
                self.step(step)
                times[k] = self.t
                self._read(reads, out[k])
                if stop_if is not None:
                    reason = stop_if(self.t, out[k])
                    if reason:
                        raise RunStopped(f"stopped at t = {self.t:g} s: {reason}")
                if progress is not None:
                    progress(k + 1, n)
        except MasterError as e:
            # the row of a step that failed was not completed; a stopped step's row was
            e.partial = signals(k + 1 if isinstance(e, RunStopped) else k)
            raise
        return signals(n)

    def _reads(self, refs):
        """What `_read` reads for the signals `refs`: one fmi2GetReal per FMU and step, for
        all its recorded variables."""
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for j, (unit, _, vr) in enumerate(refs):
            columns, vrs = groups.setdefault(unit, ([], []))
            columns.append(j)
            vrs.append(vr)
        return [(self.units[unit], columns, _vrs(vrs), (fmi2Real * len(vrs))())
                for unit, (columns, vrs) in groups.items()]

    def _read(self, reads, row):
        for u, columns, vrs, buffer in reads:
            u.call("fmi2GetReal", self.t, u.slave.fmi2GetReal, u.slave.component, vrs, len(vrs), buffer)
            row[columns] = buffer

    def close(self):
        for u in self.units.values():
            try:
                u.slave.terminate()
            except Exception:
                pass
            u.slave.freeInstance()
            u.log.close()
            if u.folder:
                shutil.rmtree(u.folder, ignore_errors=True)


@dataclass
class Unit3(Unit):
    """An FMI 3.0 Co-Simulation FMU of a System3. `elements` maps each FMI 2.0 name
    (`name[k]` of an array, `name` of a scalar) to (the FMI 3.0 variable, its 0-based
    element); `variables` holds the model description's variables by name and `sizes`
    their numbers of elements."""

    variables: dict = field(default_factory=dict, repr=False)
    sizes: dict[str, int] = field(default_factory=dict)
    elements: dict[str, tuple[str, int]] = field(default_factory=dict)


_FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


def load3(name: str, path: Path) -> Unit3:
    if not path.is_file():
        raise MasterError(f"FMU '{name}': {path} does not exist (run scripts/package)")
    folder = extract(str(path))
    md = read_model_description(folder)
    if md.fmiVersion != "3.0" or md.coSimulation is None:
        raise MasterError(f"FMU '{name}': {path} is not an FMI 3.0 Co-Simulation FMU")
    log = Log()

    def log_message(env, status, category, message):
        log.records.append(LogRecord(status, text(category), text(message), name))

    slave = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate(logMessage=log_message)
    variables, sizes, elements = {}, {}, {}
    for v in md.modelVariables:
        if len(v.dimensions) > 1 or any(d.valueReference is not None for d in v.dimensions):
            raise MasterError(f"FMU '{name}': variable '{v.name}' has a shape this master does not handle")
        variables[v.name] = v
        sizes[v.name] = v.dimensions[0].start if v.dimensions else 1
        if v.dimensions:
            elements.update({f"{v.name}[{k + 1}]": (v.name, k) for k in range(sizes[v.name])})
        else:
            elements[v.name] = (v.name, 0)
    vr = {n: variables[var].valueReference for n, (var, _) in elements.items()}
    types = {n: _FMI3_TYPES.get(variables[var].type, variables[var].type) for n, (var, _) in elements.items()}
    return Unit3(name, slave, vr, types, log, None, folder, variables=variables, sizes=sizes, elements=elements)


def _start_values(u: Unit3, var: str) -> list:
    """The start values of one FMI 3.0 variable's elements, from its model description."""
    v = u.variables[var]
    n = u.sizes[var]
    if v.type == "String":
        if n != 1:
            raise MasterError(f"FMU '{u.name}': String array '{var}' can only be set whole")
        return [v.start or ""]
    convert = {"Float64": float, "Int32": int, "Boolean": lambda x: x in ("true", "1")}[v.type]
    values = [convert(x) for x in (v.start or "").split()]
    if len(values) != n:
        raise MasterError(f"FMU '{u.name}': '{var}' has {len(values)} start values for {n} elements")
    return values


class System3(System):
    """The System through FMI 3.0 FMUs: the same wiring, parameters, schemes and recorded
    signals by their FMI 2.0 names. Each connection between two FMUs is one fmi3GetFloat64
    of the whole source arrays and one fmi3SetFloat64 of the whole destination arrays (an
    element no connection writes keeps its start value); each FMU's recorded signals are
    one fmi3GetFloat64 per step."""

    _load = staticmethod(load3)

    def _ref(self, text: str):
        unit, variable, u = self._unit_of(text, lambda u: u.elements)
        var, k = u.elements[variable]
        if u.variables[var].type != "Float64":
            raise MasterError(f"connection '{text}': only Float64 variables are wired")
        return unit, variable, u.vr[variable], var, k

    def _arrays(self, u: Unit3, variables: list[str]):
        """One call's value references and buffer for the whole arrays `variables`, with
        each array's offset in the buffer."""
        offsets, n = {}, 0
        for var in variables:
            offsets[var] = n
            n += u.sizes[var]
        vrs = (fmi3ValueReference * len(variables))(*(u.variables[var].valueReference for var in variables))
        buffer = (fmi3Float64 * n)()
        return vrs, buffer, np.ctypeslib.as_array(buffer), offsets

    def _wire(self):
        grouped: dict[tuple[str, str], list] = {}
        for (src, _, _, svar, sk), (dst, _, _, dvar, dk) in self.connections:
            grouped.setdefault((src, dst), []).append((svar, sk, dvar, dk))
        # the current values of every connected input array, start values until set
        self.inputs = {}
        self.links = {}
        for (src, dst), pairs in grouped.items():
            a, b = self.units[src], self.units[dst]
            svars = list(dict.fromkeys(p[0] for p in pairs))
            dvars = list(dict.fromkeys(p[2] for p in pairs))
            for var in dvars:
                if (dst, var) not in self.inputs:
                    self.inputs[dst, var] = np.array(_start_values(b, var), dtype=float)
            get = self._arrays(a, svars)
            put = self._arrays(b, dvars)
            moves = [(self.inputs[dst, var], np.array([get[3][sv] + sk for sv, sk, dv, dk in pairs if dv == var]),
                      np.array([dk for sv, sk, dv, dk in pairs if dv == var]), put[3][var], b.sizes[var])
                     for var in dvars]
            self.links[src, dst] = (get, put, moves)

    def _initialize(self):
        for u in self.units.values():
            u.call("fmi3EnterInitializationMode", 0.0, u.slave.enterInitializationMode, None, 0.0)
        for _ in range(2):  # outputs of initialization mode, then their consumers' outputs
            self._propagate(self.order)
        for u in self.units.values():
            u.call("fmi3ExitInitializationMode", 0.0, u.slave.exitInitializationMode)

    def _set_all(self, u: Unit3, values: dict, what: str):
        arrays: dict[str, dict[int, object]] = {}
        for name, value in values.items():
            if name not in u.elements:
                raise MasterError(f"FMU '{u.name}': {what}: no variable '{name}'")
            var, k = u.elements[name]
            arrays.setdefault(var, {})[k] = value
        for var, given in arrays.items():
            v = u.variables[var]
            whole = [given[k] for k in range(u.sizes[var])] if len(given) == u.sizes[var] else None
            if whole is None:
                whole = _start_values(u, var)
                for k, value in given.items():
                    whole[k] = value
            setter = {"Float64": u.slave.setFloat64, "Int32": u.slave.setInt32, "Boolean": u.slave.setBoolean,
                      "String": u.slave.setString}[v.type]
            u.call(f"{what}: {var} = {whole!r}", self.t, setter, [v.valueReference], whole)

    def _propagate(self, targets):
        for (src, dst), ((svrs, sbuf, sview, _), (dvrs, dbuf, dview, _), moves) in self.links.items():
            if dst in targets:
                a, b = self.units[src], self.units[dst]
                a.call("fmi3GetFloat64", self.t, a.slave.fmi3GetFloat64, a.slave.component, svrs, len(svrs),
                       sbuf, len(sbuf))
                for current, source, element, offset, size in moves:
                    current[element] = sview[source]
                    dview[offset:offset + size] = current
                b.call("fmi3SetFloat64", self.t, b.slave.fmi3SetFloat64, b.slave.component, dvrs, len(dvrs),
                       dbuf, len(dbuf))

    def get(self, signal: str) -> float:
        unit, _, _, var, k = self._ref(signal)
        u = self.units[unit]
        return u.call("fmi3GetFloat64", self.t, u.slave.getFloat64, [u.variables[var].valueReference],
                      u.sizes[var])[k]

    def _do_step(self, name: str, h: float):
        u = self.units[name]
        start = time.perf_counter()
        _, terminate, early, last = u.call("fmi3DoStep", self.t, u.slave.doStep, self.t, h)
        self.step_seconds[name] += time.perf_counter() - start
        if terminate or early:
            raise MasterError(f"FMU '{name}': fmi3DoStep at t = {self.t:g} s returned terminateSimulation = "
                              f"{terminate}, earlyReturn = {early} (lastSuccessfulTime = {last:g})\n"
                              f"logged by the FMU:\n{u.messages()}")

    def _reads(self, refs):
        groups: dict[str, list] = {}
        for j, (unit, _, _, var, k) in enumerate(refs):
            groups.setdefault(unit, []).append((j, var, k))
        reads = []
        for unit, picks in groups.items():
            u = self.units[unit]
            vrs, buffer, view, offsets = self._arrays(u, list(dict.fromkeys(var for _, var, _ in picks)))
            reads.append((u, np.array([j for j, _, _ in picks]), vrs, buffer, view,
                          np.array([offsets[var] + k for _, var, k in picks])))
        return reads

    def _read(self, reads, row):
        for u, columns, vrs, buffer, view, picks in reads:
            u.call("fmi3GetFloat64", self.t, u.slave.fmi3GetFloat64, u.slave.component, vrs, len(vrs), buffer,
                   len(buffer))
            row[columns] = view[picks]


STANDARDS = {"fmi2": System, "fmi3": System3}


def choose(values: dict, name: str, value: str) -> None:
    """Sets the String selector `name` (arm, mode, scenario) in one element's start values and
    drops its Integer twin `<name>_code`, which the SSP files carry for masters that apply no
    String start values: with the code left at 0 the String decides (a code that named
    another value would be a contradiction, which the FMU refuses)."""
    values[name] = value
    values.pop(f"{name}_code", None)


def apply_overrides(parameters: dict[str, dict], overrides: dict[str, dict] | None) -> None:
    """Changes the start values of `parameters` (by element, by name) to `overrides`'; a String
    whose Integer twin the set carries goes through `choose`, so the two cannot contradict."""
    for element, values in (overrides or {}).items():
        for name, value in values.items():
            if isinstance(value, str) and f"{name}_code" in parameters[element]:
                choose(parameters[element], name, value)
            else:
                parameters[element][name] = value


def merged(*overrides: dict[str, dict] | None) -> dict[str, dict]:
    """Sets of start values (by element, by name) as one, a later set's value winning."""
    out: dict[str, dict] = {}
    for values in overrides:
        for element, named in (values or {}).items():
            out.setdefault(element, {}).update(named)
    return out


def ssp_file(arm: str, fmus: Path = FMUS, step: float | None = None) -> Path:
    """The packaged SSP system file of `arm`, beside the folder of the FMUs: the shipped
    configuration's at its step (1 ms), or with `step` the packager's file for another
    communication step of systems/flexarm.toml's couplings (flexarm_<arm>_<step>ms.ssp: the
    DOB sampling at that step, with the joint layer tuned for it)."""
    suffix = "" if step is None else f"_{round(step * 1e6) / 1e3:g}ms"
    return fmus.parent / "systems" / f"flexarm_{arm}{suffix}.ssp"


def system_parameters(arm: str, mode: str | None = None, scenario: str | None = None, q0=None,
                      fmus: Path = FMUS, overrides: dict[str, dict] | None = None,
                      step: float | None = None) -> dict[str, dict]:
    """The start values of `three_fmus`' system: those of the arm's SSP file (of `step`, see
    `ssp_file`), with the controller's mode and scenario, the plant's start pose and then
    `overrides` changed."""
    parameters = parameters_from_ssp(ssp_file(arm, fmus, step))
    if mode is not None:
        choose(parameters["controller"], "mode", mode)
    if scenario is not None:
        choose(parameters["controller"], "scenario", scenario)
    if q0 is not None:
        parameters["plant"].update({f"q0[{i + 1}]": v for i, v in enumerate(q0)})
    apply_overrides(parameters, overrides)
    return parameters


def fmu_paths(fmus: Path = FMUS, standard: str = "fmi2") -> dict[str, Path]:
    """The packaged FMUs of the system by element (their FMI 3.0 twins in fmus/fmi3 for
    standard "fmi3"); a MasterError names one that is missing."""
    if standard not in STANDARDS:
        raise MasterError(f"standard '{standard}' is not one of: {', '.join(STANDARDS)}")
    folder = fmus / "fmi3" if standard == "fmi3" else fmus
    paths = {name: folder / f for name, f in FMU_FILES.items()}
    for name, path in paths.items():
        if not path.is_file():
            raise MasterError(f"FMU '{name}': {path} does not exist (run scripts/package)")
    return paths


def wired_system(arm: str, parameters: dict[str, dict], scheme: str = "gauss-seidel", fmus: Path = FMUS,
                 standard: str = "fmi2") -> System:
    """The three FMUs wired by the arm's SSP file (DESIGN.md section 7), with these start
    values, through the FMI 2.0 FMUs or (standard "fmi3") their FMI 3.0 twins."""
    return STANDARDS[standard](fmu_paths(fmus, standard), wiring_from_ssp(ssp_file(arm, fmus)), parameters,
                               order=["controller", "dob", "plant"], scheme=scheme)


def three_fmus(arm: str, mode: str | None = None, scenario: str | None = None, q0=None,
               scheme: str = "gauss-seidel", fmus: Path = FMUS, overrides: dict[str, dict] | None = None,
               standard: str = "fmi2", step: float | None = None) -> System:
    """The project's system of DESIGN.md section 7 for one arm, with the start values of its
    SSP file (the tuned configuration of systems/flexarm.toml; with `step`, the file of that
    communication step), optionally changed (see `system_parameters`); standard "fmi3" runs
    the FMI 3.0 twins in fmus/fmi3."""
    fmu_paths(fmus, standard)
    return wired_system(arm, system_parameters(arm, mode, scenario, q0, fmus, overrides, step), scheme, fmus,
                        standard)
