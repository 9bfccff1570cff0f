"""The offboard loop: one tick per period, in a fixed order (STYLE.md 7).

snapshot inputs -> estimate -> failsafes -> flight state -> reference -> law -> setpoint -> send -> log.

The loop owns time (``offboard.ticker``); it talks to the vehicle only through the MAVLink link and to mocap only
through the Zenoh input, so a real and a simulated vehicle are the same to it. Commands that wait for an ACK run on
``offboard.command_runner`` so the setpoint stream never stalls.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from controllers.registry import get as get_law
from controllers.types import Reference
from interfaces.frames import euler_from_quat
from offboard.assist import HoverSettle
from offboard.coast import Coast
from offboard.command_pipeline import CommandPipeline
from offboard.command_runner import CommandRunner, Job
from offboard.config import OffboardConfig
from offboard.crash_check import MAV_LANDED_STATE_ON_GROUND, CrashCheck
from offboard.estimator import PlanarEstimate, PlanarEstimator
from offboard.failsafe import FailsafeMonitor, FailsafeSnapshot, fallback_descent_setpoint, land_failsafe_names
from offboard.flight_result import FlightResult, MissionTrace, landing_outcome
from offboard.flight_state import FlightInputs, FlightState, FlightStateMachine, flight_outcome
from offboard.landing import GroundReference, TouchdownDetector, disarm_step, spool_down_setpoint
from offboard.loop_counters import loop_counters
from offboard.loop_inputs import LoopInputs
from offboard.loop_output import LoopOutput
from offboard.loop_stats import LoopStats, record_timing
from offboard.missions import Mission, land_profile, takeoff_profile
from offboard.protocols import PoseInput, Ticker, VehicleLink
from offboard.request_edges import RequestEdges
from offboard.setpoint import AttitudeSetpoint
from offboard.stream_requests import StreamRequests, required_streams
from offboard.vehicle_prep import prepare_vehicle

S = FlightState
# Tuples, not frozensets, for the per-tick membership tests (offboard.flight_state: an Enum's __hash__ is Python code).
_REQUEST_STATES = (S.WAIT_INPUTS, S.STREAM_IDLE)
"""States in which missing streams are (re-)requested: before arming, where a command job delays nothing."""
_GROUND_STATES = (S.WAIT_INPUTS, S.STREAM_IDLE, S.ARMING)
"""States in which a disarmed vehicle's mocap altitude is the ground reference."""
_AIRBORNE = (S.TAKEOFF, S.MISSION, S.LAND)


