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

from fmpy.fmi3 import fmi3IntermediateUpdateCallback

from support.fmi import make_callbacks, OK
from support.fmi3 import LOGGER3, resource_path

# Every cycle runs against the FMI 2.0 FMU and its FMI 3.0 twin (conftest.pytest_generate_tests):
# the whole file takes seconds, so nothing is left out for FMI 3.0.
STANDARDS = ("fmi2", "fmi3")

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
    """Argument buffers made once; the FMI 2.0 calls of one library, each a method so that
    Raw3 makes the same cycles through FMI 3.0."""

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
        self.uvr = (C.c_uint * 1)(fmu.U[0])
        self.sout = (C.c_char_p * 1)()
        self.state = C.c_void_p()
        self.size = C.c_size_t()

    def instantiate(self, guid=None):
        return self.f["fmi2Instantiate"](
            self.name, 1, guid or self.guid, self.res, C.byref(self.callbacks), 0, self.logging_on
        )

    def initialise(self, c):
        assert self.f["fmi2SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert self.f["fmi2EnterInitializationMode"](c) == OK
        assert self.f["fmi2ExitInitializationMode"](c) == OK

    def started(self):
        c = self.instantiate()
        assert c
        self.initialise(c)
        return c

    def free(self, c):
        self.f["fmi2FreeInstance"](c)

    def step(self, c, t, h):
        return self.f["fmi2DoStep"](c, t, h, 1)

    def get_x(self, c):
        return self.f["fmi2GetReal"](c, self.xs, 10, self.out)

    def get_integrator(self, c):
        return self.f["fmi2GetString"](c, self.svr, 1, self.sout)

    def set_u1(self, c, value):
        return self.f["fmi2SetReal"](c, self.uvr, 1, value)

    def reset(self, c):
        return self.f["fmi2Reset"](c)

    def get_state(self, c, s):
        return self.f["fmi2GetFMUstate"](c, C.byref(s))

    def set_state(self, c, s):
        return self.f["fmi2SetFMUstate"](c, s)

    def free_state(self, c, s):
        return self.f["fmi2FreeFMUstate"](c, C.byref(s))

    def state_size(self, c, s):
        return self.f["fmi2SerializedFMUstateSize"](c, s, C.byref(self.size))

    def serialize(self, c, s, buf, n):
        return self.f["fmi2SerializeFMUstate"](c, s, buf, n)

    def deserialize(self, c, buf, n, s):
        return self.f["fmi2DeSerializeFMUstate"](c, buf, n, C.byref(s))


class Raw3(Raw):
    """The same calls through FMI 3.0 (x and u are arrays: x is read whole, u[1] is set with
    the whole array)."""

    def __init__(self, fmu, slave, logging_on=False):
        super().__init__(fmu, slave, logging_on)
        self.res = resource_path(fmu.resources.as_uri()).encode()
        self.xs = (C.c_uint * 1)(fmu.element[fmu.X[0]][0])
        self.svr = (C.c_uint * 1)(fmu.element[fmu.INTEGRATOR][0])
        self.uvr = (C.c_uint * 1)(fmu.element[fmu.U[0]][0])
        self.u = (C.c_double * 10)()
        self.flags = [C.c_bool(), C.c_bool(), C.c_bool(), C.c_double()]
        self.flag_refs = [C.byref(v) for v in self.flags]
        self.no_update = fmi3IntermediateUpdateCallback()
        self.bytes = C.POINTER(C.c_ubyte)

    def instantiate(self, guid=None):
        # instanceEnvironment NULL (0): no sink, the messages are dropped in the callback
        return self.f["fmi3InstantiateCoSimulation"](
            self.name, guid or self.guid, self.res, False, bool(self.logging_on), False, False, None, 0, None,
            LOGGER3, self.no_update,
        )

    def initialise(self, c):
        assert self.f["fmi3EnterInitializationMode"](c, False, 0.0, 0.0, False, 0.0) == OK
        assert self.f["fmi3ExitInitializationMode"](c) == OK

    def free(self, c):
        self.f["fmi3FreeInstance"](c)

    def step(self, c, t, h):
        return self.f["fmi3DoStep"](c, t, h, True, *self.flag_refs)

    def get_x(self, c):
        return self.f["fmi3GetFloat64"](c, self.xs, 1, self.out, 10)

    def get_integrator(self, c):
        return self.f["fmi3GetString"](c, self.svr, 1, self.sout, 1)

    def set_u1(self, c, value):
        self.u[0] = value[0]
        return self.f["fmi3SetFloat64"](c, self.uvr, 1, self.u, 10)

    def reset(self, c):
        return self.f["fmi3Reset"](c)

    def get_state(self, c, s):
        return self.f["fmi3GetFMUState"](c, C.byref(s))

    def set_state(self, c, s):
        return self.f["fmi3SetFMUState"](c, s)

    def free_state(self, c, s):
        return self.f["fmi3FreeFMUState"](c, C.byref(s))

    def state_size(self, c, s):
        return self.f["fmi3SerializedFMUStateSize"](c, s, C.byref(self.size))

    def serialize(self, c, s, buf, n):
        return self.f["fmi3SerializeFMUState"](c, s, C.cast(buf, self.bytes), n)

    def deserialize(self, c, buf, n, s):
        return self.f["fmi3DeserializeFMUState"](c, C.cast(buf, self.bytes), n, C.byref(s))


def raw_calls(fmu, slave) -> Raw:
    return (Raw3 if fmu.standard == "fmi3" else Raw)(fmu, slave)


@pytest.fixture
def raw(fmu, shared_slave):
    return raw_calls(fmu, shared_slave)


def assert_no_growth(kb, what):
    print(f"{what}: {kb} kB")
    assert kb < BOUND_KB, f"RSS grew by {kb} kB over the measured {what} cycles (bound {BOUND_KB} kB)"


def test_instantiate_free_cycles(raw):
    def cycle():
        c = raw.instantiate()
        assert c
        raw.free(c)

    assert_no_growth(growth_kb(cycle), "instantiate/free")


def test_full_run_cycles(raw, fmu):
    """instantiate, initialize, step, read, get a string, take states, free (states not freed
    by the master: fmi2FreeInstance must release them)."""

    def cycle():
        c = raw.started()
        for i in range(5):
            assert raw.step(c, i * 0.1, 0.1) == OK
            assert raw.get_x(c) == OK
            assert raw.get_integrator(c) == OK
        for _ in range(3):
            s = C.c_void_p()
            assert raw.get_state(c, s) == OK
        raw.free(c)

    assert_no_growth(growth_kb(cycle), "instantiate/run/free")


def test_refused_instantiation_cycles(fmu, shared_slave):
    """The failure path (wrong GUID, error message through the logger) leaks nothing."""
    r = raw_calls(fmu, shared_slave)

    def cycle():
        assert r.instantiate(r.bad_guid) is None

    assert_no_growth(growth_kb(cycle), "refused instantiate")


def test_error_and_reset_cycles(raw, fmu):
    c = raw.started()
    nan = (C.c_double * 1)(float("nan"))

    def cycle():
        assert raw.set_u1(c, nan) == 3
        assert raw.reset(c) == OK
        raw.initialise(c)

    try:
        assert_no_growth(growth_kb(cycle, total=5000), "error/reset")
    finally:
        raw.free(c)


def test_get_free_state_cycles(raw):
    c = raw.started()

    def cycle():
        s = C.c_void_p()
        assert raw.get_state(c, s) == OK
        assert raw.free_state(c, s) == OK
        assert s.value is None

    try:
        assert_no_growth(growth_kb(cycle, total=STATE_CYCLES), "get/free FMU state")
    finally:
        raw.free(c)


def test_reused_state_slot_cycles(raw):
    c = raw.started()
    s = C.c_void_p()
    assert raw.get_state(c, s) == OK
    first = s.value

    def cycle():
        assert raw.get_state(c, s) == OK
        assert s.value == first
        assert raw.set_state(c, s) == OK

    try:
        assert_no_growth(growth_kb(cycle, total=STATE_CYCLES), "get (reused slot)/set FMU state")
    finally:
        raw.free(c)


def test_serialize_deserialize_cycles(raw):
    c = raw.started()
    s = C.c_void_p()
    assert raw.get_state(c, s) == OK
    assert raw.state_size(c, s) == OK
    n = raw.size.value
    buf = C.create_string_buffer(n)
    garbage = C.create_string_buffer(b"FXFMUST\0" + b"\x01" * (n - 8), n)

    def cycle():
        # a fresh state each time, so the serialized bytes are made anew
        t = C.c_void_p()
        assert raw.get_state(c, t) == OK
        assert raw.state_size(c, t) == OK
        assert raw.serialize(c, t, buf, n) == OK
        u = C.c_void_p()
        assert raw.deserialize(c, buf, n, u) == OK
        assert raw.set_state(c, u) == OK
        v = C.c_void_p()
        assert raw.deserialize(c, garbage, n, v) == 3  # refused
        assert raw.free_state(c, t) == OK
        assert raw.free_state(c, u) == OK
        assert raw.set_state(c, s) == OK  # leave the error state

    try:
        assert_no_growth(growth_kb(cycle, total=5000), "serialize/deserialize")
    finally:
        raw.free(c)


def test_measurement_detects_a_1kB_leak(raw):
    """Positive control: the same instantiate/free loop plus a deliberate 1 kB leak."""
    leaked = []

    def cycle():
        c = raw.instantiate()
        raw.free(c)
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
