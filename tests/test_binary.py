"""Checks on the shared libraries inside the packaged FMUs: the exported C API, the runtime
dependencies, and a valgrind run of a short simulation through the C API."""

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from support.paths import FMUS, HOST_BIN, TEST_FMUS


# The 34 functions of FMI 2.0 for Co-Simulation (common API + Co-Simulation API).
FMI2_CS_FUNCTIONS = """
fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance
fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate
fmi2Reset fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal
fmi2SetInteger fmi2SetBoolean fmi2SetString fmi2GetFMUstate fmi2SetFMUstate
fmi2FreeFMUstate fmi2SerializedFMUstateSize fmi2SerializeFMUstate fmi2DeSerializeFMUstate
fmi2GetDirectionalDerivative fmi2SetRealInputDerivatives fmi2GetRealOutputDerivatives
fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus fmi2GetIntegerStatus
fmi2GetBooleanStatus fmi2GetStringStatus
""".split()

# What an FMU binary may need at run time: the C runtime and nothing else.
ALLOWED_LIBRARIES = {"libc", "libm", "libpthread", "libdl", "libgcc_s", "ld-linux-x86-64", "linux-vdso", "librt"}


def packaged_fmus():
    found = sorted(TEST_FMUS.glob("*.fmu")) + sorted(FMUS.glob("*.fmu"))
    assert found, f"no .fmu in {TEST_FMUS} or {FMUS}: run scripts/package --test-models"
    return found


@pytest.fixture(scope="module", params=[p.name for p in packaged_fmus()])
def extracted(request, tmp_path_factory):
    path = next(p for p in packaged_fmus() if p.name == request.param)
    out = tmp_path_factory.mktemp(path.stem)
    with zipfile.ZipFile(path) as z:
        z.extractall(out)
    return out, path.stem


def test_the_fmu_holds_the_standard_layout(extracted):
    folder, identifier = extracted
    assert (folder / "modelDescription.xml").is_file()
    assert (folder / "binaries" / "linux64" / f"{identifier}.so").is_file()
    assert (folder / "documentation" / "index.html").is_file()
    assert (folder / "resources").is_dir()


def test_all_34_functions_are_exported(extracted):
    folder, identifier = extracted
    so = folder / "binaries" / "linux64" / f"{identifier}.so"
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if " T " in line}
    missing = [f for f in FMI2_CS_FUNCTIONS if f not in exported]
    assert not missing, f"missing symbols: {missing}"
    assert len(FMI2_CS_FUNCTIONS) == 34


def test_runtime_dependencies_are_only_the_c_runtime(extracted):
    folder, identifier = extracted
    so = folder / "binaries" / "linux64" / f"{identifier}.so"
    out = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout
    libraries = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert libraries, out
    extra = [lib for lib in libraries if re.sub(r"\.so.*$", "", Path(lib).name) not in ALLOWED_LIBRARIES]
    assert not extra, f"unexpected runtime dependencies: {extra}\n{out}"


def test_valgrind_finds_no_leaks_or_invalid_accesses(tmp_path):
    valgrind = shutil.which("valgrind")
    assert valgrind, "valgrind is not installed (scripts/setup installs it)"
    runner = HOST_BIN / "fmi_run"
    assert runner.is_file(), f"{runner} missing: cargo build --release -p fmi_host"
    with zipfile.ZipFile(TEST_FMUS / "dahlquist.fmu") as z:
        z.extractall(tmp_path)
    result = subprocess.run(
        [valgrind, "--leak-check=full", "--errors-for-leak-kinds=definite,indirect,possible",
         "--error-exitcode=99", str(runner), str(tmp_path), "dahlquist", "300"],
        capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    assert "ERROR SUMMARY: 0 errors" in result.stderr, result.stderr[-4000:]
    assert "definitely lost: 0 bytes" in result.stderr or "All heap blocks were freed" in result.stderr
    # The run went through every round, including the FMU-state round trip.
    assert result.stdout.count("round ") == 3, result.stdout
