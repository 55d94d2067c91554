"""Third-party checks (issue #10): the standards' XML schemas (xmllint), two independent FMI
masters that run each FMU alone (fmusim of the Reference-FMUs, the FMU Compliance Checker)
and a third SSP master (OMSimulator 3.0).

The tools are not in any package registry; ../shared/tools holds builds of them, which
`.ci/run` passes in through environment variables:

    FLEXARM_SCHEMAS      folder with fmi2/ (FMI 2.0.5) and ssp1/ (SSP 1.0.1) XSD schemas
    FLEXARM_FMUSIM       the fmusim executable
    FLEXARM_FMUCHECK     the fmuCheck executable
    FLEXARM_OMSIMULATOR  the folder holding OMSimulator's executable

A test whose variable is unset skips and says so (a fresh clone passes scripts/test); a
variable that is set but wrong is a failure. xmllint comes from Debian's libxml2-utils,
which scripts/setup installs.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from support.paths import packaged_fmu, TEST_FMUS

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402
FMU_FILES = ["flex_arm_plant.fmu", "joint_dob.fmu", "nn_adaptive_ctrl.fmu"]
ARMS = ["lab9", "orbit9"]
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "oms": "https://www.openmodelica.org/OMSimulator",
}


def tool(variable: str, what: str) -> Path:
    value = os.environ.get(variable)
    if not value:
        pytest.skip(f"{variable} is not set: no {what} to check with (.ci/run sets it from ../shared/tools)")
    path = Path(value)
    if not path.exists():
        pytest.fail(f"{variable}={value}: no such file or folder", pytrace=False)
    return path


CONFIG = experiments.load_config()
# Every system file the packager writes: each arm's at [run] step, and at each other step of
# the couplings (flexarm_<arm>_<step>ms.ssp).
SYSTEM_FILES = [(arm, step) for arm in ARMS for step in experiments.system_steps(CONFIG)]
SYSTEM_FILE_IDS = [experiments.master.ssp_file(arm, step=step).stem for arm, step in SYSTEM_FILES]


def system_file(arm: str, step: float | None = None) -> Path:
    path = experiments.master.ssp_file(arm, step=step)
    if not path.is_file():
        pytest.fail(f"{path} missing: run scripts/package", pytrace=False)
    return path


def dahlquist_fmu() -> Path:
    path = TEST_FMUS / "dahlquist.fmu"
    if not path.is_file():
        pytest.fail(f"{path} missing: run scripts/package --test-models", pytrace=False)
    return path


def run(command: list, timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in command], capture_output=True, text=True, timeout=timeout, **kwargs)


# --------------------------------------------------------------------------------------
# a. XML schemas


def xmllint(schema: Path, document: Path):
    if shutil.which("xmllint") is None:
        pytest.fail("xmllint is missing: scripts/setup installs it (Debian libxml2-utils)", pytrace=False)
    result = run(["xmllint", "--noout", "--schema", schema, document])
    assert result.returncode == 0, f"{document.name} against {schema.name}:\n{result.stderr}"
    assert "validates" in result.stderr, result.stderr


@pytest.mark.parametrize("name", FMU_FILES + ["dahlquist.fmu"])
def test_model_description_is_valid_fmi_2_0_5(name, tmp_path):
    schema = tool("FLEXARM_SCHEMAS", "XSD schemas") / "fmi2" / "fmi2ModelDescription.xsd"
    fmu = dahlquist_fmu() if name == "dahlquist.fmu" else packaged_fmu(name)
    document = tmp_path / "modelDescription.xml"
    with zipfile.ZipFile(fmu) as z:
        document.write_bytes(z.read("modelDescription.xml"))
    xmllint(schema, document)


@pytest.mark.parametrize("arm, step", SYSTEM_FILES, ids=SYSTEM_FILE_IDS)
def test_system_file_is_valid_ssp_1_0_1(arm, step, tmp_path):
    """SystemStructure.ssd against the normative XML Schema 1.0 files of SSP 1.0.1, and the
    parameter sets too: that schema can only accept inline content as xs:any (see the note
    in SystemStructureDescription.xsd on ParameterValues), so each inline ssv:ParameterSet
    is checked on its own against SystemStructureParameterValues.xsd, as any .ssv file."""
    from lxml import etree

    schemas = tool("FLEXARM_SCHEMAS", "XSD schemas") / "ssp1"
    with zipfile.ZipFile(system_file(arm, step)) as z:
        ssd = tmp_path / "SystemStructure.ssd"
        ssd.write_bytes(z.read("SystemStructure.ssd"))
        ssv_files = [n for n in z.namelist() if n.endswith(".ssv")]
        for n in ssv_files:
            (tmp_path / Path(n).name).write_bytes(z.read(n))
    xmllint(schemas / "SystemStructureDescription.xsd", ssd)
    for n in ssv_files:
        xmllint(schemas / "SystemStructureParameterValues.xsd", tmp_path / Path(n).name)
    sets = etree.parse(str(ssd)).getroot().findall(".//ssv:ParameterSet", NS)
    assert len(sets) == 3, "one parameter set per FMU"
    for k, parameter_set in enumerate(sets):
        document = tmp_path / f"inline{k}.ssv"
        document.write_bytes(etree.tostring(parameter_set, xml_declaration=True, encoding="UTF-8"))
        xmllint(schemas / "SystemStructureParameterValues.xsd", document)


@pytest.mark.parametrize("arm, step", SYSTEM_FILES, ids=SYSTEM_FILE_IDS)
def test_system_file_carries_omsimulators_annotation(arm, step):
    """The vendor annotation of ../shared/tools/README.md as the last child of the root
    ssd:System, with the file's step: systems/flexarm.toml's [run] step, or the coupling
    step the file was written for."""
    with zipfile.ZipFile(system_file(arm, step)) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    system = root.find("ssd:System", NS)
    last = list(system)[-1]
    assert last.tag == f"{{{NS['ssd']}}}Annotations"
    annotation = last.find("ssc:Annotation", NS)
    assert annotation.get("type") == "org.openmodelica"
    master = annotation.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert master is not None and master.get("description") == "oms-ma"
    assert float(master.get("stepSize")) == (CONFIG["run"]["step"] if step is None else step)


# --------------------------------------------------------------------------------------
# b. Each FMU alone in fmusim and the FMU Compliance Checker, with its default start values

LAB9 = tomllib.loads((ROOT / "crates" / "arm" / "arms" / "lab9.toml").read_text())
DRIVES = [b["drive"] for b in LAB9["bodies"]]
I_MAX = [d["max_current"] for d in DRIVES]
# What each drive can give at its joint: N K_t i_max.
PEAK = [d["gear_ratio"] * d["torque_constant"] * d["max_current"] for d in DRIVES]


def lab9_reach():
    """(the shoulder point, the rigid reach from it, the lengths of the flexible booms) of
    lab9. Joint 1 turns about z through the base origin and joint 2 sits on that axis, so
    joint 2's origin is a fixed point; from it the end effector is at most the sum of the
    offsets to it (triangle inequality). A boom of length L whose tip is deflected by w
    across its axis makes its offset sqrt(L^2 + w^2): the assumed-mode model does not
    shorten a bent boom."""
    bodies = LAB9["bodies"]
    assert all(b["joint"]["rpy"] == [0.0, 0.0, 0.0] for b in bodies) and LAB9["end_effector"]["rpy"] == [0.0] * 3
    assert bodies[0]["joint"]["axis"] == [0.0, 0.0, 1.0] and bodies[0]["joint"]["origin"] == [0.0, 0.0, 0.0]
    shoulder = np.array(bodies[1]["joint"]["origin"])
    assert shoulder[0] == shoulder[1] == 0.0
    offsets = [b["joint"]["origin"] for b in bodies[2:]] + [LAB9["end_effector"]["origin"]]
    reach = sum(float(np.linalg.norm(o)) for o in offsets)
    booms = []
    for k, b in enumerate(bodies):
        if "flexible" in b:
            length = b["flexible"]["length"]
            assert bodies[k + 1]["joint"]["origin"] == [length, 0.0, 0.0], "the next joint sits at the boom's tip"
            booms.append(length)
    return shoulder, reach, booms


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    names = [n.strip() for n in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    return {n: data[:, i] for i, n in enumerate(names)}


def check_outputs(fmu_name: str, result: dict[str, np.ndarray], tool_name: str):
    """Finite, and within what lab9's drives and geometry allow (every FMU defaults to lab9)."""
    t = result["time"]
    assert t[-1] == pytest.approx(10.0, abs=1e-9), f"{tool_name} stopped at t = {t[-1]}"
    bad = [n for n, v in result.items() if not np.all(np.isfinite(v))]
    assert not bad, f"{tool_name}, {fmu_name}: outputs not finite: {bad[:5]}"
    worst = []  # (ratio to the bound, what)
    for j in range(9):
        n = j + 1
        if fmu_name == "joint_dob":
            worst.append((np.abs(result[f"i_cmd[{n}]"]).max() / I_MAX[j], f"|i_cmd[{n}]| / i_max"))
        if fmu_name == "nn_adaptive_ctrl":
            worst.append((np.abs(result[f"tau_ff[{n}]"]).max() / PEAK[j], f"|tau_ff[{n}]| / (N K_t i_max)"))
        if fmu_name == "flex_arm_plant":
            worst.append((np.abs(result[f"tau_joint[{n}]"]).max() / PEAK[j], f"|tau_joint[{n}]| / (N K_t i_max)"))
    if fmu_name == "flex_arm_plant":
        shoulder, reach, booms = lab9_reach()
        ee = np.stack([result[f"ee_pos[{k}]"] for k in (1, 2, 3)], axis=1)
        distance = np.linalg.norm(ee - shoulder, axis=1)
        bound = reach + sum(np.sqrt(L**2 + result[f"tip_deflection[{b + 1}]"] ** 2) - L for b, L in enumerate(booms))
        worst.append((float(np.max(distance / bound)), "|ee_pos - shoulder| / reach"))
    ratio, what = max(worst)
    print(f"{tool_name}, {fmu_name}: largest {what} = {ratio:.6g}")
    over = [(f"{r:.3g}", w) for r, w in worst if not r <= 1.0]
    assert not over, f"{tool_name}, {fmu_name}: beyond the drives or the reach: {over}"


