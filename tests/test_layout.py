"""The rule the layout shows (issue 13): the libraries under crates/ are plain Rust and never
depend on the FMI layer, the modelDescription writer, the packager or an FMU, so the physics
can be used, tested and read without FMI. Checked on cargo's own view of the workspace."""

import json
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FMI_SIDE = ("fmi", "fmus")


def workspace() -> list[dict]:
    out = subprocess.run(["cargo", "metadata", "--format-version", "1", "--no-deps", "--offline"],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return json.loads(out)["packages"]


def folder(package: dict) -> Path:
    return Path(package["manifest_path"]).parent.relative_to(ROOT)


def test_no_library_depends_on_the_fmi_side():
    packages = workspace()
    side = {p["name"]: folder(p) for p in packages}
    libraries = [p for p in packages if folder(p).parts[0] == "crates"]
    assert {p["name"] for p in libraries} >= {"arm", "multibody", "rigid_arm", "dob", "rbf_bp",
                                               "adaptive_control"}
    offending = []
    for p in libraries:
        for d in p["dependencies"]:
            where = side.get(d["name"])
            if where is not None and where.parts[0] in FMI_SIDE:
                offending.append(f"{p['name']} -> {d['name']} ({where}, {d['kind'] or 'normal'})")
    assert not offending, f"libraries depending on the FMI side: {offending}"


def test_every_workspace_crate_is_in_its_place():
    """fmi/ holds the layer, the writer and the packager; fmus/<name>/ a model crate and its
    cdylib (fmus/<name>/fmu); crates/ the libraries; tools/ the importer, trainer, probes."""
    for p in workspace():
        top = folder(p).parts[0]
        assert top in ("fmi", "crates", "fmus", "tools"), f"{p['name']} lives in {folder(p)}"
        if top == "fmus":
            kinds = {k for t in p["targets"] for k in t["kind"]}
            is_cdylib = "cdylib" in kinds
            assert is_cdylib == (folder(p).name == "fmu"), f"{p['name']}: {folder(p)}, {kinds}"
