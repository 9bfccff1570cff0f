"""Missions: what the vehicle should fly, as a ``Reference`` (controllers.types) at mission time ``t``.

A ``Mission`` has ``reference(t) -> Reference``, ``duration_s`` and ``start_position`` (x, z) [m]. Mission time is
given by the caller and starts at 0 when the MISSION phase starts (so metrics compare with ``pvtol sim``).

- ``paper_mission()``: the paper's Sec. 4 scenario (ERRATA.md): start at x = -2 m, z = 1 m; z_d = 1 m; x set-points
  2, 4, 5 m from t = 0, 20, 40 s; 60 s.
- ``SetpointMission``: timed set-points ``(t, x, z)`` (Python list, CSV or TOML); derivatives zero.
- ``TrajectoryMission``: a smooth trajectory through CSV waypoints ``t,x,z``. The laws need derivatives: NLB up to
  x'''' and the HSC up to z'''. A quintic interpolating spline (``scipy.interpolate.make_interp_spline(k=5)``) is
  C^4: x..x'''' are continuous everywhere (x'''' is piecewise linear), which is exactly what NLB needs. Boundary
  conditions: velocity and acceleration zero at both ends, so the trajectory starts from and ends in a hover
  (jerk and snap at the ends are what the spline gives; outside [t0, tN] the end point is held). The spline is
  converted to piecewise polynomials once and evaluated with Horner's rule in plain floats (a few microseconds).
- ``takeoff_profile`` / ``land_profile``: references that bring the vehicle from where it is to the mission start
  (vertical climb, then the horizontal leg) and down to the ground at a controlled rate. Each leg is a
  ``SmoothMove1D``: speed-limited, with polynomial ramps smooth enough that every derivative the laws use (up to
  the 4th) is continuous; a plain quintic would leave the 4th derivative jumping at its ends.

Files: a CSV has a header line naming the columns ``t,x,z`` (any order, extra whitespace allowed; ``#`` comments and
blank lines skipped). A bad file raises ``ValueError`` naming the file, the line and the column.
"""

from __future__ import annotations

import bisect
import csv
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

from controllers.types import Reference
from interfaces.config_schema import check, from_table, setting

MISSION_KINDS = ("paper", "setpoints", "trajectory")


@runtime_checkable
class Mission(Protocol):
    """A reference generator on mission time ``t`` [s] (0 = start of the phase)."""

    duration_s: float
    start_position: tuple[float, float]

    def reference(self, t: float) -> Reference: ...


# ------------------------------------------------------------------------------------------------- set-points
class SetpointMission:
    """Piecewise-constant set-points ``(t_s, x_m, z_m)``, each held from its time to the next.

    Before the first set-point time the reference is ``start_position``. ``start_position`` defaults to the first
    set-point; ``duration_s`` to the last set-point time (it must be >= it).
    """

    __slots__ = ("setpoints", "duration_s", "start_position", "_times")

    def __init__(self, setpoints: Sequence[Sequence[float]], duration_s: float | None = None,
                 start_position: Sequence[float] | None = None) -> None:
        pts: list[tuple[float, float, float]] = []
        for i, p in enumerate(setpoints):
            try:
                t, x, z = (float(v) for v in p)
            except (TypeError, ValueError):
                raise ValueError(f"setpoint {i}: expected (t, x, z) numbers, got {p!r}") from None
            if not all(math.isfinite(v) for v in (t, x, z)):
                raise ValueError(f"setpoint {i}: values must be finite, got {p!r}")
            if t < 0:
                raise ValueError(f"setpoint {i}: time must be >= 0, got {t}")
            if pts and t <= pts[-1][0]:
                raise ValueError(f"setpoint {i}: times must increase strictly, got {t} after {pts[-1][0]}")
            pts.append((t, x, z))
        if not pts:
            raise ValueError("a set-point mission needs at least one set-point")
        dur = pts[-1][0] if duration_s is None else float(duration_s)
        if not (math.isfinite(dur) and dur > 0 and dur >= pts[-1][0]):
            raise ValueError(f"duration_s must be > 0 and >= the last set-point time {pts[-1][0]}, got {duration_s}")
        self.setpoints = tuple(pts)
        self.duration_s = dur
        self.start_position = (pts[0][1], pts[0][2]) if start_position is None else _pair("start_position",
                                                                                          start_position)
        self._times = [p[0] for p in pts]

    def reference(self, t: float) -> Reference:
        i = bisect.bisect_right(self._times, t) - 1
        if i < 0:
            return Reference.setpoint(*self.start_position)
        _, x, z = self.setpoints[i]
        return Reference.setpoint(x, z)

    def __repr__(self) -> str:
        return f"SetpointMission({list(self.setpoints)!r}, duration_s={self.duration_s}, " \
               f"start_position={self.start_position})"


