"""Every frame conversion of the project (DESIGN.md "Frames and units").

World frame NED, body frame FRD, quaternions (w, x, y, z) rotating body FRD into NED. Euler angles are ZYX
(yaw psi, pitch theta, roll phi), as PX4 and ArduPilot use them. Mocap source frames (Y-up, Z-up, ROS ENU/FLU) are
converted here and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """(w, x, y, z) of the ZYX rotation yaw-pitch-roll (body FRD -> NED)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quat(q: Quat) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of a unit quaternion (w, x, y, z); pitch in [-pi/2, pi/2]."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    s = 2 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conjugate(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Quat) -> Quat:
    n = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"cannot normalize quaternion {q!r}")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def rotate(q: Quat, v: Vec3) -> Vec3:
    """Rotate vector ``v`` by unit quaternion ``q`` (body -> world for q_frd_ned)."""
    w, x, y, z = quat_multiply(quat_multiply(q, (0.0, *v)), quat_conjugate(q))
    return (x, y, z)


def planar_from_ned(position_ned: Vec3, psi_line: float = 0.0) -> tuple[float, float, float]:
    """(x along the flight line, lateral offset to the right of it, altitude z = -Down) from a NED position.

    ``psi_line`` is the flight line's heading [rad] (0 = north, pi/2 = east).
    """
    n, e, d = position_ned
    c, s = math.cos(psi_line), math.sin(psi_line)
    return (c * n + s * e, -s * n + c * e, -d)


def ned_from_planar(x_line: float, y_lateral: float, z_alt: float, psi_line: float = 0.0) -> Vec3:
    """Inverse of ``planar_from_ned``."""
    c, s = math.cos(psi_line), math.sin(psi_line)
    return (c * x_line - s * y_lateral, s * x_line + c * y_lateral, -z_alt)


# --- more quaternion helpers -----------------------------------------------------------------------------------------

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


def quat_canonical(q: Quat) -> Quat:
    """The same rotation with w >= 0 (q and -q are one attitude)."""
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def quat_from_axis_angle(axis: Vec3, angle: float) -> Quat:
    """Rotation of ``angle`` [rad] about ``axis`` (need not be unit, must not be zero), right-hand rule."""
    n = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"rotation axis {axis!r} must be finite and non-zero")
    s = math.sin(angle / 2) / n
    return (math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s)


def quat_from_rotation_vector(rv: Vec3) -> Quat:
    """Exponential map: rotation of |rv| [rad] about rv (the zero vector gives the identity)."""
    angle = math.sqrt(rv[0] ** 2 + rv[1] ** 2 + rv[2] ** 2)
    if angle < 1e-12:
        # second-order series, exact to double precision at this size
        return quat_normalize((1.0, rv[0] / 2, rv[1] / 2, rv[2] / 2))
    return quat_from_axis_angle(rv, angle)


def rotation_vector_from_quat(q: Quat) -> Vec3:
    """Logarithmic map of a unit quaternion: axis * angle with angle in [0, pi]."""
    w, x, y, z = quat_canonical(q)
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return (2 * x, 2 * y, 2 * z)
    angle = 2 * math.atan2(s, w)
    return (x / s * angle, y / s * angle, z / s * angle)


def quat_angle_between(a: Quat, b: Quat) -> float:
    """Angle [rad, 0..pi] of the rotation taking attitude ``a`` to attitude ``b``."""
    d = abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
    return 2 * math.acos(min(1.0, d))


def quat_from_yaw(yaw: float) -> Quat:
    """Rotation about the NED Down axis by ``yaw`` [rad] (positive = clockwise seen from above, north to east)."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def rotate_yaw(v: Vec3, yaw: float) -> Vec3:
    """Rotate a NED vector about Down by ``yaw`` [rad] (north towards east)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def matrix_from_quat(q: Quat) -> tuple[Vec3, Vec3, Vec3]:
    """Rotation matrix (rows) of a unit quaternion: ``v_world = R @ v_body``."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def wrap_pi(angle: float) -> float:
    """Angle [rad] wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


# --- mocap source frames -> NED/FRD (DESIGN.md frames table) ---------------------------------------------------------
#
# Y-up and Z-up are one axis permutation applied to the ground axes and to the body axes alike (the rigid body is
# defined in the mocap software with the same axes as the ground at rest), so the quaternion's vector part maps like
# a position and w is unchanged. ROS uses different conventions for the world (ENU) and the body (FLU), so its
# quaternion is converted by q_ned = q_enu2ned * q * q_flu2frd.

_SQRT_HALF = math.sqrt(0.5)
Q_ENU_TO_NED: Quat = (0.0, _SQRT_HALF, _SQRT_HALF, 0.0)
"""NED <- ENU: rotation by pi about (North + East) / sqrt(2); maps ENU coordinates (e, n, u) to NED (n, e, -u)."""
Q_FLU_TO_FRD: Quat = (0.0, 1.0, 0.0, 0.0)
"""Body FLU <-> FRD: rotation by pi about the forward axis (its own inverse)."""


