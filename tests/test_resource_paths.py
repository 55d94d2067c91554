"""Files the FMUs are pointed to that are not description or weights files: the String
parameter `arm` of all three FMUs naming a FIFO, /dev/zero, /dev/urandom or a folder, and
the controller's weights file replaced by a FIFO. Opening a FIFO blocked initialisation for
ever, and a device was read without end; now each is refused at initialisation, without
opening it, with fmi2Error naming the path and what it is.

Every initialisation runs in a process of its own with a timeout and a bounded address
space (support.bounded.run_bounded): a call that blocks or reads without end fails its test."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import fmpy
import pytest

from support.bounded import run_bounded
from support.fmi import ERROR
from support.paths import packaged_fmu

FMUS = ["flex_arm_plant", "joint_dob", "nn_adaptive_ctrl"]

# The FMI 2.0 FMUs and their FMI 3.0 twins (conftest.pytest_generate_tests).
STANDARDS = ("fmi2", "fmi3")


@pytest.fixture(scope="module")
def extracted(standard, tmp_path_factory) -> dict[str, Path]:
    """name -> the extracted FMU of ``standard`` (for FMI 3.0 the twin in build/fmus/fmi3)."""
    folder = tmp_path_factory.mktemp("fmus")
    prefix = "fmi3/" if standard == "fmi3" else ""
    return {name: Path(fmpy.extract(str(packaged_fmu(f"{prefix}{name}.fmu")), unzipdir=str(folder / name)))
            for name in FMUS}


def bounded(standard, unzipdir, body):
    """run_bounded of ``body`` on the FMU in ``unzipdir``; an FMI 3.0 twin is driven with the
    value references of its FMI 2.0 FMU."""
    fmi2 = packaged_fmu(f"{Path(unzipdir).name}.fmu") if standard == "fmi3" else None
    return run_bounded(unzipdir, body, timeout=60, fmi2_description=fmi2)


@pytest.fixture(scope="module")
def fifo(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("fifo") / "arm.toml"
    os.mkfifo(path)
    return path


INITIALISE = """
    dut.must(dut.set_string([fmu.vr["arm"]], [{arm!r}]))
    dut.must(dut.setup(0.0))
    mark = dut.mark()
    result["status"] = dut.enter_init()
    if result["status"] == OK:
        result["status"] = dut.exit_init()
    result["errors"] = [r.message for r in dut.find(mark, ERROR)]
"""


@pytest.mark.parametrize("fmu", FMUS)
@pytest.mark.parametrize("target, kind", [
    ("fifo", "a FIFO (named pipe), not a regular file"),
    ("/dev/zero", "a character device, not a regular file"),
    ("/dev/urandom", "a character device, not a regular file"),
    ("folder", "a folder, not a regular file"),
])
def test_an_arm_path_that_is_no_regular_file_is_refused_without_opening_it(standard, extracted, fifo, fmu, target,
                                                                           kind):
    path = {"fifo": str(fifo), "folder": str(fifo.parent)}.get(target, target)
    result = bounded(standard, extracted[fmu], INITIALISE.format(arm=path))
    assert result["status"] == ERROR, result
    assert any(f"arm description {path}: {kind}" in m for m in result["errors"]), result


def test_a_weights_file_that_is_a_fifo_is_refused_naming_it(standard, extracted, tmp_path):
    controller = tmp_path / "nn_adaptive_ctrl"
    shutil.copytree(extracted["nn_adaptive_ctrl"], controller)
    weights = controller / "resources" / "weights" / "lab9.json"
    weights.unlink()
    os.mkfifo(weights)
    body = INITIALISE.format(arm="lab9").replace(
        "dut.must(dut.setup(0.0))",
        'dut.must(dut.set_string([fmu.vr["mode"]], ["nn_adaptive"]))\n    dut.must(dut.setup(0.0))',
    )
    result = bounded(standard, controller, body)
    assert result["status"] == ERROR, result
    assert any(f"weights file {weights}: cannot be accessed: a FIFO" in m for m in result["errors"]), result
