"""The one copy of the PVTOL's equations of motion and of the RK4 step that integrates them.

The paper's model (vtol_control_overview.md Sec. 2, Eqs. 2-4; with ``eps = 0`` Eqs. 5-7, ERRATA.md "Model used
throughout"), in DESIGN.md's planar coordinates (``x`` along the flight line, ``z`` altitude, ``theta`` pitch,
nose-up positive) and symbols (``u1`` thrust [N], ``u2`` pitch torque [N m], ``m``, ``J``, ``g``, ``eps``)::

    m xdd     = -u1 sin(theta) + eps u2 cos(theta)  - kdv xdot
    m zdd     =  u1 cos(theta) + eps u2 sin(theta)  - kdv zdot  - m g
    J thetadd =  u2                                 - kdw thetadot

(with J != 1, ``eps u2`` reads ``eps (1 kg m^2 / J) u2``: :func:`coefficients`.)

The ``kdv`` / ``kdw`` terms are PX4 SIH's linear drag (``Sih::generate_force_and_torques``), off (exact zeros)
in the paper's plant. Eq. 8 gives the motor forces: ``u1 = f1 + f2``, ``u2 = l (f1 - f2)``, f1 the FRONT motor (pair);
a first-order motor lag makes them states: ``f_i' = (f_i_cmd - f_i) / tau``.

Who calls it: :class:`sim_bridge.plant.Plant` (the reference model), :class:`sim_bridge.airframe.Airframe` (the
vehicle's hot path, plus ground contact) and :func:`tools.scenario.run_scenario` (the paper's Sec. 4 scenario, the law
evaluated inside the RK4 stages). Floating point: one operation order for all of them, so a trajectory is the same
float for float whichever of them flies it (``tests/sim_bridge/test_vehicle_airframe.py``).

- :func:`accelerations`: Eqs. 2-4 at one state;
- :func:`rk4_body`: one classical RK4 step of the body's six states under an input ``(u1, u2)`` that is either held
  over the step or a function of the stage (a continuous-time control law);
- :func:`rk4_motors`: the same step with the two motor forces as states (motor lag);
  :func:`rk4_motors_held`: its held-command case written out (the vehicle's every physics step);
- :func:`rk4_step`: the generic RK4 step (``fun(t, y) -> dy``) they unroll, for any other ODE.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

__all__ = ["PAPER_J", "Coefficients", "coefficients", "accelerations", "rk4_body", "rk4_motors", "rk4_motors_held",
           "lag_stages", "rk4_step"]

_sin = math.sin
_cos = math.cos


PAPER_J = 1.0
"""The paper's J [kg m^2]: the inertia its ``eps`` is defined at (``coefficients``)."""


class Coefficients(NamedTuple):
    """The constants of Eqs. 2-4: mass ``m`` [kg], inertia ``J`` [kg m^2], ``g`` [m/s^2], the coupling ``eps``
    (lateral force per N m of THIS airframe's torque, ``coefficients``), linear drag ``kdv`` [N/(m/s)] and ``kdw``
    [N m/(rad/s)]."""

    m: float
    J: float
    g: float
    eps: float
    kdv: float = 0.0
    kdw: float = 0.0


def coefficients(params, *, drag: bool = True) -> Coefficients:
    """The :class:`Coefficients` of a :class:`sim_bridge.plant.PlantParams` (``drag=False``: the paper's Eqs. 2-4
    without the SIH drag terms, whatever the params say).

    ``params.eps`` keeps the paper's meaning at any J: the coupling of the paper's input ``u2`` = ``PAPER_J x
    thetadd`` (its J = 1 model), i.e. the lateral force is ``eps x PAPER_J x`` the angular acceleration the torque
    gives. On an airframe with J != 1 the same angular acceleration takes ``J / PAPER_J`` times the torque, so the
    per-torque coefficient is ``eps x PAPER_J / J`` (exactly ``eps`` at J = 1, the scenario's plant). Taken literally
    (per N m) on the simulated vehicle's 0.025 / 0.0077 kg m^2 airframes, the eps faults would shrink 40-130x.
    """
    kv, kw = (params.drag_kdv, params.drag_kdw) if drag else (0.0, 0.0)
    return Coefficients(params.m, params.J, params.g, params.eps * (PAPER_J / params.J), kv, kw)


