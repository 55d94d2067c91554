"""Arm descriptions for the rigid-body suites, and Pinocchio's models of the arms."""

from __future__ import annotations

import json
import pathlib
import tomllib

import numpy as np

from support.paths import ROOT

ARMS = ROOT / "crates" / "arm" / "arms"


def fmt(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def skewed_arm(path: pathlib.Path) -> pathlib.Path:
    """lab9 with non-zero rpy everywhere, joint axes off the coordinate axes, centres of mass
    off the x-axis, products of inertia, a tilted gravity, a rotated end effector and an
    off-axis payload (used by test_urdf.py and test_rigid_arm.py)."""
    rng = np.random.default_rng(42)
    lines = []
    for line in (ARMS / "lab9.toml").read_text().splitlines():
        if line.startswith('name = "lab9"'):
            line = 'name = "skewed"'
        elif line.startswith("gravity = "):
            line = "gravity = [1.25, -2.5, -9.5]"
        elif line.startswith("joint = {"):
            origin = line[line.index("origin = ") : line.index(", rpy")]
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            line = f"joint = {{ {origin}, rpy = {fmt(rng.uniform(-1.0, 1.0, 3))}, axis = {fmt(axis)} }}"
        elif line.startswith("inertial = {"):
            inertial = tomllib.loads("t = " + line[len("inertial = ") :])["t"]
            com = np.array(inertial["com"]) + rng.uniform(-0.02, 0.02, 3)
            ixx, iyy, izz = inertial["inertia"][:3]
            products = 0.1 * min(ixx, iyy, izz) * rng.uniform(-1.0, 1.0, 3)
            line = (
                f"inertial = {{ mass = {inertial['mass']!r}, com = {fmt(com)}, "
                f"inertia = {fmt([ixx, iyy, izz, *products])} }}"
            )
        elif line.startswith("rpy = "):  # the end effector's
            line = "rpy = [0.3, -0.7, 1.1]"
        elif line.startswith("com = [0.0, 0.0, 0.1]"):  # the payload's
            line = "com = [0.01, -0.02, 0.1]"
        lines.append(line)
    path.write_text("\n".join(lines) + "\n")
    return path


def pinocchio_arm(urdf: pathlib.Path, gravity=(0.0, 0.0, 0.0), free_flyer: bool = False):
    """Pinocchio's model of a URDF written by arm_urdf: the rotors' armature from the
    .armature.json beside it, the given gravity, a fixed base or a free-flyer root."""
    import pinocchio as pin

    model = (pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer()) if free_flyer
             else pin.buildModelFromUrdf(str(urdf)))
    model.gravity.linear = np.array(gravity, dtype=float)
    armature = json.loads(urdf.with_name(urdf.stem + ".armature.json").read_text())
    for j in range(1, 10):
        model.armature[model.joints[model.getJointId(f"joint{j}")].idx_v] = armature[f"joint{j}"]
    return model
