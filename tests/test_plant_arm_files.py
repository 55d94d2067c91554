"""The plant FMU carries its arms for rigid-body tools (issue 15): for each shipped arm the
rigid-equivalent URDF and the armature sidecar under resources/urdf/, byte for byte what
the `arm_urdf` command writes for the description the FMU ships, named in the FMU's
documentation, and loadable by Pinocchio from the extracted FMU alone."""

from __future__ import annotations

import subprocess
import tomllib
import zipfile
from pathlib import Path

import pytest
from support.arms import pinocchio_arm
from support.paths import HOST_BIN, packaged_fmu

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ["lab9", "orbit9"]


def arm_urdf(arm: str, out: Path) -> Path:
    """Runs the project's arm_urdf (FLEXARM_HOST_BIN's build, or through cargo)."""
    binary = HOST_BIN / "arm_urdf"
    cmd = [str(binary)] if binary.is_file() else ["cargo", "run", "--quiet", "--release", "-p", "arm",
                                                   "--bin", "arm_urdf", "--"]
    subprocess.run([*cmd, arm, str(out)], cwd=ROOT, check=True, capture_output=True, timeout=600)
    return out


@pytest.fixture(scope="module")
def plant():
    return zipfile.ZipFile(packaged_fmu("flex_arm_plant.fmu"))


@pytest.mark.parametrize("arm", SHIPPED)
def test_the_fmu_carries_what_arm_urdf_writes(plant, arm, tmp_path):
    urdf = arm_urdf(arm, tmp_path / f"{arm}.urdf")
    assert plant.read(f"resources/urdf/{arm}.urdf") == urdf.read_bytes()
    assert plant.read(f"resources/urdf/{arm}.armature.json") == (tmp_path / f"{arm}.armature.json").read_bytes()


def test_the_documentation_names_the_files(plant):
    page = plant.read("documentation/index.html").decode()
    assert "The arms as URDF" in page
    for arm in SHIPPED:
        assert f"resources/urdf/{arm}.urdf" in page and f"resources/urdf/{arm}.armature.json" in page


@pytest.mark.parametrize("arm", SHIPPED)
def test_pinocchio_loads_the_arm_from_the_fmu(plant, arm, tmp_path):
    """The extracted files alone: every body's and the payload's mass, and the armature."""
    import pinocchio as pin

    plant.extractall(tmp_path, [n for n in plant.namelist() if n.startswith("resources/")])
    description = tomllib.loads(plant.read(f"resources/arms/{arm}.toml").decode())
    free = description["base"]["kind"] != "fixed"
    model = pinocchio_arm(tmp_path / "resources" / "urdf" / f"{arm}.urdf", description["gravity"], free)
    mass = sum(b["inertial"]["mass"] for b in description["bodies"]) + description["payload"]["mass"]
    mass += description["base"]["inertial"]["mass"] if free else 0.0
    assert pin.computeTotalMass(model) == pytest.approx(mass, rel=1e-12)
    rotor = [b["drive"]["gear_ratio"] ** 2 * b["drive"]["rotor_inertia"] for b in description["bodies"]]
    assert list(model.armature[-9:]) == pytest.approx(rotor, rel=1e-12)
