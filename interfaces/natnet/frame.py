"""NAT_FRAMEOFDATA: decode (the bridge) and encode (the emulator) per stream version.

Section order (NatNet SDK ``PythonClient/NatNetClient.py`` ``__unpack_mocap_data``; ``NatNetTypes.h``
``sFrameOfMocapData``), for NatNet 3.0+: frame number; marker sets (name, markers); legacy "other" markers; rigid
bodies (``int32 ID, float x, y, z, float qx, qy, qz, qw, float MeanError, int16 params``: bit 0 = tracking valid);
skeletons (id, rigid bodies as above); assets (4.1+); labeled markers (id, position, size, int16 params, residual);
force plates and devices (id, channels of float frames); then the suffix: ``uint32 Timecode, TimecodeSubframe,
double fTimestamp`` (seconds), ``uint64 CameraMidExposureTimestamp, CameraDataReceivedTimestamp,
TransmitTimestamp`` (host clock ticks, ``ServerInfo.clock_frequency_hz`` per second), from 4.0 the precision
timestamp (``uint32`` seconds and fraction), ``int16 params`` (bit 0 recording, bit 1 tracked models changed).
From 4.1 every section's count is followed by an ``int32`` byte count of the section. The emulator ends a frame with
a zero ``int32`` end-of-data tag as the SDK's PacketClient reads it; decoders ignore what follows the params.

Everything past the rigid bodies is parsed only to reach the suffix; positions and quaternions stay float32 values
(widened to Python floats exactly).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from interfaces.natnet import FRAME_MODELS_CHANGED, NAT_FRAMEOFDATA, RB_TRACKING_VALID, Version, layout
from interfaces.natnet.buffer import Reader, Writer
from interfaces.natnet.messages import pack_message


@dataclass(frozen=True, slots=True)
class RigidBodyData:
    id: int
    position: tuple[float, float, float]
    """Metres, in Motive's world axes (Y-up by default)."""
    q_xyzw: tuple[float, float, float, float]
    """Orientation as NatNet sends it: qx, qy, qz, qw."""
    mean_error_m: float = 0.0
    params: int = RB_TRACKING_VALID

    @property
    def tracking_valid(self) -> bool:
        return bool(self.params & RB_TRACKING_VALID)

    @property
    def q_wxyz(self) -> tuple[float, float, float, float]:
        x, y, z, w = self.q_xyzw
        return (w, x, y, z)


@dataclass(frozen=True, slots=True)
class FrameOfData:
    frame_number: int
    rigid_bodies: tuple[RigidBodyData, ...] = ()
    timestamp_s: float = 0.0
    """Motive's frame timestamp [s] since its clock started."""
    mid_exposure_ticks: int = 0
    data_received_ticks: int = 0
    transmit_ticks: int = 0
    timecode: int = 0
    timecode_sub: int = 0
    precision_s: int = 0
    precision_frac: int = 0
    params: int = 0
    marker_sets: tuple[tuple[str, tuple[tuple[float, float, float], ...]], ...] = field(default=())
    """(name, marker positions); decoded frames leave it empty (the bridge does not need markers)."""
    labeled_markers: tuple[tuple[int, tuple[float, float, float]], ...] = field(default=())

    @property
    def models_changed(self) -> bool:
        return bool(self.params & FRAME_MODELS_CHANGED)


def _rigid_body(r: Reader) -> RigidBodyData:
    rb_id = r.i32()
    pos = r.vec3()
    q = r.vec4()
    err = r.f32()
    params = r.i16()
    return RigidBodyData(rb_id, pos, q, err, params)


def _section(r: Reader, name: str, sized: bool) -> int:
    n = r.count(name)
    if sized:
        r.i32()  # byte count of the section (4.1+); the parser reads the elements themselves
    return n


def _skip_channels(r: Reader) -> None:
    r.i32()
    for _ in range(r.count("channel")):
        r.skip(4 * r.count("analog frame"))


