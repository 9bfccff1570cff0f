"""The paper's simulation scenario (Sec. 4 with ERRATA's open choices) as an importable function.

Defaults: start at x = -2 m, z = 1 m, at rest and level; z_d = 1 m; x set-points 2, 4, 5 m switched at t = 0, 20,
40 s; 60 s in all; fixed-step RK4 with dt = 1 ms. The law is evaluated at every RK4 stage by default (a
continuous-time law: 4 evaluations per step); ``control_rate_hz`` instead computes the command once per control
period at the sampled state and holds it (zero-order hold), as a digital controller would.

The plant is :mod:`sim_bridge.plant` (Eqs. 2-4), integrated by :mod:`sim_bridge.pvtol_dynamics` (the vehicle's
kernel). Unless a :class:`~sim_bridge.plant.PlantParams` is given, it is built from the law's own parameters (``m``,
``J``, ``g``: an exact model) with ``eps`` (default 0), no motor limit and no motor lag, i.e. the paper's ideal
model. ``mass_scale`` makes the plant heavier or lighter than the law believes (a thrust/mass mismatch).

Set-points switch at step boundaries: every stage of the step starting at ``t_k`` sees the set-point active at
``t_k``; switch times are rounded to the nearest step.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from controllers.types import PlanarState, Reference
from sim_bridge.plant import PlantParams, mix, saturate_motors, unmix
from sim_bridge.pvtol_dynamics import coefficients, rk4_body, rk4_motors

__all__ = [
    "DEFAULT_X0",
    "DEFAULT_SETPOINTS",
    "DEFAULT_SWITCH_TIMES",
    "ScenarioResult",
    "run_scenario",
    "resolve_law",
    "CONTROLLERS",
]

CONTROLLERS = ("lb", "nlb", "ns", "hsc")
"""Registry names of the four laws, in the paper's order."""
DEFAULT_X0 = (-2.0, 0.0, 1.0, 0.0, 0.0, 0.0)
"""(x, xdot, z, zdot, theta, thetadot) at t = 0."""
DEFAULT_SETPOINTS = (2.0, 4.0, 5.0)
DEFAULT_SWITCH_TIMES = (0.0, 20.0, 40.0)
DEFAULT_Z_D = 1.0
DEFAULT_T_END = 60.0
DEFAULT_DT = 1e-3


@dataclass(frozen=True, eq=False)
class ScenarioResult:
    """Time histories of one run, sampled every ``dt`` at ``t = k dt`` (k = 0..N).

    ``state`` is (N+1, 6) in PlanarState order; ``reference`` is (N+1, 2) = (x_d, z_d); ``u1`` [N], ``u2`` [N m],
    ``theta_d``, ``thetadot_d`` [rad, rad/s] are the law's command at each sample (the held one with a control rate;
    NaN where a law gives none); ``u_applied`` (N+1, 2) is the (u1, u2) actually acting after motor limits and lag.
    If the run diverged (non-finite state, or an arithmetic error in the law or the plant after the first step) the
    arrays stop at the last finite sample; ``diverged_at_s`` says when and ``diverged_reason`` why.
    """

    controller: str
    params_name: str
    t: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    theta_d: np.ndarray
    thetadot_d: np.ndarray
    u_applied: np.ndarray
    dt: float
    t_end: float
    switch_times: tuple[float, ...]
    setpoints: tuple[float, ...]
    control_rate_hz: float | None
    plant: PlantParams
    law_evaluations: int
    clipped_evaluations: int
    wall_time_s: float
    diverged_at_s: float | None = None
    diverged_reason: str | None = None

    def signals(self) -> dict[str, np.ndarray]:
        """The signal dict that :mod:`tools.metrics` and :mod:`tools.plots` take (see there for the contract)."""
        s = self.state
        return {
            "t": self.t,
            "x": s[:, 0],
            "xdot": s[:, 1],
            "z": s[:, 2],
            "zdot": s[:, 3],
            "theta": s[:, 4],
            "thetadot": s[:, 5],
            "x_r": self.reference[:, 0],
            "z_r": self.reference[:, 1],
            "u1": self.u1,
            "u2": self.u2,
            "theta_d": self.theta_d,
        }