def test_lab9_drives_and_reach_are_as_documented():
    assert [round(p, 12) for p in PEAK] == [96.0] * 3 + [36.0] * 3 + [9.0] * 3
    assert round(lab9_reach()[1], 12) == 1.49


@pytest.mark.parametrize("name", FMU_FILES)
def test_fmusim_runs_each_fmu_alone(name, tmp_path):
    fmusim = tool("FLEXARM_FMUSIM", "fmusim")
    out = tmp_path / "out.csv"
    result = run([fmusim, "--interface-type", "cs", "--stop-time", "10", "--output-interval", "1e-3",
                  "--output-file", out, packaged_fmu(name)])
    assert result.returncode == 0, f"fmusim failed ({result.returncode}):\n{result.stdout}\n{result.stderr}"
    values = read_csv(out)
    assert len(values["time"]) == 10_001
    check_outputs(name.removesuffix(".fmu"), values, "fmusim")


@pytest.mark.parametrize("name", FMU_FILES)
def test_fmu_compliance_checker_runs_each_fmu_alone(name, tmp_path):
    fmucheck = tool("FLEXARM_FMUCHECK", "FMU Compliance Checker")
    out, log = tmp_path / "out.csv", tmp_path / "log.txt"
    # -n 0: a row at every communication point, not 500 of them.
    result = run([fmucheck, "-k", "cs", "-h", "1e-3", "-s", "10", "-n", "0", "-l", "3", "-o", out, "-e", log,
                  "-t", tmp_path, packaged_fmu(name)])
    report = result.stdout + result.stderr + log.read_text()
    assert result.returncode == 0, f"fmuCheck failed ({result.returncode}):\n{report}"
    assert "0 Warning(s)" in report and "0 Error(s)" in report, report
    # The FMU may warn where the issue asks it to: the controller alone, its reference moving
    # while nothing measures a motion, asks more than a drive gives and logs the limit it
    # applies. Any other warning, and any error, fails.
    assert "FMU status:Error" not in report and "FMU status:Fatal" not in report, report
    warnings = [line for line in report.splitlines() if "FMU status:Warning" in line]
    unexpected = [w for w in warnings if not (name == "nn_adaptive_ctrl.fmu" and "tau_ff[" in w and "drive" in w)]
    assert not unexpected, "the FMU reported unexpected warnings:\n" + "\n".join(unexpected)
    values = read_csv(out)
    assert len(values["time"]) == 10_001
    check_outputs(name.removesuffix(".fmu"), values, "fmuCheck")


