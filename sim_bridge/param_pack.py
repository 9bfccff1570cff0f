"""ArduPilot's ``@PARAM/param.pck``: the whole parameter table as one file for a MAVLink FTP download.

Layout (``libraries/AP_Filesystem/AP_Filesystem_Param.cpp``, decoded by MAVProxy ``modules/lib/param_ftp.py``):
a header ``<HHH`` = magic (0x671b, or 0x671c with ``?withdefaults=1``), the number of parameters in the file, the
total count; then one entry per parameter in table order: a type byte (low nibble: 1 INT8, 2 INT16, 3 INT32, 4
FLOAT; high nibble flags, bit 0: a default follows), a length byte (high nibble: name suffix length - 1, low nibble:
how many leading characters the name shares with the previous one, at most 15), the name suffix, the value
little-endian in its type, and with defaults, the default when it differs from the value.
"""

from __future__ import annotations

import struct

from interfaces.mavlink import mavlink

__all__ = ["param_pack", "MAGIC", "MAGIC_DEFAULTS"]

MAGIC = 0x671B
MAGIC_DEFAULTS = 0x671C
_TYPES = {
    mavlink.MAV_PARAM_TYPE_INT8: (1, "<b"),
    mavlink.MAV_PARAM_TYPE_INT16: (2, "<h"),
    mavlink.MAV_PARAM_TYPE_INT32: (3, "<i"),
    mavlink.MAV_PARAM_TYPE_REAL32: (4, "<f"),
}


def _common(a: bytes, b: bytes) -> int:
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n


def param_pack(params, *, with_defaults: bool) -> bytes:
    """The file for a ``sim_bridge.params.ParamTable`` (stored values, as PARAM_VALUE reports them)."""
    out = [struct.pack("<HHH", MAGIC_DEFAULTS if with_defaults else MAGIC, len(params), len(params))]
    last = b""
    for name in params.names:
        d = params.definition(name)
        ptype, fmt = _TYPES[d.param_type]
        raw = name.encode("ascii")
        common = min(_common(last, raw), len(raw) - 1, 15)
        suffix = raw[common:]
        value = params.stored(name)
        default = d.default
        has_default = with_defaults and value != default
        out.append(bytes([ptype | (0x10 if has_default else 0), (len(suffix) - 1) << 4 | common]))
        out.append(suffix)
        out.append(struct.pack(fmt, value))
        if has_default:
            out.append(struct.pack(fmt, int(default) if d.is_int else default))
        last = raw
    return b"".join(out)
