"""PX4-like pitch attitude controller of the emulated autopilot: attitude error -> rate setpoint (P) -> rate PID.

The structure is PX4's ``mc_att_control`` / ``mc_rate_control`` reduced to the PVTOL's one rotational axis:

1. the pitch setpoint is clipped to the tilt limit (``tilt_max_deg``, PX4 ``MPC_TILTMAX_AIR`` = 45 deg);
2. ``rate_sp = attitude_p * (theta_sp - theta) + rate_ff``, clipped to ``rate_max_deg_s`` (PX4 ``MC_PITCH_P`` = 6.5,
   ``MC_PITCHRATE_MAX`` = 220 deg/s);
3. a PID on the rate error gives a commanded angular acceleration
   ``alpha = rate_p * e + rate_i * int(e) - rate_d * d(rate)/dt`` (derivative on the measurement, as PX4), with the
   integral term clipped to ``rate_i_limit_rad_s2`` and frozen while the torque saturates;
4. the torque is ``u2 = J * alpha``.

Gains are in physical units (1/s, 1/s^2, dimensionless) instead of PX4's normalised-torque units, so they do not
depend on the airframe: the torque scale is the airframe's nominal ``J`` (``AirframeConfig.autopilot_inertia_kgm2``:
the flavour's real airframe, ``sim_bridge.airframe_config``), i.e. the emulated autopilot is assumed tuned for the
airframe it flies unless an ``inertia_scale`` / ``tuned_inertia_kgm2`` says otherwise; the integrator's limit is a
fraction of full torque, as in the autopilots (``rate_i_limit``). A pure law in the house style: gains in, state in,
setpoint out; the small integrator state lives in :class:`PitchRateController` and ``dt`` is an argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.config_schema import check, setting

__all__ = ["AttitudeControlParams", "PitchRateController", "pitch_rate_setpoint", "RATE_I_LIMIT_FRACTION",
           "rate_i_limit"]

RATE_I_LIMIT_FRACTION = {"px4": 0.3, "ardupilot": 0.5}
"""The rate integrator's limit as a fraction of full pitch torque: PX4 MC_PR_INT_LIM 0.30
(src/modules/mc_rate_control/mc_rate_control_params.c), ArduPilot ATC_RAT_PIT_IMAX 0.5
(AC_ATC_MULTI_RATE_RP_IMAX, libraries/AC_AttitudeControl/AC_AttitudeControl_Multi.h)."""


@dataclass(frozen=True, slots=True)
class AttitudeControlParams:
    """Default gains of the emulated attitude controller (documented PX4 equivalents in the module docstring)."""

    attitude_p_per_s: float = setting(6.5, gt=0)
    """Pitch angle P [1/s]: rate setpoint per angle error (PX4 MC_PITCH_P)."""
    rate_max_deg_s: float = setting(220.0, gt=0)
    """Pitch rate setpoint limit [deg/s] (PX4 MC_PITCHRATE_MAX)."""
    tilt_max_deg: float = setting(45.0, gt=0, lt=90)
    """Pitch setpoint limit [deg] (PX4 MPC_TILTMAX_AIR)."""
    rate_p_per_s: float = setting(20.0, gt=0)
    """Rate P [1/s]: angular acceleration per rate error."""
    rate_i_per_s2: float = setting(10.0, ge=0)
    """Rate I [1/s^2]."""
    rate_d: float = setting(0.0, ge=0, unit="1")
    """Rate D [-]: angular acceleration per rate derivative (on the measurement)."""
    rate_i_limit_rad_s2: float | None = setting(None, ge=0)
    """Limit of the integral term [rad/s^2]; absent = the flavour's fraction of full torque (PX4 MC_PR_INT_LIM 0.3,
    ArduPilot ATC_RAT_PIT_IMAX 0.5) times the airframe's full pitch acceleration ``arm x f_max / J``."""

    def __post_init__(self) -> None:
        check(self)

    @property
    def rate_max_rad_s(self) -> float:
        return math.radians(self.rate_max_deg_s)

    @property
    def tilt_max_rad(self) -> float:
        return math.radians(self.tilt_max_deg)


