"""The rigid-equivalent URDF export (`arm_urdf`, crate `arm`) checked against Pinocchio.

The URDFs are written by the Rust binary and loaded with Pinocchio (`pin` 4.1); every
expected value is computed here, independently of the Rust code, from the arm's TOML with
`tomllib` and numpy: a small forward kinematics (URDF rpy, Rodrigues rotation about the
joint axis), the centre of mass, the static joint torques under gravity and the armature
N^2 J_rotor.

Pinocchio conventions these tests pin down (the plant comparison relies on them):
- A fixed-base model (`buildModelFromUrdf(path)`, lab9) puts the root link's inertia on the
  universe (`model.inertias[0]`): `computeTotalMass` and `centerOfMass` leave it out.
- A free-flyer model (`buildModelFromUrdf(path, JointModelFreeFlyer())`, orbit9) has
  nq = 7 + 9, nv = 6 + 9; q[0:3] is the base origin in the world, q[3:7] the base attitude as
  a quaternion ordered (x, y, z, w) (scalar LAST); v[0:6] = (linear, angular) velocity of the
  base frame expressed in the base frame (body/LOCAL), the linear part being the velocity of
  the base frame's origin. q is advanced with `pin.integrate`, not q + v dt.
- `model.gravity` defaults to (0, 0, -9.81) whatever the URDF says: set it from the TOML.

Build: the binary is run with `cargo run --quiet --release -p arm --bin arm_urdf` from the
workspace root, or taken from the environment variable FLEXARM_ARM_URDF.
"""

from __future__ import annotations

import json
import os
import subprocess
import tomllib
from pathlib import Path

import numpy as np
from support.arms import skewed_arm
import pytest

import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent
ARMS = ROOT / "crates" / "arm" / "arms"
BINARY_ENV = "FLEXARM_ARM_URDF"

# (arm, payload_mass given on the command line; None: the description's default)
# "skewed": lab9 edited to exercise rpy, unaligned axes, products of inertia (see skewed_arm).
CASES = [("lab9", None), ("lab9", 0.0), ("orbit9", None), ("orbit9", 1234.5), ("skewed", None)]

TOL = 1e-12


# --------------------------------------------------------------------------------------
# Running the exporter


def run_arm_urdf(*args: str) -> subprocess.CompletedProcess:
    binary = os.environ.get(BINARY_ENV)
    if binary:
        cmd = [binary, *args]
    else:
        cmd = ["cargo", "run", "--quiet", "--release", "-p", "arm", "--bin", "arm_urdf", "--", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)


def load_toml(path: Path) -> dict:
    with open(path, "rb") as f:
        return tomllib.load(f)


class Export:
    """One exported arm: the TOML, the payload mass, the URDF and armature paths, the model."""

    def __init__(self, arm: str, payload: float | None, out_dir: Path):
        self.arm = arm
        source = str(skewed_arm(out_dir / "skewed.toml")) if arm == "skewed" else arm
        self.desc = load_toml(Path(source) if arm == "skewed" else ARMS / f"{arm}.toml")
        self.payload_mass = self.desc["payload"]["mass"] if payload is None else payload
        stem = f"{arm}_{'default' if payload is None else payload}"
        self.urdf = out_dir / f"{stem}.urdf"
        self.armature = out_dir / f"{stem}.armature.json"
        args = [source, str(self.urdf)] + ([] if payload is None else [repr(payload)])
        r = run_arm_urdf(*args)
        assert r.returncode == 0, f"arm_urdf {' '.join(args)} failed:\n{r.stderr}"
        self.free = self.desc["base"]["kind"] == "free_floating"
        if self.free:
            self.model = pin.buildModelFromUrdf(str(self.urdf), pin.JointModelFreeFlyer())
        else:
            self.model = pin.buildModelFromUrdf(str(self.urdf))
        self.model.gravity.linear = np.array(self.desc["gravity"], dtype=float)
        self.data = self.model.createData()
        self.nb = 7 if self.free else 0  # leading base coordinates in q
        self.vb = 6 if self.free else 0  # ... and in v

    def config(self, q_arm, base_pos=(0.0, 0.0, 0.0), base_quat_wxyz=(1.0, 0.0, 0.0, 0.0)):
        """Pinocchio's q for joint angles `q_arm` (and, free-flying, a base pose)."""
        if not self.free:
            return np.asarray(q_arm, dtype=float)
        w, x, y, z = base_quat_wxyz
        return np.concatenate([base_pos, [x, y, z, w], q_arm]).astype(float)


