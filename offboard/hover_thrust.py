"""Online hover-thrust estimate for the thrust map (the idea of PX4's ``mc_hover_thrust_estimator``, on the mocap
velocity instead of the IMU).

Why: the laws' altitude loop (Eq. 9) has no integral action, so a hover thrust off by ``d`` leaves a steady altitude
error ``d g / kz1`` (0.025 m per 1 % with kz1 = 4): the fault campaign's lift-error cells fail the takeoff gate. The
force -> thrust map (``offboard.thrust``) is ours, not the law's, so correcting it leaves the law as published.

Model, vertical, airborne: ``m a = m g (T c / T_h) - m g`` with ``T`` the normalized thrust sent, ``c = cos(theta)
cos(roll)`` and ``T_h`` the true hover thrust, so one measurement is ``T_h = g T c / (a + g)``. ``a`` is the
derivative of the estimator's vertical velocity; it and ``T c`` go through the same first-order low-pass
(``accel_tau_s``) so their lags match. The estimate follows the measurement with time constant ``tau_s``, only while
the vehicle is airborne (``z >`` ``min_altitude_m``), not accelerating hard, not tilted much and not saturated, and
stays within ``bounds``. On the ground a vehicle that does not lift off gives no information (the ground carries
it), so a lift error too large for the law to take off with is not learned (HSC's bounded thrust, campaign).
"""

from __future__ import annotations

import math


class HoverThrustEstimator:
    """``update(dt, z, zdot, thrust, theta, roll, clamped) -> hover_thrust`` once per tick, after the send."""

    def __init__(self, hover_thrust: float, g: float, *, tau_s: float = 2.0, accel_tau_s: float = 0.2,
                 min_altitude_m: float = 0.15, max_accel_m_s2: float = 3.0, max_tilt_rad: float = math.radians(30),
                 bounds: tuple[float, float] = (0.1, 0.9)) -> None:
        if not (0.0 < hover_thrust < 1.0):
            raise ValueError(f"hover_thrust must be in (0, 1), got {hover_thrust!r}")
        if not (tau_s > 0 and accel_tau_s > 0):
            raise ValueError(f"tau_s and accel_tau_s must be > 0, got {tau_s!r}, {accel_tau_s!r}")
        self.value = float(hover_thrust)
        self.initial = float(hover_thrust)
        self.g = float(g)
        self.tau_s, self.accel_tau_s = float(tau_s), float(accel_tau_s)
        self.min_altitude_m, self.max_accel, self.max_tilt = min_altitude_m, max_accel_m_s2, max_tilt_rad
        self.lo, self.hi = bounds
        self.updates = 0
        self._zdot_prev: float | None = None
        self._a_f = 0.0
        self._tc_f: float | None = None

    def update(self, dt: float, z: float, zdot: float, thrust: float, theta: float, roll: float,
               clamped: bool) -> float:
        if not (dt > 0 and all(map(math.isfinite, (z, zdot, thrust, theta, roll)))):
            return self.value
        a = 0.0 if self._zdot_prev is None else (zdot - self._zdot_prev) / dt
        self._zdot_prev = zdot
        alpha = dt / (self.accel_tau_s + dt)
        tc = thrust * math.cos(theta) * math.cos(roll)
        self._a_f += alpha * (a - self._a_f)
        self._tc_f = tc if self._tc_f is None else self._tc_f + alpha * (tc - self._tc_f)
        airborne = z > self.min_altitude_m
        calm = abs(self._a_f) < self.max_accel and abs(theta) < self.max_tilt and abs(roll) < self.max_tilt
        if airborne and calm and not clamped:
            measured = self.g * self._tc_f / (self._a_f + self.g)
            k = dt / (self.tau_s + dt)
            self.value = min(self.hi, max(self.lo, self.value + k * (measured - self.value)))
            self.updates += 1
        return self.value