def resolve_law(controller):
    """A law object from a registry name (``"lb"``, ``"nlb"``, ``"ns"``, ``"hsc"``) or the object itself."""
    if isinstance(controller, str):
        from controllers import registry  # imported late: the registry is another engineer's module

        return registry.get(controller)
    if not callable(getattr(controller, "compute", None)):
        raise ValueError(f"controller must be a registry name or a law with compute(), got {controller!r}")
    return controller


def _floats(name: str, values, n: int | None = None) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if n is not None and len(out) != n:
        raise ValueError(f"{name} must have {n} values, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be finite, got {values!r}")
    return out


def _check_timing(sp, sw, z_d, t_end, dt, control_rate_hz) -> tuple[int, int]:
    """(number of steps, control period in steps or 0) of a scenario's timing; ValueError naming the argument."""
    if not sp:
        raise ValueError("setpoints must not be empty")
    if len(sp) != len(sw):
        raise ValueError(f"setpoints and switch_times must have the same length, got {len(sp)} and {len(sw)}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 and finite, got {dt!r}")
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be > 0 and finite, got {t_end!r}")
    if not math.isfinite(z_d):
        raise ValueError(f"z_d must be finite, got {z_d!r}")
    if sw[0] != 0.0:
        raise ValueError(f"switch_times must start at 0, got {sw[0]!r}")
    if any(b <= a for a, b in zip(sw, sw[1:], strict=False)) or sw[-1] >= t_end:
        raise ValueError(f"switch_times must be strictly increasing and before t_end={t_end}, got {sw!r}")
    n_steps = round(t_end / dt)
    if n_steps < 1 or abs(n_steps * dt - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"t_end={t_end} must be a whole number of steps dt={dt}")
    hold = 0
    if control_rate_hz is not None:
        if not (math.isfinite(control_rate_hz) and control_rate_hz > 0):
            raise ValueError(f"control_rate_hz must be > 0, got {control_rate_hz!r}")
        ratio = 1.0 / (control_rate_hz * dt)
        hold = round(ratio)
        if hold < 1 or abs(hold - ratio) > 1e-6 * ratio:
            raise ValueError(f"control_rate_hz={control_rate_hz}: the control period must be a whole number of dt={dt}")
    return n_steps, hold


def _plant_of(lparams, plant: PlantParams | None, eps: float | None, mass_scale: float, dt: float) -> PlantParams:
    """The plant flown: ``plant`` (with ``eps`` if given), else the law's own m, J, g (times ``mass_scale``)."""
    if not (math.isfinite(mass_scale) and mass_scale > 0):
        raise ValueError(f"mass_scale must be > 0, got {mass_scale!r}")
    if plant is not None and not isinstance(plant, PlantParams):
        raise ValueError(f"plant must be a PlantParams, got {type(plant).__name__}")
    if plant is None:
        plant = PlantParams(m=lparams.m * mass_scale, J=lparams.J, g=lparams.g, eps=0.0 if eps is None else eps)
    elif eps is not None:
        plant = replace(plant, eps=float(eps))
    if plant.motor_tau_s > 0.0 and dt > 0.5 * plant.motor_tau_s:
        raise ValueError(f"dt={dt} must be <= motor_tau_s / 2 = {0.5 * plant.motor_tau_s} with a motor lag")
    return plant


