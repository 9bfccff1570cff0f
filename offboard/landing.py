"""The end of a flight on a real autopilot: where the ground is, when the vehicle has touched it, and the thrust
ramp that lets the autopilot's land detector see it.

Why (issue 10, real SITLs): the laws hold thrust near hover on the ground (the HSC floors at ~95 % of hover), and
neither autopilot calls that landed. ArduCopter's detector (``ArduCopter/land_detector.cpp``,
``Copter::update_land_detector``) needs the motors at their lower throttle limit with the throttle mix at minimum
for ``LAND_DETECTOR_TRIGGER_SEC`` (1 s), and ``AP_Arming_Copter::disarm`` refuses a MAVLink disarm until it has;
PX4's (``src/modules/land_detector/MulticopterLandDetector.cpp``) needs the thrust setpoint below
``MPC_MANTHR_MIN + 0.01`` outside climb-rate control. So the loop decides touchdown from the mocap (it sees the
ground), ramps the thrust to zero (``SPOOL_DOWN``, level), waits for the autopilot's landed report and disarms; a
refused disarm hands the vehicle to the autopilot's own LAND (which on the ground detects the landing at once and
disarms), and as a last resort, only while the mocap shows it resting on the ground, a forced disarm.

``GroundReference``: the altitude the mocap reports for the vehicle resting on the ground before arming (a body
origin sits a few cm above the floor on a real quad), so "on the ground" does not assume z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.config_schema import check, setting
from offboard.setpoint import AttitudeSetpoint


@dataclass(frozen=True, slots=True)
class LandingConfig:
    """``[landing]``: when the vehicle counts as landed, and what happens if it stays armed."""

    touchdown_height_m: float = setting(0.05, gt=0)
    """Touchdown: at most this high above the ground reference ..."""
    touchdown_speed_mps: float = setting(0.15, gt=0)
    """... at a vertical speed under this ..."""
    touchdown_hold_s: float = setting(0.3, gt=0)
    """... for this long."""
    below_ground_m: float = setting(0.3, gt=0)
    """The land profile aims this far under the ground so the law keeps pushing down until touchdown."""
    force_disarm_on_ground: bool = setting(True)
    """In DISARM, still armed after ``force_disarm_after_s`` while the mocap shows the vehicle resting on the ground
    (height and speed as for touchdown): send a forced disarm (21196); false = leave it to the autopilot."""
    force_disarm_after_s: float = setting(6.0, gt=0)
    """How long DISARM waits before the forced disarm."""

    def __post_init__(self) -> None:
        check(self)


class GroundReference:
    """Mean mocap altitude while the vehicle rests disarmed; restarts when it moves by more than ``move_m``."""

    def __init__(self, move_m: float = 0.05) -> None:
        self.move_m = float(move_m)
        self._sum = 0.0
        self._n = 0

    @property
    def z(self) -> float:
        """The ground altitude [m] (0 until a sample was seen)."""
        return self._sum / self._n if self._n else 0.0

    @property
    def samples(self) -> int:
        return self._n

    def observe(self, z: float) -> None:
        if not math.isfinite(z):
            return
        if self._n and abs(z - self.z) > self.move_m:  # carried to the take-off spot: start over
            self._sum, self._n = 0.0, 0
        self._sum += z
        self._n += 1


class TouchdownDetector:
    """``update(t, height, zdot) -> bool``: resting on the ground (height above the reference and vertical speed
    under their limits) for ``hold_s`` without a break."""

    def __init__(self, cfg: LandingConfig) -> None:
        self.cfg = cfg
        self._since: float | None = None

    def resting(self, height: float, zdot: float) -> bool:
        c = self.cfg
        return height <= c.touchdown_height_m and abs(zdot) <= c.touchdown_speed_mps

    def update(self, t: float, height: float, zdot: float) -> bool:
        if not self.resting(height, zdot):
            self._since = None
            return False
        if self._since is None:
            self._since = t
        return t - self._since >= self.cfg.touchdown_hold_s

    def reset(self) -> None:
        self._since = None


def spool_down_setpoint(thrust0: float, t_in_state: float, spool_down_s: float, yaw: float) -> AttitudeSetpoint:
    """Level at heading ``yaw``, thrust ramped linearly from ``thrust0`` to 0 over ``spool_down_s``, then 0."""
    frac = max(0.0, 1.0 - t_in_state / spool_down_s)
    return AttitudeSetpoint.from_euler(0.0, 0.0, yaw, max(0.0, min(1.0, thrust0 * frac)))


@dataclass(frozen=True, slots=True)
class DisarmStep:
    """A step of the DISARM state: ``name`` (``disarmed``, ``autopilot_land``, ``forced_disarm``) and the reason for
    the event log (empty for the plain outcome)."""

    name: str
    reason: str = ""


def disarm_step(done: set[str] | frozenset[str], *, armed: bool, disarm_ok: bool, disarm_refused: bool,
                resting: bool, time_in_state_s: float, cfg: LandingConfig) -> DisarmStep | None:
    """The next thing to do in DISARM, given the steps already ``done``, or ``None``.

    Disarmed after our own accepted disarm -> ``disarmed`` (the landing's outcome). A refused disarm -> hand the
    vehicle to the autopilot's LAND (ArduCopter refuses a MAVLink disarm until its land detector fires,
    ``AP_Arming_Copter::disarm``; in LAND on the ground it fires and the mode disarms). Still armed
    ``force_disarm_after_s`` into DISARM while the mocap shows it resting on the ground -> a forced disarm
    (``force_disarm_on_ground``).
    """
    if not armed:
        if disarm_ok and not done & {"autopilot_land", "forced_disarm", "disarmed"}:
            return DisarmStep("disarmed")
        return None
    if disarm_refused and "autopilot_land" not in done:
        return DisarmStep("autopilot_land", "disarm refused: the autopilot's LAND finishes the landing")
    if (cfg.force_disarm_on_ground and resting and "forced_disarm" not in done
            and time_in_state_s >= cfg.force_disarm_after_s):
        return DisarmStep("forced_disarm", f"still armed {cfg.force_disarm_after_s} s after touchdown, resting on "
                                           "the ground (mocap): forced disarm")
    return None
