"""No memory grows with repeated instantiate/free, FMU-state and step cycles.

Method: run a cycle ``WARMUP`` times (allocator pools and caches reach their steady size),
read VmRSS from /proc/self/status, run it ``n`` more times, read VmRSS again; before each
reading ``malloc_trim(0)`` returns free heap pages to the system, so the difference is
memory that is still allocated. The calls go
straight to the C functions of one loaded library with argument buffers made once, so
Python itself allocates nothing that survives an iteration.

Choice of the bound: measured on this model, RSS does not move at all over thousands of
instantiate/free cycles (0 kB: the steady state reuses the same heap pages), one instance
costs about 18 kB and one FMU state about 0.2 kB. ``BOUND_KB`` = 256 kB (64 pages) leaves
room for a few pages of allocator noise, while a leak of 1 kB per instantiate/free cycle
would add 800 kB over the 800 measured cycles, three times the bound; any leak of more
than ~330 bytes per instance is caught, and a leaked instance (18 kB) is caught 60 times
over. The state cycles run 10,000 times so that even leaking one whole FMU state (~200 B)
per cycle (~2 MB) exceeds the bound. ``test_measurement_detects_a_1kB_leak`` is the positive
control: the same loop with a deliberate 1 kB C-heap leak per cycle must exceed the bound,
so the measurement cannot silently pass everything.
"""

import ctypes as C

import pytest

from support.fmi import make_callbacks, OK

BOUND_KB = 256
WARMUP = 200
CYCLES = 1000  # instantiate/free: rss(after cycle 1000) - rss(after cycle 200)
STATE_CYCLES = 10_000

_libc = C.CDLL(None)
_libc.malloc.restype = C.c_void_p
_libc.malloc.argtypes = [C.c_size_t]
_libc.free.argtypes = [C.c_void_p]


_libc.malloc_trim.argtypes = [C.c_size_t]
_libc.malloc_trim.restype = C.c_int


def rss_kb() -> int:
    """Resident set size after handing free heap pages back to the system, so that only
    live memory counts (else a leak could hide in free memory already resident from
    earlier tests, and the positive control would not see its own leak)."""
    _libc.malloc_trim(0)
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def growth_kb(cycle, total=CYCLES, warmup=WARMUP) -> int:
    for _ in range(warmup):
        cycle()
    start = rss_kb()
    for _ in range(total - warmup):
        cycle()
    return rss_kb() - start