# --------------------------------------------------------------------------------------
# c. OMSimulator runs the shipped system files, and agrees with libcosim

STOP = 1.0
STEP = 1e-3


def system_name(ssp: Path) -> str:
    """The name of the file's system (OMSimulator's model name): flexarm_<arm> in every file
    of the arm, whatever its step."""
    with zipfile.ZipFile(ssp) as z:
        return ET.fromstring(z.read("SystemStructure.ssd")).get("name")


def omsimulator(tmp: Path, ssp: Path, strings: dict[str, str] | None = None) -> dict[str, np.ndarray]:
    """OMSimulator's run of `ssp` to STOP (at the file's step, from its annotation): with
    `strings` ({"element.name": value}) through a Lua script that sets them with
    oms_setString before initialization, else the command line on the file as it is.
    Returns the result file's signals by "element.variable"."""
    folder = tool("FLEXARM_OMSIMULATOR", "OMSimulator")
    exe = folder / "OMSimulator"
    result_file = tmp / "result.mat"
    if strings is None:
        command = [exe, f"--stopTime={STOP}", f"--resultFile={result_file}", f"--tempDir={tmp / 'temp'}", ssp]
    else:
        model = system_name(ssp)
        lines = [f'oms_setTempDirectory("{tmp / "temp"}")',
                 f'model, status = oms_importFile("{ssp}")',
                 'if status ~= 0 then error("import") end',
                 f'oms_setResultFile(model, "{result_file}")',
                 f"oms_setStopTime(model, {STOP!r})",
                 'if oms_instantiate(model) ~= 0 then error("instantiate") end']
        for name, value in strings.items():
            lines.append(f'if oms_setString(model .. ".{model}.{name}", "{value}") ~= 0 then error("{name}") end')
        lines += ['if oms_initialize(model) ~= 0 then error("initialize") end',
                  'if oms_simulate(model) ~= 0 then error("simulate") end',
                  "oms_terminate(model)", "oms_delete(model)"]
        script = tmp / "run.lua"
        script.write_text("\n".join(lines) + "\n")
        command = [exe, script]
    done = run(command, cwd=tmp)
    log = "\n".join(line for line in (done.stdout + done.stderr).splitlines() if "will not be stored" not in line)
    assert done.returncode == 0, f"OMSimulator failed ({done.returncode}):\n{log}"
    assert "internal error" not in log, log
    print(f"OMSimulator on {ssp.name}:\n{log}")
    name = system_name(ssp)
    return read_mat(result_file, prefix=f"{name}.{name}.")


