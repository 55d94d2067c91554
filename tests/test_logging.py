"""The logger: every message goes through the format "%s" (so '%' in messages, instance
names or echoed values is printed, never interpreted), errors are always reported, other
categories only when switched on, and fmi2Reset restores the settings of fmi2Instantiate."""

import pytest

from support.fmi import DISCARD, ERROR, OK
from support.scenario import K, run_actions, scenario_actions

INFO = f"initialized with k = {K} 1/s, integrator exact"
PERCENTS = "%s%s%n%d%x%p%999999999s%"


def _run(d, fmu):
    return run_actions(d, scenario_actions(fmu))


def _info(d, mark=0):
    return [r for r in d.log[mark:] if r.status == OK]


# --------------------------------------------------------------------------------------
# The format


def test_every_message_is_passed_as_percent_s(make_dut, fmu):
    """With a raw callback that sees the format and the first variadic argument: every
    message (error, discard, info, and fmi2Instantiate's) uses the format "%s"."""
    d = make_dut(logger="raw", logging_on=True)
    assert d.instantiated
    assert d.set_string([fmu.INTEGRATOR], [PERCENTS]) == ERROR  # error (echoes the value)
    d.must(d.reset())
    _run(d, fmu)  # info at fmi2ExitInitializationMode
    d.must(d.set_real([fmu.X_MAX], [1e-9]))
    assert d.step(0.6, 0.05) == DISCARD  # discard
    bad = make_dut(logger="raw", guid="{not-the-guid}")  # fmi2Instantiate's error
    assert not bad.instantiated

    records = d.log + bad.log
    statuses = {r.status for r in records}
    assert {OK, DISCARD, ERROR} <= statuses, records
    for r in records:
        assert r.format == b"%s", f"message logged with format {r.format!r}"
        assert r.argument is not None
    assert any(PERCENTS.encode() in r.argument for r in d.log)
    assert any(INFO.encode() == r.argument for r in d.log)
    assert any(b"{not-the-guid}" in r.argument for r in bad.log)


def test_percent_sequences_in_echoed_value_are_printed_literally(make_dut, fmu):
    """Through fmpy's native proxy, which really runs vsnprintf(format, args): had the FMU
    passed the message as the format, %n would write through a garbage pointer."""
    d = make_dut()
    assert d.set_string([fmu.INTEGRATOR], [PERCENTS]) == ERROR
    rec = d.assert_logged(0, ERROR, "fmi2SetString", "'integrator'")
    assert f"'{PERCENTS}' is not one of" in rec.message
    d.must(d.reset())
    assert _run(d, fmu)  # the instance is fine afterwards


def test_very_long_echoed_value(make_dut, fmu):
    long_value = ("%n" * 50_000) + "end"
    d = make_dut(logger="raw")
    assert d.set_string([fmu.INTEGRATOR], [long_value]) == ERROR
    (rec,) = [r for r in d.log if r.status == ERROR]
    assert long_value.encode() in rec.argument


def test_percent_in_instance_name(make_dut, fmu):
    name = "inst %s%n%d 100%"
    d = make_dut(name=name)
    assert d.instantiated, d.messages()
    assert d.set_real([fmu.K], [-1.0]) == ERROR
    (rec,) = d.log
    assert rec.instance == name, "instanceName is passed to the logger unchanged"
    assert "'k'" in rec.message

    bad = make_dut(name=name, guid="{x}")
    assert not bad.instantiated
    assert bad.log and all(r.instance == name for r in bad.log)


def test_percent_in_resource_path(make_dut, tmp_path):
    folder = tmp_path / "%s%n%d"
    folder.mkdir()
    d = make_dut(resource_uri=folder.as_uri())  # as_uri encodes '%' as %25
    assert not d.instantiated
    d.assert_logged(0, ERROR, "fmi2Instantiate", str(folder / "default_decay_rate.txt"))


def test_non_utf8_instance_name(make_dut):
    d = make_dut(name=b"caf\xe9")
    assert not d.instantiated
    d.assert_logged(0, ERROR, "fmi2Instantiate", "instanceName", "UTF-8")


# --------------------------------------------------------------------------------------
# Which messages are sent


