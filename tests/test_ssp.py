"""The SSP 1.0 system files written by the packager (build/systems/flexarm_<arm>.ssp): the
wiring of DESIGN.md section 7, and a second, independent master: libcosim
(`CosimExecution.from_ssp_file`) runs the three FMUs from the file, and its trajectories
equal those of the project's fmpy master with the same (Jacobi) scheme and step to 1e-9
relative. libcosim is a pure Jacobi master that samples right after each step."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import master  # noqa: E402

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
SIGNALS = [("plant", "ee_pos[1]"), ("plant", "ee_pos[3]"), ("plant", "q[2]"), ("plant", "tip_deflection[1]"),
           ("controller", "tau_ff[2]"), ("controller", "q_ref[4]"), ("dob", "i_cmd[2]"), ("dob", "d_hat[4]")]


@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
def test_the_system_file_holds_the_design_wiring(arm):
    ssp = master.SYSTEMS / f"flexarm_{arm}.ssp"
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    assert {"SystemStructure.ssd", "resources/flex_arm_plant.fmu", "resources/joint_dob.fmu",
            "resources/nn_adaptive_ctrl.fmu"} <= names
    assert root.get("version") == "1.0"
    connections = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                   for c in root.iterfind(".//ssd:Connection", NS)}
    # DESIGN.md section 7, written out here independently of the packager.
    expected = set()
    for i in range(1, 10):
        expected |= {("plant", f"q[{i}]", "controller", f"q[{i}]"), ("plant", f"dq[{i}]", "controller", f"dq[{i}]"),
                     ("plant", f"theta_m[{i}]", "dob", f"q_meas[{i}]"), ("dob", f"i_cmd[{i}]", "plant", f"i_cmd[{i}]")}
        expected |= {("controller", f"{n}[{i}]", "dob", f"{n}[{i}]") for n in ("q_ref", "dq_ref", "tau_ff")}
    expected |= {("plant", f"ee_pos[{i}]", "controller", f"ee_pos[{i}]") for i in range(1, 4)}
    assert connections == expected
    arms = {p.get("value") for p in root.iterfind(".//ssv:Parameter[@name='arm']/ssv:String", NS)}
    assert arms == {arm}
    # The Integer twin on all three elements, for masters that apply no String start values
    # (arm_code's description: 1 = lab9, 2 = orbit9).
    codes = [p.get("value") for p in root.iterfind(".//ssv:Parameter[@name='arm_code']/ssv:Integer", NS)]
    assert codes == [{"lab9": "1", "orbit9": "2"}[arm]] * 3


def libcosim_run(ssp: Path, steps: int, step: float):
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {}
    for element, variable in SIGNALS:
        by_name = {v.name.decode(): v.reference for v in execution.slave_variables(index[element])}
        refs[(element, variable)] = by_name[variable]
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows = []
    for _ in range(steps):
        assert execution.step(1), "libcosim step failed"
        rows.append([observer.last_real_values(index[e], [refs[(e, v)]])[0] for e, v in SIGNALS])
    return np.array(rows)


@pytest.mark.parametrize("step, system_step", [(1e-3, None), (2e-3, 2e-3)], ids=["shipped", "2ms"])
def test_libcosim_runs_the_ssp_file_like_the_fmpy_master(step, system_step):
    """The shipped file at its 1 ms, and the packager's file for a 2 ms step (the DOB at
    T_s = 2 ms with the joint layer tuned for it), each at its own step."""
    steps = 200
    ssp = master.ssp_file("lab9", step=system_step)
    theirs = libcosim_run(ssp, steps, step)
    system = master.three_fmus("lab9", scheme="jacobi", step=system_step)  # the file's own configuration
    try:
        ours = system.run(steps * step, step, [f"{e}.{v}" for e, v in SIGNALS])
    finally:
        system.close()
    largest = 0.0
    for j, (e, v) in enumerate(SIGNALS):
        a, b = theirs[:, j], ours[f"{e}.{v}"]
        scale = max(np.abs(b).max(), 1e-12)
        worst = float(np.abs(a - b).max() / scale)
        assert worst < 1e-9, f"{e}.{v}: libcosim and the fmpy master differ by {worst:.1e} (relative)"
        largest = max(largest, worst)
    print(f"libcosim vs fmpy master, {ssp.name}, {steps} steps of {step * 1e3:g} ms, {len(SIGNALS)} signals:"
          f" largest relative difference {largest:.1e}")
    assert np.abs(ours["controller.tau_ff[2]"]).max() > 1.0, "the loop did not run"


@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
def test_the_parameter_sets_follow_the_tuning_rule_with_pinocchios_inertias(arm, tmp_path):
    """systems/flexarm.toml's rule: E = damping_rate M_ii, Kd = E, Kp = lambda E,
    Ki = integral_rate Kp with the arm's rates ([gains] and [arms.<arm>.gains]); M from
    Pinocchio's crba on the exported URDF with the rotors' armature (fixed base),
    independently of the packager's rigid_arm CRBA. The joint layer's parameters are the
    arm's [arms.<arm>.joint_layer], joint by joint."""
    import subprocess
    import tomllib

    import pinocchio as pin

    from support.arms import pinocchio_arm

    config = tomllib.loads((ROOT / "systems" / "flexarm.toml").read_text())
    values = master.parameters_from_ssp(master.SYSTEMS / f"flexarm_{arm}.ssp")
    urdf = tmp_path / f"{arm}.urdf"
    subprocess.run([str(ROOT / "target" / "release" / "arm_urdf"), arm, str(urdf)], check=True, capture_output=True)
    model = pinocchio_arm(urdf)
    q0 = np.array([values["plant"][f"q0[{j}]"] for j in range(1, 10)])
    assert list(q0) == config["run"]["q0"]
    inertia = np.diag(pin.crba(model, model.createData(), q0))
    g = {**config["gains"], **config["arms"][arm].get("gains", {})}
    rule = {("controller", "E"): g["damping_rate"], ("controller", "Kd"): g["damping_rate"],
            ("controller", "Kp"): g["lambda"] * g["damping_rate"],
            ("controller", "Ki"): g["integral_rate"] * g["lambda"] * g["damping_rate"]}
    worst = 0.0
    for (element, name), factor in rule.items():
        ours = np.array([values[element][f"{name}[{j}]"] for j in range(1, 10)])
        worst = max(worst, float(np.max(np.abs(ours - factor * inertia) / (factor * inertia))))
    assert worst < 1e-9, f"{arm}: parameter sets differ from the rule on Pinocchio's M_ii by {worst:.1e}"
    assert all(values["controller"][f"Lambda[{j}]"] == g["lambda"] for j in range(1, 10))
    for name, value in config["arms"][arm]["joint_layer"].items():
        each = value if isinstance(value, list) else [value] * 9
        assert [values["dob"][f"{name}[{j}]"] for j in range(1, 10)] == each, name
    assert not any(k.startswith("J_n[") for k in values["dob"]), "J_n is the drive's rotor inertia, not set"
    print(f"{arm}: E, Kp, Ki, Kd = rule x Pinocchio's M_ii to {worst:.1e} (relative)")


