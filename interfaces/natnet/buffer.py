"""Bounded little-endian reader and writer for NatNet payloads (a short datagram raises, never reads past the end)."""

from __future__ import annotations

import struct

from interfaces.natnet import NatNetError

_I16 = struct.Struct("<h")
_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_V3 = struct.Struct("<3f")
_V4 = struct.Struct("<4f")

MAX_COUNT = 100_000
"""Largest element count accepted (NatNetTypes.h MAX_PACKETSIZE is 100000 bytes): a garbage count fails fast."""


class Reader:
    def __init__(self, data: bytes | bytearray | memoryview, what: str = "payload") -> None:
        self.data = memoryview(data)
        self.pos = 0
        self.what = what

    @property
    def remaining(self) -> int:
        return len(self.data) - self.pos

    def _take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise NatNetError("truncated", f"{self.what} ends at byte {len(self.data)}, needed {self.pos + n}")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def skip(self, n: int) -> None:
        self._take(n)

    def u8(self) -> int:
        return self._take(1)[0]

    def i16(self) -> int:
        return _I16.unpack(self._take(2))[0]

    def i32(self) -> int:
        return _I32.unpack(self._take(4))[0]

    def u32(self) -> int:
        return _U32.unpack(self._take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self._take(8))[0]

    def f32(self) -> float:
        return _F32.unpack(self._take(4))[0]

    def f64(self) -> float:
        return _F64.unpack(self._take(8))[0]

    def vec3(self) -> tuple[float, float, float]:
        return _V3.unpack(self._take(12))

    def vec4(self) -> tuple[float, float, float, float]:
        return _V4.unpack(self._take(16))

    def count(self, name: str) -> int:
        n = self.i32()
        if not 0 <= n <= MAX_COUNT:
            raise NatNetError("count", f"{self.what}: {name} count {n} out of range")
        return n

    def cstr(self, max_len: int | None = None) -> str:
        """A NUL-terminated string (within ``max_len`` bytes when given: a fixed char[] field)."""
        rest = self.data[self.pos:] if max_len is None else self._peek(max_len)
        raw = bytes(rest)
        end = raw.find(b"\0")
        if end < 0:
            if max_len is None:
                raise NatNetError("truncated", f"{self.what}: string without its NUL")
            end = max_len
        self.pos += max_len if max_len is not None else end + 1
        return raw[:end].decode("utf-8", "replace")

    def _peek(self, n: int) -> memoryview:
        if self.pos + n > len(self.data):
            raise NatNetError("truncated", f"{self.what} ends at byte {len(self.data)}, needed {self.pos + n}")
        return self.data[self.pos:self.pos + n]


class Writer:
    def __init__(self) -> None:
        self.buf = bytearray()

    def u8(self, v: int) -> None:
        self.buf.append(v & 0xFF)

    def i16(self, v: int) -> None:
        self.buf += _I16.pack(v)

    def i32(self, v: int) -> None:
        self.buf += _I32.pack(v)

    def u32(self, v: int) -> None:
        self.buf += _U32.pack(v)

    def u64(self, v: int) -> None:
        self.buf += _U64.pack(v)

    def f32(self, v: float) -> None:
        self.buf += _F32.pack(v)

    def f64(self, v: float) -> None:
        self.buf += _F64.pack(v)

    def vec3(self, v) -> None:
        self.buf += _V3.pack(*v)

    def vec4(self, v) -> None:
        self.buf += _V4.pack(*v)

    def cstr(self, s: str, fixed: int | None = None) -> None:
        raw = s.encode("utf-8")
        if fixed is None:
            self.buf += raw + b"\0"
        else:
            self.buf += raw[:fixed - 1].ljust(fixed, b"\0")

    def raw(self, b: bytes) -> None:
        self.buf += b

    def reserve_i32(self) -> int:
        """Placeholder for a size field written later with ``fill_size``."""
        self.buf += b"\0\0\0\0"
        return len(self.buf)

    def fill_size(self, after: int) -> None:
        """Write the byte count from ``after`` (a ``reserve_i32`` result) to the end into the placeholder."""
        self.buf[after - 4:after] = _I32.pack(len(self.buf) - after)

    def bytes(self) -> bytes:
        return bytes(self.buf)
