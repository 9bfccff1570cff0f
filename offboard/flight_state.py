"""The flight state machine: an explicit enum and one pure transition function.

Sequence (issue 4, DESIGN.md "MAVLink")::

    WAIT_INPUTS     heartbeat, fresh mocap and fresh attitude all present            -> STREAM_IDLE
    STREAM_IDLE     idle setpoints (level, thrust 0) streamed for >= min_idle_stream_s -> ARMING
    ARMING          the loop sends COMPONENT_ARM_DISARM; vehicle reports armed         -> ENTER_OFFBOARD
    ENTER_OFFBOARD  the loop sends DO_SET_MODE OFFBOARD / GUIDED_NOGPS; mode reported  -> TAKEOFF
    TAKEOFF         the law flies the takeoff profile to the mission start; arrived    -> MISSION
    MISSION         the law flies the mission (mission time from 0); mission over      -> LAND
    LAND            the law flies the land profile; touched down (or reported landed) -> SPOOL_DOWN
    SPOOL_DOWN      level, thrust ramped to 0 over spool_down_s; autopilot reports
                    landed (or landed_wait_s more passed)                              -> DISARM
    DISARM          the loop sends disarm (idle setpoints meanwhile; refused: the
                    autopilot's LAND, then a forced disarm on the ground); disarmed     -> DONE

Off the happy path:

- Abort (a keypress, ``abort_requested``): before takeoff -> ABORTED (or DISARM if already armed); in
  TAKEOFF/MISSION -> LAND (our own controlled landing); a second abort during LAND -> FAILSAFE_LAND (the
  autopilot's LAND mode).
- Stop (SIGINT/SIGTERM, ``stop_requested``): the program must end within seconds in every state. Not armed ->
  ABORTED; in PILOT_OVERRIDE / FAILSAFE_LAND (someone else flies) -> DONE; otherwise -> STOPPING, where the loop
  asks the autopilot for its LAND (airborne) or disarms (on the ground) and ends (DONE) once the command is answered
  or after ``stop_timeout_s``; a second stop -> DONE at once.
- A failsafe (``FlightInputs.failsafes``, from ``offboard.failsafe``) in TAKEOFF/MISSION/LAND -> FAILSAFE_LAND:
  the loop asks the autopilot for its LAND mode, falling back to a level descending setpoint stream. Before takeoff
  lost inputs go back to WAIT_INPUTS (not armed) or to DISARM (armed).
- Pilot override: the vehicle left offboard (or disarmed) while we were flying and we did not ask for it ->
  PILOT_OVERRIDE: stop commanding, keep logging, never take control back; DONE once disarmed.
- Refusals and timeouts (arm rejected, offboard rejected, no progress within the ``FsmConfig`` timeouts) go to
  ABORTED (nothing flown) or DISARM, each with its reason.

Every transition returns a reason string for the event log. ``transition`` is pure: the caller passes the input
snapshot, the time ``t`` [s, loop clock] and the time the current state was entered (``FlightStateMachine`` keeps
that bookkeeping).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

from interfaces.config_schema import check, setting
from interfaces.records import one_call_init


class FlightState(enum.Enum):
    WAIT_INPUTS = "wait_inputs"
    STREAM_IDLE = "stream_idle"
    ARMING = "arming"
    ENTER_OFFBOARD = "enter_offboard"
    TAKEOFF = "takeoff"
    MISSION = "mission"
    LAND = "land"
    DISARM = "disarm"
    DONE = "done"
    FAILSAFE_LAND = "failsafe_land"
    PILOT_OVERRIDE = "pilot_override"
    ABORTED = "aborted"
    SPOOL_DOWN = "spool_down"
    STOPPING = "stopping"

    @property
    def terminal(self) -> bool:
        return self in (FlightState.DONE, FlightState.ABORTED)

    @property
    def flying(self) -> bool:
        """States in which the law commands the vehicle in offboard."""
        return self in _LAW_STATES

    @property
    def sends_setpoints(self) -> bool:
        """States in which the loop streams setpoints (idle ones outside the law states; in FAILSAFE_LAND only
        the fallback descent when the LAND mode was refused)."""
        return self in _SETPOINT_STATES

    @property
    def runs_law(self) -> bool:
        return self in _LAW_STATES


# Tuples, not frozensets: the loop tests membership several times a tick, and an Enum member's __hash__ is Python code
# (enum.py) while a tuple's `in` compares identities in C (~2x cheaper).
_LAW_STATES = (FlightState.TAKEOFF, FlightState.MISSION, FlightState.LAND)
_SETPOINT_STATES = (FlightState.STREAM_IDLE, FlightState.ARMING, FlightState.ENTER_OFFBOARD,
                    FlightState.TAKEOFF, FlightState.MISSION, FlightState.LAND, FlightState.SPOOL_DOWN,
                    FlightState.DISARM, FlightState.FAILSAFE_LAND, FlightState.STOPPING)
_PREFLIGHT = (FlightState.STREAM_IDLE, FlightState.ARMING, FlightState.ENTER_OFFBOARD)
_WHO_FLIES = {FlightState.PILOT_OVERRIDE: "pilot", FlightState.FAILSAFE_LAND: "autopilot's LAND"}


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class FlightInputs:
    """Snapshot of what the transition function may look at (built by the loop each tick).

    ``heartbeat_ok``, ``mocap_fresh``, ``attitude_fresh``: inputs present and not stale. ``streamed_for_s``: how
    long idle setpoints have been streamed without a gap. ``armed``, ``in_offboard`` (OFFBOARD / GUIDED_NOGPS),
    ``landed`` (EXTENDED_SYS_STATE): as the vehicle reports them. ``takeoff_done``, ``mission_done``: the profile
    or mission is over and (takeoff) the vehicle is at the mission start. ``abort_requested``: SIGINT / keypress
    since the last tick. ``failsafes``: names of the triggered failsafes whose action is LAND.
    ``arm_rejected``, ``offboard_rejected``: the link gave up on the command (denied / no ACK after retries).
    ``vehicle_rebooted``: the vehicle's ``time_boot_ms`` restarted during this run (sticky).
    ``streams_ok``: every required telemetry stream arrives at its minimum rate (``offboard.stream_requests``);
    ``streams_missing``: what is missing and how to fix it, for the time-out message.
    ``stop_requested``: SIGINT/SIGTERM since the last tick; ``stop_done``: STOPPING's command was answered.
    ``touchdown``: the mocap says the vehicle rests on the ground (``offboard.landing``).
    """

    heartbeat_ok: bool = False
    mocap_fresh: bool = False
    attitude_fresh: bool = False
    streamed_for_s: float = 0.0
    armed: bool = False
    in_offboard: bool = False
    landed: bool = False
    takeoff_done: bool = False
    mission_done: bool = False
    abort_requested: bool = False
    vehicle_rebooted: bool = False
    failsafes: tuple[str, ...] = ()
    arm_rejected: bool = False
    offboard_rejected: bool = False
    streams_ok: bool = True
    streams_missing: str = ""
    stop_requested: bool = False
    stop_done: bool = False
    touchdown: bool = False

    @property
    def inputs_ok(self) -> bool:
        return self.heartbeat_ok and self.mocap_fresh and self.attitude_fresh

    @property
    def failsafe_triggered(self) -> bool:
        return bool(self.failsafes)

    def missing_inputs(self) -> str:
        names = [n for n, ok in (("heartbeat", self.heartbeat_ok), ("mocap", self.mocap_fresh),
                                 ("attitude", self.attitude_fresh)) if not ok]
        if not self.streams_ok:
            names.append(self.streams_missing or "telemetry streams")
        return ", ".join(names) or "none"


@dataclass(frozen=True, slots=True)
class FsmConfig:
    """Sequence timings [s] (``[sequence]``); an absent optional timeout is disabled."""

    min_idle_stream_s: float = setting(1.0, ge=1.0)
    """Idle streaming before arming (PX4 refuses OFFBOARD without >= 1 s of setpoints)."""
    wait_inputs_timeout_s: float | None = setting(30.0, gt=0)
    """Give up waiting for inputs (ABORTED)."""
    arm_timeout_s: float | None = setting(5.0, gt=0)
    """Arm command not confirmed (ABORTED)."""
    offboard_timeout_s: float | None = setting(5.0, gt=0)
    """Offboard mode not confirmed (DISARM)."""
    takeoff_timeout_s: float | None = setting(60.0, gt=0)
    """Not at the mission start (LAND)."""
    land_timeout_s: float | None = setting(60.0, gt=0)
    """Not landed (FAILSAFE_LAND)."""
    spool_down_s: float = setting(1.0, gt=0)
    """Thrust ramp to 0 after touchdown."""
    landed_wait_s: float = setting(3.0, gt=0)
    """After the ramp, how long to wait for the autopilot's landed report before disarming anyway."""
    disarm_timeout_s: float | None = setting(10.0, gt=0)
    """Disarm not confirmed (DONE, with a warning reason: the vehicle's own auto-disarm then takes over)."""
    failsafe_land_timeout_s: float | None = setting(60.0, gt=0)
    """The autopilot's LAND not finished (DONE: it keeps control)."""
    stop_timeout_s: float = setting(3.0, gt=0)
    """STOPPING's command not answered (DONE)."""

    def __post_init__(self) -> None:
        v = self.min_idle_stream_s
        if not isinstance(v, bool) and isinstance(v, int | float) and 0 < v < 1.0:  # say why, not just the range
            raise ValueError(f"min_idle_stream_s must be >= 1.0 (PX4 needs >= 1 s), got {v}")
        check(self)