def accelerations(k: Coefficients, u1: float, u2: float, th: float, xd: float, zd: float, thd: float
                  ) -> tuple[float, float, float]:
    """``(xdd, zdd, thetadd)`` of Eqs. 2-4 (+ drag) under thrust ``u1`` [N] and torque ``u2`` [N m]."""
    m, J, g, eps, kv, kw = k
    s = _sin(th)
    c = _cos(th)
    e = eps * u2
    return (-u1 * s + e * c - kv * xd) / m, (u1 * c + e * s - kv * zd) / m - g, (u2 - kw * thd) / J


Inputs = Callable[[float, float, float, float, float, float, float], tuple[float, float]]
"""``inputs(t, x, xdot, z, zdot, theta, thetadot) -> (u1, u2)``: the input at one RK4 stage."""


def rk4_body(k: Coefficients, t: float, y: Sequence[float], dt: float,
             u: tuple[float, float] | Sequence[tuple[float, float]] | Inputs
             ) -> tuple[float, float, float, float, float, float]:
    """One RK4 step of ``(x, xdot, z, zdot, theta, thetadot)`` from ``t`` to ``t + dt``.

    ``u``: ``(u1, u2)`` held over the step (zero-order hold); four ``(u1, u2)`` pairs, one a stage; or
    ``inputs(t, *stage_state) -> (u1, u2)`` called at the four stages ``t, t + dt/2, t + dt/2, t + dt`` in that order
    (a control law evaluated inside the step). :func:`rk4_step`'s operations, unrolled.
    """
    law = callable(u)
    staged = not law and len(u) == 4
    x, xd, z, zd, th, thd = y
    h2 = 0.5 * dt
    u1, u2 = u(t, x, xd, z, zd, th, thd) if law else (u[0] if staged else u)
    a1x, a1z, a1t = accelerations(k, u1, u2, th, xd, zd, thd)
    x2 = x + h2 * xd
    xd2 = xd + h2 * a1x
    z2 = z + h2 * zd
    zd2 = zd + h2 * a1z
    th2 = th + h2 * thd
    thd2 = thd + h2 * a1t
    if law:
        u1, u2 = u(t + h2, x2, xd2, z2, zd2, th2, thd2)
    elif staged:
        u1, u2 = u[1]
    a2x, a2z, a2t = accelerations(k, u1, u2, th2, xd2, zd2, thd2)
    x3 = x + h2 * xd2
    xd3 = xd + h2 * a2x
    z3 = z + h2 * zd2
    zd3 = zd + h2 * a2z
    th3 = th + h2 * thd2
    thd3 = thd + h2 * a2t
    if law:
        u1, u2 = u(t + h2, x3, xd3, z3, zd3, th3, thd3)
    elif staged:
        u1, u2 = u[2]
    a3x, a3z, a3t = accelerations(k, u1, u2, th3, xd3, zd3, thd3)
    x4 = x + dt * xd3
    xd4 = xd + dt * a3x
    z4 = z + dt * zd3
    zd4 = zd + dt * a3z
    th4 = th + dt * thd3
    thd4 = thd + dt * a3t
    if law:
        u1, u2 = u(t + dt, x4, xd4, z4, zd4, th4, thd4)
    elif staged:
        u1, u2 = u[3]
    a4x, a4z, a4t = accelerations(k, u1, u2, th4, xd4, zd4, thd4)
    h6 = dt / 6.0
    return (
        x + h6 * (xd + 2.0 * xd2 + 2.0 * xd3 + xd4),
        xd + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
        z + h6 * (zd + 2.0 * zd2 + 2.0 * zd3 + zd4),
        zd + h6 * (a1z + 2.0 * a2z + 2.0 * a3z + a4z),
        th + h6 * (thd + 2.0 * thd2 + 2.0 * thd3 + thd4),
        thd + h6 * (a1t + 2.0 * a2t + 2.0 * a3t + a4t),
    )