def read_mat(path: Path, prefix: str) -> dict[str, np.ndarray]:
    """A MAT v4 result in the 'binTrans' trajectory layout OMSimulator writes: names and
    dataInfo column-wise; data_2 rows are the signals (dataInfo[1] their 1-based row,
    negative for a negated alias)."""
    import scipy.io

    m = scipy.io.loadmat(str(path), chars_as_strings=False)
    info = m["dataInfo"]
    count = info.shape[1]
    chars = m["name"]
    names = ["".join(chars[:, i]).rstrip("\x00 ") for i in range(count)]
    out = {}
    for i, name in enumerate(names):
        row = int(info[1, i])
        data = m["data_1"] if int(info[0, i]) == 1 else m["data_2"]
        out[name.removeprefix(prefix)] = math.copysign(1.0, row) * data[abs(row) - 1, :]
    return out


def at_communication_points(result: dict[str, np.ndarray], names: list[str], step: float = STEP) -> np.ndarray:
    """The values at t = step, 2 step, ..., STOP: OMSimulator writes each point twice (after
    the step, and after the inputs were updated); the FMUs' outputs are the same in both, the
    last one is taken."""
    t = result["time"]
    last = {}
    for j, tj in enumerate(t):
        last[round(tj / step)] = j
    n = round(STOP / step)
    missing = [k for k in range(1, n + 1) if k not in last]
    assert not missing, f"OMSimulator's result has no row at steps {missing[:5]}"
    rows = [last[k] for k in range(1, n + 1)]
    return np.stack([result[name][rows] for name in names], axis=1)


