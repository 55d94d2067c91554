"""FMU states: fmi2GetFMUstate / fmi2SetFMUstate / fmi2FreeFMUstate and the serialized form.

A continuation from a restored state must be bit-identical to the continuation without the
save (records compare the raw bytes of the doubles). Bad serialized bytes and FMUstate
pointers that are not the instance's own are refused with fmi2Error and a message, the
instance enters the error state, and a good state (or fmi2Reset) recovers.
"""

import ctypes as C
import random
import struct

import pytest

from support.fmi import ERROR, OK
from support.fmi3 import open_dut
from support.scenario import K, PHASES, run_actions, scenario_actions, step_time, X0
from support.states import build_state, parse_state, STATE_MAGIC, STATE_VERSION, STATES

# Every test runs against the FMI 2.0 FMU and its FMI 3.0 twin (conftest.pytest_generate_tests).
STANDARDS = ("fmi2", "fmi3")


def run_to(dut, fmu, phase):
    acts = scenario_actions(fmu)
    return run_actions(dut, acts[: PHASES[phase]]), acts[PHASES[phase] :]


@pytest.fixture(scope="module")
def good_bytes(fmu, shared_slave):
    """Serialized state of an instance in stepComplete (made on its own instance)."""
    d = open_dut(fmu, slave=shared_slave, name="state-source")
    run_to(d, fmu, "stepComplete")
    data = d.state_bytes()
    d.free()
    return data


# --------------------------------------------------------------------------------------
# Round trips


@pytest.mark.parametrize("phase", list(PHASES))
def test_get_set_state_continuation_is_bit_identical(dut, fmu, reference, phase):
    before, rest = run_to(dut, fmu, phase)
    saved = dut.saved()
    first = run_actions(dut, rest)
    assert before + first == reference.records
    # Back to the saved point twice: the same continuation each time, bit for bit.
    for _ in range(2):
        dut.must(dut.set_state(saved))
        assert run_actions(dut, rest) == first


def test_restore_at_every_step(dut, fmu):
    """Save at each communication point, run three steps, restore, run them again."""
    dut.must(dut.set_real(fmu.U, [float(i) for i in range(10)]))
    dut.must(dut.setup(0.0, None))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    h = 0.013

    def three(i):
        out = []
        for j in range(3):
            dut.must(dut.step((i + j) * h, h))
            out.append(dut.get_real_bytes(fmu.X)[1])
        return out

    for i in range(0, 30, 3):
        p = dut.saved()
        a = three(i)
        dut.must(dut.set_state(p))
        b = three(i)
        assert a == b
        dut.must(dut.free_state(p)[0])


def test_serialize_deserialize_round_trip_same_instance(dut, fmu, reference):
    before, rest = run_to(dut, fmu, "stepComplete")
    s, p = dut.get_state()
    dut.must(s)
    s, data = dut.serialize(p)
    dut.must(s)
    s2, n = dut.serialized_size(p)
    assert (s2, n) == (OK, len(data))

    run_actions(dut, rest[:3])  # move on, then come back through the bytes
    s, q = dut.deserialize(data)
    dut.must(s, "fmi2DeSerializeFMUstate")
    assert q and q != p
    dut.must(dut.set_state(q))
    assert before + run_actions(dut, rest) == reference.records
    # Serializing the deserialized state gives the same bytes.
    assert dut.serialize(q) == (OK, data)


@pytest.mark.parametrize("target_phase", ["instantiated", "stepComplete", "error", "terminated"])
def test_restore_into_another_instance(make_dut, fmu, reference, target_phase):
    """Bytes from instance A restored into a second instance B (fresh or elsewhere)."""
    a = make_dut(name="A")
    before, rest = run_to(a, fmu, "stepComplete")
    data = a.state_bytes()
    a.free()

    b = make_dut(name="B")
    if target_phase == "stepComplete":
        run_actions(b, scenario_actions(fmu))
    elif target_phase == "error":
        assert b.set_real([fmu.K], [-1.0]) == ERROR
    elif target_phase == "terminated":
        run_actions(b, scenario_actions(fmu))
        b.must(b.terminate())
    assert b.core()[0] == target_phase

    s, q = b.deserialize(data)
    b.must(s, "fmi2DeSerializeFMUstate")
    b.must(b.set_state(q))
    assert b.core()[0] == "stepComplete"
    assert before + run_actions(b, rest) == reference.records


