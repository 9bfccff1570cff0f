"""Failsafe checks: pure functions of an input snapshot and ``t``; the loop performs the actions.

Each check, and its action (``FailsafeAction``):

| kind | trigger | action |
|---|---|---|
| ``mocap_stale`` | no tracked pose yet, or for > ``mocap_timeout_s`` (0.2 s; coast: ``mocap_coast_s``, 1.5 s) | LAND |
| ``mocap_invalid`` | the state estimate is missing or non-finite | LAND |
| ``attitude_stale`` | no ATTITUDE for > ``attitude_timeout_s`` (0.2 s) | LAND |
| ``heartbeat_lost`` | no vehicle HEARTBEAT for > ``heartbeat_timeout_s`` (3 s) | LAND |
| ``offboard_lost`` | vehicle out of offboard while we expect it (a pilot took over) | STOP_COMMANDING |
| ``command_nonfinite`` | the law's command or the setpoint has NaN/inf | LAND |
| ``geofence`` | planar position outside the ``Geofence`` box | LAND |
| ``tilt`` | measured tilt ``acos(cos roll cos pitch)`` > ``tilt_limit_deg`` | LAND |
| ``thrust_saturated`` | thrust clamped continuously for > ``thrust_saturation_timeout_s`` (1 s) | LAND |

Coast (``offboard.coast``): in MISSION and LAND, airborne, a tracked pose older than ``mocap_timeout_s`` but not
older than ``mocap_coast_s`` is no failsafe: the loop keeps flying the law on the estimator's prediction, driven by
the thrust it commands and the autopilot's attitude (events ``coast`` start / end). ``mocap_coast_s = 0`` turns it
off (``mocap_stale`` after ``mocap_timeout_s`` everywhere, as before the coast mode).

LAND means: ask the autopilot for its own LAND mode (PX4 AUTO.LAND via DO_SET_MODE / MAV_CMD_NAV_LAND, ArduPilot
LAND = mode 9); if the mode change is refused or not acknowledged, stream ``fallback_descent_setpoint``: level,
heading held, thrust a little below hover, so the vehicle sinks slowly (PX4's own offboard-loss failsafe is the
last line if the loop itself dies). STOP_COMMANDING: the pilot owns the vehicle; send nothing, keep logging.
The flight state machine (``offboard.flight_state``) gets the LAND failsafes' names and moves to FAILSAFE_LAND
or PILOT_OVERRIDE; which failsafes apply is decided there (the checks run every tick, also on the ground).

``FailsafeMonitor`` keeps the one piece of history a check needs (when thrust saturation started); it reads no
clock.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from interfaces.config_schema import check, setting
from interfaces.records import one_call_init
from offboard.setpoint import AttitudeSetpoint


class FailsafeAction(enum.Enum):
    LAND = "land"
    STOP_COMMANDING = "stop_commanding"


class FailsafeKind(enum.Enum):
    MOCAP_STALE = "mocap_stale"
    MOCAP_INVALID = "mocap_invalid"
    ATTITUDE_STALE = "attitude_stale"
    HEARTBEAT_LOST = "heartbeat_lost"
    OFFBOARD_LOST = "offboard_lost"
    COMMAND_NONFINITE = "command_nonfinite"
    GEOFENCE = "geofence"
    TILT = "tilt"
    THRUST_SATURATED = "thrust_saturated"
    CRASH = "crash"

    @property
    def action(self) -> FailsafeAction:
        if self is FailsafeKind.OFFBOARD_LOST:
            return FailsafeAction.STOP_COMMANDING
        return FailsafeAction.LAND


@dataclass(frozen=True, slots=True)
class Failsafe:
    kind: FailsafeKind
    detail: str

    @property
    def action(self) -> FailsafeAction:
        return self.kind.action

    @property
    def name(self) -> str:
        return self.kind.value

    def as_event(self, t: float) -> dict:
        return {"type": "failsafe", "t": t, "kind": self.kind.value, "action": self.action.value,
                "detail": self.detail}


@dataclass(frozen=True, slots=True)
class Geofence:
    """Box in planar coordinates [m]: ``x`` along the flight line, ``y`` lateral (right of it), ``z`` altitude.

    The defaults contain the paper mission (x from -2 to 5 m at 1 m altitude) with ~1 m margins; set them to the
    room; each ``_min_m`` must be below its ``_max_m``.
    """

    enabled: bool = setting(True)
    """Check the box at all (false e.g. for a simulated vehicle with no room)."""
    x_min_m: float = setting(-3.5)
    """Lower bound along the flight line."""
    x_max_m: float = setting(6.5)
    """Upper bound along the flight line."""
    y_min_m: float = setting(-1.5)
    """Lower bound across it (right of the line is positive)."""
    y_max_m: float = setting(1.5)
    """Upper bound across it."""
    z_min_m: float = setting(-0.5)
    """Lowest altitude."""
    z_max_m: float = setting(3.0)
    """Highest altitude."""

    def __post_init__(self) -> None:
        check(self)
        for axis in "xyz":
            lo, hi = getattr(self, f"{axis}_min_m"), getattr(self, f"{axis}_max_m")
            if lo >= hi:
                raise ValueError(f"{axis}_min_m must be < {axis}_max_m, got {lo} >= {hi}")

    def violation(self, x: float, y: float, z: float) -> str | None:
        """``None`` inside the box, else which bound is crossed."""
        # bounds read directly, not by f-string name: this runs every tick of a flight
        for axis, v, lo, hi in (("x", x, self.x_min_m, self.x_max_m), ("y", y, self.y_min_m, self.y_max_m),
                                ("z", z, self.z_min_m, self.z_max_m)):
            if not v >= lo:  # also catches NaN
                return f"{axis} = {v:.3f} m < {axis}_min_m = {lo} m"
            if v > hi:
                return f"{axis} = {v:.3f} m > {axis}_max_m = {hi} m"
        return None


@dataclass(frozen=True, slots=True)
class FailsafeConfig:
    """Failsafe thresholds; the module table (``offboard.failsafe``) lists every failsafe and its action."""

    mocap_timeout_s: float = setting(0.2, gt=0)
    """mocap_stale: no tracked, valid pose for longer than this (or none yet) -> LAND."""
    mocap_coast_s: float = setting(1.5, ge=0, le=10)
    """Coast: airborne in MISSION/LAND, fly on the model-driven prediction until no tracked pose has come for
    longer than this, then mocap_stale (``offboard.coast``; 0 = off, > mocap_timeout_s otherwise)."""
    attitude_timeout_s: float = setting(0.2, gt=0)
    """attitude_stale: no ATTITUDE for longer than this -> LAND."""
    heartbeat_timeout_s: float = setting(3.0, gt=0)
    """heartbeat_lost: no vehicle HEARTBEAT for longer than this -> LAND. Three of the autopilots' 1 Hz heartbeats:
    one late or lost heartbeat is not a lost link (the MAVLink heartbeat protocol counts a system gone after four or
    five missed on RF links; ATTITUDE at 50-250 Hz already catches a dead link within ``attitude_timeout_s``). At
    1.5 s a single late heartbeat from real PX4 SIH landed two of ~12 flights mid-mission."""
    tilt_limit_deg: float = setting(60.0, gt=0, lt=90)
    """tilt: the *measured* tilt acos(cos roll cos pitch) above this -> LAND; above the setpoint limit
    ``attitude.tilt_max_deg``."""
    thrust_saturation_timeout_s: float = setting(1.0, gt=0)
    """thrust_saturated: thrust clamped continuously for longer than this -> LAND."""
    geofence: Geofence = field(default_factory=Geofence)
    fallback_thrust_ratio: float = setting(0.9, gt=0, lt=1)
    """Fallback descent thrust as a fraction of hover thrust (open loop: ~0.1 g downward on a linear thrust map)."""

    def __post_init__(self) -> None:
        check(self)
        if 0 < self.mocap_coast_s <= self.mocap_timeout_s:
            raise ValueError(f"mocap_coast_s must be 0 (off) or > mocap_timeout_s = {self.mocap_timeout_s}, "
                             f"got {self.mocap_coast_s}")
        if not isinstance(self.geofence, Geofence):
            raise ValueError(f"geofence must be a Geofence, got {self.geofence!r}")


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class FailsafeSnapshot:
    """What the checks look at, all times on the loop clock [s] (``None``: never received).

    ``t_mocap_s``: receive time of the newest tracked, valid pose. ``estimate_ok``: an estimate exists and is
    finite. ``t_attitude_s`` / ``t_heartbeat_s``: newest ATTITUDE / HEARTBEAT. ``in_offboard``,
    ``offboard_expected`` (we put it there and did not ask to leave). ``command_finite``: the law output and the
    setpoint. ``position``: planar (x, y_lat, z) [m] or ``None``. ``roll``, ``pitch`` [rad]: measured.
    ``thrust_clamped``: the thrust map clamped this tick. ``coast_ok``: coasting is allowed now (``offboard.coast``):
    ``mocap_stale`` waits for ``mocap_coast_s``.
    """

    t_mocap_s: float | None = None
    estimate_ok: bool = True
    t_attitude_s: float | None = None
    t_heartbeat_s: float | None = None
    in_offboard: bool = True
    offboard_expected: bool = False
    command_finite: bool = True
    position: tuple[float, float, float] | None = None
    roll: float | None = None
    pitch: float | None = None
    thrust_clamped: bool = False
    coast_ok: bool = False


def measured_tilt(roll: float, pitch: float) -> float:
    """Angle [rad] between the body z axis and the vertical for ZYX Euler angles."""
    return math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch))))


def _stale(name: str, t_last: float | None, t: float, timeout: float) -> str | None:
    if t_last is None:
        return f"no {name} received"
    age = t - t_last
    if not age <= timeout:
        return f"{name} is {age:.3f} s old (> {timeout} s)"
    return None


class FailsafeMonitor:
    """``check(snapshot, t) -> list[Failsafe]``: every failsafe that holds now (empty = all clear)."""

    def __init__(self, config: FailsafeConfig | None = None) -> None:
        self.config = config if config is not None else FailsafeConfig()
        self._saturated_since: float | None = None

    def reset(self) -> None:
        self._saturated_since = None

    def check(self, s: FailsafeSnapshot, t: float) -> list[Failsafe]:
        c = self.config
        out: list[Failsafe] = []
        K = FailsafeKind
        if (why := _stale("mocap pose", s.t_mocap_s, t, c.mocap_timeout_s)) is not None:
            if s.coast_ok and c.mocap_coast_s > 0:
                why = _stale("mocap pose", s.t_mocap_s, t, c.mocap_coast_s)  # coasting until the window ends
            if why is not None:
                out.append(Failsafe(K.MOCAP_STALE, why))
        if not s.estimate_ok:
            out.append(Failsafe(K.MOCAP_INVALID, "state estimate missing or not finite"))
        if (why := _stale("ATTITUDE", s.t_attitude_s, t, c.attitude_timeout_s)) is not None:
            out.append(Failsafe(K.ATTITUDE_STALE, why))
        if (why := _stale("HEARTBEAT", s.t_heartbeat_s, t, c.heartbeat_timeout_s)) is not None:
            out.append(Failsafe(K.HEARTBEAT_LOST, why))
        if s.offboard_expected and not s.in_offboard:
            out.append(Failsafe(K.OFFBOARD_LOST, "vehicle left offboard without being asked (pilot override)"))
        if not s.command_finite:
            out.append(Failsafe(K.COMMAND_NONFINITE, "control command or setpoint has NaN/inf"))
        if c.geofence.enabled and s.position is not None:
            why = c.geofence.violation(*s.position)
            if why is not None:
                out.append(Failsafe(K.GEOFENCE, why))
        if s.roll is not None and s.pitch is not None:
            if not (math.isfinite(s.roll) and math.isfinite(s.pitch)):
                out.append(Failsafe(K.TILT, f"attitude not finite (roll={s.roll}, pitch={s.pitch})"))
            elif math.degrees(tilt := measured_tilt(s.roll, s.pitch)) > c.tilt_limit_deg:
                out.append(Failsafe(K.TILT, f"tilt {math.degrees(tilt):.1f} deg > {c.tilt_limit_deg} deg"))
        if s.thrust_clamped:
            if self._saturated_since is None:
                self._saturated_since = t
            held = t - self._saturated_since
            if held > c.thrust_saturation_timeout_s:
                out.append(Failsafe(K.THRUST_SATURATED,
                                    f"thrust clamped for {held:.2f} s (> {c.thrust_saturation_timeout_s} s)"))
        else:
            self._saturated_since = None
        return out


def land_failsafe_names(failsafes: list[Failsafe]) -> tuple[str, ...]:
    """Names of the failsafes whose action is LAND (``FlightInputs.failsafes``)."""
    return tuple(f.name for f in failsafes if f.action is FailsafeAction.LAND)


def fallback_descent_setpoint(hover_thrust: float, yaw: float, thrust_ratio: float = 0.9,
                              zdot: float | None = None, descent_rate_mps: float = 0.3,
                              rate_gain_per_s: float = 2.0) -> AttitudeSetpoint:
    """The LAND fallback when the autopilot refuses its LAND mode: level at heading ``yaw`` and a thrust below hover.

    Without a vertical speed (``zdot is None``, e.g. mocap is what failed) the thrust is open loop,
    ``thrust_ratio * hover_thrust`` (0.9: about 0.1 g downward on a linear thrust map, so keep it for low
    altitudes; the vehicle's own failsafes are the next layer). With ``zdot`` [m/s] (still trusted) it holds a
    descent rate: ``thrust = hover * (1 + k (-descent_rate - zdot) / g)``, limited to [0.5, 1.2] x hover.
    """
    if not (0.0 < hover_thrust < 1.0 and 0.0 < thrust_ratio < 1.0):
        raise ValueError(f"hover_thrust and thrust_ratio must be in (0, 1), got {hover_thrust!r}, {thrust_ratio!r}")
    if zdot is None or not math.isfinite(zdot):
        thrust = hover_thrust * thrust_ratio
    else:
        ratio = 1.0 + rate_gain_per_s * (-descent_rate_mps - zdot) / 9.81
        thrust = hover_thrust * max(0.5, min(1.2, ratio))
    return AttitudeSetpoint.from_euler(0.0, 0.0, yaw, min(1.0, thrust))