class Raw:
    """Argument buffers made once; the FMI calls of one library."""

    def __init__(self, fmu, slave, logging_on=False):
        self.f = slave._functions
        self.fmu = fmu
        # An environment id with no sink: messages pass through the proxy and the Python
        # callback, and are dropped there (no Python object survives).
        self.callbacks = make_callbacks(env_id=0)
        self.name = b"mem"
        self.guid = fmu.guid.encode()
        self.bad_guid = b"{00000000-0000-0000-0000-000000000000}"
        self.res = fmu.resources.as_uri().encode()
        self.logging_on = 1 if logging_on else 0
        self.xs = (C.c_uint * 10)(*fmu.X)
        self.out = (C.c_double * 10)()
        self.svr = (C.c_uint * 1)(fmu.INTEGRATOR)
        self.sout = (C.c_char_p * 1)()
        self.state = C.c_void_p()
        self.size = C.c_size_t()

    def instantiate(self, guid=None):
        return self.f["fmi2Instantiate"](
            self.name, 1, guid or self.guid, self.res, C.byref(self.callbacks), 0, self.logging_on
        )

    def started(self):
        c = self.instantiate()
        assert c
        assert self.f["fmi2SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert self.f["fmi2EnterInitializationMode"](c) == OK
        assert self.f["fmi2ExitInitializationMode"](c) == OK
        return c


@pytest.fixture
def raw(fmu, shared_slave):
    return Raw(fmu, shared_slave)


def assert_no_growth(kb, what):
    print(f"{what}: {kb} kB")
    assert kb < BOUND_KB, f"RSS grew by {kb} kB over the measured {what} cycles (bound {BOUND_KB} kB)"


def test_instantiate_free_cycles(raw):
    def cycle():
        c = raw.instantiate()
        assert c
        raw.f["fmi2FreeInstance"](c)

    assert_no_growth(growth_kb(cycle), "instantiate/free")


def test_full_run_cycles(raw, fmu):
    """instantiate, initialize, step, read, get a string, take states, free (states not freed
    by the master: fmi2FreeInstance must release them)."""

    def cycle():
        c = raw.started()
        for i in range(5):
            assert raw.f["fmi2DoStep"](c, i * 0.1, 0.1, 1) == OK
            assert raw.f["fmi2GetReal"](c, raw.xs, 10, raw.out) == OK
            assert raw.f["fmi2GetString"](c, raw.svr, 1, raw.sout) == OK
        for _ in range(3):
            s = C.c_void_p()
            assert raw.f["fmi2GetFMUstate"](c, C.byref(s)) == OK
        raw.f["fmi2FreeInstance"](c)

    assert_no_growth(growth_kb(cycle), "instantiate/run/free")


def test_refused_instantiation_cycles(fmu, shared_slave):
    """The failure path (wrong GUID, error message through the logger) leaks nothing."""
    r = Raw(fmu, shared_slave)

    def cycle():
        assert r.instantiate(r.bad_guid) is None

    assert_no_growth(growth_kb(cycle), "refused instantiate")


def test_error_and_reset_cycles(raw, fmu):
    c = raw.started()
    nan = (C.c_double * 1)(float("nan"))
    vr = (C.c_uint * 1)(fmu.U[0])

    def cycle():
        assert raw.f["fmi2SetReal"](c, vr, 1, nan) == 3
        assert raw.f["fmi2Reset"](c) == OK
        assert raw.f["fmi2SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert raw.f["fmi2EnterInitializationMode"](c) == OK
        assert raw.f["fmi2ExitInitializationMode"](c) == OK

    try:
        assert_no_growth(growth_kb(cycle, total=5000), "error/reset")
    finally:
        raw.f["fmi2FreeInstance"](c)


def test_get_free_state_cycles(raw):
    c = raw.started()

    def cycle():
        s = C.c_void_p()
        assert raw.f["fmi2GetFMUstate"](c, C.byref(s)) == OK
        assert raw.f["fmi2FreeFMUstate"](c, C.byref(s)) == OK
        assert s.value is None

    try:
        assert_no_growth(growth_kb(cycle, total=STATE_CYCLES), "get/free FMU state")
    finally:
        raw.f["fmi2FreeInstance"](c)


def test_reused_state_slot_cycles(raw):
    c = raw.started()
    s = C.c_void_p()
    assert raw.f["fmi2GetFMUstate"](c, C.byref(s)) == OK
    first = s.value

    def cycle():
        assert raw.f["fmi2GetFMUstate"](c, C.byref(s)) == OK
        assert s.value == first
        assert raw.f["fmi2SetFMUstate"](c, s) == OK

    try:
        assert_no_growth(growth_kb(cycle, total=STATE_CYCLES), "get (reused slot)/set FMU state")
    finally:
        raw.f["fmi2FreeInstance"](c)


def test_serialize_deserialize_cycles(raw):
    c = raw.started()
    s = C.c_void_p()
    assert raw.f["fmi2GetFMUstate"](c, C.byref(s)) == OK
    assert raw.f["fmi2SerializedFMUstateSize"](c, s, C.byref(raw.size)) == OK
    n = raw.size.value
    buf = C.create_string_buffer(n)
    garbage = C.create_string_buffer(b"FXFMUST\0" + b"\x01" * (n - 8), n)

    def cycle():
        # a fresh state each time, so the serialized bytes are made anew
        t = C.c_void_p()
        assert raw.f["fmi2GetFMUstate"](c, C.byref(t)) == OK
        assert raw.f["fmi2SerializedFMUstateSize"](c, t, C.byref(raw.size)) == OK
        assert raw.f["fmi2SerializeFMUstate"](c, t, buf, n) == OK
        u = C.c_void_p()
        assert raw.f["fmi2DeSerializeFMUstate"](c, buf, n, C.byref(u)) == OK
        assert raw.f["fmi2SetFMUstate"](c, u) == OK
        v = C.c_void_p()
        assert raw.f["fmi2DeSerializeFMUstate"](c, garbage, n, C.byref(v)) == 3  # refused
        assert raw.f["fmi2FreeFMUstate"](c, C.byref(t)) == OK
        assert raw.f["fmi2FreeFMUstate"](c, C.byref(u)) == OK
        assert raw.f["fmi2SetFMUstate"](c, s) == OK  # leave the error state

    try:
        assert_no_growth(growth_kb(cycle, total=5000), "serialize/deserialize")
    finally:
        raw.f["fmi2FreeInstance"](c)


def test_measurement_detects_a_1kB_leak(raw):
    """Positive control: the same instantiate/free loop plus a deliberate 1 kB leak."""
    leaked = []

    def cycle():
        c = raw.instantiate()
        raw.f["fmi2FreeInstance"](c)
        p = _libc.malloc(1024)
        C.memset(p, 1, 1024)  # touch it, as real use would
        leaked.append(p)

    try:
        kb = growth_kb(cycle)
    finally:
        for p in leaked:
            _libc.free(p)
    print(f"positive control (1 kB leaked per cycle): {kb} kB")
    assert kb >= BOUND_KB, f"a 1 kB/cycle leak grew RSS by only {kb} kB: the bound would not catch it"