def paper_mission() -> SetpointMission:
    """Sec. 4 of the paper (ERRATA.md "Choices"): start (-2, 1) m, x set-points 2, 4, 5 m at 0, 20, 40 s, z 1 m."""
    return SetpointMission([(0.0, 2.0, 1.0), (20.0, 4.0, 1.0), (40.0, 5.0, 1.0)], 60.0, (-2.0, 1.0))


def _pair(name: str, value) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two numbers (x, z), got {value!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a, b


# ------------------------------------------------------------------------------------------------- CSV reading
def read_txz_csv(path: str | Path) -> list[tuple[float, float, float]]:
    """Rows ``(t, x, z)`` of a CSV with a ``t,x,z`` header; ``ValueError`` naming file, line and column."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read mission file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a UTF-8 text file") from None
    rows: list[tuple[float, float, float]] = []
    columns: dict[str, int] | None = None
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        cells = [c.strip() for c in next(csv.reader([line]))]
        if columns is None:
            names = [c.lower() for c in cells]
            missing = [c for c in ("t", "x", "z") if c not in names]
            if missing or len(set(names)) != len(names):
                raise ValueError(f"{path}:{lineno}: header must name the columns t, x, z once each, got {cells!r}")
            columns = {n: names.index(n) for n in ("t", "x", "z")}
            width = len(names)
            continue
        if len(cells) != width:
            raise ValueError(f"{path}:{lineno}: expected {width} columns, got {len(cells)}")
        values = []
        for name in ("t", "x", "z"):
            cell = cells[columns[name]]
            try:
                v = float(cell)
            except ValueError:
                raise ValueError(f"{path}:{lineno}: column {name!r}: not a number: {cell!r}") from None
            if not math.isfinite(v):
                raise ValueError(f"{path}:{lineno}: column {name!r}: not finite: {cell!r}")
            values.append(v)
        if rows and values[0] <= rows[-1][0]:
            raise ValueError(f"{path}:{lineno}: column 't': times must increase strictly ({values[0]} after "
                             f"{rows[-1][0]})")
        rows.append((values[0], values[1], values[2]))
    if columns is None:
        raise ValueError(f"{path}: empty mission file (expected a 't,x,z' header)")
    return rows


def setpoints_from_csv(path: str | Path, duration_s: float | None = None,
                       start_position: Sequence[float] | None = None) -> SetpointMission:
    rows = read_txz_csv(path)
    if not rows:
        raise ValueError(f"{path}: no set-points after the header")
    return SetpointMission(rows, duration_s, start_position)


# ------------------------------------------------------------------------------------------------- trajectory
class _PiecewisePoly:
    """Piecewise polynomial with value and derivatives by Horner's rule on ascending coefficients per interval."""

    __slots__ = ("breaks", "coeffs", "t0", "t1")

    def __init__(self, breaks: list[float], coeffs: list[list[float]]) -> None:
        self.breaks = breaks  # left end of each interval, strictly increasing
        self.coeffs = coeffs  # ascending powers of (t - left)
        self.t0 = breaks[0]

    def derivatives(self, t: float, n: int) -> list[float]:
        """[p(t), p'(t), ..., p^(n)(t)] for t inside the domain (the caller clamps)."""
        i = max(0, bisect.bisect_right(self.breaks, t) - 1)
        s = t - self.breaks[i]
        c = self.coeffs[i]
        out = []
        for _ in range(n + 1):
            acc = 0.0
            for a in reversed(c):
                acc = acc * s + a
            out.append(acc)
            c = [k * c[k] for k in range(1, len(c))] or [0.0]
        return out


def _quintic_spline(t: Sequence[float], y: Sequence[float]) -> _PiecewisePoly:
    import numpy as np
    from scipy.interpolate import PPoly, make_interp_spline

    bc = ([(1, 0.0), (2, 0.0)], [(1, 0.0), (2, 0.0)])
    spl = make_interp_spline(np.asarray(t, float), np.asarray(y, float), k=5, bc_type=bc)
    pp = PPoly.from_spline(spl)
    breaks, coeffs = [], []
    for i in range(pp.c.shape[1]):
        left, right = float(pp.x[i]), float(pp.x[i + 1])
        if right > left:  # PPoly keeps zero-length intervals at repeated knots
            breaks.append(left)
            coeffs.append([float(v) for v in pp.c[::-1, i]])
    return _PiecewisePoly(breaks, coeffs)


class TrajectoryMission:
    """Smooth trajectory through waypoints ``(t, x, z)``: quintic splines (see the module docstring).

    ``duration_s`` defaults to the last waypoint time; ``start_position`` is the first waypoint. Before the first
    and after the last waypoint the end point is held with zero derivatives.
    """

    def __init__(self, waypoints: Sequence[Sequence[float]], duration_s: float | None = None) -> None:
        pts = SetpointMission(waypoints, duration_s).setpoints  # same validation
        if len(pts) < 2:
            raise ValueError("a trajectory needs at least two waypoints")
        t = [p[0] for p in pts]
        self.waypoints = pts
        self.t_first, self.t_last = t[0], t[-1]
        self.duration_s = pts[-1][0] if duration_s is None else float(duration_s)
        self.start_position = (pts[0][1], pts[0][2])
        self._x = _quintic_spline(t, [p[1] for p in pts])
        self._z = _quintic_spline(t, [p[2] for p in pts])

    @classmethod
    def from_csv(cls, path: str | Path, duration_s: float | None = None) -> TrajectoryMission:
        rows = read_txz_csv(path)
        if len(rows) < 2:
            raise ValueError(f"{path}: a trajectory needs at least two rows after the header, got {len(rows)}")
        return cls(rows, duration_s)

    def reference(self, t: float) -> Reference:
        if t <= self.t_first:
            return Reference.setpoint(self.waypoints[0][1], self.waypoints[0][2])
        if t >= self.t_last:
            return Reference.setpoint(self.waypoints[-1][1], self.waypoints[-1][2])
        x, xd, xdd, x3, x4 = self._x.derivatives(t, 4)
        z, zd, zdd, z3 = self._z.derivatives(t, 3)
        return Reference(x, z, xd, xdd, x3, x4, zd, zdd, z3)


# ------------------------------------------------------------------------------------------------- takeoff / land
def _poly_derivatives(coeffs: Sequence[float], u: float, n: int) -> list[float]:
    """[P(u), P'(u), ..., P^(n)(u)] of the polynomial with ascending ``coeffs``."""
    out = []
    c = list(coeffs)
    for _ in range(n + 1):
        acc = 0.0
        for a in reversed(c):
            acc = acc * u + a
        out.append(acc)
        c = [k * c[k] for k in range(1, len(c))] or [0.0]
    return out


_RAMP_POSITION = (0.0, 0.0, 0.0, 0.0, 0.0, 7.0, -14.0, 10.0, -2.5)
"""Integral of the 7th-order smoothstep ``35u^4 - 84u^5 + 70u^6 - 20u^7`` (the ramp's velocity blend): the ramp's
distance in units of ``v_max ramp_s``; 0.5 at ``u = 1``."""
_REST_TO_REST = (0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0)
"""9th-order smoothstep: 0 -> 1 with velocity, acceleration, jerk and snap zero at both ends."""
_REST_TO_REST_PEAK_SPEED = 630.0 / 256.0
"""Its peak slope (at u = 1/2): a short move of distance D in T has peak speed 2.46 D / T."""


class SmoothMove1D:
    """A rest-to-rest move from ``p0`` to ``p1`` with speed at most ``v_max`` [m/s].

    Long moves: a ramp of ``ramp_s`` up to ``v_max`` (the velocity follows the 7th-order smoothstep
    ``35u^4 - 84u^5 + 70u^6 - 20u^7``), cruise, mirrored ramp down; duration ``D / v_max + ramp_s``. Short moves
    (``D <= v_max ramp_s``): one 9th-order smoothstep ``p0 + D P(t/T)`` with ``T = 2.46 D / v_max``. Both keep the
    position continuous up to the 4th derivative everywhere, joints and ends included, so the NLB snap
    feed-forward and the HSC jerk feed-forward never jump. ``derivatives(t)`` returns position and 4 derivatives.
    """

    __slots__ = ("p0", "sign", "distance", "v_max", "ramp_s", "duration_s", "_short")

    def __init__(self, p0: float, p1: float, v_max: float, ramp_s: float = 1.0) -> None:
        if not (math.isfinite(v_max) and v_max > 0 and math.isfinite(ramp_s) and ramp_s > 0):
            raise ValueError(f"v_max and ramp_s must be finite and > 0, got {v_max!r}, {ramp_s!r}")
        if not (math.isfinite(p0) and math.isfinite(p1)):
            raise ValueError(f"move end points must be finite, got {p0!r}, {p1!r}")
        self.p0, self.v_max, self.ramp_s = float(p0), float(v_max), float(ramp_s)
        self.distance = abs(p1 - p0)
        self.sign = 1.0 if p1 >= p0 else -1.0
        self._short = self.distance <= v_max * ramp_s
        if self._short:
            self.duration_s = _REST_TO_REST_PEAK_SPEED * self.distance / v_max
        else:
            self.duration_s = self.distance / v_max + ramp_s

    def _ramp(self, t: float) -> list[float]:
        """Distance and 4 derivatives of the ramp-up at ``0 <= t <= ramp_s``."""
        tr = self.ramp_s
        d = _poly_derivatives(_RAMP_POSITION, t / tr, 4)
        scale = self.v_max * tr
        return [scale * dk / tr**k for k, dk in enumerate(d)]

    def derivatives(self, t: float) -> list[float]:
        """[p, p', p'', p''', p''''] at time ``t`` since the start (held outside [0, duration])."""
        T = self.duration_s
        if t <= 0.0 or T == 0.0:
            return [self.p0, 0.0, 0.0, 0.0, 0.0]
        if t >= T:
            return [self.p0 + self.sign * self.distance, 0.0, 0.0, 0.0, 0.0]
        if self._short:
            d = [self.distance * dk / T**k for k, dk in enumerate(_poly_derivatives(_REST_TO_REST, t / T, 4))]
        elif t <= self.ramp_s:
            d = self._ramp(t)
        elif t < T - self.ramp_s:
            d = [0.5 * self.v_max * self.ramp_s + self.v_max * (t - self.ramp_s), self.v_max, 0.0, 0.0, 0.0]
        else:  # mirrored ramp: f(t) = D - g(T - t)
            g = self._ramp(T - t)
            d = [self.distance - g[0], g[1], -g[2], g[3], -g[4]]
        s = self.sign
        return [self.p0 + s * d[0], s * d[1], s * d[2], s * d[3], s * d[4]]


class LegsProfile:
    """Consecutive ``SmoothMove1D`` legs in x and z (one axis moves per leg); implements ``Mission``."""

    def __init__(self, start: tuple[float, float], legs: Sequence[tuple[str, SmoothMove1D]]) -> None:
        self.start_position = start
        self.legs = [(axis, move) for axis, move in legs if move.duration_s > 0.0]
        self._starts = []
        t = 0.0
        for _, move in self.legs:
            self._starts.append(t)
            t += move.duration_s
        self.duration_s = t
        x, z = start
        for axis, move in legs:
            if axis == "x":
                x = move.p0 + move.sign * move.distance
            else:
                z = move.p0 + move.sign * move.distance
        self.end_position = (x, z)

    def reference(self, t: float) -> Reference:
        x, z = self.start_position
        xd = [x, 0.0, 0.0, 0.0, 0.0]
        zd = [z, 0.0, 0.0, 0.0, 0.0]
        for (axis, move), t0 in zip(self.legs, self._starts, strict=True):
            if t < t0:
                break
            d = move.derivatives(t - t0)
            if axis == "x":
                xd = d
            else:
                zd = d
            if t < t0 + move.duration_s:
                break
            # finished leg: keep its end value, zero derivatives, and go on to the next
            if axis == "x":
                xd = [d[0], 0.0, 0.0, 0.0, 0.0]
            else:
                zd = [d[0], 0.0, 0.0, 0.0, 0.0]
        return Reference(xd[0], zd[0], xd[1], xd[2], xd[3], xd[4], zd[1], zd[2], zd[3])

    def is_settled(self, t: float, x: float, z: float, tolerance_m: float) -> bool:
        """True when the profile has ended and the position is within ``tolerance_m`` of its end."""
        ex, ez = self.end_position
        return t >= self.duration_s and math.hypot(x - ex, z - ez) <= tolerance_m


def takeoff_profile(start: tuple[float, float], target: tuple[float, float], max_speed_mps: float = 0.5,
                    ramp_s: float = 1.0) -> LegsProfile:
    """Climb vertically from ``start`` (x, z) to the target altitude, then fly along the line to the target x.

    Vertical first so the vehicle never drags along the ground; each leg is speed-limited with smooth ramps.
    """
    (x0, z0), (x1, z1) = _pair("start", start), _pair("target", target)
    return LegsProfile((x0, z0), [("z", SmoothMove1D(z0, z1, max_speed_mps, ramp_s)),
                                  ("x", SmoothMove1D(x0, x1, max_speed_mps, ramp_s))])


def land_profile(start: tuple[float, float], descent_speed_mps: float = 0.3, z_ground: float = 0.0,
                 below_ground_m: float = 0.3, ramp_s: float = 1.0) -> LegsProfile:
    """Descend at ``descent_speed_mps`` from ``start`` (x held) to ``below_ground_m`` under ``z_ground``.

    The reference ends below the ground so that the altitude loop keeps reducing thrust after touchdown, which the
    autopilot's land detector needs; the flight state machine moves on when the vehicle reports "landed".
    """
    x0, z0 = _pair("start", start)
    return LegsProfile((x0, z0), [("z", SmoothMove1D(z0, z_ground - below_ground_m, descent_speed_mps, ramp_s))])


# ------------------------------------------------------------------------------------------------- config
@dataclass(frozen=True, slots=True)
class MissionConfig:
    """The ``[mission]`` section: which mission, and the takeoff/land profiles."""

    kind: str = setting("paper", choices=MISSION_KINDS)
    """"paper", "setpoints" (``setpoints`` rows or a CSV ``file``) or "trajectory" (CSV ``file``)."""
    file: str = ""
    """A t,x,z CSV (setpoints or trajectory), relative to the current directory."""
    setpoints: tuple[tuple[float, float, float], ...] = ()
    """[t, x, z] rows (s, m, m) for kind = "setpoints"."""
    duration_s: float | None = None
    """Mission length override (absent = from the mission)."""
    start_x_m: float | None = setting(None)
    """Start point override, with ``start_z_m`` (absent = from the mission)."""
    start_z_m: float | None = setting(None)
    """Start altitude override, with ``start_x_m``."""
    takeoff_speed_mps: float = setting(0.5, gt=0)
    """Climb speed of the takeoff profile."""
    land_speed_mps: float = setting(0.3, gt=0)
    """Descent speed of the land profile."""
    ramp_s: float = setting(1.0, gt=0)
    """Ramp time of the takeoff and land profiles."""
    takeoff_tolerance_m: float = setting(0.05, gt=0)
    """How close to the mission start counts as arrived."""

    def __post_init__(self) -> None:
        check(self)
        if self.kind == "trajectory" and not self.file:
            raise ValueError("file must name a t,x,z CSV when kind = 'trajectory'")
        if self.kind == "setpoints" and not self.file and not self.setpoints:
            raise ValueError("setpoints must list [t, x, z] rows (or file name a CSV) when kind = 'setpoints'")
        if (self.start_x_m is None) != (self.start_z_m is None):
            raise ValueError("start_x_m and start_z_m must be given together")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be > 0, got {self.duration_s!r}")


def build_mission(cfg: MissionConfig, base_dir: str | Path | None = None) -> Mission:
    """The mission a ``MissionConfig`` describes; a relative ``file`` is taken relative to ``base_dir``."""
    start = None if cfg.start_x_m is None else (cfg.start_x_m, cfg.start_z_m)
    path = Path(cfg.file) if cfg.file else None
    if path is not None and base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
    if cfg.kind == "paper":
        m = paper_mission()
        if cfg.duration_s is None and start is None:
            return m
        return SetpointMission(m.setpoints, cfg.duration_s or m.duration_s, start or m.start_position)
    if cfg.kind == "setpoints":
        if path is not None:
            return setpoints_from_csv(path, cfg.duration_s, start)
        return SetpointMission(cfg.setpoints, cfg.duration_s, start)
    assert path is not None
    if start is not None:
        raise ValueError("start_x_m/start_z_m cannot override a trajectory's first waypoint")
    return TrajectoryMission.from_csv(path, cfg.duration_s)


def load_mission(spec: str | Path) -> Mission:
    """``"paper"``, a ``.csv`` trajectory (``t,x,z``) or a ``.toml`` file holding a ``[mission]``-style table
    (``kind``, ``setpoints``, ``file``, ...; the ``pvtol fly --mission`` argument)."""
    if str(spec) == "paper":
        return paper_mission()
    path = Path(spec)
    if path.suffix.lower() == ".csv":
        return TrajectoryMission.from_csv(path)
    if path.suffix.lower() == ".toml":
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ValueError(f"{path}: cannot read mission file ({exc.strerror or exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: invalid TOML: {exc}") from None
        try:
            cfg = from_table(MissionConfig, data.get("mission", data), "mission.")
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        return build_mission(cfg, base_dir=path.parent)
    raise ValueError(f"mission {str(spec)!r}: expected 'paper', a .csv trajectory or a .toml mission file")