@pytest.fixture(scope="module")
def exports(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("urdf")
    return {case: Export(*case, out) for case in CASES}


@pytest.fixture(params=CASES, ids=lambda c: f"{c[0]}-payload_{'default' if c[1] is None else c[1]}")
def ex(request, exports) -> Export:
    return exports[request.param]


# --------------------------------------------------------------------------------------
# Independent kinematics from the TOML


def rpy_matrix(rpy) -> np.ndarray:
    """URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rodrigues(axis, angle) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def quat_matrix(wxyz) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def transform(rot, pos) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = pos
    return t


def chain(desc, q_arm, base=np.eye(4)):
    """World transforms of the base, the nine bodies and the end effector."""
    frames = {"base": base}
    t = base
    bodies = []
    for body, angle in zip(desc["bodies"], q_arm):
        j = body["joint"]
        t_joint = t @ transform(rpy_matrix(j["rpy"]), j["origin"])
        t = t_joint @ transform(rodrigues(j["axis"], angle), np.zeros(3))
        bodies.append(t)
    ee = desc["end_effector"]
    frames["bodies"] = bodies
    frames["end_effector"] = t @ transform(rpy_matrix(ee["rpy"]), ee["origin"])
    return frames


def point(t, p) -> np.ndarray:
    return t[:3, :3] @ np.asarray(p, dtype=float) + t[:3, 3]


def masses_and_coms(desc, payload_mass, frames, with_base: bool):
    """(mass, world centre of mass) of every massive part of the model."""
    parts = []
    if with_base:
        parts.append((desc["base"]["inertial"]["mass"], point(frames["base"], desc["base"]["inertial"]["com"])))
    for body, t in zip(desc["bodies"], frames["bodies"]):
        parts.append((body["inertial"]["mass"], point(t, body["inertial"]["com"])))
    if payload_mass > 0:
        parts.append((payload_mass, point(frames["end_effector"], desc["payload"]["com"])))
    return parts


def random_configs(ex: Export, n: int, seed: int):
    """n random (pinocchio q, joint angles, world transform of the base)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q_arm = rng.uniform(-np.pi, np.pi, 9)
        if ex.free:
            pos = rng.uniform(-5.0, 5.0, 3)
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            base = transform(quat_matrix(quat), pos)
            out.append((ex.config(q_arm, pos, quat), q_arm, base))
        else:
            out.append((ex.config(q_arm), q_arm, np.eye(4)))
    return out


# --------------------------------------------------------------------------------------
# (a) structure


def test_dimensions_and_joint_names(ex: Export):
    m = ex.model
    expected = ["universe"] + (["root_joint"] if ex.free else []) + [f"joint{i}" for i in range(1, 10)]
    assert list(m.names) == expected
    assert m.nv == 9 + ex.vb
    assert m.nq == 9 + ex.nb
    # One angle per arm joint, in order, right after the base coordinates.
    for i in range(1, 10):
        jid = m.getJointId(f"joint{i}")
        assert m.joints[jid].nq == 1 and m.joints[jid].nv == 1
        assert m.joints[jid].idx_q == ex.nb + i - 1
        assert m.joints[jid].idx_v == ex.vb + i - 1
        assert m.parents[jid] == jid - 1
    assert m.lowerPositionLimit[ex.nb:].max() <= -10 * np.pi + 1e-12
    assert m.upperPositionLimit[ex.nb:].min() >= 10 * np.pi - 1e-12
    effort = [b["drive"]["gear_ratio"] * b["drive"]["torque_constant"] * b["drive"]["max_current"] for b in ex.desc["bodies"]]
    np.testing.assert_allclose(m.effortLimit[ex.vb:], effort, rtol=1e-15)
    assert m.existFrame("end_effector")
    assert m.existFrame("payload") == (ex.payload_mass > 0)
    for body in ex.desc["bodies"]:
        assert m.existFrame(body["name"])


# --------------------------------------------------------------------------------------
# (b) mass


def test_total_mass(ex: Export):
    desc = ex.desc
    base = desc["base"]["inertial"]["mass"]
    arm = sum(b["inertial"]["mass"] for b in desc["bodies"]) + ex.payload_mass
    total = pin.computeTotalMass(ex.model)
    if ex.free:
        # The base link is the free flyer's body and counts.
        expected = base + arm
        assert ex.model.inertias[0].mass == 0.0
    else:
        # The fixed base link sits on the universe, which computeTotalMass leaves out.
        expected = arm
        assert ex.model.inertias[0].mass == base
    assert total == pytest.approx(expected, rel=TOL, abs=0)


def skew(c) -> np.ndarray:
    return np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])


