"""The `<ModelStructure>` of the packaged FMUs (issue #10), against the FMI 2.0 standard's
text (section 2.2.8, ModelStructure) and the wiring of the shipped SSP systems.

The standard: every output is listed in `<Outputs>`; `<InitialUnknowns>` lists exactly the
outputs with initial "approx" or "calculated" and the calculated parameters, ordered by
index; a `dependencies` attribute that is "not present" means the unknown "depends on all
Knowns". The knowns are, at communication points, the inputs (and continuous-time states
and the independent variable, which these Co-Simulation FMUs do not expose), and in
initialization mode the inputs and the variables with initial "exact". Without the attribute
an importer must assume a feedthrough from every input to every output, which closes an
algebraic loop through the three FMUs as they are wired (OMSimulator does exactly that).
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from support.paths import packaged_fmu, TEST_FMUS

ROOT = Path(__file__).resolve().parent.parent
SYSTEMS = ROOT / "build" / "systems"
FMU_FILES = ["flex_arm_plant.fmu", "joint_dob.fmu", "nn_adaptive_ctrl.fmu"]
SSD = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}


def fmu_path(name: str) -> Path:
    """A packaged FMU, or the layer's test model from build/test-fmus."""
    if name in FMU_FILES:
        return packaged_fmu(name)
    folder = TEST_FMUS
    path = folder / name
    if not path.is_file():
        pytest.fail(f"{path} missing: run scripts/package --test-models", pytrace=False)
    return path


ALL_FMUS = FMU_FILES + ["dahlquist.fmu"]


class Structure:
    """What a modelDescription.xml says about variables and their dependencies."""

    def __init__(self, xml: bytes):
        root = ET.fromstring(xml)
        self.variables = root.findall("./ModelVariables/ScalarVariable")  # index i + 1
        self.names = [v.get("name") for v in self.variables]
        ms = root.find("ModelStructure")
        self.outputs = ms.findall("./Outputs/Unknown")
        self.initial_unknowns = ms.findall("./InitialUnknowns/Unknown")

    def variable(self, index: int):
        return self.variables[index - 1]

    def causality(self, index: int) -> str:
        return self.variable(index).get("causality", "local")

    def initial(self, index: int) -> str | None:
        # The standard's default for a parameter is "exact" (table of section 2.2.7).
        v = self.variable(index)
        if v.get("initial") is not None:
            return v.get("initial")
        return "exact" if v.get("causality") == "parameter" else None

    @staticmethod
    def dependencies(unknown) -> list[int] | None:
        text = unknown.get("dependencies")
        return None if text is None else [int(i) for i in text.split()]

    def inputs(self) -> list[int]:
        return [i for i in range(1, len(self.variables) + 1) if self.causality(i) == "input"]


def structure_of(fmu: Path) -> Structure:
    with zipfile.ZipFile(fmu) as z:
        return Structure(z.read("modelDescription.xml"))


@pytest.mark.parametrize("name", ALL_FMUS)
def test_every_unknown_declares_its_dependencies(name):
    fmu = fmu_path(name)
    s = structure_of(fmu)
    for list_name, unknowns in (("Outputs", s.outputs), ("InitialUnknowns", s.initial_unknowns)):
        missing = [s.names[int(u.get("index")) - 1] for u in unknowns if u.get("dependencies") is None]
        assert not missing, f"{fmu.name}: {list_name} without a dependencies attribute: {missing[:5]} ..."


@pytest.mark.parametrize("name", ALL_FMUS)
def test_the_lists_and_their_dependencies_follow_the_standard(name):
    s = structure_of(fmu_path(name))
    n = len(s.variables)
    outputs = [int(u.get("index")) for u in s.outputs]
    assert sorted(outputs) == [i for i in range(1, n + 1) if s.causality(i) == "output"]
    expected_initial = [
        i for i in range(1, n + 1)
        if (s.causality(i) == "output" and s.initial(i) in (None, "approx", "calculated"))
        or s.causality(i) == "calculatedParameter"
    ]
    assert [int(u.get("index")) for u in s.initial_unknowns] == expected_initial
    for u in s.outputs:
        deps = s.dependencies(u)
        assert deps == sorted(set(deps)), "indices must be ordered, without duplicates"
        wrong = [s.names[d - 1] for d in deps if s.causality(d) != "input"]
        assert not wrong, f"output {s.names[int(u.get('index')) - 1]} depends on non-knowns {wrong}"
    for u in s.initial_unknowns:
        deps = s.dependencies(u)
        assert deps == sorted(set(deps))
        wrong = [s.names[d - 1] for d in deps if s.causality(d) != "input" and s.initial(d) != "exact"]
        assert not wrong, f"initial unknown {s.names[int(u.get('index')) - 1]} depends on non-knowns {wrong}"