def run_scenario(
    controller,
    params="sim",
    *,
    x0: Sequence[float] = DEFAULT_X0,
    setpoints: Sequence[float] = DEFAULT_SETPOINTS,
    switch_times: Sequence[float] = DEFAULT_SWITCH_TIMES,
    z_d: float = DEFAULT_Z_D,
    t_end: float = DEFAULT_T_END,
    dt: float = DEFAULT_DT,
    control_rate_hz: float | None = None,
    eps: float | None = None,
    mass_scale: float = 1.0,
    plant: PlantParams | None = None,
) -> ScenarioResult:
    """Fly the paper's scenario with one law and return its time histories.

    ``controller``: registry name or a law object (``compute(t, state, ref, params) -> Command`` and, when ``params``
    is a preset name, ``preset(name)``). ``params``: preset name (``"sim"``, ``"exp"``) or the law's parameter object
    (it must have ``m``, ``J``, ``g``). ``x0``: (x, xdot, z, zdot, theta, thetadot). ``setpoints``/``switch_times``:
    x set-points [m] and the times [s] they are imposed (first at 0, strictly increasing, before ``t_end``).
    ``control_rate_hz``: None = law at every RK4 stage; otherwise zero-order hold, ``1 / (rate dt)`` must be an
    integer. ``eps``: coupling of Eqs. 2-3 in the plant (overrides ``plant.eps`` when given). ``mass_scale``: plant
    mass / law mass (ignored when ``plant`` is given). ``plant``: full plant parameters (limits, lag, ...); with a
    motor lag ``dt`` must be <= ``motor_tau_s / 2`` (motor forces are RK4 states, started at the hover force).
    """
    law = resolve_law(controller)
    name = controller if isinstance(controller, str) else str(getattr(law, "name", type(law).__name__))
    if isinstance(params, str):
        params_name = params
        lparams = law.preset(params)
    else:
        params_name = str(getattr(params, "preset_name", "custom"))
        lparams = params
    y0, sp, sw = _floats("x0", x0, 6), _floats("setpoints", setpoints), _floats("switch_times", switch_times)
    n_steps, hold = _check_timing(sp, sw, z_d, t_end, dt, control_rate_hz)
    plant = _plant_of(lparams, plant, eps, mass_scale, dt)

    # Segment boundaries in steps: segment i covers steps [k_i, k_{i+1}).
    ks = [round(s / dt) for s in sw] + [n_steps]
    refs = [Reference.setpoint(x, z_d) for x in sp]

    wall0 = time.perf_counter()
    if plant.motor_tau_s > 0.0:
        out = _run_lagged(law.compute, lparams, plant, y0, refs, ks, dt, hold)
    else:
        out = _run_direct(law.compute, lparams, plant, y0, refs, ks, dt, hold)
    wall = time.perf_counter() - wall0
    ys, cmds, uapp, n_eval, n_clip, diverged, reason = out

    n = len(ys)
    t = np.arange(n, dtype=float) * dt
    seg = np.searchsorted(np.asarray(ks[1:-1], dtype=float), np.arange(n), side="right")
    x_r = np.asarray(sp)[seg]
    cmd = _array(cmds, n, 4)
    return ScenarioResult(
        controller=name,
        params_name=params_name,
        t=t,
        state=_array(ys, n, 6),
        reference=np.column_stack([x_r, np.full(n, float(z_d))]),
        u1=cmd[:, 0],
        u2=cmd[:, 1],
        theta_d=cmd[:, 2],
        thetadot_d=cmd[:, 3],
        u_applied=_array(uapp, n, 2),
        dt=float(dt),
        t_end=float(t_end),
        switch_times=sw,
        setpoints=sp,
        control_rate_hz=None if control_rate_hz is None else float(control_rate_hz),
        plant=plant,
        law_evaluations=n_eval,
        clipped_evaluations=n_clip,
        wall_time_s=wall,
        diverged_at_s=None if diverged is None else diverged * dt,
        diverged_reason=reason,
    )


_NAN = float("nan")


def _array(rows, n: int, width: int) -> np.ndarray:
    """(n, width) float array from a list of n tuples (np.fromiter: about twice as fast as np.asarray here)."""
    return np.fromiter(itertools.chain.from_iterable(rows), dtype=float, count=n * width).reshape(n, width)