def spatial_inertia(mass, com, inertia6, rot=np.eye(3)) -> np.ndarray:
    """6x6 (linear, angular) spatial inertia about the frame origin of a part whose centre of
    mass is `com` and whose inertia [ixx, iyy, izz, ixy, ixz, iyz] is given in axes `rot`."""
    ixx, iyy, izz, ixy, ixz, iyz = inertia6
    ic = rot @ np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) @ rot.T
    cx = skew(np.asarray(com, dtype=float))
    out = np.zeros((6, 6))
    out[:3, :3] = mass * np.eye(3)
    out[:3, 3:] = -mass * cx
    out[3:, :3] = mass * cx
    out[3:, 3:] = ic - mass * cx @ cx
    return out


def test_link_inertias(ex: Export):
    """Each joint carries its body's inertia; joint 9 also the payload; the base sits on the
    free flyer (orbit9) or on the universe (lab9)."""
    desc, m = ex.desc, ex.model
    b = desc["base"]["inertial"]
    base = spatial_inertia(b["mass"], b["com"], b["inertia"])
    np.testing.assert_allclose(m.inertias[1 if ex.free else 0].matrix(), base, rtol=0, atol=TOL * np.abs(base).max())
    for i, body in enumerate(desc["bodies"], start=1):
        b = body["inertial"]
        expected = spatial_inertia(b["mass"], b["com"], b["inertia"])
        if i == 9 and ex.payload_mass > 0:
            ee = desc["end_effector"]
            p = desc["payload"]
            r_ee = rpy_matrix(ee["rpy"])
            com = np.asarray(ee["origin"], dtype=float) + r_ee @ np.asarray(p["com"], dtype=float)
            mp, r2, h2 = ex.payload_mass, p["radius"] ** 2, p["height"] ** 2
            cyl = [mp * (3 * r2 + h2) / 12, mp * (3 * r2 + h2) / 12, mp * r2 / 2, 0.0, 0.0, 0.0]
            expected = expected + spatial_inertia(mp, com, cyl, r_ee)
        got = m.inertias[m.getJointId(f"joint{i}")].matrix()
        np.testing.assert_allclose(got, expected, rtol=0, atol=TOL * np.abs(expected).max(), err_msg=f"joint{i}")


# --------------------------------------------------------------------------------------
# (c) forward kinematics


def assert_frame(ex: Export, q, frames, what: str):
    pin.framesForwardKinematics(ex.model, ex.data, q)
    oMf = ex.data.oMf[ex.model.getFrameId("end_effector")]
    ee = frames["end_effector"]
    np.testing.assert_allclose(oMf.translation, ee[:3, 3], rtol=0, atol=TOL, err_msg=what)
    np.testing.assert_allclose(oMf.rotation, ee[:3, :3], rtol=0, atol=TOL, err_msg=what)
    if ex.payload_mass > 0:
        # The payload frame sits at the payload's centre, with the end effector's axes.
        oMp = ex.data.oMf[ex.model.getFrameId("payload")]
        np.testing.assert_allclose(oMp.translation, point(ee, ex.desc["payload"]["com"]), rtol=0, atol=TOL, err_msg=what)
        np.testing.assert_allclose(oMp.rotation, ee[:3, :3], rtol=0, atol=TOL, err_msg=what)
    for body, t in zip(ex.desc["bodies"], frames["bodies"]):
        oMb = ex.data.oMf[ex.model.getFrameId(body["name"])]
        np.testing.assert_allclose(oMb.homogeneous, t, rtol=0, atol=TOL, err_msg=f"{what}: {body['name']}")


def test_end_effector_at_zero_is_the_sum_of_origins(ex: Export):
    desc = ex.desc
    # At q = 0: the origins composed with the rpy rotations (identity in the shipped arms).
    pos, rot = np.zeros(3), np.eye(3)
    for body in desc["bodies"]:
        pos = pos + rot @ np.asarray(body["joint"]["origin"], dtype=float)
        rot = rot @ rpy_matrix(body["joint"]["rpy"])
    pos = pos + rot @ np.asarray(desc["end_effector"]["origin"], dtype=float)
    frames = chain(desc, np.zeros(9))
    np.testing.assert_allclose(frames["end_effector"][:3, 3], pos, rtol=0, atol=TOL)
    assert_frame(ex, ex.config(np.zeros(9)), frames, "q = 0")
    if ex.arm == "skewed":
        return
    # The shipped arms are stretched along +x at q = 0, with the reach their comments give
    # (along x, from the shoulder).
    reach = {"lab9": 1.49, "orbit9": 15.3}[ex.arm]
    assert pos[0] == pytest.approx(reach, abs=1e-9)
    assert pos[1] == 0.0