def test_what_the_models_compute_is_what_they_declare():
    """The declared lists against the models' code as the README describes it: no FMU passes
    an input to an output within a communication point (outputs change only in fmi2DoStep);
    in initialization mode joint_dob's i_cmd[n] is tau_ff[n] / (K_t[n] N[n]) limited by
    i_max[n] (drive values from `arm` or `arm_code` unless set), the plant's accelerations and transmitted
    torques see the wrenches but no output sees i_cmd (the amplifiers start at the holding
    current), and the controller's outputs keep their start values."""
    structures = {f: structure_of(packaged_fmu(f)) for f in FMU_FILES}
    for f, s in structures.items():
        assert all(s.dependencies(u) == [] for u in s.outputs), f"{f}: a direct feedthrough is declared"
    dob = structures["joint_dob.fmu"]
    for u in dob.initial_unknowns:
        name = dob.names[int(u.get("index")) - 1]
        deps = sorted(dob.names[d - 1] for d in dob.dependencies(u))
        if name.startswith("i_cmd["):
            n = name[len("i_cmd["):-1]
            assert deps == sorted(["arm", "arm_code", f"K_t[{n}]", f"N[{n}]", f"i_max[{n}]", f"tau_ff[{n}]"]), (name, deps)
        else:
            assert deps == [], (name, deps)
    plant = structures["flex_arm_plant.fmu"]
    loads = {f"F_ee[{i}]" for i in range(1, 7)} | {f"F_base[{i}]" for i in range(1, 7)}
    for u in plant.initial_unknowns:
        name = plant.names[int(u.get("index")) - 1]
        inputs = {plant.names[d - 1] for d in plant.dependencies(u) if plant.causality(d) == "input"}
        assert inputs == (loads if name.split("[")[0] in ("ddq", "tau_joint") else set()), (name, inputs)
        assert "q0[2]" in {plant.names[d - 1] for d in plant.dependencies(u)}, name
    ctrl = structures["nn_adaptive_ctrl.fmu"]
    assert all(ctrl.dependencies(u) == [] for u in ctrl.initial_unknowns)


def system_graph(ssp: Path, lists: str, full_feedthrough: bool = False) -> dict[str, set[str]]:
    """The directed graph of the system in `ssp` at communication points (lists = "Outputs")
    or in initialization mode ("InitialUnknowns"): an edge from each connected output to the
    input it drives (the file's connections) and from each input of an FMU to each output
    that depends on it (the modelDescription of the FMU inside the file). With
    `full_feedthrough`, every unknown depends on every input: what an importer must assume
    where the attribute is absent."""
    graph: dict[str, set[str]] = {}
    with zipfile.ZipFile(ssp) as z:
        ssd = ET.fromstring(z.read("SystemStructure.ssd"))
        for component in ssd.iterfind(".//ssd:Component", SSD):
            element = component.get("name")
            with zipfile.ZipFile(io.BytesIO(z.read(component.get("source")))) as fmu:
                s = Structure(fmu.read("modelDescription.xml"))
            for u in s.outputs if lists == "Outputs" else s.initial_unknowns:
                deps = s.dependencies(u)
                if full_feedthrough or deps is None:  # absent: "depends on all Knowns"
                    deps = s.inputs()
                for d in deps:
                    if s.causality(d) == "input":
                        graph.setdefault(f"{element}.{s.names[d - 1]}", set()).add(
                            f"{element}.{s.names[int(u.get('index')) - 1]}")
        for c in ssd.iterfind(".//ssd:Connection", SSD):
            graph.setdefault(f"{c.get('startElement')}.{c.get('startConnector')}", set()).add(
                f"{c.get('endElement')}.{c.get('endConnector')}")
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of `graph` if it has one (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(graph):
        if state.get(start):
            continue
        path, stack = [start], [iter(sorted(graph.get(start, ())))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


@pytest.mark.parametrize("lists", ["Outputs", "InitialUnknowns"])
@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
def test_the_wired_system_has_no_algebraic_loop(arm, lists):
    ssp = SYSTEMS / f"flexarm_{arm}.ssp"
    if not ssp.is_file():
        pytest.fail(f"{ssp} missing: run scripts/package", pytrace=False)
    graph = system_graph(ssp, lists)
    cycle = find_cycle(graph)
    assert cycle is None, f"{ssp.name} ({lists}): algebraic loop {' -> '.join(cycle)}"
    # The search does see loops: with full feedthrough the same wiring closes one through
    # all three FMUs.
    loop = find_cycle(system_graph(ssp, lists, full_feedthrough=True))
    assert loop is not None and {x.split(".")[0] for x in loop} == {"plant", "controller", "dob"}, loop
    edges = sum(len(v) for v in graph.values())
    print(f"{ssp.name} {lists}: {edges} edges, acyclic; with full feedthrough: {' -> '.join(loop)}")
