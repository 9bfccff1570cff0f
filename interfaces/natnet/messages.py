"""NatNet messages other than the frame of data: header, connect, server info, echo, requests, data descriptions.

Layouts (NatNet SDK ``NatNetTypes.h`` ``sPacket`` / ``sSender`` / ``sSender_Server``; ``PythonClient/NatNetClient.py``
``send_request``, ``__unpack_server_info``, ``__unpack_data_descriptions``):

- header: ``uint16 iMessage, uint16 nDataBytes``; the payload follows.
- NAT_CONNECT: the SDK 4.x client sends 270 bytes ("Ping", zeros, the requested bitstream version at bytes
  265..268) plus a NUL, nDataBytes = 271; older clients (and libmotioncapture) send an empty payload.
- NAT_SERVERINFO: ``char szName[256], uint8 Version[4], uint8 NatNetVersion[4]`` then, from NatNet 3.0,
  ``uint64 HighResClockFrequency, uint16 DataPort, bool IsMulticast, uint8 MulticastGroupAddress[4]``.
- NAT_ECHOREQUEST: ``uint64`` client timestamp; NAT_ECHORESPONSE: that timestamp and the server's receive time in
  host clock ticks (the SDK's Cristian clock synchronisation).
- NAT_MODELDEF: ``int32 count`` then per dataset ``int32 type`` (4.1+: ``int32`` size in bytes) and the description.
"""

from __future__ import annotations

import socket
import struct
from dataclasses import dataclass

from interfaces.natnet import (
    MAX_NAMELENGTH,
    NAT_CONNECT,
    NAT_ECHOREQUEST,
    NAT_ECHORESPONSE,
    NAT_MODELDEF,
    NAT_SERVERINFO,
    NatNetError,
    Version,
    layout,
)
from interfaces.natnet.buffer import Reader, Writer

_HEADER = struct.Struct("<HH")
CONNECT_PAYLOAD_SIZE = 271


def pack_message(message_id: int, payload: bytes = b"") -> bytes:
    if len(payload) > 0xFFFF:
        raise ValueError(f"NatNet payload of {len(payload)} bytes does not fit the uint16 size field")
    return _HEADER.pack(message_id, len(payload)) + payload


def unpack_message(data: bytes | bytearray | memoryview) -> tuple[int, memoryview]:
    """(message id, payload) of one datagram; the payload is ``nDataBytes`` long (extra bytes are ignored)."""
    if len(data) < 4:
        raise NatNetError("truncated", f"datagram of {len(data)} bytes has no header")
    message_id, size = _HEADER.unpack_from(data)
    if 4 + size > len(data):
        raise NatNetError("truncated", f"message {message_id} says {size} payload bytes, datagram has {len(data) - 4}")
    return message_id, memoryview(data)[4:4 + size]


# --- connect and server info -----------------------------------------------------------------------------------------

def encode_connect(requested: Version | None = (4, 1, 0, 0)) -> bytes:
    """NAT_CONNECT as the SDK 4.x Python client sends it (``None``: the empty form of older clients)."""
    if requested is None:
        return pack_message(NAT_CONNECT)
    body = bytearray(CONNECT_PAYLOAD_SIZE)
    body[0:4] = b"Ping"
    body[265:269] = bytes(requested)
    return pack_message(NAT_CONNECT, bytes(body))


def decode_connect(payload) -> Version | None:
    """The bitstream version a NAT_CONNECT asks for, ``None`` when it asks for none (empty or zero)."""
    raw = bytes(payload)
    if len(raw) >= 269 and any(raw[265:269]):
        return tuple(raw[265:269])  # type: ignore[return-value]
    return None


@dataclass(frozen=True, slots=True)
class ServerInfo:
    app_name: str
    app_version: Version
    natnet_version: Version
    clock_frequency_hz: int | None = None
    """Host high-resolution clock ticks per second (None: a server before NatNet 3.0)."""
    data_port: int | None = None
    multicast: bool | None = None
    multicast_address: str | None = None


def encode_server_info(info: ServerInfo) -> bytes:
    w = Writer()
    w.cstr(info.app_name, MAX_NAMELENGTH)
    w.raw(bytes(info.app_version))
    w.raw(bytes(info.natnet_version))
    if info.clock_frequency_hz is not None:
        w.u64(info.clock_frequency_hz)
        w.raw(struct.pack("<H?", info.data_port or 0, bool(info.multicast)))
        w.raw(socket.inet_aton(info.multicast_address or "0.0.0.0"))
    return pack_message(NAT_SERVERINFO, w.bytes())


