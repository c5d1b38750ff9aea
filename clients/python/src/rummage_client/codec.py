"""The rummage native wire format: a 12-byte envelope around a bincode 2 payload.

Mirrors ``shared/msgs/src/codec.rs``:

========  ==========================================
bytes     field
========  ==========================================
0..4      magic ``b"RMG1"``
4..6      schema version (u16 LE, currently 2)
6..8      message kind (u16 LE, e.g. RgbdFrame = 1)
8..12     payload length (u32 LE)
12..      bincode 2 "standard" payload, exactly that long
========  ==========================================

The bincode *standard* configuration is little endian with variable-length
integers: an unsigned value below 251 is one byte; otherwise a marker byte
251/252/253 is followed by the value as u16/u32/u64 LE. Floats are raw LE,
strings and sequences are a varint length then the elements, ``Option`` is a
0/1 byte then the value, an enum is its variant index (varint) then its
fields, a struct is its fields in declaration order and a fixed-size array
is its elements without a length.

Only what the Python side needs is implemented: primitive writers/readers
and the envelope. Message layouts live next to their types (see
:mod:`rummage_client.bridge` for ``RgbdFrame``).
"""

from __future__ import annotations

import struct
from enum import IntEnum
from typing import List, Sequence, Tuple

MAGIC = b"RMG1"
SCHEMA_VERSION = 3
HEADER_LEN = 12
MAX_MESSAGE_BYTES = 64 << 20

#: Zenoh media type of binary payloads; the schema is ``rummage/<Type>/v2``.
BINARY_ENCODING = "application/octet-stream"
JSON_ENCODING = "application/json"


class MessageKind(IntEnum):
    """Message kind codes of the envelope (``MessageKind`` in Rust)."""

    RGBD_FRAME = 1
    CAPTURE_REQUEST = 2
    MODEL_LIBRARY = 3
    PERCEIVED_OBJECTS = 4
    LABELLED_FRAME = 5
    VOXEL_MAP = 6
    PLAN_REQUEST = 7
    PLAN_REPLY = 8
    JOINT_STATE = 9
    EXECUTE_REQUEST = 10
    EXECUTE_REPLY = 11
    DRIVER_STATS = 12
    TASK_REQUEST = 13
    TASK_REPLY = 14
    TASK_EVENT = 15
    PLANNER_STATE = 16
    DEPENDENCY_GRAPH = 17


class CodecError(ValueError):
    """Bytes that are not a valid rummage message (or a value that cannot be encoded)."""


_U16_MAX = 0xFFFF
_U32_MAX = 0xFFFF_FFFF
_U64_MAX = 0xFFFF_FFFF_FFFF_FFFF


class Writer:
    """Appends bincode-2-standard encodings to a buffer."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def u8(self, v: int) -> None:
        if not 0 <= v <= 0xFF:
            raise CodecError(f"u8 out of range: {v}")
        self.buf.append(v)

    def varint(self, v: int) -> None:
        """An unsigned integer (u16/u32/u64/usize) in bincode's varint form."""
        if v < 0:
            raise CodecError(f"unsigned integer is negative: {v}")
        if v < 251:
            self.buf.append(v)
        elif v <= _U16_MAX:
            self.buf.append(251)
            self.buf += struct.pack("<H", v)
        elif v <= _U32_MAX:
            self.buf.append(252)
            self.buf += struct.pack("<I", v)
        elif v <= _U64_MAX:
            self.buf.append(253)
            self.buf += struct.pack("<Q", v)
        else:
            raise CodecError(f"integer too large for u64: {v}")

    def bool(self, v: bool) -> None:
        self.buf.append(1 if v else 0)

    def f32(self, v: float) -> None:
        self.buf += struct.pack("<f", v)

    def f64(self, v: float) -> None:
        self.buf += struct.pack("<d", v)

    def f64_array(self, vs: Sequence[float], n: int) -> None:
        """A fixed-size ``[f64; n]`` (no length prefix)."""
        if len(vs) != n:
            raise CodecError(f"expected {n} values, got {len(vs)}")
        self.buf += struct.pack(f"<{n}d", *vs)

    def string(self, s: str) -> None:
        b = s.encode("utf-8")
        self.varint(len(b))
        self.buf += b

    def bytes_vec(self, b: bytes) -> None:
        """A ``Vec<u8>``: length then the raw bytes."""
        self.varint(len(b))
        self.buf += b

    def varint_vec(self, vs: Sequence[int]) -> None:
        """A ``Vec<u16>`` / ``Vec<u32>`` / ``Vec<u64>``: length then varints."""
        self.varint(len(vs))
        buf = self.buf
        pack_h = struct.Struct("<H").pack
        for v in vs:
            if 0 <= v < 251:
                buf.append(v)
            elif 251 <= v <= _U16_MAX:
                buf.append(251)
                buf += pack_h(v)
            else:
                self.varint(v)

    def f32_vec(self, vs: Sequence[float]) -> None:
        self.varint(len(vs))
        self.buf += struct.pack(f"<{len(vs)}f", *vs)

    def option_tag(self, present: bool) -> None:
        self.buf.append(1 if present else 0)

    def variant(self, index: int) -> None:
        self.varint(index)

    def getvalue(self) -> bytes:
        return bytes(self.buf)


