"""What one flight returns (``OffboardLoop.run``, ``offboard.fly.run``): the outcome, the events, the loop's
statistics (``offboard.loop_stats``) and the mission-phase trace that ``pvtol demo`` scores."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from offboard.loop_stats import LoopStats

__all__ = ["FlightResult", "LoopStats", "MissionTrace"]


@dataclass
class MissionTrace:
    """The mission phase, sampled each tick (mission time from 0): what ``pvtol demo`` scores."""

    t: list[float] = field(default_factory=list)
    state: list[tuple[float, ...]] = field(default_factory=list)
    x_ref: list[float] = field(default_factory=list)
    z_ref: list[float] = field(default_factory=list)
    u1: list[float] = field(default_factory=list)
    u2: list[float] = field(default_factory=list)
    theta_d: list[float] = field(default_factory=list)
    theta_sp: list[float] = field(default_factory=list)

    def record(self, t_phase: float, state, ref, cmd, theta_sp: float) -> None:
        """One MISSION tick: the ``PlanarState``, the law's ``Reference`` and ``Command``, the pitch sent."""
        self.t.append(t_phase)
        self.state.append(state.as_tuple())
        self.x_ref.append(ref.x_d)
        self.z_ref.append(ref.z_d)
        self.u1.append(cmd.u1)
        self.u2.append(cmd.u2)
        self.theta_d.append(math.nan if cmd.theta_d is None else cmd.theta_d)
        self.theta_sp.append(theta_sp)


@dataclass
class FlightResult:
    outcome: str
    """``completed``, ``failsafe``, ``crash``, ``pilot_override``, ``aborted`` or ``vehicle_lost``."""
    final_state: str
    failsafes: list[dict]
    events: list[dict]
    stats: LoopStats
    trace: MissionTrace
    mission_completed: bool
    log_path: str | None = None
    counters: dict = field(default_factory=dict)
    landing: str | None = None
    """How the flight ended on the ground: ``disarmed`` (our disarm), ``auto_disarm`` (the vehicle disarmed itself),
    ``autopilot_land`` (the autopilot's LAND finished it), ``forced_disarm``, ``not_disarmed`` (still armed when
    the loop ended) or ``None`` (never armed)."""


def landing_outcome(was_armed: bool, still_armed: bool, disarm_steps: set[str]) -> str | None:
    """``FlightResult.landing`` from whether the vehicle was ever armed, is armed at the end, and the DISARM steps
    taken (``offboard.landing.disarm_step`` names)."""
    if not was_armed:
        return None
    if still_armed:
        return "not_disarmed"
    for step in ("forced_disarm", "autopilot_land"):
        if step in disarm_steps:
            return step
    return "disarmed" if "disarmed" in disarm_steps else "auto_disarm"