def test_serialized_form(dut, fmu):
    run_to(dut, fmu, "stepComplete")
    data = dut.state_bytes()
    parts = parse_state(data)
    assert parts.magic == STATE_MAGIC
    assert parts.version == STATE_VERSION
    assert parts.guid == fmu.guid.encode()
    assert build_state(parts.guid, parts.payload) == data, "CRC-32 of the header and payload"
    assert STATES[parts.payload[0]] == "stepComplete"
    (t,) = struct.unpack_from("<d", parts.payload, 1)
    assert t == pytest.approx(step_time(4), rel=1e-15)


def test_get_state_reuses_the_given_slot(dut, fmu, reference):
    before, rest = run_to(dut, fmu, "stepComplete")
    p = dut.saved()
    run_actions(dut, rest[:3])
    mid = dut.core()
    s, q = dut.get_state(p)  # overwrite p with the current state
    dut.must(s)
    assert q == p
    run_actions(dut, rest[3:])
    dut.must(dut.set_state(p))
    assert dut.core() == mid


def test_deserialize_into_own_slot(dut, fmu, good_bytes):
    run_to(dut, fmu, "initializationMode")
    p = dut.saved()
    s, q = dut.deserialize(good_bytes, slot=p)
    dut.must(s)
    assert q == p
    dut.must(dut.set_state(p))
    assert dut.state_bytes() == good_bytes


def test_free_state(dut, fmu):
    run_to(dut, fmu, "stepComplete")
    p = dut.saved()
    s, after = dut.free_state(p)
    assert (s, after) == (OK, None), "fmi2FreeFMUstate sets *FMUstate to NULL"
    assert dut.free_state(None) == (OK, None), "freeing a NULL state does nothing"
    assert dut.core()[0] == "stepComplete"


def test_states_stay_valid_across_reset(dut, fmu, reference):
    before, rest = run_to(dut, fmu, "stepComplete")
    p = dut.saved()
    dut.must(dut.reset())
    assert dut.core()[0] == "instantiated"
    dut.must(dut.set_state(p))
    assert before + run_actions(dut, rest) == reference.records


def test_state_saved_in_initialization_mode_keeps_pending_output_update(dut, fmu):
    """In initialization mode x = x0 is recomputed before the next fmi2Get* after a set.
    A state saved between the set and the get must, once restored, give the same outputs as
    the instance would have given without the save/restore."""
    dut.must(dut.setup(0.0, None))
    dut.must(dut.enter_init())
    dut.must(dut.set_real([fmu.X0[0]], [5.0]))
    p = dut.saved()
    assert dut.get_real([fmu.X[0]]) == (OK, [5.0])  # without the restore
    dut.must(dut.set_state(p))
    assert dut.get_real([fmu.X[0]]) == (OK, [5.0]), (
        "after fmi2SetFMUstate of a state saved in initialization mode, the output x[1] "
        "no longer reflects x0[1] set before the save"
    )


def test_state_saved_in_initialization_mode_restored_by_bytes(make_dut, fmu):
    """Same as above, through serialize / deserialize into a fresh instance."""
    a = make_dut(name="A")
    a.must(a.setup(0.0, None))
    a.must(a.enter_init())
    a.must(a.set_real([fmu.X0[1]], [-9.0]))
    data = a.state_bytes()
    b = make_dut(name="B")
    s, q = b.deserialize(data)
    b.must(s)
    b.must(b.set_state(q))
    assert b.get_real([fmu.X[1]]) == (OK, [-9.0])
    assert a.get_real([fmu.X[1]]) == (OK, [-9.0])


# --------------------------------------------------------------------------------------
# FMUstate pointers that are not the instance's own


def test_set_state_of_another_instance(refused, make_dut, fmu):
    other = make_dut(name="other")
    run_to(other, fmu, "stepComplete")
    foreign = other.saved()

    refused("stepComplete", lambda d: d.set_state(foreign), "fmi2SetFMUstate", "not an FMU state of this instance")
    # The owner can still use it.
    other.must(other.set_state(foreign))


