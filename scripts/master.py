"""A co-simulation master on fmpy for the project's FMUs (DESIGN.md section 7).

It loads the packaged FMUs, sets their parameters, wires them with a connection table
("fmu.variable" -> "fmu.variable"), and steps them at a fixed communication step, either
Gauss-Seidel (in the order given: each FMU sees the outputs the previous ones produced at t)
or Jacobi (every FMU sees the outputs of t). It records the named signals at every step and
fails with a MasterError naming the FMU, the call, the time and the FMU's logged messages.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2Real, fmi2ValueReference
from fmpy.ssp.ssd import read_ssd

from fmi_logger import Log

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
                {v.name: v.type for v in md.modelVariables}, log, callbacks)


class System:
    """FMUs wired by a connection table and stepped at a fixed step."""

    def __init__(self, fmus: dict[str, Path], connections, parameters: dict[str, dict] | None = None,
                 order: list[str] | None = None, scheme: str = "gauss-seidel"):
        if scheme not in ("gauss-seidel", "jacobi"):
            raise MasterError(f"scheme '{scheme}' is not one of: gauss-seidel, jacobi")
        self.scheme = scheme
        self.order = order or list(fmus)
        self.units = {name: load(name, Path(path)) for name, path in fmus.items()}
        self.wiring = list(connections)  # as given: ("fmu.variable", "fmu.variable")
        self.connections = [(self._ref(a), self._ref(b)) for a, b in self.wiring]
        grouped: dict[tuple[str, str], tuple[list[int], list[int]]] = {}
        for (src, _, svr), (dst, _, dvr) in self.connections:
            svrs, dvrs = grouped.setdefault((src, dst), ([], []))
            svrs.append(svr)
            dvrs.append(dvr)
        # one fmi2GetReal and one fmi2SetReal per pair of connected FMUs, through one buffer
        self.links = {pair: (_vrs(svrs), _vrs(dvrs), (fmi2Real * len(svrs))())
                      for pair, (svrs, dvrs) in grouped.items()}
        self.t = 0.0
        # wall time spent in each FMU's fmi2DoStep, to tell which one limits a run
        self.step_seconds = {name: 0.0 for name in self.units}
        for name, values in (parameters or {}).items():
            self._set_all(self.units[name], values, "setting parameters")
        for u in self.units.values():
            u.call("fmi2SetupExperiment", 0.0, u.slave.setupExperiment, None, 0.0)
            u.call("fmi2EnterInitializationMode", 0.0, u.slave.enterInitializationMode)
        for _ in range(2):  # outputs of initialization mode, then their consumers' outputs
            self._propagate(self.order)
        for u in self.units.values():
            u.call("fmi2ExitInitializationMode", 0.0, u.slave.exitInitializationMode)

    def _ref(self, text: str):
        unit, _, variable = text.partition(".")
        if unit not in self.units:
            raise MasterError(f"connection '{text}': no FMU named '{unit}' (have {', '.join(self.units)})")
        u = self.units[unit]
        if variable not in u.vr:
            raise MasterError(f"connection '{text}': FMU '{unit}' has no variable '{variable}'")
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
        # one fmi2GetReal per FMU and step, for all its recorded variables
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for j, (unit, _, vr) in enumerate(refs):
            columns, vrs = groups.setdefault(unit, ([], []))
            columns.append(j)
            vrs.append(vr)
        reads = [(self.units[unit], columns, _vrs(vrs), (fmi2Real * len(vrs))())
                 for unit, (columns, vrs) in groups.items()]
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
                for u, columns, vrs, buffer in reads:
                    u.call("fmi2GetReal", self.t, u.slave.fmi2GetReal, u.slave.component, vrs, len(vrs), buffer)
                    out[k, columns] = buffer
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

    def close(self):
        for u in self.units.values():
            try:
                u.slave.terminate()
            except Exception:
                pass
            u.slave.freeInstance()
            u.log.close()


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


def ssp_file(arm: str, fmus: Path = FMUS) -> Path:
    """The packaged SSP system file of `arm`, beside the folder of the FMUs."""
    return fmus.parent / "systems" / f"flexarm_{arm}.ssp"


def system_parameters(arm: str, mode: str | None = None, scenario: str | None = None, q0=None,
                      fmus: Path = FMUS, overrides: dict[str, dict] | None = None) -> dict[str, dict]:
    """The start values of `three_fmus`' system: those of the arm's SSP file, with the
    controller's mode and scenario, the plant's start pose and then `overrides` changed."""
    parameters = parameters_from_ssp(ssp_file(arm, fmus))
    if mode is not None:
        choose(parameters["controller"], "mode", mode)
    if scenario is not None:
        choose(parameters["controller"], "scenario", scenario)
    if q0 is not None:
        parameters["plant"].update({f"q0[{i + 1}]": v for i, v in enumerate(q0)})
    apply_overrides(parameters, overrides)
    return parameters


def fmu_paths(fmus: Path = FMUS) -> dict[str, Path]:
    """The packaged FMUs of the system by element; a MasterError names one that is missing."""
    paths = {name: fmus / f for name, f in FMU_FILES.items()}
    for name, path in paths.items():
        if not path.is_file():
            raise MasterError(f"FMU '{name}': {path} does not exist (run scripts/package)")
    return paths


def wired_system(arm: str, parameters: dict[str, dict], scheme: str = "gauss-seidel", fmus: Path = FMUS) -> System:
    """The three FMUs wired by the arm's SSP file (DESIGN.md section 7), with these start values."""
    return System(fmu_paths(fmus), wiring_from_ssp(ssp_file(arm, fmus)), parameters,
                  order=["controller", "dob", "plant"], scheme=scheme)


def three_fmus(arm: str, mode: str | None = None, scenario: str | None = None, q0=None,
               scheme: str = "gauss-seidel", fmus: Path = FMUS, overrides: dict[str, dict] | None = None) -> System:
    """The project's system of DESIGN.md section 7 for one arm, with the start values of its
    SSP file (the tuned configuration of systems/flexarm.toml), optionally changed (see
    `system_parameters`)."""
    fmu_paths(fmus)
    return wired_system(arm, system_parameters(arm, mode, scenario, q0, fmus, overrides), scheme, fmus)