def _state_factory():
    """A fast ``PlanarState(x, xdot, z, zdot, theta, thetadot)`` for the hot path (about half the dataclass's cost).

    A frozen slotted dataclass's ``__init__`` sets each field through ``object.__setattr__``; setting the six slots
    through their member descriptors builds the same object for half the cost. Used only if ``PlanarState`` is a
    slotted dataclass without ``__post_init__`` and the result equals the normal construction; else the class.
    """
    names = ("x", "xdot", "z", "zdot", "theta", "thetadot")
    try:
        setters = [PlanarState.__dict__[n].__set__ for n in names]
    except (KeyError, AttributeError):
        return PlanarState
    if hasattr(PlanarState, "__post_init__") or tuple(getattr(PlanarState, "__slots__", ())) != names:
        return PlanarState
    new = object.__new__
    s0, s1, s2, s3, s4, s5 = setters

    def make(x, xd, z, zd, th, thd):
        o = new(PlanarState)
        s0(o, x)
        s1(o, xd)
        s2(o, z)
        s3(o, zd)
        s4(o, th)
        s5(o, thd)
        return o

    probe = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    return make if make(*probe) == PlanarState(*probe) else PlanarState


_make_state = _state_factory()


def _cmd_tuple(c) -> tuple[float, float, float, float]:
    td = c.theta_d
    tdd = c.thetadot_d
    return (c.u1, c.u2, _NAN if td is None else td, _NAN if tdd is None else tdd)


def _integrate(refs, ks, y, step, keep):
    """``y = step(k, ref, y)`` over the segments, ``keep(y)`` after each finite step.

    Returns ``(steps done, last finite state, diverged step or None, reason or None)``: a non-finite state, or an
    arithmetic error in the law or the plant (math.sin/cos of an infinite angle) after the first step, ends the run;
    on the very first step an error cannot be divergence: a real error, re-raised.
    """
    isfinite = math.isfinite
    k = 0
    try:
        for seg_i, ref in enumerate(refs):
            while k < ks[seg_i + 1]:
                y_next = step(k, ref, y)
                k += 1
                if not all(isfinite(v) for v in y_next):
                    return k, y, k, "non-finite state"
                y = y_next
                keep(y)
    except (ArithmeticError, ValueError) as exc:
        if k == 0:
            raise
        return k, y, k + 1, f"{type(exc).__name__}: {exc}"
    return k, y, None, None


def _actuate(u1: float, u2: float, plant: PlantParams) -> tuple[float, float, bool]:
    """(u1, u2) the motors make of a command through the per-motor limit (Eq. 8 both ways), and whether it clipped."""
    f1, f2, clipped = saturate_motors(*mix(u1, u2, plant.l), plant.f_max)
    a1, a2 = unmix(f1, f2, plant.l)
    return a1, a2, clipped


