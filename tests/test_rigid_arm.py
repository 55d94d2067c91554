"""The controller's rigid model (crate `rigid_arm`, probed by the `rigid_probe` binary)
against Pinocchio on the URDF export (`arm_urdf`, crate `arm`).

Both arms are loaded FIXED-BASE (`pin.buildModelFromUrdf(path)`), also the free-floating
orbit9: the controller's model treats the base frame as the inertial frame on purpose (see
the crate documentation). Armature from the `.armature.json` beside the URDF, gravity from
the TOML. For each arm and 100 random states (q, dq, v, a), plus 100 with v = dq:

- M vs `pin.crba` (upper triangle mirrored), C vs `pin.computeCoriolisMatrix`, g vs
  `pin.computeGeneralizedGravity`, rnea(q, dq, a) vs `pin.rnea`, and the Slotine-Li torque
  M a + C v + g from Pinocchio's matrices, all to 1e-9 relative to the largest entry;
- the end-effector pose, the body origins and the LOCAL_WORLD_ALIGNED Jacobian of frame
  "end_effector" (1e-12 / 1e-10), and J_dot dq vs Pinocchio's classical acceleration at a = 0;
- the payload regressor: theta is the payload's inertia from Pinocchio (the difference of
  `model.inertias[joint9]` with and without the payload, expressed in the end-effector frame,
  `toDynamicParameters()`), and Y theta equals Pinocchio's (M a + C v + g) with the payload
  minus without it, and at v = dq `pin.rnea` with minus without, to 1e-10 relative to scale.

The "skewed" arm (lab9 edited as in test_urdf.py) adds non-zero rpy, unaligned joint axes,
products of inertia, a tilted gravity, a rotated end effector and an off-axis payload.

Build: `cargo build --release -p arm -p rigid_arm --bins`; binaries are taken from the
folder in FLEXARM_HOST_BIN (default target/release).
"""

from __future__ import annotations

import json
import subprocess
import tomllib
from pathlib import Path

import numpy as np
from support.arms import pinocchio_arm, skewed_arm
import pinocchio as pin
import pytest
from support.paths import HOST_BIN as BIN

ROOT = Path(__file__).resolve().parent.parent
ARMS = ROOT / "crates" / "arm" / "arms"
PAYLOAD = {"lab9": 0.5, "orbit9": 200.0, "skewed": 0.5}
COUNT = 100


def binary(name: str) -> Path:
    path = BIN / name
    assert path.is_file(), f"{path} missing: cargo build --release -p arm -p rigid_arm --bins"
    return path


def load_model(urdf: Path, description: dict) -> pin.Model:
    """Fixed base, armature from the .armature.json beside the URDF, gravity from the TOML."""
    return pinocchio_arm(urdf, description["gravity"])


class Reference:
    """One arm: the description, Pinocchio with and without the payload, and the probe's
    answer at the random states."""

    def __init__(self, name: str, out: Path):
        self.name = name
        source = skewed_arm(out / "skewed.toml") if name == "skewed" else ARMS / f"{name}.toml"
        self.description = tomllib.loads(source.read_text())
        self.arm = str(source) if name == "skewed" else name
        self.mass = PAYLOAD[name]
        urdf = {}
        for tag, mass in (("with", self.mass), ("without", 0.0)):
            urdf[tag] = out / f"{name}_{tag}.urdf"
            subprocess.run([str(binary("arm_urdf")), self.arm, str(urdf[tag]), repr(mass)], check=True, capture_output=True)
        self.model = load_model(urdf["with"], self.description)
        self.bare = load_model(urdf["without"], self.description)
        self.data, self.bare_data = self.model.createData(), self.bare.createData()
        self.ee = self.model.getFrameId("end_effector")
        rng = np.random.default_rng({"lab9": 1, "orbit9": 2, "skewed": 3}[name])
        self.states = []
        for k in range(2 * COUNT):
            s = {
                "q": rng.uniform(-np.pi, np.pi, 9),
                "dq": rng.uniform(-1.0, 1.0, 9),
                "v": rng.uniform(-1.0, 1.0, 9),
                "a": rng.uniform(-2.0, 2.0, 9),
            }
            if k >= COUNT:  # the second half: v = dq, for the comparison with pin.rnea
                s["v"] = s["dq"].copy()
            self.states.append(s)
        self.answer = probe({"arm": self.arm, "payload_mass": self.mass,
                             "states": [{k: v.tolist() for k, v in s.items()} for s in self.states]})

    def theta(self) -> np.ndarray:
        """The payload's inertial parameters from Pinocchio, in the end-effector frame."""
        joint9 = self.model.getJointId("joint9")
        diff = self.model.inertias[joint9].toDynamicParameters() - self.bare.inertias[joint9].toDynamicParameters()
        frame = self.model.frames[self.ee]
        assert frame.parentJoint == joint9
        return frame.placement.actInv(pin.Inertia.FromDynamicParameters(diff)).toDynamicParameters()


