"""Where the tests find what the build made: the folders scripts/test exports (FLEXARM_FMUS,
FLEXARM_TEST_FMUS, FLEXARM_HOST_BIN) or, where one is unset, the repository's own build/fmus,
build/test-fmus and target/release (what scripts/package and cargo write)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "scripts"
FMUS = Path(os.environ.get("FLEXARM_FMUS", ROOT / "build" / "fmus"))
TEST_FMUS = Path(os.environ.get("FLEXARM_TEST_FMUS", ROOT / "build" / "test-fmus"))
HOST_BIN = Path(os.environ.get("FLEXARM_HOST_BIN", ROOT / "target" / "release"))

# the project's scripts (master, experiments, fmi_logger) are modules the tests import
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))


def packaged_fmu(file_name: str) -> Path:
    """A project FMU in FLEXARM_FMUS (build/fmus); fails with the command that builds it."""
    path = FMUS / file_name
    if not path.is_file():
        pytest.fail(f"{path} missing: run scripts/package (or scripts/test, or set FLEXARM_FMUS)", pytrace=False)
    return path


def layer_test_fmu(file_name: str = "dahlquist.fmu") -> Path:
    """The layer's test model in FLEXARM_TEST_FMUS (build/test-fmus); fails with the command
    that builds it."""
    path = TEST_FMUS / file_name
    if not path.is_file():
        pytest.fail(f"{path} missing: run scripts/package --test-models (or scripts/test, or set"
                    " FLEXARM_TEST_FMUS)", pytrace=False)
    return path

