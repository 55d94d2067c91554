"""The FMI 3.0 twins as archives: the standard's layout (FMI 3.0, section 2.5: binaries in
the platform-tuple folder x86_64-linux), every function of the standard's fmi3Functions.h
exported, and the same library as the FMI 2.0 twin, so that the two cannot drift apart."""

import re
import subprocess
import zipfile
from pathlib import Path

import pytest
from support.paths import FMUS, ROOT, TEST_FMUS

# The standard's header, where the project sits beside ../shared (as on CI); the count it
# must give is the standard's own: 75 functions.
HEADER = ROOT.parent / "shared" / "fmi3-spec" / "headers" / "fmi3Functions.h"


def twins():
    found = [(p, FMUS / "fmi3" / p.name) for p in sorted(FMUS.glob("*.fmu"))]
    found += [(TEST_FMUS / "dahlquist.fmu", TEST_FMUS / "fmi3" / "dahlquist.fmu")]
    missing = [str(p3) for _, p3 in found if not p3.is_file()]
    assert not missing, f"missing FMI 3.0 twins {missing}: run scripts/package --test-models"
    return found


@pytest.fixture(scope="module", params=[p.name for p, _ in twins()])
def pair(request):
    return next(t for t in twins() if t[0].name == request.param)


def library(fmu: Path, folder: str) -> bytes:
    with zipfile.ZipFile(fmu) as z:
        return z.read(f"binaries/{folder}/{fmu.stem}.so")


def test_the_fmi3_twin_holds_the_standard_layout_and_the_same_library(pair):
    fmu2, fmu3 = pair
    with zipfile.ZipFile(fmu3) as z:
        names = set(z.namelist())
    assert {"modelDescription.xml", f"binaries/x86_64-linux/{fmu3.stem}.so", "documentation/index.html"} <= names
    assert not any(n.startswith("binaries/linux64/") for n in names), "FMI 2.0's platform folder in an FMI 3.0 FMU"
    assert library(fmu3, "x86_64-linux") == library(fmu2, "linux64")
    with zipfile.ZipFile(fmu2) as z2, zipfile.ZipFile(fmu3) as z3:
        resources2 = {n: z2.read(n) for n in z2.namelist() if n.startswith("resources/")}
        resources3 = {n: z3.read(n) for n in z3.namelist() if n.startswith("resources/")}
    assert resources2 == resources3


def test_every_function_of_the_standard_header_is_exported(pair, tmp_path):
    if not HEADER.is_file():
        pytest.skip(f"the FMI 3.0 header is not at {HEADER} (../shared beside the project)")
    declared = re.findall(r"^FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+)\s*;", HEADER.read_text(), re.M)
    assert len(declared) == 75, declared
    so = tmp_path / "fmu.so"
    so.write_bytes(library(pair[1], "x86_64-linux"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if " T " in line}
    missing = [f for f in declared if f not in exported]
    assert not missing, f"missing symbols: {missing}"