def decode_server_info(payload) -> ServerInfo:
    r = Reader(payload, "server info")
    name = r.cstr(MAX_NAMELENGTH)
    app = tuple(r.u8() for _ in range(4))
    nn = tuple(r.u8() for _ in range(4))
    if r.remaining < 15:
        return ServerInfo(name, app, nn)  # type: ignore[arg-type]
    freq = r.u64()
    port, multicast = struct.unpack("<H?", bytes(r.data[r.pos:r.pos + 3]))
    r.skip(3)
    group = socket.inet_ntoa(bytes(r.data[r.pos:r.pos + 4]))
    return ServerInfo(name, app, nn, freq, port, multicast, group)  # type: ignore[arg-type]


# --- echo (clock synchronisation) ------------------------------------------------------------------------------------

def encode_echo_request(client_stamp: int) -> bytes:
    return pack_message(NAT_ECHOREQUEST, struct.pack("<Q", client_stamp))


def encode_echo_response(client_stamp: int, server_ticks: int) -> bytes:
    return pack_message(NAT_ECHORESPONSE, struct.pack("<QQ", client_stamp, server_ticks))


def decode_echo_response(payload) -> tuple[int, int]:
    r = Reader(payload, "echo response")
    return r.u64(), r.u64()


# --- data descriptions (NAT_MODELDEF) --------------------------------------------------------------------------------

DESC_MARKERSET, DESC_RIGIDBODY, DESC_SKELETON, DESC_FORCEPLATE, DESC_DEVICE, DESC_CAMERA, DESC_ASSET = range(7)


@dataclass(frozen=True, slots=True)
class RigidBodyDescription:
    name: str
    id: int
    parent_id: int = -1
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


def encode_model_definitions(bodies: list[RigidBodyDescription], version: Version) -> bytes:
    """NAT_MODELDEF with one rigid-body description per body (no markers), in ``version``'s layout."""
    major, minor = layout(version)
    w = Writer()
    w.i32(len(bodies))
    for b in bodies:
        w.i32(DESC_RIGIDBODY)
        size_at = w.reserve_i32() if (major, minor) >= (4, 1) else None
        w.cstr(b.name)
        w.i32(b.id)
        w.i32(b.parent_id)
        w.vec3(b.offset)
        w.i32(0)  # markers (NatNet 3.0+); none: their positions, labels and (4.0+) names are empty
        if size_at is not None:
            w.fill_size(size_at)
    return pack_message(NAT_MODELDEF, w.bytes())


def _rigid_body_desc(r: Reader, major: int) -> RigidBodyDescription:
    name = r.cstr()
    rb_id, parent = r.i32(), r.i32()
    offset = r.vec3()
    n = r.count("rigid-body marker")
    r.skip(16 * n)  # marker positions (3 float) and required active labels (int32)
    if major >= 4:
        for _ in range(n):
            r.cstr()
    return RigidBodyDescription(name, rb_id, parent, offset)


def _skip_marker_desc(r: Reader) -> None:
    r.cstr()
    r.skip(4 + 12 + 4 + 2)  # id, initial position, size, params


def _skip_description(r: Reader, kind: int, major: int) -> None:
    """Read past one description that is not a top-level rigid body (skeleton bones and asset bodies included)."""
    if kind == DESC_MARKERSET:
        r.cstr()
        for _ in range(r.count("marker name")):
            r.cstr()
    elif kind == DESC_SKELETON:
        r.cstr()
        r.i32()
        for _ in range(r.count("bone")):
            _rigid_body_desc(r, major)
    elif kind == DESC_FORCEPLATE:
        r.i32()
        r.cstr()
        r.skip(4 * (2 + 3 + 144 + 12 + 2))  # width, length, origin, calibration matrix, corners, types
        for _ in range(r.count("channel")):
            r.cstr()
    elif kind == DESC_DEVICE:
        r.i32()
        r.cstr()
        r.cstr()
        r.skip(8)
        for _ in range(r.count("channel")):
            r.cstr()
    elif kind == DESC_CAMERA:
        r.cstr()
        r.skip(12 + 16)
    elif kind == DESC_ASSET:
        r.cstr()
        r.skip(8)
        for _ in range(r.count("asset body")):
            _rigid_body_desc(r, major)
        for _ in range(r.count("asset marker")):
            _skip_marker_desc(r)
    else:
        raise NatNetError("modeldef", f"unknown data description type {kind}")


def decode_model_definitions(payload, version: Version) -> list[RigidBodyDescription]:
    """The top-level rigid bodies of a NAT_MODELDEF (skeleton bones and asset bodies are not streamable ids)."""
    major, minor = layout(version)
    r = Reader(payload, "data descriptions")
    bodies: list[RigidBodyDescription] = []
    for _ in range(r.count("data description")):
        kind = r.i32()
        size = r.i32() if (major, minor) >= (4, 1) else None
        start = r.pos
        if kind == DESC_RIGIDBODY:
            bodies.append(_rigid_body_desc(r, major))
        elif size is not None and kind not in range(7):
            r.skip(size)  # 4.1+: a type this module does not know is skipped by its size
        else:
            _skip_description(r, kind, major)
        if size is not None and r.pos - start != size:
            r.pos = start
            r.skip(size)
    return bodies