def ned_from_yup(p: Vec3) -> Vec3:
    """Y-up (Motive default: X, Y up, Z) position -> NED: (x, z, -y)."""
    return (p[0], p[2], -p[1])


def yup_from_ned(p: Vec3) -> Vec3:
    """Inverse of ``ned_from_yup``."""
    return (p[0], -p[2], p[1])


def q_ned_from_yup(q: Quat) -> Quat:
    """Y-up body -> Y-up world quaternion (w, x, y, z) -> FRD -> NED: (w, x, z, -y)."""
    return (q[0], q[1], q[3], -q[2])


def q_yup_from_ned(q: Quat) -> Quat:
    """Inverse of ``q_ned_from_yup``."""
    return (q[0], q[1], -q[3], q[2])


def ned_from_zup(p: Vec3) -> Vec3:
    """Z-up (Vicon, Qualisys, Motive Z-up: X, Y, Z up) position -> NED: (x, -y, -z)."""
    return (p[0], -p[1], -p[2])


def zup_from_ned(p: Vec3) -> Vec3:
    """Inverse of ``ned_from_zup`` (the mapping is its own inverse)."""
    return (p[0], -p[1], -p[2])


def q_ned_from_zup(q: Quat) -> Quat:
    """Z-up body -> Z-up world quaternion -> FRD -> NED: (w, x, -y, -z)."""
    return (q[0], q[1], -q[2], -q[3])


def q_zup_from_ned(q: Quat) -> Quat:
    """Inverse of ``q_ned_from_zup`` (its own inverse)."""
    return (q[0], q[1], -q[2], -q[3])


def ned_from_enu(p: Vec3) -> Vec3:
    """ROS ENU position -> NED: (y, x, -z)."""
    return (p[1], p[0], -p[2])


def enu_from_ned(p: Vec3) -> Vec3:
    """Inverse of ``ned_from_enu`` (its own inverse)."""
    return (p[1], p[0], -p[2])


def q_frd_ned_from_flu_enu(q: Quat) -> Quat:
    """ROS quaternion (w, x, y, z) rotating body FLU into ENU -> FRD into NED: q_enu2ned * q * q_flu2frd."""
    return quat_canonical(quat_multiply(quat_multiply(Q_ENU_TO_NED, q), Q_FLU_TO_FRD))


def q_flu_enu_from_frd_ned(q: Quat) -> Quat:
    """Inverse of ``q_frd_ned_from_flu_enu``: q_ned2enu * q * q_frd2flu."""
    return quat_canonical(quat_multiply(quat_multiply(quat_conjugate(Q_ENU_TO_NED), q), quat_conjugate(Q_FLU_TO_FRD)))


MOCAP_FRAMES = ("ned", "yup", "zup", "enu")
"""Source frames an adapter can declare: ``ned`` (already NED/FRD), ``yup``, ``zup``, ``enu`` (ROS ENU/FLU)."""

_TO_NED = {
    "ned": (lambda p: (p[0], p[1], p[2]), lambda q: (q[0], q[1], q[2], q[3])),
    "yup": (ned_from_yup, q_ned_from_yup),
    "zup": (ned_from_zup, q_ned_from_zup),
    "enu": (ned_from_enu, q_frd_ned_from_flu_enu),
}
_FROM_NED = {
    "ned": (lambda p: (p[0], p[1], p[2]), lambda q: (q[0], q[1], q[2], q[3])),
    "yup": (yup_from_ned, q_yup_from_ned),
    "zup": (zup_from_ned, q_zup_from_ned),
    "enu": (enu_from_ned, q_flu_enu_from_frd_ned),
}


@dataclass(frozen=True, slots=True)
class MocapFrame:
    """How a mocap system's ground and body axes relate to NED/FRD.

    ``source`` is one of ``MOCAP_FRAMES``. ``yaw_offset_rad`` is the heading (NED, north towards east) of the axis
    that the default mapping sends to North, for a mocap whose ground axes are not laid out along north: a point on
    that axis at 1 m is at ``(cos(yaw), sin(yaw), 0)`` in NED. 0 (the default) means the layout of the frames table.
    """

    source: str = "ned"
    yaw_offset_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.source not in MOCAP_FRAMES:
            raise ValueError(f"mocap frame source {self.source!r} must be one of {', '.join(MOCAP_FRAMES)}")
        if not math.isfinite(self.yaw_offset_rad) or abs(self.yaw_offset_rad) > 2 * math.pi:
            raise ValueError(f"mocap frame yaw_offset_rad {self.yaw_offset_rad!r} must be finite, within +-2*pi")

    def position_to_ned(self, p: Vec3) -> Vec3:
        return rotate_yaw(_TO_NED[self.source][0](p), self.yaw_offset_rad)

    def quat_to_ned(self, q: Quat) -> Quat:
        """Source body -> source world quaternion (w, x, y, z) -> q_frd_ned."""
        q_ned = _TO_NED[self.source][1](q)
        if self.yaw_offset_rad != 0.0:
            q_ned = quat_multiply(quat_from_yaw(self.yaw_offset_rad), q_ned)
        return q_ned

    def position_from_ned(self, p_ned: Vec3) -> Vec3:
        return _FROM_NED[self.source][0](rotate_yaw(p_ned, -self.yaw_offset_rad))

    def quat_from_ned(self, q_frd_ned: Quat) -> Quat:
        if self.yaw_offset_rad != 0.0:
            q_frd_ned = quat_multiply(quat_from_yaw(-self.yaw_offset_rad), q_frd_ned)
        return _FROM_NED[self.source][1](q_frd_ned)

    def to_ned(self, position: Vec3, q: Quat) -> tuple[Vec3, Quat]:
        """(position_ned, q_frd_ned) of a pose given in the source frame."""
        return self.position_to_ned(position), self.quat_to_ned(q)

    def from_ned(self, position_ned: Vec3, q_frd_ned: Quat) -> tuple[Vec3, Quat]:
        """Inverse of ``to_ned`` (used by emulators and tests that publish in a source frame)."""
        return self.position_from_ned(position_ned), self.quat_from_ned(q_frd_ned)