@pytest.mark.parametrize("pointer", [0, 0xDEADBEEF, 8], ids=["NULL", "garbage", "small"])
def test_set_state_bad_pointer(refused, pointer):
    refused(
        "stepComplete",
        lambda d: d.set_state(pointer or None),
        "fmi2SetFMUstate",
        "FMUstate",
        "not an FMU state of this instance",
    )


def test_set_state_after_free(refused):
    def bad(d):
        p = d.saved()
        d.must(d.free_state(p)[0])
        return d.set_state(p)

    refused("stepComplete", bad, "fmi2SetFMUstate", "not an FMU state of this instance")


def test_free_state_of_another_instance(refused, make_dut, fmu):
    other = make_dut(name="other")
    foreign = other.saved()
    refused("stepComplete", lambda d: d.free_state(foreign)[0], "fmi2FreeFMUstate", "not an FMU state of this instance")
    assert other.free_state(foreign) == (OK, None)


def test_serialize_state_of_another_instance(refused, make_dut, fmu):
    other = make_dut(name="other")
    foreign = other.saved()
    refused(
        "stepComplete",
        lambda d: d.serialized_size(foreign)[0],
        "fmi2SerializedFMUstateSize",
        "not an FMU state of this instance",
    )


def test_get_state_into_foreign_slot(refused, make_dut, fmu):
    other = make_dut(name="other")
    foreign = other.saved()
    refused("stepComplete", lambda d: d.get_state(foreign)[0], "fmi2GetFMUstate", "neither NULL nor")


# --------------------------------------------------------------------------------------
# Bad serialized bytes


def _flip_middle(b):
    i = len(b) // 2
    return b[:i] + bytes([b[i] ^ 0x10]) + b[i + 1 :]


def _foreign_guid(b, recompute_crc):
    parts = parse_state(b)
    g = bytearray(parts.guid)
    pos = 5  # a hex digit inside the GUID
    g[pos] = ord("0") if g[pos] != ord("0") else ord("1")
    if recompute_crc:
        return build_state(bytes(g), parts.payload)
    return b[: parts.guid_offset] + bytes(g) + b[parts.guid_offset + len(g) :]


def _rebuilt(**kw):
    def make(b):
        parts = parse_state(b)
        return build_state(kw.get("guid", parts.guid), kw.get("payload", parts.payload), kw.get("version", STATE_VERSION), kw.get("magic", STATE_MAGIC))

    return make


