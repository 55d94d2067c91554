"""The floating-base rigid model (`rigid_arm::floating`, probed by the `floating_probe` binary)
against Pinocchio's free-flyer model of the URDF export (`arm_urdf`, crate `arm`).

Every arm is loaded with a free-flyer root, `pin.buildModelFromUrdf(path,
JointModelFreeFlyer())`, also the fixed-base lab9 and the "skewed" arm (lab9 edited as in
test_urdf.py), so that the base's inertia (the URDF's root link, the description's
`base.inertial`) is the free flyer's body. Armature from the `.armature.json` beside the URDF,
gravity from the TOML (zero for orbit9). Coordinates are Pinocchio's: q = [base origin,
quaternion (x, y, z, w), joint angles], v = [base twist in base axes (LOCAL); q_dot], a = v_dot.

For each arm and 50 random states (base pose, base twist, q, dq, accelerations), each to 1e-9
relative to the largest entry of Pinocchio's value:

- M (15 x 15) vs `pin.crba` (upper triangle mirrored), the inverse dynamics (base wrench in
  base axes and joint torques) vs `pin.rnea`;
- the momentum about the centre of mass in world axes vs `pin.computeCentroidalMomentum`
  (`data.hg`), the centroidal map vs `pin.computeCentroidalMap`, the centre of mass vs
  `pin.centerOfMass`;
- the end-effector Jacobian vs `pin.getFrameJacobian(..., LOCAL_WORLD_ALIGNED)`, and the
  generalized Jacobian J* = J_m - J_b H_b^-1 H_bm built from that Jacobian and `pin.crba`'s
  blocks; the base twist that keeps zero momentum gives Pinocchio's momentum zero, and J* dq
  is Pinocchio's end-effector velocity at that twist;
- the free-floating inverse dynamics (joint torques at zero momentum, no base wrench) run
  forwards through `pin.aba`, and the generalized inertia against `pin.crba`'s blocks.

Build: `cargo build --release -p arm -p rigid_arm -p probes --bins`; binaries are taken from
the folder in FLEXARM_HOST_BIN (default target/release).
"""

from __future__ import annotations

import json
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from support.arms import ARMS, pinocchio_arm, skewed_arm
from support.paths import HOST_BIN as BIN

PAYLOAD = {"lab9": 0.5, "orbit9": 200.0, "skewed": 0.5}
SEED = {"lab9": 11, "orbit9": 12, "skewed": 13}
COUNT = 50
TOL = 1e-9


def binary(name: str) -> Path:
    path = BIN / name
    assert path.is_file(), f"{path} missing: cargo build --release -p arm -p rigid_arm -p probes --bins"
    return path


