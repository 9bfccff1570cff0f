"""ArduPilot's attitude target on the PVTOL's pitch axis: ``AC_AttitudeControl`` input shaping, as ArduCopter's
modes feed it (``libraries/AC_AttitudeControl/AC_AttitudeControl.cpp``), and the angle boost
(``AC_AttitudeControl_Multi.cpp``).

ArduPilot does not fly a setpoint directly: it keeps its own attitude target (``_attitude_target``, here ``theta_t``)
and target angular velocity (``_ang_vel_target_rads``, here ``omega_t``), moves them towards what it is asked for
with acceleration limits, and its angle controller follows the target. One step (``dt``), pitch only:

- ``update_attitude_target``: ``theta_t += omega_t dt`` (first, at every input call);
- ``input_rate_bf_roll_pitch_yaw_rads(rate)`` (GUIDED body rates, attitude ignored): ``omega_t`` slews towards
  ``rate`` by at most ``ATC_ACCEL_P_MAX dt`` (``input_shaping_ang_vel`` with ``ACRO_RP_RATE_TC`` = 0, its default):
  the rates are integrated into the attitude target, never flown as rates;
- ``input_quaternion(q_des, rate_ff)`` (GUIDED attitude, attitude + rates, the guided timeout's level attitude, and
  here also ALT_HOLD/LAND's level attitude): ``omega_t = input_shaping_angle(theta_des - theta_t, ATC_INPUT_TC,
  ATC_ACCEL_P_MAX, omega_t, rate_ff, ATC_RATE_P_MAX)`` = slew-limited ``rate_ff + sqrt_controller(error, 1 /
  ATC_INPUT_TC, ATC_ACCEL_P_MAX)``; then the desired attitude itself advances by ``rate_ff dt`` (the caller's
  quaternion is passed by reference: GUIDED's stored attitude setpoint dead-reckons along its rates until the next
  message). With ``ATC_RATE_FF_ENAB`` = 0 both inputs skip the shaping (target = input, ``omega_t`` = rate / 0);
- ``attitude_controller_run_quat``: body-rate setpoint = ``sqrt_controller(theta_t - theta, ATC_ANG_PIT_P,
  clip(ATC_ACCEL_P_MAX / 2, 40, 720 deg/s^2))`` + the target rate as feed-forward (scaled down when the thrust
  error exceeds 30 deg, dropped above 60 deg), limited to ``ATC_RATE_P_MAX`` (0 = no limit). The rate loop that
  follows it is this vehicle's own (``sim_bridge.attitude_control``).

``sqrt_controller`` is ``libraries/AP_Math/control.cpp``. Angle boost (``get_throttle_boosted``, used by
``set_throttle_out(thrust, true, ...)`` in ``ModeGuided::angle_control_run``): with ``ATC_ANGLE_BOOST`` = 1,
``thrust x inverted_factor / clip(cos(theta_t), 0.1, 1)`` with ``inverted_factor = clip(10 cos(theta), 0, 1)``
(the target's tilt, not the vehicle's). Planar simplification: the target-frame to body-frame rotations of the
source are the identity on the pitch axis of a vehicle that never rolls or yaws off its line.
"""

from __future__ import annotations

import math

__all__ = ["sqrt_controller", "AttitudeTargetShaper", "angle_boost"]

