"""The value checks of the telemetry the loop reads: a record reaches the link's snapshot only if it passes.

An ATTITUDE, ATTITUDE_QUATERNION or LOCAL_POSITION_NED with a NaN/inf or physically meaningless field (angles
beyond ``ANGLE_LIMIT_RAD``, rates beyond ``RATE_LIMIT_RAD_S``, positions beyond ``POSITION_LIMIT_M``, velocities
beyond ``VELOCITY_LIMIT_M_S``, a quaternion whose norm is off 1 by more than ``UNIT_QUATERNION_TOLERANCE``) is
dropped by the reader (``offboard.link_reader``) and counted in ``invalid_values``; the snapshot keeps the previous
valid record, which then ages, so the loop's staleness checks decide. Pure functions, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from interfaces.mavlink import mavlink

ANGLE_LIMIT_RAD = 100.0
"""|roll|, |pitch|, |yaw| of an accepted ATTITUDE [rad]: wrapped angles are within pi; this only refuses nonsense."""
RATE_LIMIT_RAD_S = 1000.0
"""|body rate| of an accepted ATTITUDE / ATTITUDE_QUATERNION [rad/s] (gyros saturate near 35-70 rad/s)."""
POSITION_LIMIT_M = 1.0e6
"""|x|, |y|, |z| of an accepted LOCAL_POSITION_NED [m]."""
VELOCITY_LIMIT_M_S = 1.0e4
"""|vx|, |vy|, |vz| of an accepted LOCAL_POSITION_NED [m/s]."""
UNIT_QUATERNION_TOLERANCE = 1e-3
"""Allowed | |q| - 1 | of an accepted ATTITUDE_QUATERNION (float32 on the wire stays far inside it)."""



def finite_within(limit: float, *values: float) -> bool:
    isfinite = math.isfinite
    for v in values:  # noqa: SIM110 - a loop, not all(generator): this checks every ATTITUDE / LOCAL_POSITION_NED
        if not (isfinite(v) and -limit <= v <= limit):
            return False
    return True


def _attitude_ok(msg) -> bool:
    return finite_within(ANGLE_LIMIT_RAD, msg.roll, msg.pitch, msg.yaw) and finite_within(
        RATE_LIMIT_RAD_S, msg.rollspeed, msg.pitchspeed, msg.yawspeed
    )


def _attitude_quaternion_ok(msg) -> bool:
    q = (msg.q1, msg.q2, msg.q3, msg.q4)
    if not finite_within(2.0, *q) or not finite_within(RATE_LIMIT_RAD_S, msg.rollspeed, msg.pitchspeed,
                                                         msg.yawspeed):
        return False
    return abs(math.sqrt(sum(v * v for v in q)) - 1.0) <= UNIT_QUATERNION_TOLERANCE


def _local_position_ok(msg) -> bool:
    return finite_within(POSITION_LIMIT_M, msg.x, msg.y, msg.z) and finite_within(
        VELOCITY_LIMIT_M_S, msg.vx, msg.vy, msg.vz
    )


VALUE_CHECKS: dict[int, Callable[[object], bool]] = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: _attitude_ok,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion_ok,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ok,
}
"""Telemetry the loop reads, validated before it reaches the snapshot (module docstring)."""