def probe(request: dict) -> dict:
    out = subprocess.run([str(binary("floating_probe"))], input=json.dumps(request), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def full(m: np.ndarray) -> np.ndarray:
    """Pinocchio's crba fills the upper triangle only."""
    return np.triu(m) + np.triu(m, 1).T


def rel(ours, reference) -> float:
    """The largest difference relative to the largest entry of the reference."""
    ours, reference = np.asarray(ours, dtype=float), np.asarray(reference, dtype=float)
    return float(np.max(np.abs(ours - reference)) / max(np.max(np.abs(reference)), 1e-300))


class Reference:
    """One arm on a free flyer: the description, Pinocchio's model, the random states and the
    probe's answer at them."""

    def __init__(self, name: str, out: Path):
        self.name = name
        source = skewed_arm(out / "skewed.toml") if name == "skewed" else ARMS / f"{name}.toml"
        self.description = tomllib.loads(source.read_text())
        self.arm = str(source) if name == "skewed" else name
        urdf = out / f"{name}.urdf"
        subprocess.run([str(binary("arm_urdf")), self.arm, str(urdf), repr(PAYLOAD[name])], check=True,
                       capture_output=True)
        self.model = pinocchio_arm(urdf, self.description["gravity"], free_flyer=True)
        self.data = self.model.createData()
        self.ee = self.model.getFrameId("end_effector")
        rng = np.random.default_rng(SEED[name])
        self.states = []
        for _ in range(COUNT):
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            self.states.append({
                "base_position": rng.uniform(-2.0, 2.0, 3),
                "base_orientation": quat,  # (x, y, z, w), Pinocchio's order
                "q": rng.uniform(-np.pi, np.pi, 9),
                "v": np.concatenate([rng.uniform(-0.5, 0.5, 6), rng.uniform(-1.0, 1.0, 9)]),
                "a": np.concatenate([rng.uniform(-1.0, 1.0, 6), rng.uniform(-2.0, 2.0, 9)]),
            })
        self.answer = probe({"arm": self.arm, "payload_mass": PAYLOAD[name],
                             "states": [{k: v.tolist() for k, v in s.items()} for s in self.states]})

    @staticmethod
    def configuration(s: dict) -> np.ndarray:
        return np.concatenate([s["base_position"], s["base_orientation"], s["q"]])


@pytest.fixture(scope="module", params=["lab9", "orbit9", "skewed"])
def ref(request, tmp_path_factory) -> Reference:
    return Reference(request.param, tmp_path_factory.mktemp(f"floating_{request.param}"))


def test_free_flyer_carries_the_descriptions_base(ref: Reference):
    """The comparison is only one if Pinocchio's free-flyer body is the description's base."""
    root = ref.model.getJointId("root_joint")
    assert ref.model.joints[root].shortname() == "JointModelFreeFlyer"
    assert ref.model.nq == 16 and ref.model.nv == 15
    b = ref.description["base"]["inertial"]
    ixx, iyy, izz, ixy, ixz, iyz = b["inertia"]
    expected = pin.Inertia(b["mass"], np.array(b["com"], dtype=float),
                           np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    inertia = ref.model.inertias[root]
    scale = np.abs(expected.matrix()).max()
    np.testing.assert_allclose(inertia.matrix(), expected.matrix(), rtol=0, atol=1e-12 * scale)
    ours = ref.answer["base_inertia"]
    assert ours["mass"] == b["mass"]
    np.testing.assert_allclose(ours["first_moment"], b["mass"] * np.array(b["com"]), rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(ours["rotational"], expected.matrix()[3:, 3:], rtol=0, atol=1e-12 * scale)
    assert abs(ref.answer["total_mass"] - pin.computeTotalMass(ref.model)) <= 1e-12 * ref.answer["total_mass"]


def test_floating_dynamics_match_pinocchio(ref: Reference):
    model, data = ref.model, ref.data
    worst = {k: 0.0 for k in ("M", "rnea", "momentum", "centroidal_map", "centre_of_mass")}
    for s, r in zip(ref.states, ref.answer["results"]):
        q = ref.configuration(s)
        m = full(pin.crba(model, data, q).copy())
        tau = pin.rnea(model, data, q, s["v"], s["a"]).copy()
        hg = pin.computeCentroidalMomentum(model, data, q, s["v"]).vector.copy()
        ag = pin.computeCentroidalMap(model, data, q).copy()
        com = pin.centerOfMass(model, data, q).copy()
        for key, ours, theirs in (
            ("M", r["mass_matrix"], m),
            ("rnea", r["rnea"], tau),
            ("momentum", r["momentum"], hg),
            ("centroidal_map", r["centroidal_map"], ag),
            ("centre_of_mass", r["centre_of_mass"], com),
        ):
            worst[key] = max(worst[key], rel(ours, theirs))
    print(f"\n{ref.name} floating dynamics, largest relative differences: "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) < TOL, f"{ref.name}: largest relative differences {worst}"


def test_generalized_jacobian_matches_pinocchio(ref: Reference):
    model, data = ref.model, ref.data
    worst = {k: 0.0 for k in ("jacobian", "generalized_jacobian", "ee_position", "zero_momentum",
                              "ee_velocity")}
    for s, r in zip(ref.states, ref.answer["results"]):
        q, dq = ref.configuration(s), s["v"][6:]
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        jacobian = pin.getFrameJacobian(model, data, ref.ee, pin.LOCAL_WORLD_ALIGNED).copy()
        position = data.oMf[ref.ee].translation.copy()
        m = full(pin.crba(model, data, q).copy())
        h_b, h_bm = m[:6, :6], m[:6, 6:]
        generalized = jacobian[:, 6:] - jacobian[:, :6] @ np.linalg.solve(h_b, h_bm)
        worst["jacobian"] = max(worst["jacobian"], rel(r["jacobian"], jacobian))
        worst["generalized_jacobian"] = max(worst["generalized_jacobian"], rel(r["generalized_jacobian"], generalized))
        worst["ee_position"] = max(worst["ee_position"], rel(r["ee_position"], position))
        # The physics J* stands for: with the base twist that keeps zero momentum, Pinocchio's
        # momentum is zero (relative to the momentum the joint rates alone would give) and
        # the end effector moves at J* dq.
        v = np.concatenate([r["zero_momentum_base_twist"], dq])
        joints_only = pin.computeCentroidalMomentum(model, data, q, np.concatenate([np.zeros(6), dq])).vector.copy()
        hg = pin.computeCentroidalMomentum(model, data, q, v).vector.copy()
        worst["zero_momentum"] = max(worst["zero_momentum"], np.abs(hg).max() / np.abs(joints_only).max())
        worst["ee_velocity"] = max(worst["ee_velocity"], rel(np.array(r["generalized_jacobian"]) @ dq, jacobian @ v))
    print(f"\n{ref.name} generalized Jacobian, largest relative differences: "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) < TOL, f"{ref.name}: largest relative differences {worst}"


def test_free_floating_inverse_dynamics_matches_pinocchios_forward_dynamics(ref: Reference):
    """The controller's model of a free-floating arm (the joint torques for q_ddot at q_dot with
    zero momentum and no wrench on the base) against Pinocchio's ABA run forwards: from the
    zero-momentum base twist and those torques with a zero base wrench, pin.aba gives back the
    joint accelerations asked for and the model's base acceleration. The generalized inertia
    H* = H_m - H_bm^T H_b^-1 H_bm against pin.crba's blocks."""
    model, data = ref.model, ref.data
    worst = {k: 0.0 for k in ("joint_acceleration", "base_acceleration", "base_twist", "generalized_inertia")}
    for s, r in zip(ref.states, ref.answer["results"]):
        q, dq, ddq = ref.configuration(s), s["v"][6:], s["a"][6:]
        twist = np.array(r["free_floating_base_twist"])
        v = np.concatenate([twist, dq])
        acceleration = pin.aba(model, data, q, v, np.concatenate([np.zeros(6), r["free_floating_torque"]])).copy()
        worst["joint_acceleration"] = max(worst["joint_acceleration"], rel(acceleration[6:], ddq))
        worst["base_acceleration"] = max(worst["base_acceleration"],
                                         rel(r["free_floating_base_acceleration"], acceleration[:6]))
        # The twist keeps Pinocchio's momentum at zero (relative to what the joints alone give).
        joints_only = pin.computeCentroidalMomentum(model, data, q, np.concatenate([np.zeros(6), dq])).vector.copy()
        hg = pin.computeCentroidalMomentum(model, data, q, v).vector.copy()
        worst["base_twist"] = max(worst["base_twist"], np.abs(hg).max() / np.abs(joints_only).max())
        m = full(pin.crba(model, data, q).copy())
        reduced = m[6:, 6:] - m[6:, :6] @ np.linalg.solve(m[:6, :6], m[:6, 6:])
        worst["generalized_inertia"] = max(worst["generalized_inertia"], rel(r["generalized_inertia"], reduced))
    print(f"\n{ref.name} free-floating inverse dynamics, largest relative differences: "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) < TOL, f"{ref.name}: largest relative differences {worst}"


def test_probe_refuses_bad_requests():
    def run(request: str):
        return subprocess.run([str(binary("floating_probe"))], input=request, capture_output=True, text=True)

    state = {"base_position": [0.0] * 3, "base_orientation": [0.0, 0.0, 0.0, 1.0], "q": [0.0] * 9,
             "v": [0.0] * 15, "a": [0.0] * 15}
    r = run(json.dumps({"arm": "orbit9", "states": [{**state, "v": [0.0] * 9}]}))
    assert r.returncode == 1 and "states[0].v" in r.stderr, r.stderr
    r = run(json.dumps({"arm": "orbit9", "states": [{**state, "base_orientation": [0.0, 0.0, 0.0, 2.0]}]}))
    assert r.returncode == 1 and "base_orientation" in r.stderr, r.stderr
    r = run(json.dumps({"arm": "/nonexistent.toml", "states": []}))
    assert r.returncode == 1 and "/nonexistent.toml" in r.stderr, r.stderr
    r = run("{")
    assert r.returncode == 1 and "request" in r.stderr, r.stderr
