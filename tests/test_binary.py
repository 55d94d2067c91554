"""Checks on the shared libraries inside the packaged FMUs: the exported C API, the runtime
dependencies, and a valgrind run of a short simulation through the C API."""

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import pytest
from support.paths import FMUS, HOST_BIN, TEST_FMUS

# The valgrind run goes through FMI 2.0 (fmi_run) and FMI 3.0 (support/fmi3_run.c), the
# only test here that takes ``standard`` (conftest.pytest_generate_tests).
STANDARDS = ("fmi2", "fmi3")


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


def fmi3_runner(folder: Path) -> list[str]:
    """The command of support/fmi3_run.c, compiled into ``folder``, for the test model's FMI 3.0
    twin (its arguments after the FMU folder: identifier, steps, token, vr of u, vr of x, size)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "no C compiler for tests/support/fmi3_run.c"
    exe = folder / "fmi3_run"
    subprocess.run([cc, "-std=c11", "-Wall", "-Werror", "-g", "-O1", "-o", str(exe),
                    str(Path(__file__).parent / "support" / "fmi3_run.c"), "-ldl"], check=True)
    md = fmpy.read_model_description(str(TEST_FMUS / "fmi3" / "dahlquist.fmu"))
    vr = {v.name: v for v in md.modelVariables}
    size = int(vr["x"].dimensions[0].start)
    assert size == int(vr["u"].dimensions[0].start)
    return [str(exe), "dahlquist", "300", md.instantiationToken, str(vr["u"].valueReference),
            str(vr["x"].valueReference), str(size)]


def test_valgrind_finds_no_leaks_or_invalid_accesses(tmp_path, standard):
    valgrind = shutil.which("valgrind")
    assert valgrind, "valgrind is not installed (scripts/setup installs it)"
    fmu = tmp_path / "fmu"
    if standard == "fmi3":
        exe, *rest = fmi3_runner(tmp_path)
        command, fmu_file = [exe, str(fmu), *rest], TEST_FMUS / "fmi3" / "dahlquist.fmu"
    else:
        runner = HOST_BIN / "fmi_run"
        assert runner.is_file(), f"{runner} missing: cargo build --release -p fmi_host"
        command, fmu_file = [str(runner), str(fmu), "dahlquist", "300"], TEST_FMUS / "dahlquist.fmu"
    with zipfile.ZipFile(fmu_file) as z:
        z.extractall(fmu)
    result = subprocess.run(
        [valgrind, "--leak-check=full", "--errors-for-leak-kinds=definite,indirect,possible",
         "--error-exitcode=99", *command],
        capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    assert "ERROR SUMMARY: 0 errors" in result.stderr, result.stderr[-4000:]
    assert "definitely lost: 0 bytes" in result.stderr or "All heap blocks were freed" in result.stderr
    # The run went through every round, including the FMU-state round trip.
    assert result.stdout.count("round ") == 3, result.stdout