def lag_stages(f: float, f_cmd: float, tau: float, h: float) -> tuple[tuple[float, float, float, float], float]:
    """One RK4 step of a lagged motor force alone, ``f' = (f_cmd - f) / tau``, its command held: the force at each
    of the four stages and the force at ``t + h``."""
    h2 = 0.5 * h
    k1 = (f_cmd - f) / tau
    f2 = f + h2 * k1
    k2 = (f_cmd - f2) / tau
    f3 = f + h2 * k2
    k3 = (f_cmd - f3) / tau
    f4 = f + h * k3
    k4 = (f_cmd - f4) / tau
    return (f, f2, f3, f4), f + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


MotorCommands = Callable[[float, float, float, float, float, float, float], tuple[float, float]]
"""``commands(t, x, xdot, z, zdot, theta, thetadot) -> (f1_cmd, f2_cmd)``: motor commands at one RK4 stage."""


def rk4_motors(k: Coefficients, l: float, tau: float, t: float, y: Sequence[float], h: float,
               f_cmd: tuple[float, float] | MotorCommands) -> tuple[float, ...]:
    """One RK4 step of the body and its two lagged motor forces, ``y = (x, ..., thetadot, f1, f2)`` (8 states).

    ``f_cmd``: the motor force commands ``(f1_cmd, f2_cmd)`` [N] held over the step, or ``commands(t, *stage_state)``
    called at each stage (then the motor rates depend on the body's stage state). Each stage's ``(u1, u2)`` is
    Eq. 8 of that stage's motor forces; the forces advance in the same RK4 (:func:`rk4_step` on the 8 states,
    unrolled).
    """
    f1, f2 = y[6], y[7]
    if not callable(f_cmd):  # held: the motors do not depend on the body, their stages come first
        return rk4_motors_held(k, l, tau, *y, h, f_cmd[0], f_cmd[1])
    h2 = 0.5 * h
    stage = [f1, f2]  # the motor forces of the stage being evaluated
    rates = []  # (k_f1, k_f2) of each stage

    def inputs(ts, x, xd, z, zd, th, thd):
        n = len(rates)
        if n:
            step = h if n == 3 else h2
            stage[0] = f1 + step * rates[-1][0]
            stage[1] = f2 + step * rates[-1][1]
        c1, c2 = f_cmd(ts, x, xd, z, zd, th, thd)
        a, b = stage
        rates.append(((c1 - a) / tau, (c2 - b) / tau))
        return a + b, l * (a - b)

    body = rk4_body(k, t, y[:6], h, inputs)
    (a1, b1), (a2, b2), (a3, b3), (a4, b4) = rates
    h6 = h / 6.0
    return (*body, f1 + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4), f2 + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4))