_DEFAULT_FSM = FsmConfig()


def _timed_out(limit: float | None, t: float, entered_t: float | None) -> bool:
    return limit is not None and entered_t is not None and t - entered_t >= limit


def transition(state: FlightState, inputs: FlightInputs, t: float, *, entered_t: float | None = None,
               config: FsmConfig = _DEFAULT_FSM) -> tuple[FlightState, str]:
    """The next state and the reason (``""`` when the state does not change). See the module docstring.

    ``t``: now [s]; ``entered_t``: when ``state`` was entered (``None``: no timeouts).
    """
    S = FlightState
    i = inputs
    if state.terminal:
        return state, ""

    def timed_out(limit: float | None) -> bool:
        return _timed_out(limit, t, entered_t)

    if i.stop_requested:
        step = _on_stop_request(state, i)
    elif state is S.STOPPING:
        step = _stopping(i, timed_out, config)
    elif state is S.WAIT_INPUTS:
        step = _wait_inputs(i, timed_out, config)
    elif state in _PREFLIGHT:
        step = _preflight(state, i, timed_out, config)
    elif (state in _LAW_STATES or state is S.FAILSAFE_LAND) and i.vehicle_rebooted:
        # Its arming, mode and our setpoint stream are gone with the old boot: never re-arm on our own.
        step = S.DONE, f"vehicle rebooted during {state.value}: stop commanding"
    elif state in _LAW_STATES:
        step = _flying(state, i, timed_out, config)
    elif state in _AFTER_FLIGHT:
        step = _AFTER_FLIGHT[state](i, timed_out, config)
    else:  # pragma: no cover
        raise AssertionError(f"unhandled state {state}")
    return (state, "") if step is None else step


