"""Climb-rate controller of the emulated autopilot (hold, LAND, ArduPilot thrust-as-climb-rate).

PX4's vertical velocity loop (``MPC_Z_VEL_P_ACC`` = 4, ``MPC_Z_VEL_I_ACC`` = 2) reduced to one axis: the climb-rate
setpoint is ramped (``setpoint_accel_m_s2``, starting from the current climb rate), then an acceleration demand
``a = P (vz_ref - vz) + I int(vz_ref - vz) + dvz_ref/dt`` (up positive), clipped, and the collective thrust the
autopilot *believes* gives it, ``thrust = hover_thrust_param * (1 + a / g) / cos(theta)``. ``hover_thrust_param`` is the
autopilot's parameter (PX4 MPC_THR_HOVER, ArduPilot MOT_THST_HOVER), not the airframe's true hover thrust, so a
mismatch shows up as a steady velocity error until the integral absorbs it, as on a real vehicle. The integral is
frozen while the output or the motors clip (anti-windup).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.config_schema import check, setting

__all__ = ["VerticalControlParams", "ClimbRateController"]


@dataclass(frozen=True, slots=True)
class VerticalControlParams:
    vel_p_per_s: float = setting(4.0, gt=0)
    """Acceleration per climb-rate error [1/s] (PX4 MPC_Z_VEL_P_ACC)."""
    vel_i_per_s2: float = setting(2.0, ge=0)
    """Integral gain [1/s^2] (PX4 MPC_Z_VEL_I_ACC)."""
    vel_i_limit_m_s2: float = setting(4.0, ge=0)
    """Limit of the integral term [m/s^2]."""
    accel_max_m_s2: float = setting(5.0, ge=0)
    """Limit of the acceleration demand, up and down [m/s^2]."""
    thrust_min: float = setting(0.05, ge=0, lt=1)
    """Lowest normalized thrust the loop commands in flight (PX4 MPC_THR_MIN-like)."""
    setpoint_accel_m_s2: float = setting(2.0, ge=0)
    """The climb-rate setpoint is ramped at this rate [m/s^2] (PX4 smooths its setpoints likewise), with the ramp as
    acceleration feed-forward; 0 = steps."""

    def __post_init__(self) -> None:
        check(self)


class ClimbRateController:
    """Climb-rate PI with its integral; :meth:`thrust` runs every physics step."""

    __slots__ = ("_kp", "_ki", "_ilim", "_amax", "_tmin", "_g", "_slew", "integral", "_ref", "saturated")

    def __init__(self, params: VerticalControlParams | None = None, g: float = 9.81) -> None:
        p = params if params is not None else VerticalControlParams()
        self._kp = p.vel_p_per_s
        self._ki = p.vel_i_per_s2
        self._ilim = p.vel_i_limit_m_s2
        self._amax = p.accel_max_m_s2
        self._tmin = p.thrust_min
        self._g = g
        self._slew = p.setpoint_accel_m_s2
        self.integral = 0.0
        self._ref: float | None = None
        self.saturated = False
        """Set by the caller when the motors clipped at the last step: freezes the integral too."""

    def reset(self) -> None:
        self.integral = 0.0
        self._ref = None

    @property
    def reference(self) -> float | None:
        """The ramped climb-rate setpoint of the last step [m/s, up] (None after a reset)."""
        return self._ref

    def thrust(self, vz_sp_up: float, vz_up: float, theta: float, hover_thrust: float, dt: float) -> float:
        """Normalized collective thrust [0, 1] for a climb-rate setpoint [m/s, up positive].

        Anti-windup: the integral only moves while neither the acceleration limit nor the thrust range clips.
        """
        ff = 0.0
        slew = self._slew
        if slew > 0.0:
            ref = self._ref if self._ref is not None else vz_up
            step = slew * dt
            if vz_sp_up > ref + step:
                ref += step
                ff = slew
            elif vz_sp_up < ref - step:
                ref -= step
                ff = -slew
            else:
                ref = vz_sp_up
            self._ref = ref
            vz_sp_up = ref
        e = vz_sp_up - vz_up
        i = self.integral
        a = self._kp * e + i + ff
        amax = self._amax
        clipped = False
        if a < -amax:
            a, clipped = -amax, True
        elif a > amax:
            a, clipped = amax, True
        c = math.cos(theta)
        if c < 0.5:
            c = 0.5
        thrust = hover_thrust * (1.0 + a / self._g) / c
        tmin = self._tmin
        if thrust < tmin:
            thrust, clipped = tmin, True
        elif thrust > 1.0:
            thrust, clipped = 1.0, True
        if not clipped and not self.saturated:
            i += self._ki * e * dt
            ilim = self._ilim
            self.integral = -ilim if i < -ilim else (ilim if i > ilim else i)
        return thrust