def rk4_motors_held(k: Coefficients, l: float, tau: float, x: float, xd: float, z: float, zd: float, th: float,
                    thd: float, f1: float, f2: float, h: float, c1: float, c2: float
                    ) -> tuple[float, float, float, float, float, float, float, float]:
    """:func:`rk4_motors` with the commands ``(c1, c2)`` held, on the 8 states as arguments: the simulated vehicle's
    hot path (every physics step), so :func:`lag_stages` (twice), the Eq. 8 stage inputs, :func:`rk4_body` and its
    four :func:`accelerations` are written out in one function, each with its own operations in its own order (the
    same floats: ``tests/sim_bridge/test_plant.py`` holds it to the composed functions). Python's calls and tuples
    cost more than the arithmetic at this size."""
    m, J, g, eps, kv, kw = k
    h2 = 0.5 * h
    # lag_stages(f1, c1, tau, h), lag_stages(f2, c2, tau, h)
    p1 = (c1 - f1) / tau
    a2 = f1 + h2 * p1
    p2 = (c1 - a2) / tau
    a3 = f1 + h2 * p2
    p3 = (c1 - a3) / tau
    a4 = f1 + h * p3
    p4 = (c1 - a4) / tau
    q1 = (c2 - f2) / tau
    b2 = f2 + h2 * q1
    q2 = (c2 - b2) / tau
    b3 = f2 + h2 * q2
    q3 = (c2 - b3) / tau
    b4 = f2 + h * q3
    q4 = (c2 - b4) / tau
    # rk4_body with the stage inputs (a_i + b_i, l (a_i - b_i)); accelerations() at each stage
    u1 = f1 + f2
    u2 = l * (f1 - f2)
    s = _sin(th)
    c = _cos(th)
    e = eps * u2
    a1x = (-u1 * s + e * c - kv * xd) / m
    a1z = (u1 * c + e * s - kv * zd) / m - g
    a1t = (u2 - kw * thd) / J
    xd2 = xd + h2 * a1x
    zd2 = zd + h2 * a1z
    th2 = th + h2 * thd
    thd2 = thd + h2 * a1t
    u1 = a2 + b2
    u2 = l * (a2 - b2)
    s = _sin(th2)
    c = _cos(th2)
    e = eps * u2
    a2x = (-u1 * s + e * c - kv * xd2) / m
    a2z = (u1 * c + e * s - kv * zd2) / m - g
    a2t = (u2 - kw * thd2) / J
    xd3 = xd + h2 * a2x
    zd3 = zd + h2 * a2z
    th3 = th + h2 * thd2
    thd3 = thd + h2 * a2t
    u1 = a3 + b3
    u2 = l * (a3 - b3)
    s = _sin(th3)
    c = _cos(th3)
    e = eps * u2
    a3x = (-u1 * s + e * c - kv * xd3) / m
    a3z = (u1 * c + e * s - kv * zd3) / m - g
    a3t = (u2 - kw * thd3) / J
    xd4 = xd + h * a3x
    zd4 = zd + h * a3z
    th4 = th + h * thd3
    thd4 = thd + h * a3t
    u1 = a4 + b4
    u2 = l * (a4 - b4)
    s = _sin(th4)
    c = _cos(th4)
    e = eps * u2
    a4x = (-u1 * s + e * c - kv * xd4) / m
    a4z = (u1 * c + e * s - kv * zd4) / m - g
    a4t = (u2 - kw * thd4) / J
    h6 = h / 6.0
    return (
        x + h6 * (xd + 2.0 * xd2 + 2.0 * xd3 + xd4),
        xd + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
        z + h6 * (zd + 2.0 * zd2 + 2.0 * zd3 + zd4),
        zd + h6 * (a1z + 2.0 * a2z + 2.0 * a3z + a4z),
        th + h6 * (thd + 2.0 * thd2 + 2.0 * thd3 + thd4),
        thd + h6 * (a1t + 2.0 * a2t + 2.0 * a3t + a4t),
        f1 + h / 6.0 * (p1 + 2.0 * p2 + 2.0 * p3 + p4),
        f2 + h / 6.0 * (q1 + 2.0 * q2 + 2.0 * q3 + q4),
    )


def rk4_step(
    fun: Callable[[float, Sequence[float]], Sequence[float]], t: float, y: Sequence[float], dt: float
) -> tuple[float, ...]:
    """One classical fixed-step Runge-Kutta 4 step of ``dy/dt = fun(t, y)`` from ``(t, y)`` to ``t + dt``.

    ``fun`` is called at the four stages ``t, t + dt/2, t + dt/2, t + dt``, so a caller that evaluates a control law
    inside ``fun`` gets a continuous-time law. Plain floats; ``y`` is any sequence, the result a tuple.
    """
    h2 = 0.5 * dt
    k1 = fun(t, y)
    k2 = fun(t + h2, tuple(yi + h2 * ki for yi, ki in zip(y, k1, strict=True)))
    k3 = fun(t + h2, tuple(yi + h2 * ki for yi, ki in zip(y, k2, strict=True)))
    k4 = fun(t + dt, tuple(yi + dt * ki for yi, ki in zip(y, k3, strict=True)))
    h6 = dt / 6.0
    return tuple(yi + h6 * (a + 2.0 * b + 2.0 * c + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4, strict=True))
