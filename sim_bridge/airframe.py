"""The physical vehicle: the plant's PVTOL dynamics plus ground contact, on scalar attributes.

``Airframe.step(u1_cmd, u2_cmd, dt)`` is, step for step and float for float, :meth:`sim_bridge.plant.Plant.step`
(Eqs. 2-4, Eq. 8 mixing with motor 1 = FRONT, per-motor clipping to ``[0, f_max]``, a weak motor's
``motor_efficiency``, optional first-order motor lag integrated with the body in one RK4, the same sub-stepping rule):
both integrate with :mod:`sim_bridge.pvtol_dynamics`, the one copy of the equations and the RK4 step
(``tests/sim_bridge/test_vehicle_airframe.py`` checks the two against each other and ``pvtol bench vehicle`` measures
both). With the plant's ``drag_kdv`` / ``drag_kdw`` (PX4 SIH's linear drag) the equations carry the drag terms; with
both 0 they subtract exact zeros, so the paper's plant stays bit for bit what it was.

On top of the plant (which has no ground), ground contact at altitude ``z = 0``:

- resting: while the vertical force ``u1 cos(theta) + eps u2 sin(theta) - m g`` (level on the ground) is not
  positive, the body does not move (the legs hold it level: ``theta = 0``, all rates zero) while the motors keep
  spinning up or down with their lag;
- lift-off: as soon as that force is positive the body is integrated again from rest;
- touchdown: a step that ends below the ground puts the vehicle back on it at rest; the touchdown speed is recorded
  (``last_impact_speed_m_s``) so the vehicle can report a hard landing.

``actuator_to_force`` turns the autopilot's collective motor command into the force the motors make, through the
motors' true curve (``sim_bridge.thrust_curve.MotorCurve``, full force ``m g / hover_thrust``); ``thrust_to_force``
is the linear map through the airframe's *true* hover thrust (``force = thrust / hover_thrust * m g``), which is what
the curve gives when the autopilot's linearisation matches the motors. The autopilot's hover parameter need not match
either (it does not on the real SITLs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sim_bridge.plant import PlantParams, mix, unmix
from sim_bridge.pvtol_dynamics import accelerations, coefficients, lag_stages, rk4_body, rk4_motors_held
from sim_bridge.thrust_curve import MotorCurve

__all__ = ["Airframe"]

_INF = math.inf


class Airframe:
    """State ``(x, xdot, z, zdot, theta, thetadot)`` (plain float attributes), motor forces ``f1`` (front), ``f2``."""

    __slots__ = (
        "params",
        "hover_thrust",
        "force_per_thrust_n",
        "motor",
        "_k",
        "_m",
        "_l",
        "_g",
        "_fmax",
        "_tau",
        "_ideal",
        "_weak",
        "_e1",
        "_e2",
        "_sub_dt",
        "_sub_n",
        "_sub_h",
        "x",
        "xd",
        "z",
        "zd",
        "th",
        "thd",
        "f1",
        "f2",
        "on_ground",
        "clipped",
        "clip_count",
        "impacts",
        "last_impact_speed_m_s",
        "max_impact_speed_m_s",
    )

    def __init__(
        self,
        params: PlantParams,
        hover_thrust: float,
        state: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        motor_forces: tuple[float, float] = (0.0, 0.0),
        motor_curve: tuple[float, float, float] = (0.0, 0.0, 1.0),
    ) -> None:
        """``motor_curve``: the motors' true (expo, spin_min, spin_max); the default is linear (PX4 SIH)."""
        if not isinstance(params, PlantParams):
            raise ValueError(f"params must be a PlantParams, got {type(params).__name__}")
        if not (0.0 < hover_thrust < 1.0):
            raise ValueError(f"hover_thrust must be in (0, 1), got {hover_thrust!r}")
        y = tuple(float(v) for v in state)
        if len(y) != 6 or not all(math.isfinite(v) for v in y):
            raise ValueError(f"state must be 6 finite numbers (x, xdot, z, zdot, theta, thetadot), got {state!r}")
        self.params = params
        self.hover_thrust = float(hover_thrust)
        self.force_per_thrust_n = params.m * params.g / self.hover_thrust
        """Force [N] of normalized thrust 1.0 (linear thrust model through the true hover thrust)."""
        self.motor = MotorCurve(*motor_curve, self.force_per_thrust_n)
        """The motors' actuator -> collective force map."""
        self._k = coefficients(params)
        self._m = params.m
        self._l = params.l
        self._g = params.g
        self._fmax = params.f_max
        self._tau = params.motor_tau_s
        self._weak = params.weak_motor
        self._e1, self._e2 = (float(v) for v in params.motor_efficiency)
        self._ideal = params.f_max is None and params.motor_tau_s == 0.0 and not self._weak
        self._sub_dt = self._sub_h = -1.0  # the motor-lag sub-steps of the last step length (step)
        self._sub_n = 1
        self.x, self.xd, self.z, self.zd, self.th, self.thd = y
        self.f1, self.f2 = (float(motor_forces[0]), float(motor_forces[1]))
        self.on_ground = False
        if self.z <= 0.0:
            self._rest()
        self.clipped = False
        self.clip_count = 0
        self.impacts = 0
        self.last_impact_speed_m_s = 0.0
        self.max_impact_speed_m_s = 0.0

    # -- views ------------------------------------------------------------------------------------------------------
    @property
    def state6(self) -> tuple[float, float, float, float, float, float]:
        return (self.x, self.xd, self.z, self.zd, self.th, self.thd)

    def thrust_torque(self) -> tuple[float, float]:
        """``(u1, u2)`` [N, N m] the motors make now (Eq. 8)."""
        return unmix(self.f1, self.f2, self._l)

    def thrust_to_force(self, thrust: float) -> float:
        return thrust * self.force_per_thrust_n

    def actuator_to_force(self, actuator: float) -> float:
        """Collective force [N] of a motor command in [0, 1] (the motors' true curve)."""
        return self.motor.force(actuator)

    def accelerations(self) -> tuple[float, float, float]:
        """``(xdd, zdd, thetadd)`` now (zero while resting on the ground), e.g. for an emulated IMU."""
        if self.on_ground:
            return 0.0, 0.0, 0.0
        u1, u2 = self.thrust_torque()
        return accelerations(self._k, u1, u2, self.th, self.xd, self.zd, self.thd)

    def _rest(self) -> None:
        self.z = 0.0
        self.xd = self.zd = self.th = self.thd = 0.0
        self.on_ground = True

    # -- dynamics ---------------------------------------------------------------------------------------------------
    def step(self, u1_cmd: float, u2_cmd: float, dt: float) -> None:
        """Advance by ``dt`` [s] holding thrust ``u1_cmd`` [N] and torque ``u2_cmd`` [N m] (zero-order hold)."""
        l = self._l
        m = self._m
        if self._ideal:
            self.f1, self.f2 = mix(u1_cmd, u2_cmd, l)
            self.clipped = False
            if self.on_ground and u1_cmd - m * self._g <= 0.0:
                return
            self._rk4_const(u1_cmd, u2_cmd, dt)
        else:
            # saturate_motors(*mix(u1_cmd, u2_cmd, l), f_max), written out (every physics step)
            half_diff = 0.5 * u2_cmd / l
            half_sum = 0.5 * u1_cmd
            f1 = half_sum + half_diff
            f2 = half_sum - half_diff
            fmax = self._fmax
            if fmax is None:
                c1, c2 = f1, f2
                self.clipped = False
            else:
                c1 = 0.0 if f1 < 0.0 else (fmax if f1 > fmax else f1)
                c2 = 0.0 if f2 < 0.0 else (fmax if f2 > fmax else f2)
                clipped = self.clipped = (c1 != f1 or c2 != f2) and not (f1 != f1 or f2 != f2)
                if clipped:
                    self.clip_count += 1
            if self._weak:  # a weak motor delivers a fraction of its command (Plant.step, same floats)
                c1 = c1 * self._e1
                c2 = c2 * self._e2
            tau = self._tau
            if tau == 0.0:
                self.f1, self.f2 = c1, c2
                if self.on_ground and c1 + c2 - m * self._g <= 0.0:
                    return
                self._rk4_const(*unmix(c1, c2, l), dt)
            else:
                if dt != self._sub_dt:  # Plant.step's sub-steps, kept for the (constant) physics step
                    n = self._sub_n = max(1, math.ceil(dt / (0.5 * tau) - 1e-9))
                    self._sub_h = dt / n
                    self._sub_dt = dt
                h = self._sub_h
                k = self._k
                mg = m * self._g
                for _ in range(self._sub_n):
                    if self.on_ground and self.f1 + self.f2 - mg <= 0.0:
                        self._lag_only(c1, c2, h)
                    else:
                        self.x, self.xd, self.z, self.zd, self.th, self.thd, self.f1, self.f2 = rk4_motors_held(
                            k, l, tau, self.x, self.xd, self.z, self.zd, self.th, self.thd, self.f1, self.f2, h,
                            c1, c2)
                        self.on_ground = False
                        if self.z < 0.0:
                            self._touchdown()
                return
        if self.z < 0.0:
            self._touchdown()
        else:
            self.on_ground = False

    def _touchdown(self) -> None:
        speed = -self.zd if self.zd < 0.0 else 0.0
        if not self.on_ground:
            self.impacts += 1
            self.last_impact_speed_m_s = speed
            if speed > self.max_impact_speed_m_s:
                self.max_impact_speed_m_s = speed
        self._rest()

    def _rk4_const(self, u1: float, u2: float, dt: float) -> None:
        self.x, self.xd, self.z, self.zd, self.th, self.thd = rk4_body(self._k, 0.0, self.state6, dt, (u1, u2))

    def _lag_only(self, f1c: float, f2c: float, h: float) -> None:
        # The motors alone (body at rest on the ground): the motor half of rk4_motors.
        self.f1 = lag_stages(self.f1, f1c, self._tau, h)[1]
        self.f2 = lag_stages(self.f2, f2c, self._tau, h)[1]