class OffboardLoop:
    """One flight. ``link``, ``mocap``, ``ticker``: see ``offboard.protocols`` (``MavlinkLink``, ``MocapInput``;
    ``RealtimeTicker``, ``offboard.trigger.PoseTicker`` or ``LockstepTicker``); ``log``:
    ``FlightLogWriter`` or ``None``; ``wire_clock_ns``: the clock of pose capture stamps (``time.time_ns`` for real
    mocap; in lockstep the loop uses the vehicle's sim time instead)."""

    def __init__(self, cfg: OffboardConfig, *, link: VehicleLink, mocap: PoseInput, ticker: Ticker, mission: Mission,
                 log=None,
                 wire_clock_ns: Callable[[], int] = time.time_ns, abort_requested: Callable[[], bool] = lambda: False,
                 stop_requested: Callable[[], bool] = lambda: False,
                 on_status: Callable[[dict], None] | None = None, max_duration_s: float | None = None) -> None:
        self.cfg = cfg
        self.link, self.mocap, self.ticker, self.mission, self.log = link, mocap, ticker, mission, log
        self.wire_clock_ns = wire_clock_ns
        self.abort_requested = abort_requested
        self.stop_requested = stop_requested
        self._abort_edges = RequestEdges(abort_requested)
        self._stop_edges = RequestEdges(stop_requested)
        self.ground = GroundReference()
        self.settle = HoverSettle(cfg.assist)
        self.touchdown = TouchdownDetector(cfg.landing)
        self.output = LoopOutput(log, lockstep=cfg.lockstep, body=cfg.body, on_status=on_status)
        """Events, the flight log and the status line (``offboard.loop_output``)."""
        self.lockstep = cfg.lockstep
        self.law = get_law(cfg.controller)
        self.params = cfg.law_params()
        self.estimator = PlanarEstimator(cfg.estimator, cfg.psi_line)
        self.failsafe = FailsafeMonitor(cfg.failsafe)
        self.coast = Coast(cfg.failsafe, attitude_source=cfg.estimator.attitude_source)
        self.fsm: FlightStateMachine | None = None
        self.pipeline: CommandPipeline | None = None
        """Law -> setpoint, built once the hover thrust is known (``_prepare``)."""
        self.hover_thrust: float | None = cfg.thrust.hover_thrust
        self.runner = CommandRunner(inline=self.lockstep)
        self.streams = StreamRequests(required_streams(cfg.rate_hz, cfg.mavlink.attitude_min_rate_hz),
                                      lockstep=self.lockstep)
        self._last_answer = None
        if self.lockstep:
            ticker.set_resend(self._resend_answer)
        self.vision = None
        if cfg.mavlink.forward_mocap:
            from offboard.vision_forward import VisionForwarder

            self.vision = VisionForwarder(link, rate_hz=cfg.mavlink.forward_mocap_rate_hz)
        self.stats = LoopStats()
        self.trace = MissionTrace()
        self.events = self.output.events
        self.failsafes_seen: list[dict] = []
        self.max_duration_s = max_duration_s
        log_pose = self.output.pose if log is not None and cfg.log.log_poses else None
        self.inputs = LoopInputs(self.estimator, mocap, lockstep=self.lockstep, wire_clock_ns=wire_clock_ns,
                                 event=self.output.event, on_pose=self._on_pose, log_pose=log_pose)
        """What the loop last heard, on the loop clock (``offboard.loop_inputs``)."""
        self.crash = CrashCheck(self.ground)
        self._stream_since: float | None = None
        # sequence bookkeeping
        self._prep: Job | None = None
        self._prep_ok = False
        self._jobs: dict[str, Job] = {}
        self._profile = None
        self._t_phase0 = 0.0
        self._mission_done_flag = False
        self._fallback_stream = False
        self._pilot_override = False
        self._vehicle_lost = False
        self._aborted_reason: str | None = None
        self._prev_failsafe_names: tuple[str, ...] = ()
        self._was_armed = False
        self._last_sp: AttitudeSetpoint | None = None
        self._idle_sp = AttitudeSetpoint.idle(cfg.psi_line)
        """The idle setpoint (frozen; the same every tick it is streamed): built once."""
        self._spool = (0.0, 0.0)  # (thrust, yaw) when SPOOL_DOWN began
        self._disarm_steps: set[str] = set()

    # ------------------------------------------------------------------------------------------------ run
    def run(self) -> FlightResult:
        t_start: float | None = None
        try:
            while True:
                tick = self.ticker.next()
                if tick is None:  # lockstep: the vehicle stopped syncing
                    if self.ticker.timeouts >= 3:
                        self._vehicle_lost = True
                        self.output.event(t_start or 0.0, {"type": "vehicle_lost",
                                                     "reason": "no lockstep sync from the vehicle"})
                        break
                    continue
                if self.fsm is None:
                    self.fsm = FlightStateMachine(tick.t, self.cfg.sequence)
                    t_start = tick.t
                self._tick(tick)
                if self.fsm.state.terminal:
                    break
                if self.max_duration_s is not None and tick.t - t_start > self.max_duration_s:
                    self.output.event(tick.t, {"type": "timeout", "reason": f"run exceeded {self.max_duration_s} s"})
                    break
        finally:
            self.runner.close()
        self.stats.overruns = self.ticker.overruns
        return self._result()

    def _result(self) -> FlightResult:
        state = self.fsm.state if self.fsm is not None else S.WAIT_INPUTS
        outcome = flight_outcome(final_state=state, mission_completed=self._mission_done_flag,
                                 failsafes=[f["kind"] for f in self.failsafes_seen],
                                 pilot_override=self._pilot_override, vehicle_lost=self._vehicle_lost)
        return FlightResult(outcome, state.value, self.failsafes_seen, self.events, self.stats, self.trace,
                            self._mission_done_flag, counters=self._counters(), landing=self._landing_outcome())

    def _landing_outcome(self) -> str | None:
        return landing_outcome(self._was_armed, self._last_armed, self._disarm_steps)

    _last_armed = False

    def _counters(self) -> dict:
        return loop_counters(self.stats, self.mocap, self.ticker, self.log, self.vision,
                             self.inputs.vehicle_reboots)

    def _measure_stream(self, spec):
        return self.link.message_rate(spec.msg_id)

    def _request_stream(self, spec):
        return self.link.set_message_interval(spec.msg_id, spec.rate_hz, timeout_s=self.cfg.mavlink.command_timeout_s,
                                              retries=self.cfg.mavlink.command_retries)

    # ------------------------------------------------------------------------------------------------ tick
    def _tick(self, tick) -> None:
        wall0 = time.perf_counter()
        t = tick.t
        snap = self.link.snapshot()
        now_capture_s = self.inputs.capture_now_s(t)
        self.inputs.read(t, snap, now_capture_s)
        est = self.coast.estimate(t, self.fsm.state, self.inputs.t_mocap, now_capture_s, self.estimator,
                                  self.ground.z, self.output.event)
        self._maybe_prepare(t, snap)
        if self.fsm.state in _REQUEST_STATES:
            self.streams.update(t, snap.connected, self._measure_stream, self._request_stream, self.runner.submit)
        self._last_armed = snap.armed
        self._was_armed = self._was_armed or snap.armed
        if est is not None and not snap.armed and self.fsm.state in _GROUND_STATES:
            self.ground.observe(est.state.z)
        if self.fsm.state is S.DISARM:
            self._disarm_fallbacks(t, snap, est)

        state = self.fsm.state
        flying = state.runs_law
        failsafes = self.failsafe.check(self._failsafe_snapshot(t, snap, est, flying), t) if flying else []
        if flying and (crash := self.crash.check(state, snap, est)) is not None:
            failsafes.append(crash)
        if failsafes:
            names = tuple(f.name for f in failsafes)
            if names != self._prev_failsafe_names:
                for f in failsafes:
                    ev = f.as_event(t)
                    self.failsafes_seen.append(ev)
                    self.output.event(t, ev)
            self._prev_failsafe_names = names
        else:
            self._prev_failsafe_names = ()

        inputs = self._flight_inputs(t, snap, est, failsafes)
        tr = self.fsm.step(inputs, t)
        if tr is not None:
            self.output.event(t, tr.as_event())
            if tr.old is S.MISSION and tr.new is S.LAND and inputs.mission_done:
                self._mission_done_flag = True
            self._on_enter(tr.new, t, snap, est, tr.old)
        state = self.fsm.state

        sp, cmd, ref, t_phase, thrust_clamped = self._setpoint(state, t, tick.dt, snap, est)
        sent_ns = None
        if sp is not None:
            try:
                sent_ns = self.link.send_setpoint(sp, time_boot_ms=tick.answer_ms)
                self._last_answer = (sp, tick.answer_ms)
                self._last_sp = sp
                self.stats.sent += 1
                if self._stream_since is None:
                    self._stream_since = t
            except Exception as exc:  # noqa: BLE001 - a send failure is counted; the failsafes judge its effect
                self.stats.send_errors += 1
                self._stream_since = None
                if self.stats.send_errors <= 3:
                    self.output.event(t, {"type": "send_error", "error": str(exc)})
        else:
            self._stream_since = None
        compute_us = (time.perf_counter() - wall0) * 1e6
        # After the send (nothing sent depends on it): what the estimator dead-reckons with until the next tick.
        self.estimator.drive(now_capture_s, self._accel if self.coast.allowed and state.runs_law else None)

        latency_ms = record_timing(self.stats, tick, state.runs_law, sent_ns, compute_us, self.inputs.pose,
                                   self.inputs.take_new_pose_rx_ns(), lockstep=self.lockstep)
        if state is S.MISSION and est is not None and cmd is not None:
            self.trace.record(t_phase, est.state, ref, cmd, self._theta_sp)
        self.output.tick(tick, state, est, ref, cmd, sp, t_phase, compute_us, latency_ms, thrust_clamped, snap,
                         self.inputs.pose, mission=state is S.MISSION, assist=self._assisted(state),
                         pipeline=self.pipeline)
        self.output.status(t, state, est, latency_ms, stats=self.stats, ticker=self.ticker, mocap=self.mocap)

    # ------------------------------------------------------------------------------------------------ inputs
    def _on_pose(self, t: float, pose, t_rx_ns: int) -> None:
        """A new tracked pose (``LoopInputs``): forward it, count its transport time."""
        if self.vision is not None:
            self._forward(t, pose)
        if not self.lockstep:
            self.stats.transport_ms.append((t_rx_ns - pose.t_capture_ns) * 1e-6)

    def _forward(self, t: float, pose) -> None:
        """Mocap to the autopilot's estimator (VISION_POSITION_ESTIMATE / ODOMETRY), rate-limited by the forwarder."""
        try:
            self.vision.offer(pose)
        except Exception as exc:  # noqa: BLE001 - forwarding is optional: count, log once, keep flying
            self.stats.send_errors += 1
            if self.stats.send_errors <= 3:
                self.output.event(t, {"type": "vision_forward_error", "error": str(exc)})

    def _fresh(self, t_last: float | None, t: float, timeout: float) -> bool:
        return t_last is not None and t - t_last <= timeout

    def _failsafe_snapshot(self, t: float, snap, est: PlanarEstimate | None, flying: bool) -> FailsafeSnapshot:
        position = None
        if est is not None:
            position = (est.state.x, est.y_lat, est.state.z)
        att = snap.attitude
        return FailsafeSnapshot(
            t_mocap_s=self.inputs.t_mocap, estimate_ok=est is not None and est.is_finite(),
            t_attitude_s=self.inputs.t_att, t_heartbeat_s=self.inputs.t_heartbeat, in_offboard=snap.in_offboard,
            offboard_expected=flying and not self._pilot_override, command_finite=self._last_command_finite,
            position=position, roll=None if att is None else att.roll, pitch=None if att is None else att.pitch,
            thrust_clamped=self._last_thrust_clamped, coast_ok=self.coast.allowed)

    _last_command_finite = True
    _last_thrust_clamped = False
    _accel = None
    _theta_sp = math.nan

    def _flight_inputs(self, t: float, snap, est, failsafes) -> FlightInputs:
        fs = self.cfg.failsafe
        takeoff_done = False
        if self.fsm.state is S.TAKEOFF and self._profile is not None and est is not None:
            takeoff_done = self._profile.is_settled(t - self._t_phase0, est.state.x, est.state.z,
                                                    self.cfg.mission.takeoff_tolerance_m)
            if self.cfg.assist.assists_takeoff and self.pipeline is not None:
                takeoff_done = self._settled(t, takeoff_done)
        mission_done = self.fsm.state is S.MISSION and t - self._t_phase0 >= self.mission.duration_s
        abort = self._abort_edges() or self._aborted_reason is not None
        touchdown = False
        if self.fsm.state is S.LAND and est is not None:
            touchdown = self.touchdown.update(t, est.state.z - self.ground.z, est.state.zdot)
        streams_ok, streams_missing = True, ""
        if self.fsm.state is S.WAIT_INPUTS and not self.streams.ok(self._measure_stream):
            streams_ok = False
            streams_missing = "; ".join(self.streams.problems(self._measure_stream, snap.flavour))
        return FlightInputs(
            streams_ok=streams_ok, streams_missing=streams_missing, stop_requested=self._stop_edges(),
            stop_done=self._job_is("stop"), touchdown=touchdown,
            heartbeat_ok=self._fresh(self.inputs.t_heartbeat, t, fs.heartbeat_timeout_s) and self._prep_ok,
            mocap_fresh=self._fresh(self.inputs.t_mocap, t, fs.mocap_timeout_s) and est is not None,
            attitude_fresh=self._fresh(self.inputs.t_att, t, fs.attitude_timeout_s),
            streamed_for_s=0.0 if self._stream_since is None else t - self._stream_since,
            armed=snap.armed, in_offboard=snap.in_offboard,
            landed=snap.landed_state == MAV_LANDED_STATE_ON_GROUND,
            takeoff_done=takeoff_done, mission_done=mission_done, abort_requested=abort,
            vehicle_rebooted=self.inputs.vehicle_reboots > 0,
            failsafes=land_failsafe_names(failsafes),
            arm_rejected=self._job_is("arm", ok=False), offboard_rejected=self._job_is("offboard", ok=False))

    def _resend_answer(self) -> None:
        """Lockstep: send the last answer again (the ticker calls it when the vehicle's clock does not move)."""
        if self._last_answer is not None:
            sp, ms = self._last_answer
            try:
                self.link.send_setpoint(sp, time_boot_ms=ms)
            except Exception:  # noqa: BLE001 - the next resend or the vehicle's own timeout takes over
                self.stats.send_errors += 1

    def _job_is(self, name: str, *, ok: bool | None = None) -> bool:
        """Whether job ``name`` was submitted and is done (with ``ok``: and succeeded, or failed)."""
        job = self._jobs.get(name)
        return job is not None and job.done and (ok is None or job.ok == ok)

    def _settled(self, t: float, at_start: bool) -> bool:
        """Assisted take-off: at the start point, hover until the hover-thrust estimate has converged."""
        hover = self.pipeline.thrust_map.hover_thrust
        dob = self.pipeline.disturbance
        d = 0.0 if dob is None else dob.d
        done, converged = self.settle.update(t, at_start, hover, d)
        if done:
            self.output.event(t, {"type": "hover_settled", "converged": converged, "hover_thrust": hover,
                            "hover_thrust_initial": self.hover_thrust, "disturbance_m_s2": d,
                            **({} if converged else {"reason": f"hover-thrust estimate not converged after "
                                                               f"{self.cfg.assist.settle_max_s} s at the start"})})
        return done

    def _disarm_fallbacks(self, t: float, snap, est: PlanarEstimate | None) -> None:
        """DISARM: the fallbacks of ``offboard.landing.disarm_step``, each once."""
        resting = est is not None and self.touchdown.resting(est.state.z - self.ground.z, est.state.zdot)
        step = disarm_step(self._disarm_steps, armed=snap.armed, disarm_ok=self._job_is("disarm", ok=True),
                           disarm_refused=self._job_is("disarm", ok=False), resting=resting,
                           time_in_state_s=self.fsm.time_in_state(t), cfg=self.cfg.landing)
        if step is None:
            return
        self._disarm_steps.add(step.name)
        if step.reason:
            self.output.event(t, {"type": "landing", "step": step.name, "reason": step.reason})
        kw = {"timeout_s": self.cfg.mavlink.command_timeout_s, "retries": self.cfg.mavlink.command_retries}
        if step.name == "autopilot_land":
            self._submit("handover", lambda: self.link.land(**kw))
        elif step.name == "forced_disarm":
            self._submit("force_disarm", lambda: self.link.disarm(force=True, **kw))

    # ------------------------------------------------------------------------------------------------ sequence
    def _maybe_prepare(self, t: float, snap) -> None:
        """Once the vehicle is heard: hover thrust (parameter or override) and, for ArduPilot, GUID_OPTIONS."""
        if self._prep is None and snap.connected:
            self._prep = self.runner.submit("prepare", self._prepare)
        if self._prep is not None and self._prep.done and not self._prep_ok and self._aborted_reason is None:
            if self._prep.error is not None:
                self._aborted_reason = f"vehicle preparation failed: {self._prep.error}"
                self.output.event(t, {"type": "error", "reason": self._aborted_reason})
            else:
                self._prep_ok = True
                self.output.event(t, {"type": "prepared", **self._prep.result})

    def _prepare(self) -> dict:
        self.pipeline, info = prepare_vehicle(self.link, self.cfg, self.hover_thrust, law=self.law,
                                              params=self.params)
        self.hover_thrust = info["hover_thrust"]
        return info

    def _submit(self, name: str, fn) -> None:
        self._jobs[name] = self.runner.submit(name, fn)

    _stop_airborne = False

    def _on_enter(self, new: FlightState, t: float, snap, est: PlanarEstimate | None,
                  tr_old: FlightState | None = None) -> None:
        kw = {"timeout_s": self.cfg.mavlink.command_timeout_s, "retries": self.cfg.mavlink.command_retries}
        if new is S.ARMING:
            self._submit("arm", lambda: self.link.arm(**kw))
        elif new is S.ENTER_OFFBOARD:
            self._submit("offboard", lambda: self.link.set_offboard_mode(**kw))
        elif new in (S.TAKEOFF, S.MISSION, S.LAND):
            self._t_phase0 = t
            self.failsafe.reset()
            if est is not None:
                x, z = est.state.x, est.state.z
                if new is S.TAKEOFF:
                    self.pipeline.engage(est)
                    self.pipeline.ground_z = self.ground.z
                    self.output.event(t, {"type": "ground", "z": self.ground.z, "samples": self.ground.samples})
                    self._profile = takeoff_profile((x, z), self.mission.start_position,
                                                    self.cfg.mission.takeoff_speed_mps, self.cfg.mission.ramp_s)
                elif new is S.LAND:
                    self.touchdown.reset()
                    self._profile = land_profile((x, z), self.cfg.mission.land_speed_mps, z_ground=self.ground.z,
                                                 below_ground_m=self.cfg.landing.below_ground_m,
                                                 ramp_s=self.cfg.mission.ramp_s)
            if new is S.MISSION:
                self._profile = None
                if self.cfg.assist.assists_takeoff and est is not None:
                    self.pipeline.engage(est)  # the law takes over at rest at its start: seed it there
        elif new is S.SPOOL_DOWN:
            last = self._last_sp
            thrust = last.thrust if last is not None else 0.0
            yaw = self.cfg.psi_line if last is None else euler_from_quat(last.q_frd_ned)[2]
            self._spool = (thrust, yaw)
        elif new is S.DISARM:
            if snap.armed:
                self._submit("disarm", lambda: self.link.disarm(**kw))
        elif new is S.FAILSAFE_LAND:
            self._disarm_steps.add("autopilot_land")
            self._submit("land", lambda: self.link.land(**kw))
        elif new is S.STOPPING:
            if tr_old in _AIRBORNE:
                self._stop_airborne = True
                self._submit("stop", lambda: self.link.land(**kw))
            else:
                self._submit("stop", lambda: self.link.disarm(**kw))
        elif new is S.PILOT_OVERRIDE:
            self._pilot_override = True

    # ------------------------------------------------------------------------------------------------ command
    def _setpoint(self, state: FlightState, t: float, dt: float, snap, est: PlanarEstimate | None):
        """The setpoint of this tick (``None`` = send nothing) with the law command and reference behind it."""
        yaw = self.cfg.psi_line
        self._last_thrust_clamped = False
        self._accel = None
        if state is S.FAILSAFE_LAND:
            job = self._jobs.get("land")
            if job is not None and job.done and not job.ok and not self._fallback_stream:
                self._fallback_stream = True
                self.output.event(t, {"type": "failsafe_fallback",
                                "reason": f"autopilot LAND refused ({job.error or job.result}): level descent stream"})
            if self._fallback_stream and self.hover_thrust is not None:
                zdot = est.state.zdot if est is not None and self._fresh(self.inputs.t_mocap, t, 0.5) else None
                sp = fallback_descent_setpoint(self.hover_thrust, yaw, self.cfg.failsafe.fallback_thrust_ratio, zdot)
                return sp, None, None, None, False
            # LAND accepted (or pending): the autopilot flies; lockstep still answers its sync.
            return (self._idle_sp if self.lockstep else None), None, None, None, False
        if state is S.SPOOL_DOWN:
            thrust0, yaw0 = self._spool
            sp = spool_down_setpoint(thrust0, self.fsm.time_in_state(t), self.cfg.sequence.spool_down_s, yaw0)
            return sp, None, None, None, False
        if state is S.STOPPING and self._stop_airborne and self.hover_thrust is not None:
            # Until the autopilot's LAND takes over: level and descending (its own LAND then ignores us).
            zdot = est.state.zdot if est is not None and self._fresh(self.inputs.t_mocap, t, 0.5) else None
            sp = fallback_descent_setpoint(self.hover_thrust, yaw, self.cfg.failsafe.fallback_thrust_ratio, zdot)
            return sp, None, None, None, False
        if state.runs_law and est is not None and self.pipeline is not None:
            return self._law_setpoint(state, t, dt, est)
        if state.sends_setpoints or self.lockstep:
            # Idle stream (level, thrust 0). In lockstep every sync is answered; a vehicle that is not in
            # offboard (pilot override, before arming) does not act on it.
            return self._idle_sp, None, None, None, False
        return None, None, None, None, False

    def _law_setpoint(self, state: FlightState, t: float, dt: float, est: PlanarEstimate):
        t_phase = t - self._t_phase0
        ref: Reference = self.mission.reference(t_phase) if state is S.MISSION else self._profile.reference(t_phase)
        out = self.pipeline.step(t_phase, dt, est, ref, assist=self._assisted(state), coast=self.coast.predicting,
                                 reckon=self.coast.allowed)
        self._accel = out.accel
        if out.law_error is not None:
            self.stats.law_errors += 1
            self.output.event(t, {"type": "law_error", "error": out.law_error})
        self._last_command_finite = out.finite
        if not out.finite:
            self.stats.nonfinite_commands += 1
            return out.setpoint, out.command, ref, t_phase, False
        self._theta_sp = out.theta_sp
        if out.thrust_clamped:
            self.stats.thrust_clamps += 1
            self._last_thrust_clamped = True
        return out.setpoint, out.command, ref, t_phase, out.thrust_clamped

    def _assisted(self, state: FlightState) -> bool:
        """The take-off controller flies this phase (``offboard.assist``), not the law under test."""
        a = self.cfg.assist
        return (state is S.TAKEOFF and a.assists_takeoff) or (state is S.LAND and a.assists_landing)