class Reader:
    """Reads bincode-2-standard encodings; raises :class:`CodecError` on bad input."""

    def __init__(self, data: bytes) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def _take(self, n: int, what: str) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise CodecError(
                f"truncated reading {what} at byte {self.pos}: need {n}, "
                f"{len(self.data) - self.pos} left"
            )
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def u8(self) -> int:
        return self._take(1, "u8")[0]

    def varint(self) -> int:
        tag = self.u8()
        if tag < 251:
            return tag
        if tag == 251:
            return struct.unpack("<H", self._take(2, "u16"))[0]
        if tag == 252:
            return struct.unpack("<I", self._take(4, "u32"))[0]
        if tag == 253:
            return struct.unpack("<Q", self._take(8, "u64"))[0]
        raise CodecError(f"invalid varint marker {tag}")

    def bool(self) -> bool:
        v = self.u8()
        if v > 1:
            raise CodecError(f"invalid bool {v}")
        return v == 1

    def f32(self) -> float:
        return struct.unpack("<f", self._take(4, "f32"))[0]

    def f64(self) -> float:
        return struct.unpack("<d", self._take(8, "f64"))[0]

    def f64_array(self, n: int) -> Tuple[float, ...]:
        return struct.unpack(f"<{n}d", self._take(8 * n, f"[f64; {n}]"))

    def _len(self, elem_min: int = 1) -> int:
        n = self.varint()
        if n * elem_min > len(self.data) - self.pos:
            raise CodecError(f"length {n} exceeds the remaining {len(self.data) - self.pos} bytes")
        return n

    def string(self) -> str:
        n = self._len()
        try:
            return bytes(self._take(n, "string")).decode("utf-8")
        except UnicodeDecodeError as e:
            raise CodecError(f"string is not UTF-8: {e}") from None

    def bytes_vec(self) -> bytes:
        n = self._len()
        return bytes(self._take(n, "Vec<u8>"))

    def varint_vec(self) -> List[int]:
        n = self._len()
        out: List[int] = []
        append = out.append
        data = self.data
        for _ in range(n):
            pos = self.pos
            if pos < len(data) and data[pos] < 251:
                append(data[pos])
                self.pos = pos + 1
            else:
                append(self.varint())
        return out

    def f32_vec(self) -> List[float]:
        n = self._len(4)
        return list(struct.unpack(f"<{n}f", self._take(4 * n, "Vec<f32>")))

    def option_tag(self) -> bool:
        v = self.u8()
        if v > 1:
            raise CodecError(f"invalid Option tag {v}")
        return v == 1

    def variant(self) -> int:
        return self.varint()

    def remaining(self) -> int:
        return len(self.data) - self.pos


def envelope(kind: MessageKind, payload: bytes) -> bytes:
    """Wraps a bincode payload in the rummage envelope."""
    if len(payload) > MAX_MESSAGE_BYTES:
        raise CodecError(f"payload of {len(payload)} bytes exceeds the limit of {MAX_MESSAGE_BYTES}")
    return MAGIC + struct.pack("<HHI", SCHEMA_VERSION, int(kind), len(payload)) + payload


def open_envelope(data: bytes, expected: MessageKind) -> bytes:
    """Checks the envelope of ``data`` and returns its payload."""
    if len(data) < HEADER_LEN:
        raise CodecError(f"message too short: {len(data)} bytes, the header alone is {HEADER_LEN}")
    if data[:4] != MAGIC:
        raise CodecError(f"not a rummage message (bad magic {bytes(data[:4])!r})")
    version, kind, declared = struct.unpack("<HHI", data[4:12])
    if version != SCHEMA_VERSION:
        raise CodecError(f"schema version {version} is not supported (this client speaks {SCHEMA_VERSION})")
    if kind != int(expected):
        raise CodecError(f"expected a {expected.name} message, got kind code {kind}")
    if declared > MAX_MESSAGE_BYTES:
        raise CodecError(f"payload of {declared} bytes exceeds the limit")
    available = len(data) - HEADER_LEN
    if available != declared:
        raise CodecError(f"header declares {declared} payload bytes, {available} present")
    return bytes(data[HEADER_LEN:])


def schema(type_name: str) -> str:
    """The Zenoh encoding schema of a binary message type, e.g. ``rummage/RgbdFrame/v2``."""
    return f"rummage/{type_name}/v{SCHEMA_VERSION}"

