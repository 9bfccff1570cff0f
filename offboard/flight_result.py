"""What one flight returns (``OffboardLoop.run``, ``offboard.fly.run``): the outcome, the events, the loop's
statistics and the mission-phase trace that ``pvtol demo`` scores."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0
    sent: int = 0
    send_errors: int = 0
    law_errors: int = 0
    nonfinite_commands: int = 0
    thrust_clamps: int = 0
    latency_ms: list[float] = field(default_factory=list)
    """Capture of the pose used -> setpoint leaving the socket (wire clock; sim clock in lockstep)."""
    compute_us: list[float] = field(default_factory=list)
    """Wall time from the start of the tick to the send."""
    jitter_ms: list[float] = field(default_factory=list)
    """Real time only: tick start after its deadline."""
    transport_ms: list[float] = field(default_factory=list)
    """Per new pose: capture -> arrival at our Zenoh input (wire clock)."""
    reaction_ms: list[float] = field(default_factory=list)
    """Per new pose: arrival -> the first setpoint computed from it leaving the socket (waiting for the next tick
    plus the tick's own time)."""
    pose_latency_ms: list[float] = field(default_factory=list)
    """Real time, per new pose: capture -> the first setpoint computed from it leaving the socket (transport +
    reaction: what a new measurement waits before it reaches the autopilot)."""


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
