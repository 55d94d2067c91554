"""The FMI 3.0 twins of the FMUs (issue #14, items 3 and 4): third-party checks, and
equivalence with the FMI 2.0 FMUs.

a. Each FMI 3.0 FMU (build/fmus/fmi3/ and build/test-fmus/fmi3/dahlquist.fmu): fmpy's
   validation finds no problem; fmpy's simulate_fmu runs it with its defaults; fmusim runs
   it for 10 s at 1 ms and writes what fmusim writes for its FMI 2.0 twin; its
   modelDescription.xml is valid against the FMI 3.0 schema. The fmusim and schema checks
   need FLEXARM_FMUSIM and FLEXARM_SCHEMAS (see test_third_party.py) and skip, saying so,
   where they are unset.
b. The same run through an FMI 3.0 FMU and its FMI 2.0 twin gives bit-identical
   trajectories: each FMU alone, its inputs driven by a deterministic signal, and the
   closed loop of scripts/master.py (lab9, nn_adaptive + DOB, track scenario) in both
   schemes. Both standards run the same Rust engine, so nothing but the calling
   convention differs: equality is exact.
"""

from __future__ import annotations

import csv
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from support.paths import FMUS, layer_test_fmu, packaged_fmu
from test_third_party import run, tool, xmllint

PROJECT = ["flex_arm_plant.fmu", "joint_dob.fmu", "nn_adaptive_ctrl.fmu"]
ALL = PROJECT + ["dahlquist.fmu"]


def fmu(name: str, standard: str = "fmi3") -> Path:
    """The packaged FMU `name` of FMI 3.0 (build/fmus/fmi3/...) or of FMI 2.0."""
    relative = f"fmi3/{name}" if standard == "fmi3" else name
    return layer_test_fmu(relative) if name == "dahlquist.fmu" else packaged_fmu(relative)


# --------------------------------------------------------------------------------------
# a. Third-party checks


@pytest.mark.parametrize("name", ALL)
def test_fmpy_validation_finds_no_problem(name):
    path = fmu(name)
    assert read_model_description(str(path)).fmiVersion == "3.0"
    problems = validate_fmu(str(path))
    assert problems == [], "\n".join(problems)


@pytest.mark.parametrize("name", ALL)
def test_fmpy_simulates_with_the_defaults(name):
    result = simulate_fmu(str(fmu(name)), fmi_type="CoSimulation", stop_time=1.0)
    assert result["time"][-1] == pytest.approx(1.0, abs=1e-12)
    outputs = [n for n in result.dtype.names if n != "time"]
    assert outputs, "simulate_fmu recorded no outputs"
    bad = [n for n in outputs if not np.all(np.isfinite(result[n]))]
    assert not bad, f"outputs not finite: {bad}"


def read_fmusim_csv(path: Path) -> dict[str, list[str]]:
    """fmusim's CSV as text by FMI 2.0 name: an FMI 3.0 array column holds its elements
    separated by spaces, element k becoming `name[k]`."""
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    out: dict[str, list[str]] = {}
    for i, name in enumerate(rows[0]):
        cells = [r[i].split(" ") for r in rows[1:]]
        width = len(cells[0])
        assert all(len(c) == width for c in cells), f"column {name}: rows of different lengths"
        if width == 1:
            out[name] = [c[0] for c in cells]
        else:
            out.update({f"{name}[{k + 1}]": [c[k] for c in cells] for k in range(width)})
    return out


def fmusim(executable: Path, path: Path, out: Path) -> dict[str, np.ndarray]:
    result = run([executable, "--interface-type", "cs", "--stop-time", "10", "--output-interval", "1e-3",
                  "--output-file", out, path])
    assert result.returncode == 0, f"fmusim failed on {path} ({result.returncode}):\n{result.stdout}\n{result.stderr}"
    return read_fmusim_csv(out)


@pytest.mark.parametrize("name", ALL)
def test_fmusim_runs_it_as_its_fmi_2_0_twin(name, tmp_path):
    """fmusim prints 16 significant digits; the two runs' texts are compared, which is
    value equality to that precision (the bit-level check is in part b). With its default
    (zero) inputs the DOB's outputs stay constant: its margins and inertia bounds are
    compared all the same."""
    executable = tool("FLEXARM_FMUSIM", "fmusim")
    three = fmusim(executable, fmu(name), tmp_path / "fmi3.csv")
    two = fmusim(executable, fmu(name, "fmi2"), tmp_path / "fmi2.csv")
    assert len(three["time"]) == 10_001
    assert float(three["time"][-1]) == pytest.approx(10.0, abs=1e-9)
    values = {n: np.array([float(x) for x in v]) for n, v in three.items()}
    bad = [n for n, v in values.items() if not np.all(np.isfinite(v))]
    assert not bad, f"outputs not finite: {bad[:5]}"
    assert sorted(three) == sorted(two), f"columns differ: {sorted(set(three) ^ set(two))}"
    differ = [n for n in two if three[n] != two[n]]
    detail = {n: float(np.abs(values[n] - np.array([float(x) for x in two[n]])).max()) for n in differ[:5]}
    assert not differ, f"{len(differ)} of {len(two)} columns differ from the FMI 2.0 twin, largest: {detail}"
    assert len(two) > 1, "fmusim wrote no output column"


@pytest.mark.parametrize("name", ALL)
def test_model_description_is_valid_fmi_3_0(name, tmp_path):
    schema = tool("FLEXARM_SCHEMAS", "XSD schemas") / "fmi3" / "fmi3ModelDescription.xsd"
    document = tmp_path / "modelDescription.xml"
    with zipfile.ZipFile(fmu(name)) as z:
        document.write_bytes(z.read("modelDescription.xml"))
    xmllint(schema, document)