def decode_frame(payload, version: Version) -> FrameOfData:
    """Decode a NAT_FRAMEOFDATA payload streamed at ``version``; raises ``NatNetError`` on a malformed one."""
    major, minor = layout(version)
    sized = (major, minor) >= (4, 1)
    r = Reader(payload, "frame of data")
    frame_number = r.i32()
    for _ in range(_section(r, "marker set", sized)):
        r.cstr()
        r.skip(12 * r.count("marker"))
    r.skip(12 * _section(r, "other marker", sized))
    bodies = tuple(_rigid_body(r) for _ in range(_section(r, "rigid body", sized)))
    for _ in range(_section(r, "skeleton", sized)):
        r.i32()
        for _ in range(r.count("bone")):
            _rigid_body(r)
    if sized:
        for _ in range(_section(r, "asset", True)):
            r.i32()
            for _ in range(r.count("asset body")):
                _rigid_body(r)
            r.skip(26 * r.count("asset marker"))  # id, position, size, params, residual
    r.skip(26 * _section(r, "labeled marker", sized))
    for _ in range(_section(r, "force plate", sized)):
        _skip_channels(r)
    for _ in range(_section(r, "device", sized)):
        _skip_channels(r)
    timecode, timecode_sub = r.u32(), r.u32()
    timestamp = r.f64()
    mid, received, transmit = r.u64(), r.u64(), r.u64()
    prec_s = prec_frac = 0
    if major >= 4:
        prec_s, prec_frac = r.u32(), r.u32()
    params = r.i16()
    return FrameOfData(frame_number, bodies, timestamp, mid, received, transmit, timecode, timecode_sub,
                       prec_s, prec_frac, params)


def _write_rigid_body(w: Writer, b: RigidBodyData) -> None:
    w.i32(b.id)
    w.vec3(b.position)
    w.vec4(b.q_xyzw)
    w.f32(b.mean_error_m)
    w.i16(b.params)


def _begin(w: Writer, n: int, sized: bool) -> int | None:
    w.i32(n)
    return w.reserve_i32() if sized else None


def _end(w: Writer, at: int | None) -> None:
    if at is not None:
        w.fill_size(at)


def encode_frame(frame: FrameOfData, version: Version) -> bytes:
    """The whole datagram (header included) of ``frame`` in ``version``'s layout, as Motive streams it."""
    major, minor = layout(version)
    sized = (major, minor) >= (4, 1)
    w = Writer()
    w.i32(frame.frame_number)
    at = _begin(w, len(frame.marker_sets), sized)
    for name, markers in frame.marker_sets:
        w.cstr(name)
        w.i32(len(markers))
        for m in markers:
            w.vec3(m)
    _end(w, at)
    _end(w, _begin(w, 0, sized))  # legacy other markers: deprecated, Motive sends none
    at = _begin(w, len(frame.rigid_bodies), sized)
    for b in frame.rigid_bodies:
        _write_rigid_body(w, b)
    _end(w, at)
    _end(w, _begin(w, 0, sized))  # skeletons
    if sized:
        _end(w, _begin(w, 0, sized))  # assets
    at = _begin(w, len(frame.labeled_markers), sized)
    for marker_id, pos in frame.labeled_markers:
        w.i32(marker_id)
        w.vec3(pos)
        w.f32(0.014)  # marker size [m]
        w.i16(0)
        w.f32(0.0)  # residual
    _end(w, at)
    _end(w, _begin(w, 0, sized))  # force plates
    _end(w, _begin(w, 0, sized))  # devices
    w.u32(frame.timecode)
    w.u32(frame.timecode_sub)
    w.f64(frame.timestamp_s)
    w.u64(frame.mid_exposure_ticks)
    w.u64(frame.data_received_ticks)
    w.u64(frame.transmit_ticks)
    if major >= 4:
        w.u32(frame.precision_s)
        w.u32(frame.precision_frac)
    w.i16(frame.params)
    w.i32(0)  # end-of-data tag
    return pack_message(NAT_FRAMEOFDATA, w.bytes())
