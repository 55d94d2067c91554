"""The FMI 2.0 logger callback, one for every caller in the process (the master and the tests).

The FMU calls the variadic ``fmi2CallbackLogger``; ctypes cannot read variadic arguments,
so fmpy's native ``addLoggerProxy`` is installed in front of the Python callback. The proxy
formats ``message`` with ``vsnprintf`` and forwards the result. It keeps the Python callback
in ONE process-global slot, so all instances share a single dispatcher (``_dispatch``) that
routes each message by its ``componentEnvironment``, a unique integer per instance: an
instance's messages land in the list ``LOGS[env]`` of the ``Log`` made for it.
"""

from __future__ import annotations

import ctypes as C
import itertools
from dataclasses import dataclass

from fmpy import calloc, free
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy


@dataclass(frozen=True)
class LogRecord:
    status: int
    category: str
    message: str
    instance: str


# componentEnvironment -> the records of that instance; the dispatcher appends to the list
# of a registered environment only.
LOGS: dict[int, list] = {}
_ENV_IDS = itertools.count(1)


def text(p: bytes | None) -> str:
    """A C string the FMU passed, as text ("<NULL>" for a NULL pointer)."""
    return "<NULL>" if p is None else p.decode("utf-8", "surrogateescape")


def _dispatch(env, instance_name, status, category, message):
    sink = LOGS.get(env)
    if sink is not None:
        sink.append(LogRecord(status, text(category), text(message), text(instance_name)))


# Kept alive for the whole process: the proxy stores this function pointer.
PROXY_TARGET = fmi2CallbackLoggerTYPE(_dispatch)
CALLOC = fmi2CallbackAllocateMemoryTYPE(calloc)
FREE = fmi2CallbackFreeMemoryTYPE(free)


def callbacks(env: int, logger=PROXY_TARGET) -> fmi2CallbackFunctions:
    """An fmi2CallbackFunctions whose messages land in ``LOGS[env]`` (dropped where no list is
    registered): through fmpy's proxy (the default), through another logger function
    (``logger``, called directly; the caller keeps it alive), or with a NULL logger
    (``logger=None``)."""
    cb = fmi2CallbackFunctions()
    cb.allocateMemory = CALLOC
    cb.freeMemory = FREE
    cb.componentEnvironment = env
    if logger is PROXY_TARGET:
        cb.logger = PROXY_TARGET
        addLoggerProxy(C.byref(cb))  # cb.logger := native proxy, proxy target := _dispatch
    elif logger is not None:
        cb.logger = C.cast(logger, fmi2CallbackLoggerTYPE)
    return cb


class Log:
    """The messages of one instance: a new componentEnvironment and the list its messages go
    to (``records``), registered until ``close``."""

    def __init__(self):
        self.env = next(_ENV_IDS)
        self.records: list = []
        LOGS[self.env] = self.records

    def callbacks(self, logger=PROXY_TARGET) -> fmi2CallbackFunctions:
        return callbacks(self.env, logger)

    def close(self) -> None:
        LOGS.pop(self.env, None)
