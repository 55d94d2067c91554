"""fmuResourceLocation: the FMU reads resources/default_decay_rate.txt from the folder the
URI names, in the forms masters send, from paths with spaces and non-ASCII characters."""

import math
import pathlib
import re
import shutil
import urllib.parse

import pytest

from support.fmi import ERROR, Fmu, OK

AWKWARD = [
    "dir with spaces/ünïcødé 模型",
    "100% #1 [x] & y+z=;'q'",
    "tab\tand~tilde/ça va?",
]


def copy_fmu(extracted, model_description, base: pathlib.Path, relative: str) -> Fmu:
    target = base / relative
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copytree(extracted, target)
    return Fmu(target, model_description)


def uri_forms(resources: pathlib.Path):
    p = str(resources)
    q = urllib.parse.quote(p)
    return {
        "pathlib.as_uri": resources.as_uri(),
        "file:///percent-encoded": "file://" + q,
        "file:/percent-encoded": "file:" + q,
        "file://localhost/percent-encoded": "file://localhost" + q,
        "file://LOCALHOST/percent-encoded": "file://LOCALHOST" + q,
        "trailing-slash": "file://" + q + "/",
        "lowercase-hex-escapes": "file://" + re.sub(r"%[0-9A-F]{2}", lambda m: m.group(0).lower(), q),
        "unreserved-also-encoded": "file://" + "".join(
            c if c == "/" else "".join(f"%{b:02X}" for b in c.encode()) for c in p
        ),
    }


def k_of(d, fmu):
    d.must(d.setup(0.0, None))
    d.must(d.enter_init())
    s, (k,) = d.get_real([fmu.K])
    d.must(s)
    return k


def rate_in(folder: pathlib.Path) -> float:
    return float((folder / "default_decay_rate.txt").read_text().strip())


@pytest.fixture(scope="module")
def awkward_copies(extracted, model_description, tmp_path_factory):
    base = tmp_path_factory.mktemp("awkward")
    return [copy_fmu(extracted, model_description, base, rel) for rel in AWKWARD]


@pytest.mark.parametrize("form", list(uri_forms(pathlib.Path("/x"))))
@pytest.mark.parametrize("which", range(len(AWKWARD)), ids=[a.split("/")[0][:12] for a in AWKWARD])
def test_resource_uri_forms(make_dut, awkward_copies, which, form):
    copy = awkward_copies[which]
    uri = uri_forms(copy.resources)[form]
    d = make_dut(fmu=copy, slave=copy.slave(), resource_uri=uri)
    assert d.instantiated, f"{uri!r} refused:\n{d.messages()}"
    assert k_of(d, copy) == rate_in(copy.resources)


def test_unencoded_path_is_accepted(make_dut, awkward_copies):
    """Some masters send the path as it is; without '%' in the path it is unambiguous."""
    copy = awkward_copies[0]
    d = make_dut(fmu=copy, slave=copy.slave(), resource_uri="file://" + str(copy.resources))
    assert d.instantiated, d.messages()
    assert k_of(d, copy) == rate_in(copy.resources)


def test_library_and_resources_from_an_awkward_folder_simulate(make_dut, awkward_copies):
    copy = awkward_copies[0]
    d = make_dut(fmu=copy, slave=copy.slave())
    k = k_of(d, copy)
    d.must(d.exit_init())
    d.must(d.step(0.0, 0.5))
    s, x = d.get_real(copy.X)
    assert s == OK
    for i in range(10):
        assert x[i] == pytest.approx((i + 1) * math.exp(-k * 0.5), rel=1e-14)


@pytest.fixture
def editable_copy(extracted, model_description, tmp_path):
    return copy_fmu(extracted, model_description, tmp_path, "edited ünï/fmu")


@pytest.mark.parametrize("text, expected", [("2.5", 2.5), ("  0.125\n", 0.125), ("1e-3\r\n", 1e-3)])
def test_the_rate_file_is_read(make_dut, editable_copy, text, expected):
    (editable_copy.resources / "default_decay_rate.txt").write_text(text)
    d = make_dut(fmu=editable_copy, slave=editable_copy.slave())
    assert d.instantiated, d.messages()
    assert k_of(d, editable_copy) == expected
    d.must(d.exit_init())
    d.must(d.step(0.0, 1.0))
    s, (x1,) = d.get_real([editable_copy.X[0]])
    assert x1 == pytest.approx(math.exp(-expected), rel=1e-14)
    # fmi2Reset goes back to the start value read at instantiation.
    d.must(d.reset())
    assert k_of(d, editable_copy) == expected


def test_resource_file_is_read_at_instantiation_only(make_dut, editable_copy):
    rate = editable_copy.resources / "default_decay_rate.txt"
    rate.write_text("2.5")
    d = make_dut(fmu=editable_copy, slave=editable_copy.slave())
    rate.write_text("7.0")
    d.must(d.reset())
    assert k_of(d, editable_copy) == 2.5


def test_missing_rate_file(make_dut, editable_copy):
    path = editable_copy.resources / "default_decay_rate.txt"
    path.unlink()
    d = make_dut(fmu=editable_copy, slave=editable_copy.slave())
    assert not d.instantiated
    rec = d.assert_logged(0, ERROR, "fmi2Instantiate", "cannot read")
    assert str(path) in rec.message, rec.message


def test_resource_location_is_a_file_not_a_folder(make_dut, editable_copy):
    path = editable_copy.resources / "default_decay_rate.txt"
    d = make_dut(fmu=editable_copy, slave=editable_copy.slave(), resource_uri=path.as_uri())
    assert not d.instantiated
    d.assert_logged(0, ERROR, "fmi2Instantiate", "default_decay_rate.txt")


def test_missing_folder(make_dut, editable_copy):
    shutil.rmtree(editable_copy.resources)
    d = make_dut(fmu=editable_copy, slave=editable_copy.slave())
    assert not d.instantiated
    d.assert_logged(0, ERROR, "fmi2Instantiate", str(editable_copy.resources / "default_decay_rate.txt"))


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("abc", "'abc' is not a number"),
        ("", "is not a number"),
        ("1.5 1/s", "is not a number"),
        ("-1", "must be positive"),
        ("0", "must be positive"),
        ("nan", "must be positive"),
        ("inf", "must be positive"),
    ],
)
def test_bad_rate_file_content(make_dut, editable_copy, text, fragment):
    path = editable_copy.resources / "default_decay_rate.txt"
    path.write_text(text)
    d = make_dut(fmu=editable_copy, slave=editable_copy.slave())
    assert not d.instantiated
    rec = d.assert_logged(0, ERROR, "fmi2Instantiate", fragment)
    assert str(path) in rec.message


def test_percent_encoded_percent_sign(make_dut, extracted, model_description, tmp_path):
    """A literal '%' in the folder name must be sent as %25 and is decoded once."""
    copy = copy_fmu(extracted, model_description, tmp_path, "50%25 literally")  # folder name contains "%25"
    d = make_dut(fmu=copy, slave=copy.slave(), resource_uri=copy.resources.as_uri())
    assert d.instantiated, d.messages()
    assert k_of(d, copy) == rate_in(copy.resources)
