"""Calls that may not return, run in a child process bounded in time and memory."""

from __future__ import annotations

import json
import pathlib
import resource
import subprocess
import sys
import textwrap

import pytest

# The address space of a bounded run: a call that reads /dev/zero to its end fails there
# instead of taking the machine's memory.
BOUNDED_MEMORY = 4 << 30  # bytes


def run_bounded(unzipdir, body: str, timeout: float = 120.0, fmi2_description=None) -> dict:
    """Runs ``body`` in a new Python process where ``dut`` is a fresh Dut (logging on) of the
    extracted FMU in ``unzipdir`` and support.fmi's names are defined (with
    ``fmi2_description``, the FMI 2.0 FMU or its folder: ``unzipdir`` is its FMI 3.0 twin and
    ``dut`` a Dut3 speaking the FMI 2.0 value references); ``body`` puts what the test checks into
    the dict ``result`` (JSON values), which is returned. A process still running after
    ``timeout`` seconds is killed and the test fails: a call that does not return fails its
    test instead of hanging the run."""
    folder = str(unzipdir)
    script = textwrap.dedent(f"""\
        import json, sys
        sys.path.insert(0, {str(pathlib.Path(__file__).resolve().parents[1])!r})
        import fmpy
        from support.fmi import *
        from support.fmi3 import Dut3, ExtractedFmu3
        if {fmi2_description is None!r}:
            fmu = ExtractedFmu({folder!r}, fmpy.read_model_description({folder!r}))
            dut = Dut(fmu, logging_on=True)
        else:
            fmu = ExtractedFmu3({folder!r}, fmpy.read_model_description({str(fmi2_description)!r}),
                                fmpy.read_model_description({folder!r}))
            dut = Dut3(fmu, logging_on=True)
        result = {{}}
    """) + textwrap.dedent(body) + "\nprint(json.dumps(result))\n"

    def limit_memory():
        resource.setrlimit(resource.RLIMIT_AS, (BOUNDED_MEMORY, BOUNDED_MEMORY))

    try:
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=timeout, preexec_fn=limit_memory)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the calls did not return within {timeout} s:\n{textwrap.dedent(body)}", pytrace=False)
    assert done.returncode == 0, f"the bounded run failed ({done.returncode}):\n{done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


