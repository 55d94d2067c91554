"""The shipped system works in every FMI master (issue #10): the FMUs' defaults, their Integer
selectors and their bounds.

- The start values of the plant and the controller are systems/flexarm.toml's configuration
  on lab9 (the default arm); the controller derives the arm-dependent ones for the arm it is
  given, and a value set explicitly wins.
- Each FMU alone with its defaults (no input connected) runs 10 s with bounded, physical
  outputs; the controller's torque stays within what the drives give (N K_t i_max) and an
  end effector that the measured joint angles cannot explain is not the task's anchor.
- The three FMUs wired by hand with their defaults (the SSP wiring, no parameter set) run
  lab9's loop.
- The Integer twins of the String selectors (arm_code, mode_code, scenario_code), which a
  master that applies no String start values (OMSimulator) still sets, select the arm and
  the controller alone; a String and an Integer that contradict each other are an error
  naming both.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from support.fmi import Dut, ERROR, ExtractedFmu, OK, WARNING

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import master  # noqa: E402
from support.paths import FMUS

SYSTEMS = FMUS.parent / "systems"
CONFIG = tomllib.loads((ROOT / "systems" / "flexarm.toml").read_text())
ARMS = ROOT / "crates" / "arm" / "arms"
JOINTS = range(1, 10)
# The codes of the Integer twins, as their descriptions document them.
ARM_CODES = {"lab9": 1, "orbit9": 2}
MODE_CODES = {"pid": 1, "adaptive": 2, "nn_adaptive": 3, "nn_correction": 4}
SCENARIO_CODES = {"hold": 1, "track": 2, "external": 3}


def arm_description(arm: str) -> dict:
    return tomllib.loads((ARMS / f"{arm}.toml").read_text())


def drive_torque_limits(arm: str) -> np.ndarray:
    """N K_t i_max of each joint, from the arm description."""
    drives = [b["drive"] for b in arm_description(arm)["bodies"]]
    return np.array([d["gear_ratio"] * d["torque_constant"] * d["max_current"] for d in drives])


def current_limits(arm: str) -> np.ndarray:
    return np.array([b["drive"]["max_current"] for b in arm_description(arm)["bodies"]])


def reach(arm: str) -> tuple[np.ndarray, float]:
    """Joint 1's position and the chain's length from it to the end effector (the joint
    offsets and the end-effector offset laid end to end), from the arm description."""
    d = arm_description(arm)
    offsets = [b["joint"]["origin"] for b in d["bodies"][1:]] + [d["end_effector"]["origin"]]
    return np.array(d["bodies"][0]["joint"]["origin"]), float(sum(np.linalg.norm(o) for o in offsets))


def reals(d: Dut, names: list[str]) -> np.ndarray:
    status, values = d.get_real([d.fmu.vr[n] for n in names])
    assert status == OK
    return np.array(values)


def run(d: Dut, names: list[str], seconds: float, h=1e-3) -> np.ndarray:
    rows = []
    for k in range(int(round(seconds / h))):
        d.must(d.step(k * h, h), f"step at {k * h:g} s")
        rows.append(reals(d, names))
    return np.array(rows)


def named(prefix: str, count: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(1, count + 1)]


# ---------------------------------------------------------------------------------------
# The defaults are the shipped configuration


def start_values(fmu: ExtractedFmu) -> dict:
    kinds = {"Real": float, "Integer": int, "Boolean": lambda v: v in (True, "true", "1"), "String": str}
    return {v.name: kinds[v.type](v.start) for v in fmu.md.modelVariables if v.start is not None}


def test_the_start_values_are_the_shipped_configuration_on_lab9(fmus):
    """Every value of lab9's SSP parameter set of the plant and the controller is the FMU's
    start value (the Integer twins start at 0, "the String decides", and their Strings are the
    set's); the values systems/flexarm.toml gives directly are checked against the file
    itself. (test_ssp checks the set's gains against Pinocchio's M_ii.) joint_dob keeps its
    own defaults: only its arm and enable_dob are the system's."""
    ssp = master.parameters_from_ssp(SYSTEMS / "flexarm_lab9.ssp")
    for element, name in (("plant", "flex_arm_plant"), ("controller", "nn_adaptive_ctrl"), ("dob", "joint_dob")):
        start = start_values(fmus[name])
        checked = ssp[element] if element != "dob" else {k: ssp["dob"][k] for k in ("arm", "arm_code", "enable_dob")}
        for key, value in checked.items():
            if key.endswith("_code"):
                assert start[key] == 0, f"{name}.{key} starts at {start[key]}"
                continue
            assert start[key] == value, f"{name}.{key}: start value {start[key]!r}, the system's {value!r}"
    plant, ctrl = start_values(fmus["flex_arm_plant"]), start_values(fmus["nn_adaptive_ctrl"])
    assert [plant[n] for n in named("q0", 9)] == CONFIG["run"]["q0"]
    assert ctrl["mode"] == CONFIG["controllers"][CONFIG["system_controller"]]["mode"]
    assert ctrl["scenario"] == CONFIG["system_scenario"]
    for key in ("rho", "period", "amplitude", "null_amplitude"):
        assert ctrl[key] == CONFIG["arms"]["lab9"][key], key
    for key in ("null_gain", "adaptation_rate", "eta"):
        assert ctrl[key] == CONFIG["gains"][key], key
    assert all(ctrl[n] == CONFIG["gains"]["lambda"] for n in named("Lambda", 9))
    # Unconnected, the controller measures the start pose: the pose its network was trained for.
    assert [ctrl[n] for n in named("q", 9)] == CONFIG["run"]["q0"]


@pytest.mark.parametrize("select", [{"arm": "orbit9"}, {"arm_code": 2}])
def test_the_controller_derives_what_was_not_set_for_its_arm_and_a_set_value_wins(make, select):
    """Given only orbit9 (by String or by code) and one gain, the controller initialises with
    orbit9's values of its SSP parameter set (the packager's rule on orbit9's M_ii, orbit9's
    pace and rho), except the gain that was set."""
    d = make("nn_adaptive_ctrl")
    status, mark = d.initialise({**select, "Kp[3]": 123.0, "mode": "adaptive"})
    assert status == OK, d.messages(mark)
    expected = master.parameters_from_ssp(SYSTEMS / "flexarm_orbit9.ssp")["controller"]
    expected["Kp[3]"] = 123.0
    names = [n for n, v in expected.items() if isinstance(v, float)]
    got = dict(zip(names, reals(d, names)))
    wrong = {n: (got[n], expected[n]) for n in names if got[n] != expected[n]}
    assert not wrong, wrong
    # orbit9's M_ii are 2e4 times lab9's and its rates [arms.orbit9.gains] far lower
    assert got["Kp[1]"] != start_values(d.fmu)["Kp[1]"], "orbit9's gains are lab9's"
    status, arm = d.get_string([d.fmu.vr["arm"]])
    assert status == OK and arm == ["orbit9"], arm


# ---------------------------------------------------------------------------------------
# Each FMU alone with its defaults


def test_the_plant_alone_with_its_defaults_falls_passively_and_stays_within_reach(make):
    """No current command: the arm starts at rest at the start pose and falls under gravity.
    10 s: the end effector stays within the chain's length of joint 1 (plus the booms'
    deflection), the energy never rises above its value once the holding current has
    decayed (a passive arm with friction and damping), the transmitted torques stay within
    the drives' limits and the constraints hold."""
    d = make("flex_arm_plant", logging_on=False)
    assert d.initialise()[0] == OK
    names = named("ee_pos", 3) + named("q", 9) + named("tau_joint", 9) + ["energy", "constraint_violation"] + named("tip_deflection", 2)
    rec = run(d, names, 10.0)
    assert np.all(np.isfinite(rec))
    col = {n: rec[:, k] for k, n in enumerate(names)}
    joint1, length = reach("lab9")
    distance = np.linalg.norm(rec[:, :3] - joint1, axis=1)
    bound = length + col["tip_deflection[1]"] + col["tip_deflection[2]"]
    assert np.all(distance <= bound), f"end effector {distance.max():.3f} m from joint 1, reach {length:.3f} m"
    energy = col["energy"]
    after_decay = energy[5:]  # the amplifiers' 0.2 ms lag has long run down after 5 ms
    rise = float(np.max(after_decay - np.minimum.accumulate(after_decay)))
    assert rise < 1e-6 * np.abs(energy).max(), f"the energy of the passive arm rose by {rise:.2e} J"
    assert energy[-1] < energy[5] - 1.0, "the arm did not move"
    tau = np.abs(np.column_stack([col[n] for n in named("tau_joint", 9)])).max(axis=0)
    assert np.all(tau <= drive_torque_limits("lab9")), tau
    assert col["constraint_violation"].max() < 1e-9
    print(f"plant alone 10 s: end effector within {distance.max():.3f} m of joint 1 (reach {length:.3f} m), "
          f"energy {energy[0]:.2f} -> {energy[-1]:.2f} J, largest |tau_joint| {tau.max():.1f} N m")


def test_the_dob_alone_with_its_defaults_commands_nothing(make):
    d = make("joint_dob", logging_on=False)
    assert d.initialise()[0] == OK
    rec = run(d, named("i_cmd", 9) + named("d_hat", 9), 10.0)
    assert np.all(rec == 0.0), "with every input at 0 the joint layer commands a current"


@pytest.mark.parametrize("mode", ["nn_adaptive", "adaptive", "pid"])
def test_the_controller_alone_with_its_defaults_stays_within_the_drives(make, mode):
    """No measurement connected (q at the start pose, ee_pos where the rigid model puts it):
    the reference moves on while the arm does not, and for 10 s the torque stays within
    N K_t i_max of each joint (the limit acts: a saturating joint is reported once per
    episode), the joint reference within 1 rad of the start pose and the end-effector error
    within the track amplitude."""
    d = make("nn_adaptive_ctrl")
    status, mark = d.initialise({"mode": mode} if mode != "nn_adaptive" else {})
    assert status == OK, d.messages(mark)
    names = named("tau_ff", 9) + named("q_ref", 9) + named("ee_err", 3) + ["lyapunov"] + named("theta_hat", 10)
    rec = run(d, names, 10.0)
    assert np.all(np.isfinite(rec))
    tau = rec[:, :9]
    limits = drive_torque_limits("lab9")
    assert np.all(np.abs(tau) <= limits), np.abs(tau).max(axis=0)
    assert np.abs(rec[:, 9:18] - CONFIG["run"]["q0"]).max() < 1.0
    assert np.abs(rec[:, 18:21]).max() <= CONFIG["arms"]["lab9"]["amplitude"] + 1e-3
    warnings = d.find(mark, WARNING, "tau_ff[")
    saturated = int(np.sum(np.any(np.isclose(np.abs(tau), limits, rtol=0, atol=0), axis=0)))
    print(f"{mode} alone 10 s: |tau_ff| at 5 ms {np.abs(tau[4]).max():.1f}, largest {np.abs(tau).max():.1f} N m; "
          f"{saturated} joints reached their limit, {len(warnings)} warnings")
    if saturated:
        assert warnings, "the torque was limited without a warning"
        assert all(w.category == "logStatusWarning" for w in warnings)


def test_an_end_effector_the_joint_angles_cannot_explain_is_not_the_anchor(make):
    """The case of issue #10: mode adaptive with q = 0 and ee_pos = (0, 0, 0) (1.49 m from
    where q = 0 puts the end effector). Before, the task was anchored at the origin and the
    torque at 5 ms was -2.9e11 N m. Now a warning names ee_pos, the task starts at the rigid
    model's end effector, exactly as with anchor_at_measured = false, and the torque is that
    of holding the stretched arm."""
    values = {"mode": "adaptive", **{n: 0.0 for n in named("q", 9) + named("ee_pos", 3)}}
    names = named("tau_ff", 9) + named("q_ref", 9)
    records = []
    for anchor in (True, False):
        d = make("nn_adaptive_ctrl")
        status, mark = d.initialise({**values, "anchor_at_measured": anchor})
        assert status == OK, d.messages(mark)
        if anchor:
            w = d.assert_logged(mark, WARNING, "ee_pos", "rigid model")
            assert w.category == "logStatusWarning"
        else:
            assert not d.find(mark, WARNING, "ee_pos")
        records.append(run(d, names, 1.0))
    assert np.array_equal(records[0], records[1])
    tau = records[0][:, :9]
    assert np.all(np.abs(tau) <= drive_torque_limits("lab9"))
    print(f"adaptive, q = 0, ee_pos = 0: |tau_ff| at 5 ms {np.abs(tau[4]).max():.1f} N m (before: 2.9e11)")


def test_a_torque_beyond_the_drive_is_limited_and_reported_once(make):
    """pid, started at the start pose, then joint 2 measured 0.5 rad beyond the reference:
    Kp * 0.5 is above joint 2's 96 N m. tau_ff[2] is exactly the limit with the sign of the
    law's torque, and one warning (status fmi2Warning, category logStatusWarning) names
    tau_ff[2] and the limit."""
    d = make("nn_adaptive_ctrl")
    status, mark = d.initialise({"mode": "pid"})
    assert status == OK, d.messages(mark)
    limit = drive_torque_limits("lab9")[1]
    kp = start_values(d.fmu)["Kp[2]"]
    assert kp * 0.5 > limit, "the test would not reach the limit"
    d.must(d.set_real([d.fmu.vr["q[2]"]], [CONFIG["run"]["q0"][1] + 0.5]), "set q[2]")
    rec = run(d, ["tau_ff[2]"], 0.02)
    assert np.all(rec[:, 0] == -limit), rec[:3, 0]
    warnings = d.find(mark, WARNING, "tau_ff[2]")
    assert len(warnings) == 1, d.messages(mark)
    assert warnings[0].category == "logStatusWarning" and "96" in warnings[0].message, warnings[0]


# ---------------------------------------------------------------------------------------
# The three FMUs wired by hand with their defaults

RECORD = named("controller.ee_err", 3) + named("dob.i_cmd", 9) + named("controller.tau_ff", 9) + ["plant.constraint_violation"]


def run_system(parameters: dict | None, seconds: float, arm="lab9") -> dict:
    system = master.wired_system(arm, parameters, fmus=FMUS)
    try:
        return system.run(seconds, 1e-3, RECORD)
    finally:
        system.close()


def errors_mm(out: dict) -> tuple[np.ndarray, np.ndarray]:
    e = np.column_stack([out[f"controller.ee_err[{k}]"] for k in (1, 2, 3)]) * 1e3
    return np.abs(e).max(axis=0), np.sqrt((e**2).mean(axis=0))


def test_the_three_fmus_wired_by_hand_with_their_defaults_run_lab9s_loop():
    """DESIGN.md section 7's wiring (the SSP file's connections), no parameter set, 2 s on
    lab9: the plant and the controller with their defaults are the system of the SSP file,
    bit for bit once the joint layer gets its part of the set (joint_dob's defaults are its
    own design: nominal inertia of the rotor alone, Q-filter at 20 Hz); with joint_dob's
    defaults too the loop runs, within the drives' currents, with errors of millimetres in x
    and y and centimetres in z (measured 7.3 / 3.9 / 65 mm peak against 1.2 / 0.3 / 3.6 mm)."""
    seconds = 2.0
    configured = master.three_fmus("lab9")
    try:
        ssp = configured.run(seconds, 1e-3, RECORD)
    finally:
        configured.close()
    dob_set = master.parameters_from_ssp(SYSTEMS / "flexarm_lab9.ssp")["dob"]
    with_dob_set = run_system({"dob": dob_set}, seconds)
    for name in RECORD:
        assert np.array_equal(with_dob_set[name], ssp[name]), f"{name}: defaults + the DOB's set differ from the SSP file"
    defaults = run_system(None, seconds)
    currents = np.column_stack([defaults[f"dob.i_cmd[{j}]"] for j in JOINTS])
    assert np.all(np.isfinite(currents)) and np.all(np.abs(currents) <= current_limits("lab9"))
    assert defaults["plant.constraint_violation"].max() < 1e-9
    peak, rms = errors_mm(defaults)
    peak_ssp, rms_ssp = errors_mm(ssp)
    print(f"lab9 track nn_adaptive 2 s, peak / RMS end-effector error x, y, z in mm: hand-wired defaults "
          f"{peak.round(2)} / {rms.round(2)}; SSP configuration {peak_ssp.round(2)} / {rms_ssp.round(2)}")
    assert np.all(peak[:2] < 20.0) and peak[2] < 100.0, peak


# ---------------------------------------------------------------------------------------
# The Integer selectors


def without_strings(parameters: dict) -> dict:
    """The parameter set as OMSimulator applies it: no String start values."""
    return {element: {k: v for k, v in values.items() if not isinstance(v, str)}
            for element, values in parameters.items()}


def test_the_integer_forms_alone_run_orbit9_with_its_controller():
    """orbit9's SSP parameter set without its String parameters (as OMSimulator applies it)
    runs exactly the system with them; without the Integer codes too, the FMUs would run
    lab9 (so the comparison can fail). A controller chosen by codes alone (pid, hold) runs
    exactly the controller chosen by the Strings."""
    seconds = 0.5
    full = master.parameters_from_ssp(SYSTEMS / "flexarm_orbit9.ssp")
    assert full["plant"]["arm_code"] == full["dob"]["arm_code"] == full["controller"]["arm_code"] == ARM_CODES["orbit9"]
    # orbit9 names its own system controller (systems/flexarm.toml [arms.orbit9])
    controller = CONFIG["arms"]["orbit9"].get("system_controller", CONFIG["system_controller"])
    assert full["controller"]["mode_code"] == MODE_CODES[CONFIG["controllers"][controller]["mode"]]
    assert full["controller"]["mode"] == CONFIG["controllers"][controller]["mode"]
    assert full["controller"]["scenario_code"] == SCENARIO_CODES[CONFIG["system_scenario"]]
    reference = run_system(full, seconds, "orbit9")
    integers_only = run_system(without_strings(full), seconds, "orbit9")
    for name in RECORD:
        assert np.array_equal(integers_only[name], reference[name]), name

    def ee_at_start(values: dict) -> float:
        system = master.System({"plant": FMUS / "flex_arm_plant.fmu"}, [], {"plant": values})
        try:
            return system.get("plant.ee_pos[1]")
        finally:
            system.close()

    neither = {k: v for k, v in without_strings(full)["plant"].items() if k != "arm_code"}
    assert ee_at_start(without_strings(full)["plant"]) > 10.0 > ee_at_start(neither), "orbit9 reaches 14 m, lab9 1.5 m"

    by_codes = without_strings(full)
    by_codes["controller"].update(mode_code=MODE_CODES["pid"], scenario_code=SCENARIO_CODES["hold"])
    by_strings = {element: dict(values) for element, values in full.items()}
    master.choose(by_strings["controller"], "mode", "pid")
    master.choose(by_strings["controller"], "scenario", "hold")
    a, b = run_system(by_codes, seconds, "orbit9"), run_system(by_strings, seconds, "orbit9")
    for name in RECORD:
        assert np.array_equal(a[name], b[name]), name
    assert not np.array_equal(a["controller.tau_ff[2]"], reference["controller.tau_ff[2]"])


@pytest.mark.parametrize("fmu, values, names", [
    ("flex_arm_plant", {"arm": "lab9", "arm_code": 2}, ("'arm' = 'lab9'", "'arm_code' = 2 (orbit9)")),
    ("joint_dob", {"arm": "orbit9", "arm_code": 1}, ("'arm' = 'orbit9'", "'arm_code' = 1 (lab9)")),
    ("nn_adaptive_ctrl", {"mode": "pid", "mode_code": 3}, ("'mode' = 'pid'", "'mode_code' = 3 (nn_adaptive)")),
    ("nn_adaptive_ctrl", {"scenario": "hold", "scenario_code": 2}, ("'scenario' = 'hold'", "'scenario_code' = 2 (track)")),
])
def test_a_string_and_an_integer_that_contradict_each_other_are_an_error_naming_both(make, fmu, values, names):
    """Initialisation fails with fmi2Error and a message naming both parameters; the same
    instance, reset, initialises once they agree (the String set to the code's value)."""
    d = make(fmu)
    status, mark = d.initialise(values)
    assert status == ERROR, d.messages(mark)
    d.assert_logged(mark, ERROR, *names)
    d.must(d.reset(), "fmi2Reset")
    string = next(k for k in values if not k.endswith("_code"))
    code = values[f"{string}_code"]
    agreeing = {**values, string: {"arm": ["lab9", "orbit9"], "mode": list(MODE_CODES),
                                   "scenario": list(SCENARIO_CODES)}[string][code - 1]}
    status, mark = d.initialise(agreeing)
    assert status == OK, d.messages(mark)


@pytest.mark.parametrize("name, value", [("arm_code", 3), ("mode_code", -1), ("scenario_code", 4)])
def test_a_code_outside_the_list_is_refused_when_set(make, name, value):
    d = make("nn_adaptive_ctrl")
    mark = d.mark()
    assert d.set_integer([d.fmu.vr[name]], [value]) == ERROR
    d.assert_logged(mark, ERROR, name)


def test_omsimulator_runs_orbit9_from_its_ssp_file(tmp_path):
    """The third master, which applies no String start values: orbit9's system file runs as
    orbit9 (its end effector 14 m out, its 1500 N m drives) through the Integer codes.
    OMSimulator needs its vendor annotation in the file (../shared/tools/README.md), added
    here to a copy if the packaged file lacks it."""
    tools = os.environ.get("FLEXARM_OMSIMULATOR")  # the folder of OMSimulator's binaries
    binary = str(Path(tools) / "OMSimulator") if tools and Path(tools).is_dir() else tools
    if not binary:
        pytest.skip("FLEXARM_OMSIMULATOR is not set (the path of OMSimulator 3.0, see ../shared/tools/README.md)")
    source, ssp = SYSTEMS / "flexarm_orbit9.ssp", tmp_path / "flexarm_orbit9.ssp"
    annotation = """<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations xmlns:oms="https://www.openmodelica.org/OMSimulator"><oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" stepSize="0.001" absoluteTolerance="0.0001" relativeTolerance="0.0001"/></oms:SimulationInformation></oms:Annotations></ssc:Annotation></ssd:Annotations>"""
    with zipfile.ZipFile(source) as z, zipfile.ZipFile(ssp, "w") as out:
        for name in z.namelist():
            data = z.read(name)
            if name == "SystemStructure.ssd" and b"org.openmodelica" not in data:
                text = data.decode()
                end = text.rindex("</ssd:System>")
                data = (text[:end] + annotation + text[end:]).encode()
            out.writestr(name, data)
    result = tmp_path / "result.csv"
    done = subprocess.run([binary, str(ssp), "--stopTime=0.01", f"--resultFile={result}", f"--tempDir={tmp_path}"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.is_file(), done.stdout + done.stderr
    rows = list(csv.DictReader(result.open()))
    column = lambda suffix: np.array([float(r[next(c for c in r if c.endswith(suffix))]) for r in rows])
    assert column("plant.ee_pos[1]").min() > 10.0, "the plant did not run orbit9"
    assert np.abs(column("controller.tau_ff[2]")).max() <= drive_torque_limits("orbit9")[1]
    assert np.abs(column("dob.i_cmd[2]")).max() <= current_limits("orbit9")[1]