BAD_BYTES = {
    "flipped-middle-byte": (_flip_middle, ["checksum mismatch"]),
    "flipped-last-byte": (lambda b: b[:-1] + bytes([b[-1] ^ 1]), ["checksum mismatch"]),
    "truncated-by-one": (lambda b: b[:-1], ["truncated"]),
    "truncated-half": (lambda b: b[: len(b) // 2], ["truncated"]),
    "header-only": (lambda b: b[:10], ["truncated"]),
    "empty": (lambda b: b"", ["0 bytes", "truncated"]),
    "trailing-byte": (lambda b: b + b"\0", ["unexpected bytes after the checksum"]),
    "foreign-guid": (lambda b: _foreign_guid(b, False), ["GUID"]),
    "foreign-guid-valid-crc": (lambda b: _foreign_guid(b, True), ["GUID"]),
    "other-guid-length": (_rebuilt(guid=b"{another-fmu}"), ["GUID", "{another-fmu}"]),
    "wrong-magic": (lambda b: b"XXFMUST\0" + b[8:], ["magic"]),
    "future-version": (_rebuilt(version=STATE_VERSION + 1), [f"format version {STATE_VERSION + 1}"]),
    "payload-does-not-decode": (_rebuilt(payload=b"\x02\x00"), ["does not decode"]),
    "bad-state-variant": (lambda b: _rebuilt(payload=b"\x09" + parse_state(b).payload[1:])(b), ["does not decode"]),
    "random-garbage": (lambda b: random.Random(1).randbytes(len(b)), ["magic"]),
    "garbage-after-magic": (lambda b: STATE_MAGIC + random.Random(2).randbytes(len(b) - 8), []),
}


@pytest.mark.parametrize("kind", list(BAD_BYTES))
def test_deserialize_bad_bytes(refused, good_bytes, kind):
    mutate, fragments = BAD_BYTES[kind]
    bad = mutate(good_bytes)
    assert bad != good_bytes

    def call(d):
        s, p = d.deserialize(bad)
        assert p is None, "a refused fmi2DeSerializeFMUstate must not hand out a state"
        return s

    refused("stepComplete", call, "fmi2DeSerializeFMUstate", f"refused {len(bad)} bytes", *fragments)


def test_deserialize_every_truncation_and_every_flipped_byte(dut, fmu, reference, good_bytes):
    """Exhaustive: each prefix and each single-byte corruption is refused; afterwards a good
    state still restores and continues bit-identically."""
    before, rest = run_to(dut, fmu, "stepComplete")
    saved = dut.saved()
    candidates = [good_bytes[:n] for n in range(len(good_bytes))]
    for i in range(len(good_bytes)):
        for mask in (0x01, 0x80):
            b = bytearray(good_bytes)
            b[i] ^= mask
            candidates.append(bytes(b))
    for bad in candidates:
        mark = dut.mark()
        s, p = dut.deserialize(bad)
        assert (s, p) == (ERROR, None), f"accepted {len(bad)} bad bytes"
        dut.assert_logged(mark, ERROR, "fmi2DeSerializeFMUstate")
    assert dut.core()[0] == "error"
    dut.must(dut.set_state(saved))
    assert before + run_actions(dut, rest) == reference.records


def test_deserialize_null_buffer_with_size(refused):
    refused(
        "stepComplete",
        lambda d: d.call("fmi2DeSerializeFMUstate", None, 100, C.byref(C.c_void_p())),
        "fmi2DeSerializeFMUstate",
        "serializedState is NULL",
    )


def test_deserialize_null_out_pointer(refused, good_bytes):
    buf = C.create_string_buffer(good_bytes, len(good_bytes))
    refused(
        "stepComplete",
        lambda d: d.call("fmi2DeSerializeFMUstate", buf, len(good_bytes), None),
        "fmi2DeSerializeFMUstate",
        "FMUstate is NULL",
    )


def test_good_state_continues_after_refusals(dut, fmu, reference, good_bytes):
    """Refused bytes, then the good bytes into a new state: continuation equals reference."""
    before, rest = run_to(dut, fmu, "stepComplete")
    for mutate, _ in BAD_BYTES.values():
        assert dut.deserialize(mutate(good_bytes))[0] == ERROR
    s, p = dut.deserialize(good_bytes)
    dut.must(s, "fmi2DeSerializeFMUstate of good bytes in the error state")
    dut.must(dut.set_state(p))
    assert before + run_actions(dut, rest) == reference.records


def test_x0_is_part_of_the_state(dut, fmu):
    """Sanity check that the state holds parameters: restoring undoes a change of x0."""
    acts = scenario_actions(fmu)
    run_actions(dut, acts[:1])
    p = dut.saved()
    dut.must(dut.set_real([fmu.X0[0]], [123.0]))
    dut.must(dut.set_state(p))
    run_actions(dut, acts[1:4])
    assert dut.get_real([fmu.X0[0], fmu.X[0]]) == (OK, [X0[0], X0[0]])


def test_deserialize_refuses_a_parameter_outside_its_range(refused, good_bytes):
    """Bytes with a valid checksum whose decay rate k is negative: not a state the setters
    could have produced (k must be positive), so the layer refuses them."""
    parts = parse_state(good_bytes)
    k_bytes = struct.pack("<d", K)
    at = parts.payload.find(k_bytes)
    assert at > 0, "the decay rate's bytes are in the payload"
    payload = parts.payload[:at] + struct.pack("<d", -1.0) + parts.payload[at + 8 :]
    bad = build_state(parts.guid, payload)

    def call(d):
        s, p = d.deserialize(bad)
        assert p is None
        return s

    refused("stepComplete", call, "fmi2DeSerializeFMUstate", "'k' in the state", "must be positive")