# --- the mocap systems' axis conventions (``pvtol mocap-bridge --system``) --------------------------------------------
#
# What each system streams by default, as a ``MOCAP_FRAMES`` source; the room's yaw offset and an ``--up`` override
# go through ``system_frame``. The rigid body must be defined level, nose along the ground X axis (frames table).

SYSTEM_FRAMES = {
    "natnet": "yup",      # OptiTrack Motive streaming, "Up Axis" Y (default); Motive's Z-up option streams (x, -z, y)
    "optitrack": "yup",   # libmotioncapture's NatNet backend passes Motive's axes through unchanged
    "vicon": "zup",       # Vicon DataStream (Tracker, Nexus): X, Y, Z up
    "qualisys": "zup",    # QTM real-time protocol 6D: X, Y, Z up (QTM's default global frame)
    "vrpn": "zup",        # as the VRPN server sends it: Vicon Tracker and QTM Z-up; Motive's VRPN stream is Y-up
    "mock": "zup",        # libmotioncapture's test backend
}
"""Default source frame per mocap system name."""

UP_AXES = {"y": "yup", "z": "zup"}


def system_frame(system: str, up: str | None = None, yaw_offset_rad: float = 0.0) -> MocapFrame:
    """The ``MocapFrame`` of a mocap system's stream: its default axes (``SYSTEM_FRAMES``), or ``up`` "y" / "z"."""
    if up is not None:
        if up not in UP_AXES:
            raise ValueError(f"mocap up axis {up!r} must be y or z")
        return MocapFrame(UP_AXES[up], yaw_offset_rad)
    if system not in SYSTEM_FRAMES:
        raise ValueError(f"mocap system {system!r} must be one of {', '.join(SYSTEM_FRAMES)}")
    return MocapFrame(SYSTEM_FRAMES[system], yaw_offset_rad)


# --- geodetic -> local NED (MAVLink ground truth given as lat/lon/alt) -----------------------------------------------

WGS84_A_M = 6378137.0
WGS84_F = 1 / 298.257223563
_WGS84_E2 = WGS84_F * (2 - WGS84_F)


def ecef_from_geodetic(lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
    """WGS-84 Earth-centred Earth-fixed coordinates [m] of a latitude, longitude [deg] and ellipsoid altitude [m]."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1 - _WGS84_E2 * sl * sl)
    return ((n + alt_m) * cl * math.cos(lon), (n + alt_m) * cl * math.sin(lon), (n * (1 - _WGS84_E2) + alt_m) * sl)


def ned_from_geodetic(
    lat_deg: float, lon_deg: float, alt_m: float, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> Vec3:
    """Local NED position [m] of a geodetic point relative to an origin (exact, through ECEF).

    The altitudes only need a common datum (AMSL or ellipsoid): their difference is what counts.
    """
    x, y, z = ecef_from_geodetic(lat_deg, lon_deg, alt_m)
    x0, y0, z0 = ecef_from_geodetic(lat0_deg, lon0_deg, alt0_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    sl, cl, so, co = math.sin(lat0), math.cos(lat0), math.sin(lon0), math.cos(lon0)
    north = -sl * co * dx - sl * so * dy + cl * dz
    east = -so * dx + co * dy
    down = -cl * co * dx - cl * so * dy - sl * dz
    return (north, east, down)


def body_rates_from_euler_rates(roll: float, pitch: float, roll_rate: float, pitch_rate: float,
                                yaw_rate: float) -> Vec3:
    """Body rates (p, q, r) [rad/s, FRD] of ZYX Euler-angle rates at attitude (roll, pitch)."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return (
        roll_rate - yaw_rate * sp,
        pitch_rate * cr + yaw_rate * sr * cp,
        -pitch_rate * sr + yaw_rate * cr * cp,
    )