EE = [f"plant.ee_pos[{k}]" for k in (1, 2, 3)]


def libcosim(ssp: Path, step: float = STEP) -> np.ndarray:
    """libcosim's run of the same file (its own Jacobi master) at `step`, the plant's ee_pos
    after each step."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=round(step * 1e9))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index["plant"])}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    wanted = [refs[name.removeprefix("plant.")] for name in EE]
    rows = []
    for _ in range(round(STOP / step)):
        assert execution.step(1), "libcosim step failed"
        rows.append(observer.last_real_values(index["plant"], wanted))
    return np.array(rows)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Each master's run of each file, made once for the tests below."""
    cache: dict = {}

    def get(kind: str, arm: str, step: float | None = None):
        if (kind, arm, step) not in cache:
            ssp = system_file(arm, step)
            tmp = tmp_path_factory.mktemp(f"{kind}_{arm}")
            if kind == "libcosim":
                cache[kind, arm, step] = libcosim(ssp, step or STEP)
            elif kind == "omsimulator":
                cache[kind, arm, step] = omsimulator(tmp, ssp)
            else:
                cache[kind, arm, step] = omsimulator(tmp, ssp, strings=string_parameters(ssp))
        return cache[kind, arm, step]

    return get


def string_parameters(ssp: Path) -> dict[str, str]:
    """The String start values of the file's parameter sets, by "element.name"."""
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    out = {}
    for component in root.iterfind(".//ssd:Component", NS):
        for p in component.iterfind(".//ssv:Parameter", NS):
            value = p.find("ssv:String", NS)
            if value is not None:
                out[f"{component.get('name')}.{p.get('name')}"] = value.get("value")
    return out


def assert_agree(arm: str, theirs: np.ndarray, ours: np.ndarray, what: str, h: float = STEP):
    scale = float(np.abs(ours).max())
    worst = float(np.abs(theirs - ours).max())
    step = int(np.abs(theirs - ours).max(axis=1).argmax()) + 1
    print(f"{arm}, {what}: ee_pos differs by at most {worst:.2e} m ({worst / scale:.1e} of "
          f"{scale:.3g} m) over {STOP} s at {h * 1e3:g} ms steps, largest at t = {step * h:.3f} s")
    # The same tolerance as libcosim against the fmpy master (test_ssp.py): both are Jacobi
    # masters of the same FMUs, at the same step, from the same file.
    assert worst <= 1e-9 * scale, (
        f"{arm}: OMSimulator and libcosim disagree on the end effector by {worst:.3g} m "
        f"(t = {step * h:.3f} s; end: OMSimulator {theirs[-1]}, libcosim {ours[-1]})")


@pytest.mark.parametrize("arm, step", SYSTEM_FILES, ids=SYSTEM_FILE_IDS)
def test_omsimulator_runs_the_unmodified_system_file(runs, arm, step):
    """Every system file, each at its own step (OMSimulator takes it from the annotation)."""
    result = runs("omsimulator", arm, step)
    ee = at_communication_points(result, EE, step or STEP)
    assert np.all(np.isfinite(ee))
    assert result["time"][-1] == pytest.approx(STOP, abs=1e-12)


@pytest.mark.parametrize("arm, step", SYSTEM_FILES, ids=SYSTEM_FILE_IDS)
def test_omsimulator_and_libcosim_agree_on_the_unmodified_file(runs, arm, step):
    """OMSimulator 3.0 applies no String start value of an SSP parameter set (arm, mode,
    scenario and the plant's solver then keep the FMUs' defaults), so this holds only where
    those defaults are the file's values. libcosim runs the file at the same step."""
    h = step or STEP
    assert_agree(arm, at_communication_points(runs("omsimulator", arm, step), EE, h), runs("libcosim", arm, step),
                 "file as it is", h)


@pytest.mark.parametrize("arm", ARMS)
def test_omsimulator_with_the_string_parameters_set_agrees_with_libcosim(runs, arm):
    """The same comparison with the file's String start values given to OMSimulator through
    its scripting API (oms_setString before initialization): the masters themselves."""
    assert_agree(arm, at_communication_points(runs("omsimulator_strings", arm), EE), runs("libcosim", arm),
                 "String parameters set through oms_setString")
