"""Native mocap pose payload, version 1 (DESIGN.md "Pose over Zenoh").

Little-endian ``<BBHIqq3d4d``, 80 bytes: version (=1), flags (bit 0 = tracked), reserved, seq (u32),
t_capture_ns (i64), t_publish_ns (i64), position x, y, z [m, NED], quaternion w, x, y, z (body FRD -> NED).
This is the only encoder/decoder of the format.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass

from interfaces.records import one_call_init

VERSION = 1
FLAG_TRACKED = 0x01
_STRUCT = struct.Struct("<BBHIqq3d4d")
SIZE = _STRUCT.size  # 80
UNIT_QUATERNION_TOLERANCE = 1e-3
"""Allowed | |q| - 1 |: float32 mocap SDKs and a double round trip stay well inside it."""

DECODE_REASONS = ("size", "version", "nonfinite", "quaternion")
_BODY_RE = re.compile(r"^[A-Za-z0-9_-]+$")

IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)
SEQ_MODULUS = 1 << 32
"""seq is a u32 on the wire: it wraps to 0 after 2**32 - 1."""


class PoseDecodeError(ValueError):
    """A payload that is not a valid v1 pose; ``reason`` is one of ``DECODE_REASONS``."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"pose rejected ({reason}): {detail}")
        self.reason = reason


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class PoseSample:
    seq: int
    t_capture_ns: int
    t_publish_ns: int
    tracked: bool
    position_ned: tuple[float, float, float]
    q_frd_ned: tuple[float, float, float, float]

    @classmethod
    def untracked(cls, seq: int, t_capture_ns: int, t_publish_ns: int) -> PoseSample:
        """A frame the mocap lost (occlusion): no measurement, zeros and the identity quaternion on the wire."""
        return cls(seq, t_capture_ns, t_publish_ns, False, (0.0, 0.0, 0.0), IDENTITY_Q)


def pose_key(body: str) -> str:
    """Zenoh key expression of a body's pose: ``mocap/<body>/pose``."""
    if not _BODY_RE.match(body):
        raise ValueError(f"body name {body!r} must match [A-Za-z0-9_-]+")
    return f"mocap/{body}/pose"


def body_from_key(key: str) -> str | None:
    """Inverse of ``pose_key``; ``None`` for a key that is not a pose key."""
    parts = key.split("/")
    if len(parts) == 3 and parts[0] == "mocap" and parts[2] == "pose" and _BODY_RE.match(parts[1]):
        return parts[1]
    return None


def seq_delta(new: int, old: int) -> int:
    """Signed distance from ``old`` to ``new`` on the u32 seq circle, in [-2**31, 2**31).

    Positive when ``new`` is newer, so a wrap from 2**32 - 1 to 0 counts as one step forward.
    """
    return ((new - old + (SEQ_MODULUS >> 1)) % SEQ_MODULUS) - (SEQ_MODULUS >> 1)


def encode_pose(sample: PoseSample) -> bytes:
    """The 80-byte v1 payload (seq is taken modulo 2**32; values are not validated, ``decode_pose`` does that)."""
    flags = FLAG_TRACKED if sample.tracked else 0
    return _STRUCT.pack(
        VERSION,
        flags,
        0,
        sample.seq & 0xFFFFFFFF,
        int(sample.t_capture_ns),
        int(sample.t_publish_ns),
        *sample.position_ned,
        *sample.q_frd_ned,
    )


def decode_pose(payload: bytes | bytearray | memoryview) -> PoseSample:
    """Decode and validate one payload; raises ``PoseDecodeError`` with a counted reason."""
    if len(payload) != SIZE:
        raise PoseDecodeError("size", f"{len(payload)} bytes, expected {SIZE}")
    version, flags, _reserved, seq, t_cap, t_pub, px, py, pz, qw, qx, qy, qz = _STRUCT.unpack(payload)
    if version != VERSION:
        raise PoseDecodeError("version", f"version {version}, expected {VERSION}")
    values = (px, py, pz, qw, qx, qy, qz)
    if not all(math.isfinite(v) for v in values):
        raise PoseDecodeError("nonfinite", "position or quaternion is NaN/inf")
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise PoseDecodeError("quaternion", f"|q| = {norm:.6g}, expected 1")
    return PoseSample(seq, t_cap, t_pub, bool(flags & FLAG_TRACKED), (px, py, pz), (qw, qx, qy, qz))