def test_forward_kinematics_at_random_configurations(ex: Export):
    for k, (q, q_arm, base) in enumerate(random_configs(ex, 20, seed=1)):
        assert_frame(ex, q, chain(ex.desc, q_arm, base), f"configuration {k}")


# --------------------------------------------------------------------------------------
# (d) centre of mass


def test_centre_of_mass_at_random_configurations(ex: Export):
    for q, q_arm, base in random_configs(ex, 20, seed=2) + [(ex.config(np.zeros(9)), np.zeros(9), np.eye(4))]:
        # Pinocchio's centre of mass includes the base only when it moves (free flyer).
        parts = masses_and_coms(ex.desc, ex.payload_mass, chain(ex.desc, q_arm, base), with_base=ex.free)
        mass = sum(m for m, _ in parts)
        com = sum(m * c for m, c in parts) / mass
        np.testing.assert_allclose(pin.centerOfMass(ex.model, ex.data, q), com, rtol=0, atol=TOL)
        assert ex.data.mass[0] == pytest.approx(mass, rel=TOL)


# --------------------------------------------------------------------------------------
# (e) armature


def test_armature_json_is_the_reflected_rotor_inertia(ex: Export):
    armature = json.loads(ex.armature.read_text())
    assert list(armature) == [f"joint{i}" for i in range(1, 10)]
    for i, body in enumerate(ex.desc["bodies"], start=1):
        n, j = body["drive"]["gear_ratio"], body["drive"]["rotor_inertia"]
        assert armature[f"joint{i}"] == pytest.approx(n * n * j, rel=1e-15, abs=0)
    # The values go into model.armature by joint index and add N^2 J_rotor to the mass
    # matrix's diagonal, nothing else.
    m = ex.model
    q = random_configs(ex, 1, seed=3)[0][0]
    m.armature[:] = 0.0
    plain = pin.crba(m, ex.data, q).copy()
    for name, value in armature.items():
        m.armature[m.joints[m.getJointId(name)].idx_v] = value
    with_armature = pin.crba(m, ex.data, q).copy()
    m.armature[:] = 0.0
    expected = np.zeros(m.nv)
    expected[ex.vb:] = list(armature.values())
    diff = np.triu(with_armature - plain)
    np.testing.assert_allclose(diff, np.diag(expected), rtol=0, atol=1e-9 * np.abs(plain).max())


# --------------------------------------------------------------------------------------
# (f) gravity


def gravity_torques(desc, payload_mass, q_arm) -> np.ndarray:
    """dV/dq: minus the gravity torque about each joint axis of everything beyond it."""
    g = np.asarray(desc["gravity"], dtype=float)
    frames = chain(desc, q_arm)
    parts = masses_and_coms(desc, payload_mass, frames, with_base=False)
    if payload_mass > 0:
        owner = list(range(9)) + [8]  # the payload rides on body 9
    else:
        owner = list(range(9))
    tau = np.zeros(9)
    for j, (body, t) in enumerate(zip(desc["bodies"], frames["bodies"])):
        axis = t[:3, :3] @ np.asarray(body["joint"]["axis"], dtype=float)
        pivot = t[:3, 3]
        moment = sum(np.cross(c - pivot, m * g) for (m, c), i in zip(parts, owner) if i >= j)
        tau[j] = -axis @ moment
    return tau


def test_lab9_gravity_at_zero_joint_2(exports):
    ex = exports[("lab9", None)]
    desc = ex.desc
    tau = pin.computeGeneralizedGravity(ex.model, ex.data, np.zeros(9))
    # Joint 2 pitches about y at x = 0; the arm is stretched along +x with gravity along -z.
    # Gravity's moment about +y on the outer arm is +|g| sum m x (it pulls the arm down, and
    # a positive turn about +y moves +x towards -z), so dV/dq2 = -|g| sum m x: the joint must
    # push with a negative torque to hold the arm up.
    frames = chain(desc, np.zeros(9))
    x_joint2 = frames["bodies"][1][0, 3]
    parts = masses_and_coms(desc, ex.payload_mass, frames, with_base=False)[1:]  # bodies 2..9 + payload
    g = -desc["gravity"][2]
    expected = -g * sum(m * (c[0] - x_joint2) for m, c in parts)
    assert tau[1] == pytest.approx(expected, rel=0, abs=1e-9)
    assert tau[1] < 0
    # The arm's comment: about 49 N m at joint 2 in the stretched pose.
    assert abs(tau[1]) == pytest.approx(49.0, abs=1.0)