def probe(request: dict) -> dict:
    out = subprocess.run([str(binary("rigid_probe"))], input=json.dumps(request), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture(scope="module", params=["lab9", "orbit9", "skewed"])
def ref(request, tmp_path_factory) -> Reference:
    return Reference(request.param, tmp_path_factory.mktemp(request.param))


def full(m: np.ndarray) -> np.ndarray:
    """Pinocchio's crba fills the upper triangle only."""
    return np.triu(m) + np.triu(m, 1).T


def dynamics(model, data, s, v):
    """(M, C, g, M a + C v + g) from Pinocchio at state s with reference velocity v."""
    q, dq, a = s["q"], s["dq"], s["a"]
    m = full(pin.crba(model, data, q).copy())
    c = pin.computeCoriolisMatrix(model, data, q, dq).copy()
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    return m, c, g, m @ a + c @ v + g


def rel(ours, reference) -> float:
    ours, reference = np.asarray(ours, dtype=float), np.asarray(reference, dtype=float)
    return float(np.max(np.abs(ours - reference)) / max(1.0, np.max(np.abs(reference))))


def test_payload_parameters_are_pinocchios(ref: Reference):
    theta = ref.theta()
    np.testing.assert_allclose(ref.answer["theta"], theta, rtol=0, atol=1e-12 * max(1.0, np.abs(theta).max()))
    # Independently from the TOML: a solid cylinder about the end-effector z-axis at payload.com.
    p = ref.description["payload"]
    m, r2, h2 = ref.mass, p["radius"] ** 2, p["height"] ** 2
    c = np.array(p["com"], dtype=float)
    ic = np.diag([m * (3 * r2 + h2) / 12, m * (3 * r2 + h2) / 12, m * r2 / 2])
    io = ic + m * (c @ c * np.eye(3) - np.outer(c, c))
    expected = [m, *(m * c), io[0, 0], io[0, 1], io[1, 1], io[0, 2], io[1, 2], io[2, 2]]
    np.testing.assert_allclose(theta, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(theta).max()))
    armature = [b["drive"]["gear_ratio"] ** 2 * b["drive"]["rotor_inertia"] for b in ref.description["bodies"]]
    np.testing.assert_allclose(ref.answer["armature"], armature, rtol=1e-15)


def test_dynamics_match_pinocchio(ref: Reference):
    worst = {k: 0.0 for k in ("M", "C", "g", "rnea", "slotine_li", "without_payload")}
    for s, r in zip(ref.states, ref.answer["results"]):
        m, c, g, sl = dynamics(ref.model, ref.data, s, s["v"])
        *_, bare = dynamics(ref.bare, ref.bare_data, s, s["v"])
        tau = pin.rnea(ref.model, ref.data, s["q"], s["dq"], s["a"])
        for key, ours, theirs in (
            ("M", r["mass_matrix"], m),
            ("C", r["coriolis_matrix"], c),
            ("g", r["gravity"], g),
            ("rnea", r["rnea"], tau),
            ("slotine_li", r["slotine_li"], sl),
            ("without_payload", r["without_payload"], bare),
        ):
            worst[key] = max(worst[key], rel(ours, theirs))
    assert max(worst.values()) < 1e-9, f"{ref.name}: largest relative differences {worst}"


