"""Longitudinal mode: the law flies x, z, theta; small regulators hold the lateral offset and the yaw.

Frames (DESIGN.md): the flight line has heading ``psi_line``; ``y_lat`` is the offset to the right of it
(``interfaces.frames.planar_from_ned``). The setpoint is the ZYX Euler attitude (roll, pitch, yaw) of
``interfaces.frames.quat_from_euler``. DESIGN.md's ``theta`` (FRD pitch, nose-up positive) *is* that Euler pitch, so
``pitch = theta_ref`` with no sign change.

With ZYX angles, yaw ``psi_line``, the thrust ``T`` along body -Z gives, in flight-line axes,
``m a_x = -T cos(phi) sin(theta)``, ``m a_y = T sin(phi)``, ``m a_z = T cos(phi) cos(theta) - m g``:
positive roll (right wing down) accelerates the vehicle to the right, and roll scales the longitudinal plane's
force by ``cos(phi)``. Hence:

Lateral regulator (roll setpoint): a PD on the offset, limited::

    phi = clamp(-(kp y_lat + kd y_lat_dot), -roll_max, +roll_max)

Linearised, ``y'' = g phi``: ``y'' + g kd y' + g kp y = 0``. Defaults kp = 0.1 rad/m, kd = 0.14 rad/(m/s) give
``omega = sqrt(g kp)`` = 1 rad/s, ``zeta = g kd / (2 omega)`` = 0.69: slow and gentle, well below the
longitudinal dynamics, so it does not disturb the law; ``roll_max`` = 10 deg bounds the coupling (cos 10 deg = 0.985).

Roll compensation: sending ``u1 / cos(phi)`` restores the planar model exactly (``roll_compensated_force``).

Yaw: the setpoint yaw is ``psi_line`` (the autopilot's own yaw loop holds it; no extra damping needed), plus an
optional ``yaw_offset`` when the autopilot's heading reference differs from the mocap's (autopilot yaw - mocap yaw,
e.g. a magnetometer heading without mocap fused into the autopilot).

Combined tilt limit: the tilt of the thrust axis is ``acos(cos(phi) cos(theta))``. Pitch (the law's axis) has
priority: it is limited to ``tilt_max`` on its own, then roll gets what is left,
``|phi| <= acos(cos(tilt_max) / cos(theta))``.

Pure functions of their arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.config_schema import check, setting
from interfaces.frames import Quat, quat_from_euler
from interfaces.records import one_call_init


@dataclass(frozen=True, slots=True)
class LateralGains:
    """Lateral PD (``[lateral]``): holds the vehicle on the flight line with roll."""

    kp_rad_per_m: float = setting(0.1, ge=0)
    """Roll per metre of lateral offset."""
    kd_rad_per_mps: float = setting(0.14, ge=0)
    """Roll per m/s of lateral speed."""
    roll_max_deg: float = setting(10.0, gt=0, le=45)
    """Roll setpoint limit."""

    def __post_init__(self) -> None:
        check(self)

    @property
    def roll_max(self) -> float:
        return math.radians(self.roll_max_deg)


def roll_setpoint(y_lat: float, y_lat_dot: float, gains: LateralGains) -> float:
    """Roll [rad] that pushes the vehicle back to the flight line (see the module docstring)."""
    phi = -(gains.kp_rad_per_m * y_lat + gains.kd_rad_per_mps * y_lat_dot)
    return max(-gains.roll_max, min(gains.roll_max, phi))


def limit_combined_tilt(roll: float, pitch: float, tilt_max: float) -> tuple[float, float, bool]:
    """(roll, pitch) with ``acos(cos roll cos pitch) <= tilt_max``, pitch first; and whether a limit acted."""
    limited = False
    if abs(pitch) > tilt_max:
        pitch, limited = math.copysign(tilt_max, pitch), True
    ratio = math.cos(tilt_max) / math.cos(pitch)
    roll_room = math.acos(min(1.0, ratio))
    if abs(roll) > roll_room:
        roll, limited = math.copysign(roll_room, roll), True
    return roll, pitch, limited


def roll_compensated_force(u1: float, roll: float) -> float:
    """``u1 / cos(roll)``: the thrust that keeps the longitudinal plane's force ``u1`` while rolled."""
    return u1 / math.cos(roll)


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class LongitudinalAttitude:
    """The composed attitude: angles [rad], the quaternion (w, x, y, z) FRD->NED, and whether the tilt was limited."""

    roll: float
    pitch: float
    yaw: float
    q_frd_ned: Quat
    tilt_limited: bool


def compose_attitude(theta_ref: float, y_lat: float, y_lat_dot: float, psi_line: float, gains: LateralGains,
                     tilt_max: float, yaw_offset: float = 0.0, roll_offset: float = 0.0) -> LongitudinalAttitude:
    """Full attitude setpoint: roll from the lateral PD (plus ``roll_offset``, the autopilot's roll frame off the
    mocap's), pitch = ``theta_ref``, yaw = ``psi_line + yaw_offset``, combined tilt limit, then
    ``quat_from_euler``."""
    values = (theta_ref, y_lat, y_lat_dot, psi_line, yaw_offset, roll_offset)
    if not all(map(math.isfinite, values)):
        raise ValueError(f"compose_attitude needs finite inputs, got {values!r}")
    roll = roll_setpoint(y_lat, y_lat_dot, gains) + roll_offset
    roll, pitch, limited = limit_combined_tilt(roll, theta_ref, tilt_max)
    yaw = math.remainder(psi_line + yaw_offset, 2.0 * math.pi)
    return LongitudinalAttitude(roll, pitch, yaw, quat_from_euler(roll, pitch, yaw), limited)