@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
def test_the_parameter_sets_pid_is_stable_on_every_rigid_joint(arm, tmp_path):
    """The distributed PID of the .ssp file's parameter set, closed around each joint as a
    rigid inertia (Pinocchio's M_ii at q0): M s^3 + Kd s^2 + Kp s + Ki has its roots in the
    left half-plane (numpy), and keeps them with 3.9 times the integral gain (the rule's
    margin of 4, system_config's INTEGRAL_RATE_MARGIN). With orbit9's former integral_rate
    0.5 its roots were at +0.06 +- 0.21j 1/s."""
    import subprocess

    import pinocchio as pin

    from support.arms import pinocchio_arm

    values = master.parameters_from_ssp(master.SYSTEMS / f"flexarm_{arm}.ssp")
    urdf = tmp_path / f"{arm}.urdf"
    subprocess.run([str(ROOT / "target" / "release" / "arm_urdf"), arm, str(urdf)], check=True, capture_output=True)
    model = pinocchio_arm(urdf)
    q0 = np.array([values["plant"][f"q0[{j}]"] for j in range(1, 10)])
    inertia = np.diag(pin.crba(model, model.createData(), q0))
    c = values["controller"]
    worst = -np.inf
    for j in range(1, 10):
        kp, ki, kd = c[f"Kp[{j}]"], c[f"Ki[{j}]"], c[f"Kd[{j}]"]
        for factor in (1.0, 3.9):
            roots = np.roots([inertia[j - 1], kd, kp, factor * ki])
            rate = max(roots.real) / max(abs(roots))
            assert rate < 0, f"{arm} joint {j}: the PID with {factor} x Ki has roots {roots}"
            worst = max(worst, rate)
    print(f"{arm}: slowest relative decay of the PID's rigid-joint roots {worst:.2e}")