def test_errors_are_logged_with_logging_off(make_dut, fmu):
    d = make_dut(logging_on=False)
    _run(d, fmu)
    assert d.log == [], "a successful run with logging off logs nothing"
    assert d.set_real([fmu.U[0]], [float("nan")]) == ERROR
    (rec,) = d.log
    assert (rec.status, rec.category) == (ERROR, "logStatusError")
    assert "fmi2SetReal" in rec.message and "'u[1]'" in rec.message
    # Illegal call sequences are errors too.
    assert d.step(0.0, 0.1) == ERROR
    assert d.log[-1].category == "logStatusError" and "illegal call sequence" in d.log[-1].message


def test_info_with_logging_on(make_dut, fmu):
    d = make_dut(logging_on=True)
    _run(d, fmu)
    info = _info(d)
    assert [r.message for r in info] == [INFO]
    assert info[0].category == "logEvents"


@pytest.mark.parametrize(
    "categories, expected",
    [
        (["logEvents"], True),
        (["logAll"], True),
        ([], True),  # no categories: all of them
        (["logStatusError"], False),
        (["logStatusWarning", "logStatusDiscard"], False),
    ],
)
def test_set_debug_logging_on(make_dut, fmu, categories, expected):
    d = make_dut(logging_on=False)
    d.must(d.set_debug_logging(True, categories))
    _run(d, fmu)
    assert bool(_info(d)) == expected, d.messages()


# loggingOn = true switches every category on except logAll, so switching off logEvents
# alone silences the information messages.
@pytest.mark.parametrize("categories", [[], ["logEvents"], ["logEvents", "logAll"]])
def test_set_debug_logging_off(make_dut, fmu, categories):
    d = make_dut(logging_on=True)
    d.must(d.set_debug_logging(False, categories))
    _run(d, fmu)
    assert _info(d) == []
    # Switching everything off keeps errors.
    assert d.set_real([fmu.K], [2.0]) == ERROR
    assert d.log[-1].status == ERROR


def test_refused_set_debug_logging_changes_no_category(make_dut, fmu):
    """An unknown name refuses the whole call: logEvents, listed first, is not switched on.
    (Recovery through fmi2SetFMUstate, which does not touch logging; fmi2Reset would.)"""
    d = make_dut(logging_on=False)
    acts = scenario_actions(fmu)
    run_actions(d, acts[:4])
    saved = d.saved()
    assert d.set_debug_logging(True, ["logEvents", "logBogus"]) == ERROR
    d.assert_logged(0, ERROR, "fmi2SetDebugLogging", "'logBogus'")
    d.must(d.set_state(saved))
    run_actions(d, acts[4:])
    assert _info(d) == [], "logEvents was switched on by a refused call"


def test_discard_message_category(make_dut, fmu):
    d = make_dut(logging_on=True)
    run_actions(d, scenario_actions(fmu)[:5])
    d.must(d.set_real([fmu.X_MAX], [1e-6]))
    mark = d.mark()
    assert d.step(0.0, 0.05) == DISCARD
    (rec,) = d.since(mark)
    assert (rec.status, rec.category) == (DISCARD, "logStatusDiscard")
    assert "fmi2DoStep" in rec.message


def test_error_messages_name_their_category(make_dut, fmu):
    d = make_dut(logging_on=True)
    assert d.get_real([fmu.X[0]])[0] == ERROR
    assert d.set_real([fmu.K], [-2.0]) == ERROR
    errors = [r for r in d.log if r.status == ERROR]
    assert len(errors) == 2 and all(r.category == "logStatusError" for r in errors)


# --------------------------------------------------------------------------------------
# Logging settings across fmi2Reset and fmi2SetFMUstate


def test_reset_restores_logging_off(make_dut, fmu):
    d = make_dut(logging_on=False)
    d.must(d.set_debug_logging(True, ["logEvents"]))
    d.must(d.reset())
    _run(d, fmu)
    assert _info(d) == []


def test_reset_restores_logging_on(make_dut, fmu):
    d = make_dut(logging_on=True)
    d.must(d.set_debug_logging(False))
    d.must(d.reset())
    _run(d, fmu)
    assert [r.message for r in _info(d)] == [INFO]


def test_fmu_state_does_not_carry_logging_settings(make_dut, fmu):
    """Logging belongs to the master: restoring a state saved with logging off keeps it on."""
    d = make_dut(logging_on=False)
    acts = scenario_actions(fmu)
    run_actions(d, acts[:4])
    p = d.saved()
    d.must(d.set_debug_logging(True, ["logEvents"]))
    d.must(d.set_state(p))
    run_actions(d, acts[4:])
    assert [r.message for r in _info(d)] == [INFO]