_RP_CTRL_MIN = math.radians(40.0)  # AC_ATTITUDE_ACCEL_RP_CONTROLLER_MIN_RADSS
_RP_CTRL_MAX = math.radians(720.0)  # AC_ATTITUDE_ACCEL_RP_CONTROLLER_MAX_RADSS
_THRUST_ERROR_ANGLE = math.radians(30.0)  # AC_ATTITUDE_THRUST_ERROR_ANGLE_RAD


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """``sqrt_controller(error, p, second_ord_lim, dt)`` of AP_Math/control.cpp."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error) if error != 0.0 else 0.0
    else:
        linear_dist = second_ord_lim / (p * p)
        if error > linear_dist:
            rate = math.sqrt(2.0 * second_ord_lim * (error - linear_dist / 2.0))
        elif error < -linear_dist:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - linear_dist / 2.0))
        else:
            rate = error * p
    if dt > 0.0:
        lim = abs(error) / dt
        return -lim if rate < -lim else (lim if rate > lim else rate)
    return rate


def _slew(target: float, desired: float, accel_max: float, dt: float) -> float:
    """``input_shaping_ang_vel`` with ``input_tc`` = 0: the rate moves by at most ``accel_max dt``."""
    if accel_max > 0.0:
        d = accel_max * dt
        return target - d if desired < target - d else (target + d if desired > target + d else desired)
    return desired


def angle_boost(thrust: float, theta_target: float, theta: float) -> float:
    """``AC_AttitudeControl_Multi::get_throttle_boosted`` (ATC_ANGLE_BOOST enabled), planar."""
    inverted = 10.0 * math.cos(theta)
    inverted = 0.0 if inverted < 0.0 else (1.0 if inverted > 1.0 else inverted)
    c = math.cos(theta_target)
    c = 0.1 if c < 0.1 else (1.0 if c > 1.0 else c)
    return thrust * inverted / c


class AttitudeTargetShaper:
    """The pitch attitude target of ArduPilot's attitude controller (see the module docstring). Plain floats."""

    __slots__ = ("accel_max", "input_tc", "angle_p", "rate_max", "ff_enabled", "theta_t", "omega_t", "theta_des",
                 "thrust_error")

    def __init__(self) -> None:
        self.accel_max = math.radians(1100.0)
        self.input_tc = 0.15
        self.angle_p = 4.5
        self.rate_max = 0.0
        self.ff_enabled = True
        self.theta_t = 0.0
        """Attitude target pitch [rad] (``_attitude_target``)."""
        self.omega_t = 0.0
        """Target pitch rate [rad/s] (``_ang_vel_target_rads.y``)."""
        self.theta_des = 0.0
        """The desired attitude of the last ``quaternion`` input, advanced by its rate feed-forward."""
        self.thrust_error = 0.0

    def configure(self, accel_p_max_cdss: float, input_tc: float, angle_p: float, rate_p_max_degs: float,
                  ff_enabled: bool) -> None:
        """From the parameters ATC_ACCEL_P_MAX [cdeg/s^2], ATC_INPUT_TC [s], ATC_ANG_PIT_P, ATC_RATE_P_MAX [deg/s],
        ATC_RATE_FF_ENAB."""
        self.accel_max = math.radians(accel_p_max_cdss * 0.01)
        self.input_tc = input_tc
        self.angle_p = angle_p
        self.rate_max = math.radians(rate_p_max_degs)
        self.ff_enabled = ff_enabled

    def relax(self, theta: float) -> None:
        """``relax_attitude_controllers``: the target is the current attitude, at rest (landed, disarmed)."""
        self.theta_t = theta
        self.omega_t = 0.0
        self.theta_des = theta

    def rates(self, rate: float, dt: float) -> None:
        """``input_rate_bf_roll_pitch_yaw_rads`` (pitch)."""
        self.theta_t += self.omega_t * dt
        if self.ff_enabled:
            self.omega_t = _slew(self.omega_t, rate, self.accel_max, dt)
        else:
            self.theta_t += rate * dt
            self.omega_t = 0.0
        self.theta_des = self.theta_t

    def quaternion(self, theta_des: float, rate_ff: float, dt: float) -> None:
        """``input_quaternion`` (pitch); ``theta_des`` is the desired attitude, ``rate_ff`` its rate feed-forward."""
        self.theta_t += self.omega_t * dt
        rmax = self.rate_max
        if rmax > 0.0:
            rate_ff = -rmax if rate_ff < -rmax else (rmax if rate_ff > rmax else rate_ff)
        if self.ff_enabled:
            err = math.remainder(theta_des - self.theta_t, math.tau)
            desired = rate_ff + sqrt_controller(err, 1.0 / max(self.input_tc, 0.01), self.accel_max, dt)
            if rmax > 0.0:
                desired = -rmax if desired < -rmax else (rmax if desired > rmax else desired)
            self.omega_t = _slew(self.omega_t, desired, self.accel_max, dt)
        else:
            self.theta_t = theta_des
            self.omega_t = rate_ff
        self.theta_des = theta_des + rate_ff * dt

    def rate_setpoint(self, theta: float, dt: float) -> float:
        """``attitude_controller_run_quat``: the body pitch-rate setpoint [rad/s] for the rate loop."""
        err = self.theta_t - theta
        self.thrust_error = abs(err)
        accel = self.accel_max
        if accel != 0.0:
            lim = 0.5 * accel
            lim = _RP_CTRL_MIN if lim < _RP_CTRL_MIN else (_RP_CTRL_MAX if lim > _RP_CTRL_MAX else lim)
            rate = sqrt_controller(err, self.angle_p, lim, dt)
        else:
            rate = self.angle_p * err
        rmax = self.rate_max
        if rmax > 0.0:
            rate = -rmax if rate < -rmax else (rmax if rate > rmax else rate)
        te = self.thrust_error
        if te <= _THRUST_ERROR_ANGLE:
            rate += self.omega_t
        elif te <= 2.0 * _THRUST_ERROR_ANGLE:
            rate += self.omega_t * (1.0 - (te - _THRUST_ERROR_ANGLE) / _THRUST_ERROR_ANGLE)
        return rate