def test_gravity_at_random_configurations(ex: Export):
    if not any(ex.desc["gravity"]):
        tau = pin.computeGeneralizedGravity(ex.model, ex.data, random_configs(ex, 1, seed=4)[0][0])
        assert np.all(tau == 0.0)
        return
    for q, q_arm, _ in [(np.zeros(9), np.zeros(9), None)] + random_configs(ex, 20, seed=5):
        tau = pin.computeGeneralizedGravity(ex.model, ex.data, q)
        np.testing.assert_allclose(tau, gravity_torques(ex.desc, ex.payload_mass, q_arm), rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------
# Pinocchio's free-flyer conventions, as the plant comparison will need them


def test_free_flyer_conventions(exports):
    ex = exports[("orbit9", None)]
    m, d = ex.model, ex.data
    rng = np.random.default_rng(6)
    q, _, base = random_configs(ex, 1, seed=7)[0]
    v = rng.normal(size=m.nv)
    R = base[:3, :3]
    # q[3:7] is (x, y, z, w): the base rotation is the one our (w, x, y, z) reading gives.
    pin.framesForwardKinematics(m, d, q)
    np.testing.assert_allclose(d.oMf[m.getFrameId("base")].homogeneous, base, atol=TOL)

    def pose_along(t):
        qt = pin.integrate(m, q, v * t)
        pin.framesForwardKinematics(m, d, qt)
        return d.oMf[m.getFrameId("base")].translation.copy(), d.oMf[m.getFrameId("end_effector")].translation.copy()

    h = 1e-5
    (b1, e1), (b0, e0) = pose_along(h), pose_along(-h)
    # v[0:3] is the base origin's velocity in base axes; v[3:6] the angular velocity in base axes.
    np.testing.assert_allclose((b1 - b0) / (2 * h), R @ v[:3], rtol=0, atol=1e-7)
    pin.forwardKinematics(m, d, q, v)
    pin.updateFramePlacements(m, d)
    base_local = pin.getFrameVelocity(m, d, m.getFrameId("base"), pin.LOCAL)
    np.testing.assert_allclose(base_local.vector, v[:6], atol=TOL)
    # The inertial-frame twist (linear velocity of the frame's origin, angular velocity) is
    # LOCAL_WORLD_ALIGNED, not WORLD (which is the spatial velocity at the world origin).
    ee = pin.getFrameVelocity(m, d, m.getFrameId("end_effector"), pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(ee.linear, (e1 - e0) / (2 * h), rtol=0, atol=1e-6)
    base_world_aligned = pin.getFrameVelocity(m, d, m.getFrameId("base"), pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(base_world_aligned.linear, R @ v[:3], atol=TOL)
    np.testing.assert_allclose(base_world_aligned.angular, R @ v[3:6], atol=TOL)


# --------------------------------------------------------------------------------------
# The binary's errors


def test_binary_reports_errors_with_exit_code_1(tmp_path):
    r = run_arm_urdf(str(tmp_path / "missing.toml"), str(tmp_path / "x.urdf"))
    assert r.returncode == 1 and "missing.toml" in r.stderr, r.stderr
    r = run_arm_urdf("lab9", str(tmp_path / "x.urdf"), "-1")
    assert r.returncode == 1 and "payload_mass" in r.stderr, r.stderr
    r = run_arm_urdf("lab9", str(tmp_path / "x.urdf"), "heavy")
    assert r.returncode == 1 and "not a number" in r.stderr, r.stderr
    r = run_arm_urdf("lab9")
    assert r.returncode == 1 and "usage" in r.stderr, r.stderr
    assert not (tmp_path / "x.urdf").exists()
    r = run_arm_urdf(str(ARMS / "lab9.toml"), str(tmp_path / "custom.urdf"), "2")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "custom.armature.json").exists()
    assert 'name="payload"' in (tmp_path / "custom.urdf").read_text()
