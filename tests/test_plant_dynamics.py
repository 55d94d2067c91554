"""The plant's dynamics in the rigid limit against Pinocchio's articulated-body algorithm.

With modes off, joints rigid and friction off, the plant (crate `multibody`, evaluated by
the `dynamics_probe` binary at given states) is the rigid arm of the URDF export with the
rotors as armature. For random states and joint torques its joint accelerations (and, on
the free-floating base, the base accelerations) must equal `pin.aba` to 1e-8, through both
solution paths: the KKT system and the null-space method.

Conventions (Pinocchio): the free-flyer quaternion is (x, y, z, w); its velocity is
(R^T r_dot, R^T omega) in the base frame, and ABA returns the derivative of that vector:
(R^T r_ddot - omega_b x R^T r_dot, omega_b_dot).
"""

from __future__ import annotations

import json
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from support.arms import pinocchio_arm
from support.paths import HOST_BIN as BIN

ROOT = Path(__file__).resolve().parent.parent
PAYLOAD = {"lab9": 0.5, "orbit9": 200.0}


def binary(name: str) -> Path:
    path = BIN / name
    assert path.is_file(), f"{path} missing: cargo build --release -p arm -p multibody --bins"
    return path


def quat_to_matrix(w, x, y, z):
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


@pytest.fixture(scope="module", params=["lab9", "orbit9"])
def reference(request, tmp_path_factory):
    name = request.param
    out = tmp_path_factory.mktemp(name) / f"{name}.urdf"
    subprocess.run([str(binary("arm_urdf")), name, str(out), str(PAYLOAD[name])], check=True, capture_output=True)
    description = tomllib.loads((ROOT / "crates" / "arm" / "arms" / f"{name}.toml").read_text())
    floating = description["base"]["kind"] == "free_floating"
    model = pinocchio_arm(out, description["gravity"], free_flyer=floating)
    return name, floating, model


def random_states(floating: bool, count: int, seed: int):
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(count):
        s = {
            "q": rng.uniform(-np.pi, np.pi, 9).tolist(),
            "dq": rng.uniform(-1.0, 1.0, 9).tolist(),
            "tau": rng.uniform(-20.0, 20.0, 9).tolist(),
        }
        if floating:
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            s["base_position"] = rng.uniform(-2, 2, 3).tolist()
            s["base_quaternion"] = quat.tolist()
            s["base_twist"] = rng.uniform(-0.2, 0.2, 6).tolist()
        states.append(s)
    return states


def probe(name: str, states, solver: str, rigid_joints: bool = True, equilibrium: bool = False):
    request = {"arm": name, "payload_mass": PAYLOAD[name], "modes_per_direction": 0,
               "rigid_joints": rigid_joints, "friction": False, "solver": solver, "states": states,
               "equilibrium": equilibrium}
    out = subprocess.run([str(binary("dynamics_probe"))], input=json.dumps(request), capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)["results"]


def pinocchio_acceleration(model, floating, s):
    data = model.createData()
    if floating:
        w, x, y, z = s["base_quaternion"]
        R = quat_to_matrix(w, x, y, z)
        v_lin = R.T @ np.array(s["base_twist"][:3])
        w_loc = R.T @ np.array(s["base_twist"][3:])
        q = np.concatenate([s["base_position"], [x, y, z, w], s["q"]])
        v = np.concatenate([v_lin, w_loc, s["dq"]])
        tau = np.concatenate([np.zeros(6), s["tau"]])
    else:
        q, v, tau = np.array(s["q"]), np.array(s["dq"]), np.array(s["tau"])
    return pin.aba(model, data, q, v, tau)


@pytest.mark.parametrize("solver", ["kkt", "null_space"])
def test_rigid_limit_equals_pinocchio_aba(reference, solver):
    name, floating, model = reference
    states = random_states(floating, 100, seed=7 if floating else 3)
    results = probe(name, states, solver)
    worst = 0.0
    for s, r in zip(states, results):
        assert r["used_null_space"] == (solver == "null_space")
        a = pinocchio_acceleration(model, floating, s)
        joint_part = a[6:] if floating else a
        scale = max(1.0, np.max(np.abs(joint_part)))
        err = np.max(np.abs(np.array(r["ddq"]) - joint_part)) / scale
        worst = max(worst, err)
        if floating:
            w, x, y, z = s["base_quaternion"]
            R = quat_to_matrix(w, x, y, z)
            rdot = np.array(s["base_twist"][:3])
            wb = R.T @ np.array(s["base_twist"][3:])
            ours_lin = R.T @ np.array(r["base_linear_acceleration"]) - np.cross(wb, R.T @ rdot)
            ours = np.concatenate([ours_lin, r["base_angular_acceleration"]])
            base_err = np.max(np.abs(ours - a[:6])) / max(1.0, np.max(np.abs(a[:6])))
            worst = max(worst, base_err)
    assert worst < 1e-8, f"{name}/{solver}: largest relative difference to pin.aba {worst:.2e}"


def test_transmitted_torque_is_the_applied_torque_minus_the_rotor_inertia(reference):
    """With rigid joints, the gear passes on tau - N^2 J_rotor * ddq (Spong's armature)."""
    name, floating, model = reference
    states = random_states(floating, 10, seed=11)
    results = probe(name, states, "kkt")
    description = tomllib.loads((ROOT / "crates" / "arm" / "arms" / f"{name}.toml").read_text())
    armature = np.array([b["drive"]["gear_ratio"] ** 2 * b["drive"]["rotor_inertia"] for b in description["bodies"]])
    for s, r in zip(states, results):
        expected = np.array(s["tau"]) - armature * np.array(r["ddq"])
        assert np.allclose(r["joint_torque"], expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("rigid_joints", [True, False], ids=["rigid_joints", "compliant_joints"])
def test_static_equilibrium_torques_are_pinocchios_gravity_torques(reference, rigid_joints):
    """The static equilibrium of the rigid arm (what start_in_equilibrium holds it with) at
    random poses: its joint torques are Pinocchio's generalized gravity g(q) to 1e-9 N m
    relative, whether the gear passes them on (rigid joints) or the wound-up springs carry
    them (compliant joints). On the free-floating orbit9 (no gravity) both are zero."""
    name, floating, model = reference
    states = random_states(floating, 20, seed=13)
    results = probe(name, states, "auto", rigid_joints=rigid_joints, equilibrium=True)
    data = model.createData()
    worst, largest = 0.0, 0.0
    for s, r in zip(states, results):
        if floating:
            w, x, y, z = s["base_quaternion"]
            q = np.concatenate([s["base_position"], [x, y, z, w], s["q"]])
            expected = pin.computeGeneralizedGravity(model, data, q)[6:]
        else:
            expected = pin.computeGeneralizedGravity(model, data, np.array(s["q"]))
        scale = max(1.0, np.max(np.abs(expected)))
        worst = max(worst, np.max(np.abs(np.array(r["static_joint_torque"]) - expected)) / scale)
        largest = max(largest, np.max(np.abs(expected)))
    assert worst < 1e-9, f"{name}: static joint torques differ from pin.computeGeneralizedGravity by {worst:.1e} (relative)"
    assert floating or largest > 10.0, f"{name}: gravity torques of only {largest} N m: not a test"