def test_kinematics_match_pinocchio(ref: Reference):
    model, data = ref.model, ref.data
    bodies = [model.getFrameId(b["name"]) for b in ref.description["bodies"]]
    worst_pose = worst_jacobian = worst_drift = 0.0
    for s, r in zip(ref.states, ref.answer["results"]):
        pin.forwardKinematics(model, data, s["q"], s["dq"], np.zeros(9))
        pin.updateFramePlacements(model, data)
        oMf = data.oMf[ref.ee]
        scale = max(1.0, np.abs(oMf.translation).max())
        worst_pose = max(
            worst_pose,
            np.abs(np.array(r["ee_position"]) - oMf.translation).max() / scale,
            np.abs(np.array(r["ee_rotation"]) - oMf.rotation).max(),
            max(np.abs(np.array(p) - data.oMf[f].translation).max() / scale for p, f in zip(r["body_positions"], bodies)),
        )
        drift = pin.getFrameClassicalAcceleration(model, data, ref.ee, pin.LOCAL_WORLD_ALIGNED).vector
        worst_drift = max(worst_drift, rel(r["jacobian_dot_dq"], drift))
        pin.computeJointJacobians(model, data, s["q"])  # getFrameJacobian reads data.J
        jacobian = pin.getFrameJacobian(model, data, ref.ee, pin.LOCAL_WORLD_ALIGNED)
        worst_jacobian = max(worst_jacobian, rel(r["jacobian"], jacobian))
    assert worst_pose < 1e-12, f"{ref.name}: pose {worst_pose:.2e}"
    assert worst_jacobian < 1e-10, f"{ref.name}: Jacobian {worst_jacobian:.2e}"
    assert worst_drift < 1e-10, f"{ref.name}: J_dot dq {worst_drift:.2e}"


def test_regressor_reproduces_pinocchios_payload_torque(ref: Reference):
    theta = ref.theta()
    worst_general = worst_rnea = 0.0
    for k, (s, r) in enumerate(zip(ref.states, ref.answer["results"])):
        y_theta = np.array(r["regressor"]) @ theta
        *_, with_payload = dynamics(ref.model, ref.data, s, s["v"])
        *_, without = dynamics(ref.bare, ref.bare_data, s, s["v"])
        scale = max(1.0, np.abs(with_payload).max())
        worst_general = max(worst_general, np.abs(y_theta - (with_payload - without)).max() / scale)
        if k >= COUNT:  # v = dq: the payload's share of the inverse dynamics
            tau = pin.rnea(ref.model, ref.data, s["q"], s["dq"], s["a"])
            tau_bare = pin.rnea(ref.bare, ref.bare_data, s["q"], s["dq"], s["a"])
            scale = max(1.0, np.abs(tau).max())
            worst_rnea = max(worst_rnea, np.abs(y_theta - (tau - tau_bare)).max() / scale)
    assert worst_general < 1e-10, f"{ref.name}: Y theta vs M a + C v + g differences {worst_general:.2e}"
    assert worst_rnea < 1e-10, f"{ref.name}: Y theta vs rnea differences {worst_rnea:.2e}"


def test_probe_refuses_bad_requests():
    def run(request: str):
        return subprocess.run([str(binary("rigid_probe"))], input=request, capture_output=True, text=True)

    zeros = [0.0] * 9
    r = run(json.dumps({"arm": "lab9", "states": [{"q": [0.0], "dq": zeros, "v": zeros, "a": zeros}]}))
    assert r.returncode == 1 and "states[0].q" in r.stderr, r.stderr
    r = run(json.dumps({"arm": "lab9", "payload_mass": -1.0, "states": []}))
    assert r.returncode == 1 and "payload mass" in r.stderr, r.stderr
    r = run(json.dumps({"arm": "/nonexistent.toml", "states": []}))
    assert r.returncode == 1 and "/nonexistent.toml" in r.stderr, r.stderr
    r = run("{")
    assert r.returncode == 1 and "request" in r.stderr, r.stderr
