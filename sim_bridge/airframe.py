"""The physical vehicle: the plant's PVTOL dynamics in a fast inlined integrator, plus ground contact.

``Airframe.step(u1_cmd, u2_cmd, dt)`` is, step for step and float for float, :meth:`sim_bridge.plant.Plant.step`
(Eqs. 2-4, Eq. 8 mixing with motor 1 = FRONT, per-motor clipping to ``[0, f_max]``, a weak motor's
``motor_efficiency``, optional first-order motor lag integrated with the body in one RK4, the same sub-stepping rule)
written out with scalar locals instead of generic tuples and closures: the vehicle runs it 1000 times per simulated
second, so this is its hot path (``tests/vehicle/test_vehicle_airframe.py`` checks it against ``Plant`` and
``pvtol bench vehicle`` measures both).

With the plant's ``drag_kdv`` / ``drag_kdw`` (PX4 SIH's linear drag) the integrators carry the drag terms
(``plant.derivatives`` with drag, operation for operation); with both 0 they subtract exact zeros, so the paper's
plant stays bit for bit what it was.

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

from sim_bridge.plant import PlantParams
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
        "_m",
        "_J",
        "_l",
        "_g",
        "_eps",
        "_fmax",
        "_tau",
        "_ideal",
        "_weak",
        "_e1",
        "_e2",
        "_kv",
        "_kw",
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
        self._m = params.m
        self._J = params.J
        self._l = params.l
        self._g = params.g
        self._eps = params.eps
        self._fmax = params.f_max
        self._tau = params.motor_tau_s
        self._weak = params.weak_motor
        self._e1, self._e2 = (float(v) for v in params.motor_efficiency)
        self._ideal = params.f_max is None and params.motor_tau_s == 0.0 and not self._weak
        self._kv = params.drag_kdv
        self._kw = params.drag_kdw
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
        return self.f1 + self.f2, self._l * (self.f1 - self.f2)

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
        s, c = math.sin(self.th), math.cos(self.th)
        e = self._eps * u2
        kv = self._kv
        return ((-u1 * s + e * c - kv * self.xd) / self._m, (u1 * c + e * s - kv * self.zd) / self._m - self._g,
                (u2 - self._kw * self.thd) / self._J)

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
            half_diff = 0.5 * u2_cmd / l
            half_sum = 0.5 * u1_cmd
            self.f1 = half_sum + half_diff
            self.f2 = half_sum - half_diff
            self.clipped = False
            if self.on_ground and u1_cmd - m * self._g <= 0.0:
                return
            self._rk4_const(u1_cmd, u2_cmd, dt)
        else:
            half_diff = 0.5 * u2_cmd / l
            half_sum = 0.5 * u1_cmd
            f1 = half_sum + half_diff
            f2 = half_sum - half_diff
            fmax = self._fmax
            if fmax is None:
                c1, c2, clipped = f1, f2, False
            else:
                c1 = 0.0 if f1 < 0.0 else (fmax if f1 > fmax else f1)
                c2 = 0.0 if f2 < 0.0 else (fmax if f2 > fmax else f2)
                clipped = (c1 != f1 or c2 != f2) and not (f1 != f1 or f2 != f2)
            self.clipped = clipped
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
                self._rk4_const(c1 + c2, l * (c1 - c2), dt)
            else:
                n_sub = max(1, math.ceil(dt / (0.5 * tau) - 1e-9))
                h = dt / n_sub
                for _ in range(n_sub):
                    if self.on_ground and self.f1 + self.f2 - m * self._g <= 0.0:
                        self._lag_only(c1, c2, h)
                    else:
                        self._rk4_lag(c1, c2, h)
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
        # Plant.step's rk4_step(derivatives) with constant (u1, u2), unrolled; same operation order, same floats.
        # With drag_kdv = drag_kdw = 0 the drag terms subtract exact zeros: the paper's plant, bit for bit.
        m = self._m
        g = self._g
        J = self._J
        kv = self._kv
        kw = self._kw
        e = self._eps * u2
        sin = math.sin
        cos = math.cos
        h2 = 0.5 * dt
        x, xd, z, zd, th, thd = self.x, self.xd, self.z, self.zd, self.th, self.thd
        s = sin(th)
        c = cos(th)
        k1xd = (-u1 * s + e * c - kv * xd) / m
        k1zd = (u1 * c + e * s - kv * zd) / m - g
        k1thd = (u2 - kw * thd) / J
        xd2 = xd + h2 * k1xd
        zd2 = zd + h2 * k1zd
        th2 = th + h2 * thd
        thd2 = thd + h2 * k1thd
        s = sin(th2)
        c = cos(th2)
        k2xd = (-u1 * s + e * c - kv * xd2) / m
        k2zd = (u1 * c + e * s - kv * zd2) / m - g
        k2thd = (u2 - kw * thd2) / J
        xd3 = xd + h2 * k2xd
        zd3 = zd + h2 * k2zd
        th3 = th + h2 * thd2
        thd3 = thd + h2 * k2thd
        s = sin(th3)
        c = cos(th3)
        k3xd = (-u1 * s + e * c - kv * xd3) / m
        k3zd = (u1 * c + e * s - kv * zd3) / m - g
        k3thd = (u2 - kw * thd3) / J
        xd4 = xd + dt * k3xd
        zd4 = zd + dt * k3zd
        th4 = th + dt * thd3
        thd4 = thd + dt * k3thd
        s = sin(th4)
        c = cos(th4)
        k4xd = (-u1 * s + e * c - kv * xd4) / m
        k4zd = (u1 * c + e * s - kv * zd4) / m - g
        k4thd = (u2 - kw * thd4) / J
        h6 = dt / 6.0
        self.x = x + h6 * (xd + 2.0 * xd2 + 2.0 * xd3 + xd4)
        self.xd = xd + h6 * (k1xd + 2.0 * k2xd + 2.0 * k3xd + k4xd)
        self.z = z + h6 * (zd + 2.0 * zd2 + 2.0 * zd3 + zd4)
        self.zd = zd + h6 * (k1zd + 2.0 * k2zd + 2.0 * k3zd + k4zd)
        self.th = th + h6 * (thd + 2.0 * thd2 + 2.0 * thd3 + thd4)
        self.thd = thd + h6 * (k1thd + 2.0 * k2thd + 2.0 * k3thd + k4thd)

    def _rk4_lag(self, f1c: float, f2c: float, h: float) -> None:
        # Plant.step's 8-state RK4 (motor lag), unrolled, same operation order; drag terms as in _rk4_const.
        m = self._m
        g = self._g
        J = self._J
        l = self._l
        eps = self._eps
        tau = self._tau
        kv = self._kv
        kw = self._kw
        sin = math.sin
        cos = math.cos
        h2 = 0.5 * h
        x, xd, z, zd, th, thd, f1, f2 = self.x, self.xd, self.z, self.zd, self.th, self.thd, self.f1, self.f2

        u1 = f1 + f2
        u2 = l * (f1 - f2)
        e = eps * u2
        s = sin(th)
        c = cos(th)
        k1xd = (-u1 * s + e * c - kv * xd) / m
        k1zd = (u1 * c + e * s - kv * zd) / m - g
        k1thd = (u2 - kw * thd) / J
        k1f1 = (f1c - f1) / tau
        k1f2 = (f2c - f2) / tau
        xd2 = xd + h2 * k1xd
        zd2 = zd + h2 * k1zd
        th2 = th + h2 * thd
        thd2 = thd + h2 * k1thd
        f1_2 = f1 + h2 * k1f1
        f2_2 = f2 + h2 * k1f2
        u1 = f1_2 + f2_2
        u2 = l * (f1_2 - f2_2)
        e = eps * u2
        s = sin(th2)
        c = cos(th2)
        k2xd = (-u1 * s + e * c - kv * xd2) / m
        k2zd = (u1 * c + e * s - kv * zd2) / m - g
        k2thd = (u2 - kw * thd2) / J
        k2f1 = (f1c - f1_2) / tau
        k2f2 = (f2c - f2_2) / tau
        xd3 = xd + h2 * k2xd
        zd3 = zd + h2 * k2zd
        th3 = th + h2 * thd2
        thd3 = thd + h2 * k2thd
        f1_3 = f1 + h2 * k2f1
        f2_3 = f2 + h2 * k2f2
        u1 = f1_3 + f2_3
        u2 = l * (f1_3 - f2_3)
        e = eps * u2
        s = sin(th3)
        c = cos(th3)
        k3xd = (-u1 * s + e * c - kv * xd3) / m
        k3zd = (u1 * c + e * s - kv * zd3) / m - g
        k3thd = (u2 - kw * thd3) / J
        k3f1 = (f1c - f1_3) / tau
        k3f2 = (f2c - f2_3) / tau
        xd4 = xd + h * k3xd
        zd4 = zd + h * k3zd
        th4 = th + h * thd3
        thd4 = thd + h * k3thd
        f1_4 = f1 + h * k3f1
        f2_4 = f2 + h * k3f2
        u1 = f1_4 + f2_4
        u2 = l * (f1_4 - f2_4)
        e = eps * u2
        s = sin(th4)
        c = cos(th4)
        k4xd = (-u1 * s + e * c - kv * xd4) / m
        k4zd = (u1 * c + e * s - kv * zd4) / m - g
        k4thd = (u2 - kw * thd4) / J
        k4f1 = (f1c - f1_4) / tau
        k4f2 = (f2c - f2_4) / tau
        h6 = h / 6.0
        self.x = x + h6 * (xd + 2.0 * xd2 + 2.0 * xd3 + xd4)
        self.xd = xd + h6 * (k1xd + 2.0 * k2xd + 2.0 * k3xd + k4xd)
        self.z = z + h6 * (zd + 2.0 * zd2 + 2.0 * zd3 + zd4)
        self.zd = zd + h6 * (k1zd + 2.0 * k2zd + 2.0 * k3zd + k4zd)
        self.th = th + h6 * (thd + 2.0 * thd2 + 2.0 * thd3 + thd4)
        self.thd = thd + h6 * (k1thd + 2.0 * k2thd + 2.0 * k3thd + k4thd)
        self.f1 = f1 + h6 * (k1f1 + 2.0 * k2f1 + 2.0 * k3f1 + k4f1)
        self.f2 = f2 + h6 * (k1f2 + 2.0 * k2f2 + 2.0 * k3f2 + k4f2)
        self.on_ground = False

    def _lag_only(self, f1c: float, f2c: float, h: float) -> None:
        # The motors alone (body at rest on the ground), same RK4 as _rk4_lag restricted to f1, f2.
        tau = self._tau
        h2 = 0.5 * h
        h6 = h / 6.0
        for name, fc in (("f1", f1c), ("f2", f2c)):
            f = getattr(self, name)
            k1 = (fc - f) / tau
            k2 = (fc - (f + h2 * k1)) / tau
            k3 = (fc - (f + h2 * k2)) / tau
            k4 = (fc - (f + h * k3)) / tau
            setattr(self, name, f + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