def rate_i_limit(params: AttitudeControlParams, autopilot: str, full_accel_rad_s2: float) -> float:
    """The rate integrator's limit [rad/s^2]: the configured one, else ``RATE_I_LIMIT_FRACTION`` of the airframe's
    full pitch acceleration (a fraction of torque in the autopilots, so it follows the airframe)."""
    if params.rate_i_limit_rad_s2 is not None:
        return params.rate_i_limit_rad_s2
    return RATE_I_LIMIT_FRACTION[autopilot] * full_accel_rad_s2


def pitch_rate_setpoint(params: AttitudeControlParams, theta_sp: float, theta: float, rate_ff: float = 0.0) -> float:
    """Stage 1-2: the pitch rate setpoint [rad/s] for a pitch setpoint [rad] (tilt- and rate-limited)."""
    tilt = params.tilt_max_rad
    theta_sp = -tilt if theta_sp < -tilt else (tilt if theta_sp > tilt else theta_sp)
    rate = params.attitude_p_per_s * (theta_sp - theta) + rate_ff
    rmax = params.rate_max_rad_s
    return -rmax if rate < -rmax else (rmax if rate > rmax else rate)


class PitchRateController:
    """Stages 1-3 with the rate PID's state (integral, previous rate). Plain floats: it runs every physics step."""

    __slots__ = ("_kp_att", "_tilt", "_rmax", "_kp", "_ki", "_kd", "_ilim", "integral", "_prev_rate", "saturated")

    def __init__(self, params: AttitudeControlParams | None = None, i_limit_rad_s2: float | None = None) -> None:
        """``i_limit_rad_s2``: the integrator's limit (``rate_i_limit``); absent = ``params``', or none at all."""
        p = params if params is not None else AttitudeControlParams()
        self._kp_att = p.attitude_p_per_s
        self._tilt = p.tilt_max_rad
        self._rmax = p.rate_max_rad_s
        self._kp = p.rate_p_per_s
        self._ki = p.rate_i_per_s2
        self._kd = p.rate_d
        ilim = i_limit_rad_s2 if i_limit_rad_s2 is not None else p.rate_i_limit_rad_s2
        self._ilim = math.inf if ilim is None else ilim
        self.integral = 0.0
        self._prev_rate: float | None = None
        self.saturated = False
        """Set by the caller when the last torque was clipped by the motors: freezes the integral (anti-windup)."""

    def reset(self) -> None:
        """Clear the integral and the derivative memory (PX4 resets them while landed)."""
        self.integral = 0.0
        self._prev_rate = None
        self.saturated = False

    def rate_setpoint(self, theta_sp: float, theta: float, rate_ff: float = 0.0) -> float:
        """Pitch rate setpoint [rad/s]: tilt-limited attitude P plus feed-forward, rate-limited."""
        tilt = self._tilt
        if theta_sp < -tilt:
            theta_sp = -tilt
        elif theta_sp > tilt:
            theta_sp = tilt
        rate = self._kp_att * (theta_sp - theta) + rate_ff
        rmax = self._rmax
        return -rmax if rate < -rmax else (rmax if rate > rmax else rate)

    def angular_accel(self, rate_sp: float, rate: float, dt: float) -> float:
        """Commanded pitch angular acceleration [rad/s^2] from the rate setpoint and the measured rate."""
        rmax = self._rmax
        if rate_sp < -rmax:
            rate_sp = -rmax
        elif rate_sp > rmax:
            rate_sp = rmax
        e = rate_sp - rate
        if not self.saturated:
            i = self.integral + self._ki * e * dt
            ilim = self._ilim
            self.integral = -ilim if i < -ilim else (ilim if i > ilim else i)
        d = 0.0
        if self._kd != 0.0 and self._prev_rate is not None and dt > 0.0:
            d = (rate - self._prev_rate) / dt
        self._prev_rate = rate
        return self._kp * e + self.integral - self._kd * d
