"""The serialized FMU state of the layer (format in fmi/fmi2/src/snapshot.rs)."""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

# Order of the layer's `State` enum (fmi/fmi2/src/state.rs); the first byte of the
# postcard payload of a serialized FMU state is this index.
STATES = [
    "instantiated",
    "initializationMode",
    "stepComplete",
    "stepFailed",
    "terminated",
    "error",
    "fatal",
]

STATE_MAGIC = b"FXFMUST\0"
# fmi/fmi2/src/snapshot.rs's FORMAT_VERSION: 2 since the data became parameters, inputs,
# outputs and state (the model contract).
STATE_VERSION = 2


@dataclass
class StateBytes:
    magic: bytes
    version: int
    guid: bytes
    payload: bytes
    crc: int
    guid_offset: int
    payload_offset: int


def parse_state(data: bytes) -> StateBytes:
    """Splits `magic | version u32 | guid_len u16 | guid | payload_len u64 | payload | crc32`."""
    magic = data[:8]
    (version,) = struct.unpack_from("<I", data, 8)
    (glen,) = struct.unpack_from("<H", data, 12)
    guid = data[14 : 14 + glen]
    (plen,) = struct.unpack_from("<Q", data, 14 + glen)
    p0 = 22 + glen
    payload = data[p0 : p0 + plen]
    (crc,) = struct.unpack_from("<I", data, p0 + plen)
    assert len(data) == p0 + plen + 4, "unexpected trailing bytes"
    return StateBytes(magic, version, guid, payload, crc, 14, p0)


def build_state(guid: bytes, payload: bytes, version: int = STATE_VERSION, magic: bytes = STATE_MAGIC) -> bytes:
    """Serialized state with a correct CRC-32 (crc32fast and zlib compute the same IEEE CRC)."""
    body = magic + struct.pack("<IH", version, len(guid)) + guid + struct.pack("<Q", len(payload)) + payload
    return body + struct.pack("<I", zlib.crc32(body))