# --------------------------------------------------------------------------------------
# b. Bit-identical to the FMI 2.0 twins

STEP = 1e-3
STEPS = 1000
# The controller's start pose (its model description's start of q).
Q0 = [0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0]


def plant_inputs(t):
    """A sinusoidal current per drive, each at its own frequency and within every drive's limit."""
    return {"i_cmd": [0.8 * math.sin(2 * math.pi * (1.0 + 0.5 * j) * t + j) for j in range(9)]}


def dob_inputs(t):
    """The measured angle: a ramp and a sine per joint."""
    return {"q_meas": [0.05 * (j + 1) * t + 0.02 * math.sin(2 * math.pi * 3.0 * t + j) for j in range(9)]}


def controller_inputs(t):
    """A plant-like motion from rest at the start pose (where nn_adaptive requires it to
    begin): q and its derivative dq, each joint at its own frequency."""
    w = [2 * math.pi * (0.5 + 0.25 * j) for j in range(9)]
    return {"q": [Q0[j] + 0.02 * (1 - math.cos(w[j] * t)) for j in range(9)],
            "dq": [0.02 * w[j] * math.sin(w[j] * t) for j in range(9)]}


class Driven:
    """One FMU alone, its inputs set before every step, its Float64/Real outputs read after
    each (and after initialization), by FMI 2.0 name."""

    def __init__(self, path: Path, standard: str):
        self.standard = standard
        folder = extract(str(path))
        md = read_model_description(folder)
        self.vars = {v.name: v for v in md.modelVariables}
        kind = FMU3Slave if standard == "fmi3" else FMU2Slave
        self.slave = kind(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=f"{path.stem}_{standard}")
        self.slave.instantiate()
        real = "Float64" if standard == "fmi3" else "Real"
        self.outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == real]

    def initialize(self):
        if self.standard == "fmi3":
            self.slave.enterInitializationMode(startTime=0.0)
        else:
            self.slave.setupExperiment(startTime=0.0)
            self.slave.enterInitializationMode()

    def set(self, inputs: dict[str, list[float]]):
        for name, values in inputs.items():
            if self.standard == "fmi3":
                self.slave.setFloat64([self.vars[name].valueReference], values)
            else:
                self.slave.setReal([self.vars[f"{name}[{k + 1}]"].valueReference for k in range(len(values))], values)

    def read(self) -> dict[str, float]:
        if self.standard == "fmi2":
            values = self.slave.getReal([v.valueReference for v in self.outputs])
            return {v.name: x for v, x in zip(self.outputs, values)}
        out = {}
        for v in self.outputs:
            n = v.dimensions[0].start if v.dimensions else 1
            values = self.slave.getFloat64([v.valueReference], n)
            if v.dimensions:
                out.update({f"{v.name}[{k + 1}]": x for k, x in enumerate(values)})
            else:
                out[v.name] = values[0]
        return out

    def run(self, inputs) -> dict[str, np.ndarray]:
        self.initialize()
        self.set(inputs(0.0))
        rows = [self.read()]
        self.slave.exitInitializationMode()
        for k in range(STEPS):
            t = k * STEP
            self.set(inputs(t))
            self.slave.doStep(t, STEP)
            rows.append(self.read())
        self.slave.terminate()
        self.slave.freeInstance()
        return {n: np.array([r[n] for r in rows]) for n in rows[0]}


def assert_bit_identical(three: dict[str, np.ndarray], two: dict[str, np.ndarray], what: str):
    assert sorted(three) == sorted(two), f"{what}: signals differ: {sorted(set(three) ^ set(two))}"
    differ = {n: float(np.abs(three[n] - two[n]).max()) for n in two if not np.array_equal(three[n], two[n])}
    worst = sorted(differ.items(), key=lambda x: -x[1])[:5]
    print(f"{what}: {len(two)} signals, {len(differ)} differ")
    assert not differ, f"{what}: {len(differ)} of {len(two)} signals differ, largest |FMI 3.0 - FMI 2.0|: {worst}"
    moving = [n for n, v in two.items() if n != "time" and np.ptp(v) > 0]
    assert moving, f"{what}: no signal moves: nothing compared"


@pytest.mark.parametrize("name, inputs", [("flex_arm_plant.fmu", plant_inputs), ("joint_dob.fmu", dob_inputs),
                                          ("nn_adaptive_ctrl.fmu", controller_inputs)])
def test_each_fmu_alone_is_bit_identical_to_its_fmi_2_0_twin(name, inputs):
    three = Driven(fmu(name), "fmi3").run(inputs)
    two = Driven(fmu(name, "fmi2"), "fmi2").run(inputs)
    assert_bit_identical(three, two, f"{name} alone, driven {STEPS} steps of {STEP} s")


def recorded_signals() -> list[str]:
    """Every Real output of the three FMUs, as "element.name" (their FMI 2.0 names)."""
    import master

    out = []
    for element, file_name in master.FMU_FILES.items():
        md = read_model_description(str(packaged_fmu(file_name)))
        out += [f"{element}.{v.name}" for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return out


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_closed_loop_is_bit_identical_to_the_fmi_2_0_system(scheme):
    import master

    record = recorded_signals()
    runs = {}
    for standard in ("fmi2", "fmi3"):
        system = master.three_fmus("lab9", mode="nn_adaptive", scenario="track", scheme=scheme, fmus=FMUS,
                                   standard=standard)
        assert type(system) is master.STANDARDS[standard]
        try:
            runs[standard] = system.run(1.0, STEP, record)
        finally:
            system.close()
    assert_bit_identical(runs["fmi3"], runs["fmi2"], f"lab9 nn_adaptive track, {scheme}, 1 s at 1 ms")
    assert np.ptp(runs["fmi3"]["plant.ee_pos[1]"]) > 0