# Each phase's rules: the next state and the reason, or None to stay. ``timed_out(limit)``: ``limit`` seconds have
# passed since the state was entered.
Step = tuple[FlightState, str] | None
TimedOut = Callable[[float | None], bool]


def _on_stop_request(state: FlightState, i: FlightInputs) -> Step:
    S = FlightState
    if state is S.STOPPING:
        return S.DONE, "second stop request: exiting now"
    if state is S.WAIT_INPUTS or (state in _PREFLIGHT and not i.armed):
        return S.ABORTED, "stop requested"
    if state in (S.PILOT_OVERRIDE, S.FAILSAFE_LAND):
        return S.DONE, f"stop requested during {state.value}: the {_WHO_FLIES[state]} keeps control"
    if not i.armed:
        return S.DONE, "stop requested (vehicle disarmed)"
    return S.STOPPING, f"stop requested during {state.value}"


def _stopping(i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    S = FlightState
    if i.stop_done:
        return S.DONE, "stop: command answered"
    if not i.armed:
        return S.DONE, "stop: vehicle disarmed"
    if timed_out(config.stop_timeout_s):
        return S.DONE, f"stop: no answer after {config.stop_timeout_s} s"
    return None


def _wait_inputs(i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    S = FlightState
    if i.abort_requested:
        return S.ABORTED, "abort requested while waiting for inputs"
    if i.inputs_ok and i.streams_ok:
        return S.STREAM_IDLE, "inputs ready: heartbeat, mocap and attitude fresh, telemetry streams arriving"
    if timed_out(config.wait_inputs_timeout_s):
        return S.ABORTED, f"inputs not ready after {config.wait_inputs_timeout_s} s (missing: " \
                          f"{i.missing_inputs()})"
    return None


def _preflight(state: FlightState, i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    S = FlightState
    if i.abort_requested:
        return (S.DISARM, "abort requested (armed): disarming") if i.armed else (S.ABORTED, "abort requested")
    if not i.inputs_ok:
        if i.armed:
            return S.DISARM, f"inputs lost before takeoff ({i.missing_inputs()}): disarming"
        return S.WAIT_INPUTS, f"inputs lost before takeoff ({i.missing_inputs()})"
    if state is S.STREAM_IDLE:
        if i.streamed_for_s >= config.min_idle_stream_s:
            return S.ARMING, f"idle setpoints streamed for {i.streamed_for_s:.2f} s"
        return None
    if state is S.ARMING:
        if i.armed:
            return S.ENTER_OFFBOARD, "vehicle armed"
        if i.arm_rejected:
            return S.ABORTED, "arming rejected by the vehicle"
        if timed_out(config.arm_timeout_s):
            return S.ABORTED, f"vehicle not armed after {config.arm_timeout_s} s"
        return None
    # ENTER_OFFBOARD
    if not i.armed:
        return S.ABORTED, "vehicle disarmed before entering offboard"
    if i.in_offboard:
        return S.TAKEOFF, "vehicle in offboard mode"
    if i.offboard_rejected:
        return S.DISARM, "offboard mode rejected by the vehicle: disarming"
    if timed_out(config.offboard_timeout_s):
        return S.DISARM, f"offboard mode not entered after {config.offboard_timeout_s} s: disarming"
    return None


def _flying(state: FlightState, i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    """TAKEOFF, MISSION, LAND: the law flies."""
    S = FlightState
    if not i.armed and i.landed:
        # The autopilot disarmed itself on the ground (e.g. a takeoff that never lifted off): nobody took over.
        return S.DONE, f"vehicle disarmed itself on the ground during {state.value} (autopilot auto-disarm)"
    # Pilot first: out of offboard we must not command, whatever else is wrong.
    if not i.in_offboard:
        return S.PILOT_OVERRIDE, f"vehicle left offboard during {state.value} (pilot took over): " \
                                 "stop commanding"
    if not i.armed:
        return S.PILOT_OVERRIDE, f"vehicle disarmed during {state.value}: stop commanding"
    if i.failsafes:
        return S.FAILSAFE_LAND, "failsafe: " + ", ".join(i.failsafes)
    if state is S.LAND:
        if i.landed or i.touchdown:
            return S.SPOOL_DOWN, "touched down: thrust to idle" if i.touchdown else "landed: thrust to idle"
        if i.abort_requested:
            return S.FAILSAFE_LAND, "second abort during landing: autopilot LAND"
        if timed_out(config.land_timeout_s):
            return S.FAILSAFE_LAND, f"not landed after {config.land_timeout_s} s: autopilot LAND"
        return None
    if i.abort_requested:
        return S.LAND, f"abort requested during {state.value}: landing"
    if state is S.TAKEOFF:
        if i.takeoff_done:
            return S.MISSION, "at the mission start"
        if timed_out(config.takeoff_timeout_s):
            return S.LAND, f"mission start not reached after {config.takeoff_timeout_s} s: landing"
        return None
    if i.mission_done:
        return S.LAND, "mission complete: landing"
    return None


def _spool_down(i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    S = FlightState
    if i.vehicle_rebooted:
        return S.DONE, "vehicle rebooted during spool_down: stop commanding"
    if not i.armed:
        return S.DONE, "vehicle disarmed itself on the ground"
    if not i.in_offboard:
        return S.PILOT_OVERRIDE, "vehicle left offboard during spool_down (pilot took over): stop commanding"
    if i.landed and timed_out(config.spool_down_s):
        return S.DISARM, "landed (the autopilot reports on ground)"
    if timed_out(config.spool_down_s + config.landed_wait_s):
        return S.DISARM, f"thrust idle for {config.landed_wait_s} s and the autopilot does not report landed: " \
                         "disarming"
    return None


def _failsafe_land(i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    S = FlightState
    if not i.armed:
        return S.DONE, "disarmed after failsafe landing"
    if i.landed:
        return S.DISARM, "landed after failsafe"
    if timed_out(config.failsafe_land_timeout_s):
        return S.DONE, f"autopilot LAND not finished after {config.failsafe_land_timeout_s} s: stop; the " \
                       "autopilot keeps control"
    return None


def _disarm(i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    S = FlightState
    if not i.armed:
        return S.DONE, "vehicle disarmed"
    if timed_out(config.disarm_timeout_s):
        return S.DONE, f"disarm not confirmed after {config.disarm_timeout_s} s (vehicle may still be armed; " \
                       "its auto-disarm takes over)"
    return None


def _pilot_override(i: FlightInputs, timed_out: TimedOut, config: FsmConfig) -> Step:
    return (FlightState.DONE, "vehicle disarmed by the pilot") if not i.armed else None


_AFTER_FLIGHT = {FlightState.SPOOL_DOWN: _spool_down, FlightState.FAILSAFE_LAND: _failsafe_land,
                 FlightState.DISARM: _disarm, FlightState.PILOT_OVERRIDE: _pilot_override}


OUTCOMES = ("completed", "failsafe", "crash", "pilot_override", "aborted", "vehicle_lost")


def flight_outcome(*, final_state: FlightState | str, mission_completed: bool, failsafes: tuple[str, ...] | list[str],
                   pilot_override: bool, vehicle_lost: bool = False) -> str:
    """The one-word outcome of a flight (``pvtol fly --json``, ``pvtol report``), from what happened.

    In order: ``vehicle_lost``; ``crash`` (a ``crash`` failsafe); ``pilot_override``; ``failsafe`` (any other
    failsafe that lands); ``completed`` (the mission ran to its end and the loop finished, however the vehicle got
    back on the ground: that is ``FlightResult.landing``); otherwise ``aborted``.
    """
    final = final_state.value if isinstance(final_state, FlightState) else str(final_state)
    if vehicle_lost:
        return "vehicle_lost"
    if "crash" in failsafes:
        return "crash"
    if pilot_override:
        return "pilot_override"
    if any(name not in ("crash", "offboard_lost") for name in failsafes):
        return "failsafe"
    if mission_completed and final == FlightState.DONE.value:
        return "completed"
    return "aborted"


@dataclass(frozen=True, slots=True)
class Transition:
    """One state change, for the event log."""

    t: float
    old: FlightState
    new: FlightState
    reason: str

    def as_event(self) -> dict:
        return {"type": "state", "t": self.t, "from": self.old.value, "to": self.new.value, "reason": self.reason}


class FlightStateMachine:
    """The state plus the time it was entered; ``step`` applies ``transition`` once per tick."""

    def __init__(self, t: float, config: FsmConfig | None = None, state: FlightState = FlightState.WAIT_INPUTS):
        self.config = config if config is not None else FsmConfig()
        self.state = state
        self.entered_t = float(t)

    def time_in_state(self, t: float) -> float:
        return t - self.entered_t

    def step(self, inputs: FlightInputs, t: float) -> Transition | None:
        new, reason = transition(self.state, inputs, t, entered_t=self.entered_t, config=self.config)
        if new is self.state:
            return None
        tr = Transition(t, self.state, new, reason)
        self.state, self.entered_t = new, float(t)
        return tr
