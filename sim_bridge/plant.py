"""PVTOL plant of the paper's Eqs. 2-4 with Eq. 8's motor mixing, motor limits and an optional motor lag.

Pure: no I/O, no clock, no transport. Coordinates are DESIGN.md's planar ones: ``x`` along the flight line [m],
``z`` altitude (= -Down) [m], ``theta`` pitch [rad] (FRD, nose-up positive). State order everywhere here is
``(x, xdot, z, zdot, theta, thetadot)``, the field order of :class:`controllers.types.PlanarState`.

Model (Eqs. 2-4, printed signs; DESIGN.md's convention makes them hold as printed)::

    m xdd     = -u1 sin(theta) + eps u2 cos(theta)
    m zdd     =  u1 cos(theta) + eps u2 sin(theta) - m g
    J thetadd =  u2

Motor numbering (Eq. 8: ``u1 = f1 + f2``, ``u2 = l (f1 - f2)``): with nose-up positive pitch and ``J thetadd = u2``,
``u2 > 0`` must lift the nose, so **motor 1 is the FRONT motor (pair)** and motor 2 the REAR one. The paper's Fig. 8
labels the rear pair ``f1`` under its own sign convention; here the front pair is ``f1`` (for a quadcopter flown as a
PVTOL: ``f1 = f_front_left + f_front_right``, ``f2 = f_rear_left + f_rear_right``).

Building blocks: :func:`derivatives` (Eqs. 2-4), :func:`mix` / :func:`unmix` (Eq. 8), :func:`saturate_motors`
(each motor force into ``[0, f_max]``), :func:`rk4_step` (generic fixed-step RK4, ``fun(t, y) -> dy``), and the small
stateful :class:`Plant` with ``step(u1_cmd, u2_cmd, dt)`` (zero-order hold of the command over ``dt``). The equations
and the RK4 step themselves are :mod:`sim_bridge.pvtol_dynamics`, the one copy the vehicle's airframe and the
scenario integrate too.
Ground contact is not modelled here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

from controllers.types import G, PlanarState
from sim_bridge.pvtol_dynamics import accelerations, coefficients, rk4_body, rk4_motors, rk4_step

__all__ = [
    "PlantParams",
    "Plant",
    "derivatives",
    "mix",
    "unmix",
    "saturate_motors",
    "rk4_step",
    "hover_state",
]


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Physical parameters of the simulated PVTOL. Ranges are checked on construction (ValueError names the field).

    The defaults are the paper's scenario (ERRATA "choices the paper leaves open"): m = 1 kg, J = 1 kg m^2, g = 9.81,
    eps = 0, no thrust limit, no motor lag. :meth:`flight` gives a preset with limits and lag on.
    """

    m: float = 1.0
    """Mass [kg], > 0."""
    J: float = 1.0
    """Pitch moment of inertia [kg m^2], > 0."""
    l: float = 0.25
    """Arm: distance from the centre of mass to each motor (pair) along the body x axis [m], > 0. The paper gives
    no value; it only matters once motor forces are limited or lagged (Eq. 8)."""
    g: float = G
    """Gravitational acceleration [m/s^2], >= 0."""
    eps: float = 0.0
    """Coupling between the pitch torque and the lateral force (Eqs. 2-3) [1/m], any finite value (0 = Eqs. 5-7),
    as the paper defines it at its J = 1: with another ``J`` the force is ``eps (1 kg m^2 / J) u2``, the same per
    angular acceleration (:func:`sim_bridge.pvtol_dynamics.coefficients`)."""
    f_max: float | None = None
    """Per-motor (pair) thrust limit [N], > 0; each motor force is clipped to ``[0, f_max]``. ``None``: no limit at
    all (the ideal model: motor forces may even be negative), the default for the paper scenario."""
    motor_tau_s: float = 0.0
    """First-order motor time constant [s], >= 0; 0 = off (forces follow the command instantly)."""
    motor_efficiency: tuple[float, float] = (1.0, 1.0)
    """Fraction of its (clipped) command each motor (pair) delivers, (front f1, rear f2), each in (0, 1]: a weak
    motor (worn rotor, tired ESC). Its force limit shrinks with it (``efficiency * f_max``). The controllers do not
    know it: the attitude loop's integrator has to absorb the torque it causes, the altitude loop the lost lift."""
    drag_kdv: float = 0.0
    """Linear drag on the translational velocity [N/(m/s)], >= 0: ``-kdv (xdot, zdot)`` (PX4 SIH's first-order
    drag ``_Fa_E = -SIH_KDV v_E``, ``Sih::generate_force_and_torques``); 0 = the paper's Eqs. 2-4 exactly."""
    drag_kdw: float = 0.0
    """Linear angular damping [N m/(rad/s)], >= 0: ``-kdw thetadot`` (SIH ``_Ma_B = -SIH_KDW w_B``); 0 = none."""

    def __post_init__(self) -> None:
        eff = self.motor_efficiency
        if (
            not isinstance(eff, tuple)
            or len(eff) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 < v <= 1.0 for v in eff)
        ):
            raise ValueError(f"PlantParams.motor_efficiency must be two numbers in (0, 1] (front, rear), got {eff!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if (f.name == "f_max" and value is None) or f.name == "motor_efficiency":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"PlantParams.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"PlantParams.{f.name} must be finite, got {value!r}")
        for name in ("m", "J", "l"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PlantParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.g < 0:
            raise ValueError(f"PlantParams.g must be >= 0, got {self.g!r}")
        if self.f_max is not None and self.f_max <= 0:
            raise ValueError(f"PlantParams.f_max must be > 0 or None, got {self.f_max!r}")
        if self.motor_tau_s < 0:
            raise ValueError(f"PlantParams.motor_tau_s must be >= 0, got {self.motor_tau_s!r}")
        for name in ("drag_kdv", "drag_kdw"):
            if getattr(self, name) < 0:
                raise ValueError(f"PlantParams.{name} must be >= 0, got {getattr(self, name)!r}")

    @property
    def drag(self) -> bool:
        """Any drag (``drag_kdv`` or ``drag_kdw`` > 0): then the model is Eqs. 2-4 plus SIH's linear drag terms."""
        return self.drag_kdv != 0.0 or self.drag_kdw != 0.0

    @property
    def weak_motor(self) -> bool:
        """A motor delivers less than its command (``motor_efficiency`` != (1, 1))."""
        return self.motor_efficiency != (1.0, 1.0)

    @property
    def hover_force_n(self) -> float:
        """Force per motor (pair) at hover, ``m g / 2`` [N]."""
        return 0.5 * self.m * self.g

    @classmethod
    def flight(cls, **overrides) -> PlantParams:
        """Preset for flying through the offboard stack: thrust limit and motor lag on.

        ``f_max = m g`` per motor pair (thrust-to-weight ratio 2) and ``motor_tau_s = 0.03`` (a small quadcopter's
        ESC + rotor), on top of the paper's m, J, g. Keyword overrides replace any field.
        """
        base = cls()
        defaults = {"f_max": base.m * base.g, "motor_tau_s": 0.03}
        if "m" in overrides or "g" in overrides:
            defaults["f_max"] = overrides.get("m", base.m) * overrides.get("g", base.g)
        defaults.update(overrides)
        return replace(base, **defaults)


def derivatives(state6: Sequence[float], u1: float, u2: float, params: PlantParams) -> tuple[float, ...]:
    """Time derivative of ``(x, xdot, z, zdot, theta, thetadot)`` under thrust ``u1`` [N] and torque ``u2`` [N m].

    Eqs. 2-4 with ``params.eps`` (Eqs. 5-7 when eps = 0), plus the linear drag ``-drag_kdv (xdot, zdot) / m`` and
    ``-drag_kdw thetadot / J`` (exact zeros when not set): :func:`sim_bridge.pvtol_dynamics.accelerations`. Only the
    first six entries of ``state6`` are read (a longer vector, e.g. with motor-force states appended, is fine).
    """
    xd = state6[1]
    zd = state6[3]
    thd = state6[5]
    xdd, zdd, thdd = accelerations(coefficients(params), u1, u2, state6[4], xd, zd, thd)
    return xd, xdd, zd, zdd, thd, thdd


def mix(u1: float, u2: float, l: float) -> tuple[float, float]:
    """Motor forces ``(f1, f2)`` [N] (f1 = FRONT) giving thrust ``u1`` [N] and torque ``u2`` [N m]: inverse of Eq. 8."""
    half_diff = 0.5 * u2 / l
    half_sum = 0.5 * u1
    return half_sum + half_diff, half_sum - half_diff


def unmix(f1: float, f2: float, l: float) -> tuple[float, float]:
    """Eq. 8: ``u1 = f1 + f2``, ``u2 = l (f1 - f2)`` from the front (f1) and rear (f2) motor forces [N]."""
    return f1 + f2, l * (f1 - f2)


def saturate_motors(f1: float, f2: float, f_max: float | None) -> tuple[float, float, bool]:
    """Clip each motor force to ``[0, f_max]`` [N]; returns ``(f1, f2, clipped)``.

    ``f_max=None`` is the ideal model: nothing is clipped (``clipped`` is False). NaN passes through unclipped.
    """
    if f_max is None:
        return f1, f2, False
    c1 = 0.0 if f1 < 0.0 else (f_max if f1 > f_max else f1)
    c2 = 0.0 if f2 < 0.0 else (f_max if f2 > f_max else f2)
    return c1, c2, (c1 != f1 or c2 != f2) and not (f1 != f1 or f2 != f2)


def hover_state(x: float = 0.0, z: float = 1.0) -> PlanarState:
    """At rest and level at ``(x, z)``."""
    return PlanarState(float(x), 0.0, float(z), 0.0, 0.0, 0.0)


class Plant:
    """Stateful PVTOL: holds the state, the time and the motor forces; advances with :meth:`step`.

    ``step(u1_cmd, u2_cmd, dt)`` holds the command over ``dt`` (zero-order hold), mixes it into motor commands (Eq. 8
    inverse, f1 = FRONT), clips them to ``[0, f_max]`` when a limit is set, and integrates with RK4. With
    ``motor_tau_s > 0`` the two motor forces are extra states, ``f_i' = (f_i_cmd - f_i) / tau``, integrated with the
    body in the same RK4 (steps longer than ``tau / 2`` are split into equal sub-steps so the lag stays stable).

    A weak motor (``motor_efficiency``) delivers that fraction of its clipped command (the lag, if any, converges to
    it).

    Attributes (read-only properties): ``state`` (:class:`PlanarState`), ``t`` [s], ``motor_forces`` (f1, f2) [N]
    actually acting, ``motor_commands`` (f1, f2) [N] after clipping (before the efficiency), ``clipped`` (the last
    step's command was clipped), ``clip_count`` (steps whose command was clipped), ``params``.
    """

    __slots__ = ("_params", "_y", "_t", "_f", "_fcmd", "_clipped", "_clip_count")

    def __init__(
        self,
        params: PlantParams | None = None,
        state: PlanarState | Sequence[float] | None = None,
        *,
        t0: float = 0.0,
        motor_forces: tuple[float, float] | None = None,
    ) -> None:
        """``state`` defaults to hover at x = 0, z = 1 m; ``motor_forces`` (only used with a motor lag) default to
        the hover force ``m g / 2`` each (clipped to ``f_max``)."""
        self._params = params if params is not None else PlantParams()
        if not isinstance(self._params, PlantParams):
            raise ValueError(f"params must be a PlantParams, got {type(self._params).__name__}")
        self.reset(state, t0=t0, motor_forces=motor_forces)

    def reset(
        self,
        state: PlanarState | Sequence[float] | None = None,
        *,
        t0: float = 0.0,
        motor_forces: tuple[float, float] | None = None,
    ) -> None:
        """Set state, time and motor forces (same defaults as the constructor)."""
        if state is None:
            state = hover_state()
        y = state.as_tuple() if isinstance(state, PlanarState) else tuple(float(v) for v in state)
        if len(y) != 6 or not all(math.isfinite(v) for v in y):
            raise ValueError(f"state must be 6 finite numbers (x, xdot, z, zdot, theta, thetadot), got {state!r}")
        if not math.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0!r}")
        p = self._params
        if motor_forces is None:
            hover = p.hover_force_n
            motor_forces = saturate_motors(hover, hover, p.f_max)[:2]
        f1, f2 = (float(v) for v in motor_forces)
        if not (math.isfinite(f1) and math.isfinite(f2)):
            raise ValueError(f"motor_forces must be finite, got {motor_forces!r}")
        self._y = y
        self._t = float(t0)
        self._f = (f1, f2)
        self._fcmd = (f1, f2)
        self._clipped = False
        self._clip_count = 0

    # -- read-only views -------------------------------------------------------------------------------------------
    @property
    def params(self) -> PlantParams:
        return self._params

    @property
    def state(self) -> PlanarState:
        return PlanarState(*self._y)

    @property
    def t(self) -> float:
        return self._t

    @property
    def motor_forces(self) -> tuple[float, float]:
        """Forces (front f1, rear f2) [N] acting now (after limits and lag)."""
        return self._f

    @property
    def motor_commands(self) -> tuple[float, float]:
        """Motor force commands (f1, f2) [N] of the last step, after clipping."""
        return self._fcmd

    @property
    def clipped(self) -> bool:
        return self._clipped

    @property
    def clip_count(self) -> int:
        return self._clip_count

    def thrust_torque(self) -> tuple[float, float]:
        """``(u1, u2)`` acting now, from the motor forces (Eq. 8)."""
        return unmix(self._f[0], self._f[1], self._params.l)

    def accelerations(self) -> tuple[float, float, float]:
        """``(xdd, zdd, thetadd)`` at the current state and motor forces (e.g. for an emulated IMU)."""
        u1, u2 = self.thrust_torque()
        d = derivatives(self._y, u1, u2, self._params)
        return d[1], d[3], d[5]

    # -- dynamics --------------------------------------------------------------------------------------------------
    def step(self, u1_cmd: float, u2_cmd: float, dt: float) -> PlanarState:
        """Advance by ``dt`` [s] holding thrust ``u1_cmd`` [N] and torque ``u2_cmd`` [N m]; returns the new state."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0 and finite, got {dt!r}")
        if not (math.isfinite(u1_cmd) and math.isfinite(u2_cmd)):
            raise ValueError(f"command must be finite, got u1_cmd={u1_cmd!r}, u2_cmd={u2_cmd!r}")
        p = self._params
        k = coefficients(p)
        weak = p.weak_motor
        if p.f_max is None and p.motor_tau_s == 0.0 and not weak:
            # Ideal actuators: the forces are the exact mix of the command; integrate (u1, u2) directly.
            self._fcmd = self._f = mix(u1_cmd, u2_cmd, p.l)
            self._clipped = False
            self._y = rk4_body(k, self._t, self._y, dt, (u1_cmd, u2_cmd))
            self._t += dt
            return self.state
        f1c, f2c, clipped = saturate_motors(*mix(u1_cmd, u2_cmd, p.l), p.f_max)
        self._fcmd = (f1c, f2c)
        self._clipped = clipped
        self._clip_count += clipped
        if weak:  # what the motors deliver of their command
            f1c, f2c = f1c * p.motor_efficiency[0], f2c * p.motor_efficiency[1]
        if p.motor_tau_s == 0.0:
            self._f = (f1c, f2c)
            self._y = rk4_body(k, self._t, self._y, dt, unmix(f1c, f2c, p.l))
            self._t += dt
            return self.state
        tau = p.motor_tau_s
        n_sub = max(1, math.ceil(dt / (0.5 * tau) - 1e-9))
        h = dt / n_sub
        y = (*self._y, *self._f)
        t = self._t
        for _ in range(n_sub):
            y = rk4_motors(k, p.l, tau, t, y, h, (f1c, f2c))
            t += h
        self._y = y[:6]
        self._f = (y[6], y[7])
        self._t += dt
        return self.state
