"""How a parameter value travels in PARAM_VALUE / PARAM_SET's single float field (``param_value``).

PX4 encodes integer parameters *bytewise*: the integer's little-endian bytes copied into the float's 4 bytes
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE; ``src/modules/mavlink/mavlink_parameters.cpp``). ArduPilot *casts*
(``(float)value``, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST; ``libraries/GCS_MAVLink/GCS_Param.cpp``). Reading a
PX4 INT32 as a float corrupts it (5 arrives as 7e-45), so decoding works on the field's raw 4 bytes.

Both ends use this module: the offboard link encodes PARAM_SET and decodes PARAM_VALUE (checked:
:func:`encode_param_value`, :func:`decode_param_value`); the simulated vehicle does the reverse with the raw
primitives (:func:`bytewise_float`, :func:`bytewise_int`), which never refuse a value it holds.
"""

from __future__ import annotations

import math
import struct

from interfaces.autopilot_modes import ARDUPILOT, FLAVOURS, PX4
from interfaces.mavlink import mavlink

__all__ = [
    "INT_PARAM_FORMATS", "is_integer_param_type", "int_param_range", "uses_bytewise_params",
    "bytewise_float", "bytewise_int", "decode_param_value", "encode_param_value",
]

INT_PARAM_FORMATS = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}
"""Integer MAV_PARAM_TYPEs with their little-endian struct code (they occupy the low bytes of the 4-byte field)."""
_FLOAT32_EXACT_INT = 1 << 24


def is_integer_param_type(param_type: int) -> bool:
    return param_type in INT_PARAM_FORMATS


def int_param_range(param_type: int) -> tuple[int, int]:
    """(lowest, highest) value of an integer MAV_PARAM_TYPE."""
    fmt = INT_PARAM_FORMATS[param_type]
    bits = 8 * struct.calcsize(fmt)
    if fmt[1].isupper():
        return 0, (1 << bits) - 1
    return -(1 << (bits - 1)), (1 << (bits - 1)) - 1


def uses_bytewise_params(flavour: str) -> bool:
    """PX4 packs integer parameters bytewise; ArduPilot casts them to float."""
    if flavour == PX4:
        return True
    if flavour == ARDUPILOT:
        return False
    raise ValueError(f"flavour must be one of {FLAVOURS}, got {flavour!r}")


def bytewise_float(value: int, param_type: int) -> float:
    """The float whose 4 bytes are the integer ``value`` of ``param_type`` (zero-padded), unchecked."""
    raw = struct.pack(INT_PARAM_FORMATS[param_type], value).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]


def bytewise_int(raw: bytes, param_type: int) -> int:
    """The integer of ``param_type`` in the low bytes of a bytewise field's raw 4 little-endian bytes."""
    fmt = INT_PARAM_FORMATS[param_type]
    return struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0]


def decode_param_value(raw: bytes, param_type: int, bytewise: bool) -> float | int:
    """The value a PARAM_VALUE carries, from the raw 4 little-endian bytes of its ``param_value`` field.

    Integer types come back as ``int``, REAL32 (and anything else) as ``float``. Working on the raw bytes matters:
    a bytewise INT32 whose bit pattern is a float NaN would otherwise be altered by Python's float conversion.
    """
    raw = bytes(raw[:4]).ljust(4, b"\0")
    if param_type not in INT_PARAM_FORMATS:
        return struct.unpack("<f", raw)[0]
    if bytewise:
        return bytewise_int(raw, param_type)
    value = struct.unpack("<f", raw)[0]
    if not math.isfinite(value):
        raise ValueError(f"C-cast integer parameter carries a non-finite float {value!r}")
    return int(round(value))


def encode_param_value(value: float | int, param_type: int, bytewise: bool) -> float:
    """The float to put in PARAM_SET's ``param_value`` so that the vehicle stores ``value`` (a ``ValueError`` names
    the problem when it cannot).

    A bytewise integer whose bit pattern is a *signalling* float NaN cannot pass through pymavlink's float packing
    unchanged (the conversion quiets it), so it is refused rather than silently corrupted.
    """
    fmt = INT_PARAM_FORMATS.get(param_type)
    if fmt is None:
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"parameter value must be finite, got {value!r}")
        return v
    if isinstance(value, float) and not value.is_integer():
        raise ValueError(f"integer parameter (MAV_PARAM_TYPE {param_type}) needs an integer, got {value!r}")
    ivalue = int(value)
    try:
        packed = struct.pack(fmt, ivalue)
    except struct.error:
        raise ValueError(f"{ivalue} is out of range for MAV_PARAM_TYPE {param_type}") from None
    if not bytewise:
        if abs(ivalue) > _FLOAT32_EXACT_INT:
            raise ValueError(f"{ivalue} is not exactly representable as a C-cast float32 parameter")
        return float(ivalue)
    raw = packed.ljust(4, b"\0")
    (bits,) = struct.unpack("<I", raw)
    exponent = (bits >> 23) & 0xFF
    mantissa = bits & 0x7FFFFF
    if exponent == 0xFF and mantissa and not mantissa & 0x400000:
        raise ValueError(f"{ivalue} has the bit pattern of a signalling NaN; it cannot be sent bytewise intact")
    return struct.unpack("<f", raw)[0]