def _run_direct(compute, lp, plant: PlantParams, y0, refs, ks, dt, hold):
    """Without motor lag: the body's 6 states, the command (clipped per motor if limited) drives the RK4 directly.

    Returns (states, commands, applied (u1, u2), law evaluations, clipped evaluations, diverged step or None,
    divergence reason or None).
    """
    eom = coefficients(plant, drag=False)  # the scenario has always flown the paper's plant without SIH drag
    state_cls = _make_state
    limited = plant.f_max is not None
    ys = [y0]
    cmds = []
    uapp = []
    n = [0, 0]  # law evaluations, clipped evaluations
    box = [None, None, None]  # the segment's reference; under ZOH the held command tuple and (u1, u2)
    first = [True]  # the stage being evaluated is a step's first (its command is the sample's)

    def law(t, x, xd, z, zd, th, thd):  # the law at one RK4 stage (continuous-time law)
        c = compute(t, state_cls(x, xd, z, zd, th, thd), box[0], lp)
        if first[0]:
            cmds.append(_cmd_tuple(c))
        u1, u2 = c.u1, c.u2
        if limited:
            u1, u2, clipped = _actuate(u1, u2, plant)
            n[1] += clipped
        if first[0]:
            uapp.append((u1, u2))
            first[0] = False
        return u1, u2

    def step(k, ref, y):
        box[0] = ref
        t = k * dt
        if not hold:
            first[0] = True
            y = rk4_body(eom, t, y, dt, law)
            n[0] += 4
            return y
        if k % hold == 0:
            c = compute(t, state_cls(*y), ref, lp)
            n[0] += 1
            box[1] = _cmd_tuple(c)
            a1, a2 = c.u1, c.u2
            if limited:
                a1, a2, clipped = _actuate(a1, a2, plant)
                n[1] += clipped
            box[2] = (a1, a2)
        cmds.append(box[1])
        uapp.append(box[2])
        return rk4_body(eom, t, y, dt, box[2])

    k, y, diverged, reason = _integrate(refs, ks, y0, step, ys.append)
    if diverged is None:  # the command at the final sample, for the records
        if hold and k % hold != 0:
            cmds.append(box[1])
            uapp.append(box[2])
        else:
            try:
                c = compute(k * dt, state_cls(*y), refs[-1], lp)
                cmds.append(_cmd_tuple(c))
                uapp.append(_actuate(c.u1, c.u2, plant)[:2] if limited else (c.u1, c.u2))
            except ArithmeticError:
                cmds.append((_NAN,) * 4)
                uapp.append((_NAN, _NAN))
    else:
        del cmds[len(ys) :]
        del uapp[len(ys) :]
        if len(cmds) < len(ys):
            cmds.append((_NAN,) * 4)
            uapp.append((_NAN, _NAN))
    return ys, cmds, uapp, n[0], n[1], diverged, reason


def _run_lagged(compute, lp, plant: PlantParams, y0, refs, ks, dt, hold):
    """With motor lag: 8 states (body + front/rear motor forces), :func:`sim_bridge.pvtol_dynamics.rk4_motors`.

    Motor forces start at the hover force (clipped to ``f_max``). Same returns as :func:`_run_direct`.
    """
    p = plant
    eom = coefficients(p, drag=False)
    l = p.l
    hover = saturate_motors(p.hover_force_n, p.hover_force_n, p.f_max)[:2]
    ys = [tuple(y0)]
    cmds = []
    uapp = [unmix(hover[0], hover[1], l)]
    n = [0, 0]  # law evaluations, clipped evaluations
    box = [refs[0], None, None]  # the segment's reference; under ZOH the held command tuple and motor commands
    first = [None]  # the stage-1 command of the current step, recorded as the sample's command

    def motor_cmd(t, x, xd, z, zd, th, thd):
        c = compute(t, PlanarState(x, xd, z, zd, th, thd), box[0], lp)
        n[0] += 1
        f1c, f2c, clipped = saturate_motors(*mix(c.u1, c.u2, l), p.f_max)
        n[1] += clipped
        if first[0] is None:
            first[0] = c
        return f1c, f2c

    def step(k, ref, y):
        box[0] = ref
        t = k * dt
        first[0] = None
        if hold:
            if k % hold == 0:
                box[2] = motor_cmd(t, *y[:6])
                box[1] = _cmd_tuple(first[0])
            cmds.append(box[1])
            return rk4_motors(eom, l, p.motor_tau_s, t, y, dt, box[2])
        y = rk4_motors(eom, l, p.motor_tau_s, t, y, dt, motor_cmd)
        cmds.append(_cmd_tuple(first[0]))
        return y

    def keep(y):
        ys.append(y[:6])
        uapp.append(unmix(y[6], y[7], l))

    k, _, diverged, _reason = _integrate(refs, ks, (*y0, *hover), step, keep)
    if diverged is None:
        box[0] = refs[-1]
    del cmds[len(ys) :]
    if len(cmds) < len(ys):
        try:
            if diverged is None and hold and k % hold != 0:
                cmds.append(box[1])
            else:
                cmds.append(_cmd_tuple(compute(k * dt, PlanarState(*ys[-1]), box[0], lp)))
        except ArithmeticError:
            cmds.append((_NAN,) * 4)
    return ys, cmds, uapp, n[0], n[1], diverged, _reason
