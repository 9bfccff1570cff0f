"""One tick's law -> setpoint pipeline, without I/O: the law, the torque -> attitude interface, the lateral and
heading hold, the thrust map, and the SET_ATTITUDE_TARGET setpoint.

The offboard loop runs it every tick in TAKEOFF/MISSION/LAND; ``pvtol replay --offline`` runs the same object on a
logged flight, so both produce the same commands from the same inputs (``tests/tools/test_offline_replay.py``).

Per autopilot (``flavour``), because the real ones differ (issue 10):

- Torque laws (``attitude.torque_setpoint = "auto"``): PX4 gets body rates + thrust (type_mask 128; its rate loop
  flies them as given); ArduPilot gets the integrated pitch as attitude *with* the pitch rate as feed-forward
  (type_mask 0): ArduCopter integrates pure rate inputs into its own attitude target with acceleration limits and a
  slow yaw (``AC_AttitudeControl::input_rate_bf_roll_pitch_yaw``), which fought our roll/yaw hold on the real SITL
  (yaw rates up to ~900 deg/s commanded, pitch to 56-60 deg), while ``input_quaternion(q, ang_vel)`` takes both.
- Angle boost: ArduCopter divides SET_ATTITUDE_TARGET thrust by the cosine of its target tilt
  (``AC_AttitudeControl_Multi::get_throttle_boosted``, ``ATC_ANGLE_BOOST`` = 1 by default), and the laws' force
  already holds the altitude at any pitch, so with ``angle_boost`` the thrust sent is multiplied by
  ``cos(roll) cos(pitch)`` of the setpoint (the hover-thrust estimate learns from the thrust before that factor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controllers.registry import get as get_law
from controllers.types import Command, PlanarState, Reference
from interfaces.frames import body_rates_from_euler_rates
from interfaces.records import one_call_init
from offboard import autopilot_flavour as af
from offboard.assist import (
    AlongLineDisturbance,
    AttitudeAlignment,
    CommandedRateObserver,
    TakeoffLaw,
    TakeoffParams,
)
from offboard.attitude_interface import PitchReference, TorqueToAttitude, limit_tilt
from offboard.coast import thrust_acceleration
from offboard.config import OffboardConfig
from offboard.estimator import PlanarEstimate
from offboard.failsafe import fallback_descent_setpoint
from offboard.hover_thrust import HoverThrustEstimator
from offboard.longitudinal import compose_attitude, roll_compensated_force
from offboard.setpoint import AttitudeSetpoint
from offboard.thrust import ThrustMap

LAW_ERRORS = (ValueError, ZeroDivisionError, OverflowError)
"""What a law may raise on a hostile state; the tick then counts a NaN command instead of crashing the loop."""


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class PipelineOutput:
    """``setpoint`` is always sendable: a non-finite command gives the level, descending fallback instead.
    ``theta_sp`` [rad]: the pitch reference sent (``None`` for a non-finite command); ``law_error``: the law's
    exception message, if it raised; ``accel``: with ``step(..., reckon=True)``, the planar acceleration (x, y_lat,
    z) [m/s^2] the model gives for the thrust sent and the measured attitude (``offboard.coast``), else None."""

    command: Command
    setpoint: AttitudeSetpoint
    thrust_clamped: bool
    theta_sp: float | None
    law_error: str | None = None
    accel: tuple[float, float, float] | None = None

    @property
    def finite(self) -> bool:
        return self.theta_sp is not None


def replace_pitch(pitch: PitchReference, theta: float, tilt_max: float,
                  thetadot: float | None = None) -> PitchReference:
    """``pitch`` with its ``theta_ref`` moved to ``theta`` and its rate to ``thetadot`` (default: kept),
    tilt-limited again."""
    rate = pitch.thetadot_ref if thetadot is None else thetadot
    theta, rate, limited = limit_tilt(theta, rate, tilt_max)
    return PitchReference(theta, rate, pitch.limited or limited)


def torque_setpoint_mode(configured: str, flavour: str) -> str:
    """``"rates"``, ``"attitude"`` or ``"attitude_rates"`` for a torque law on ``flavour`` (module docstring)."""
    if configured != "auto":
        return configured
    return "attitude_rates" if flavour == af.ARDUPILOT else "rates"


class CommandPipeline:
    """The pipeline for one configuration and hover thrust (``ThrustMap`` rejects limits that exclude it).

    ``flavour``: the autopilot (``"px4"`` / ``"ardupilot"``), which picks the torque-law setpoint;
    ``angle_boost``: the autopilot divides thrust by the cosine of the tilt (ArduPilot ``ATC_ANGLE_BOOST``).
    ``step(..., assist=True)`` runs the take-off controller (``offboard.assist.TakeoffLaw``) instead of the law;
    ``coast=True``: the estimate is a prediction (a mocap dropout, ``offboard.coast``), so the learners that need the
    mocap (hover thrust, disturbance, attitude alignment) hold their values; ``reckon=True``: also return the model's
    acceleration for the estimator's dead reckoning.
    """

    def __init__(self, cfg: OffboardConfig, hover_thrust: float, *, law=None, params=None, flavour: str = af.PX4,
                 angle_boost: bool = False) -> None:
        self.cfg = cfg
        self.law = law if law is not None else get_law(cfg.controller)
        self.params = params if params is not None else cfg.law_params()
        self.flavour = flavour
        self.angle_boost = bool(angle_boost)
        self.torque_setpoint = torque_setpoint_mode(cfg.attitude.torque_setpoint, flavour)
        self.takeoff_law = TakeoffLaw()
        self.takeoff_params = TakeoffParams(cfg.assist, self.params.m, self.params.g, self.params.J)
        self.ground_z = 0.0
        """Altitude of the ground [m]: the hover-thrust estimate only learns while airborne above it."""
        a = cfg.assist
        self.disturbance: AlongLineDisturbance | None = None
        if a.enabled and a.disturbance_observer:
            self.disturbance = AlongLineDisturbance(a.disturbance_bandwidth_rad_s, self.params.g,
                                                    a.disturbance_max_m_s2)
        self.alignment: AttitudeAlignment | None = None
        if a.enabled and a.attitude_alignment:
            self.alignment = AttitudeAlignment(a.attitude_alignment_tau_s,
                                               bias_bandwidth_rad_s=a.rate_bias_bandwidth_rad_s)
        self.rate_observer: CommandedRateObserver | None = None
        if a.enabled and a.rate_observer_hz > 0:
            self.rate_observer = CommandedRateObserver(a.rate_observer_hz)
        self._rate_commanded: float | None = None
        """The pitch rate the torque law commanded on the last tick, in its frame (None: it was not a torque law)."""
        self.hover_thrust = float(hover_thrust)
        self.torque_to_attitude = TorqueToAttitude(self.params.J, cfg.attitude.tilt_max, cfg.attitude.pitch_rate_max)
        t = cfg.thrust
        self.thrust_map = ThrustMap(self.params.m, self.params.g, self.hover_thrust, t.thrust_min, t.thrust_max)
        self.hover_estimator: HoverThrustEstimator | None = None
        if t.estimate_hover or cfg.assist.enabled:
            span = t.thrust_max - t.thrust_min
            bounds = (max(0.1, t.thrust_min + 0.05 * span), min(0.9, t.thrust_max - 0.05 * span))
            self.hover_estimator = HoverThrustEstimator(self.hover_thrust, self.params.g,
                                                        tau_s=t.hover_estimate_tau_s, bounds=bounds)

    def engage(self, est: PlanarEstimate) -> None:
        """Seed the torque -> attitude integrator from the measured attitude (entering TAKEOFF), in the law's frame
        (the measured pitch and rate less the offset and its rate)."""
        self.torque_to_attitude.reset(est.state.theta - self._pitch_offset(),
                                      est.state.thetadot - self._pitch_offset_rate())

    def _pitch_offset(self) -> float:
        """Law frame -> the autopilot's: the attitude alignment plus the disturbance observer's pitch."""
        align = 0.0 if self.alignment is None else self.alignment.pitch
        return align + (0.0 if self.disturbance is None else self.disturbance.pitch_offset)

    def _pitch_offset_rate(self) -> float:
        """Law frame -> the autopilot's, for the pitch rate [rad/s]: the disturbance observer's pitch rate (a
        physical turn of the vehicle, fed forward outside the law so that the law sees the paper's drag-free plant)
        plus the autopilot's rate bias against the mocap (the alignment's pitch is not here: it is the autopilot's
        estimate drifting, not the vehicle turning)."""
        bias = 0.0 if self.alignment is None else self.alignment.pitch_rate_bias
        return bias + (0.0 if self.disturbance is None else self.disturbance.pitch_offset_rate)

    def _note_rate_commanded(self, cmd: Command, pitch) -> None:
        """Keep what this tick commands for the rate observer: a torque law's rate (with the rate mode's lead);
        anything else resets the observer."""
        mode = self.torque_setpoint
        if cmd.theta_d is None and mode in ("rates", "attitude_rates"):
            lead = cmd.u2 / self.params.J * self.cfg.attitude.rate_lead_s if mode == "rates" else 0.0
            self._rate_commanded = pitch.thetadot_ref + lead
        else:
            self._rate_commanded = None
            if self.rate_observer is not None:
                self.rate_observer.reset()

    def _align(self, dt: float, est: PlanarEstimate, coast: bool = False) -> tuple[float, float]:
        """Update the attitude alignment; the (roll, pitch) offsets of the autopilot's frame from the mocap's."""
        a = self.alignment
        if a is None:
            return 0.0, 0.0
        if est.pitch_mocap is not None and est.roll_mocap is not None and not coast:
            a.update(dt, est.roll, est.state.theta, est.roll_mocap, est.pitch_mocap, est.state.thetadot)
        return a.roll, a.pitch

    def step(self, t_phase: float, dt: float, est: PlanarEstimate, ref: Reference, *,
             assist: bool = False, coast: bool = False, reckon: bool = False) -> PipelineOutput:
        cfg = self.cfg
        if not self.torque_to_attitude.engaged:
            self.engage(est)
        error = None
        law, params = (self.takeoff_law, self.takeoff_params) if assist else (self.law, self.params)
        roll_align, pitch_align = self._align(dt, est, coast)
        offset = self._pitch_offset()
        offset_rate = self._pitch_offset_rate()
        thetadot = est.state.thetadot - offset_rate
        if self.rate_observer is not None and self._rate_commanded is not None:
            thetadot = self.rate_observer.update(dt, thetadot, self._rate_commanded)
        s = est.state
        # built directly, not with dataclasses.replace (which looks the fields up by name): once per tick
        state = s if offset == 0.0 and thetadot == s.thetadot else PlanarState(
            s.x, s.xdot, s.z, s.zdot, s.theta - offset, thetadot)
        try:
            cmd = law.compute(t_phase, state, ref, params)
        except LAW_ERRORS as exc:
            error = str(exc)
            cmd = Command(math.nan, math.nan)
        if not cmd.is_finite():
            # Never send NaN: level and a descending thrust until the failsafe takes over next tick.
            sp = fallback_descent_setpoint(self.thrust_map.hover_thrust, cfg.psi_line,
                                           cfg.failsafe.fallback_thrust_ratio)
            return PipelineOutput(cmd, sp, False, None, error)
        pitch = self.torque_to_attitude.step(cmd, dt)
        self._note_rate_commanded(cmd, pitch)
        if offset != 0.0 or offset_rate != 0.0:  # back from the law's frame to the vehicle's (offboard.assist)
            pitch = replace_pitch(pitch, pitch.theta_ref + offset, self.cfg.attitude.tilt_max,
                                  pitch.thetadot_ref + offset_rate)
        yaw_offset = 0.0
        if est.yaw_mocap is not None:
            # Command the heading in the autopilot's frame so that the physical heading is the flight line.
            yaw_offset = math.remainder(est.yaw - est.yaw_mocap, 2 * math.pi)
        att = compose_attitude(pitch.theta_ref, est.y_lat, est.y_lat_dot, cfg.psi_line, cfg.lateral,
                               cfg.attitude.tilt_max, yaw_offset, roll_offset=roll_align)
        u1 = roll_compensated_force(cmd.u1, att.roll - roll_align) if cfg.thrust.roll_compensation else cmd.u1
        thr = self.thrust_map(u1)
        theta_true, roll_true = est.state.theta - pitch_align, est.roll - roll_align
        if self.hover_estimator is not None and not coast:  # learns from what this tick sends; used from the next on
            self.thrust_map.hover_thrust = self.hover_estimator.update(
                dt, est.state.z - self.ground_z, est.state.zdot, thr.thrust, theta_true, roll_true, thr.clamped)
        if self.disturbance is not None and not coast:  # learns from this tick's measurement; acts from the next on
            self.disturbance.update(dt, est.state.xdot, est.state.zdot, theta_true,
                                    est.state.z - self.ground_z > self.cfg.landing.touchdown_height_m)
        elif self.disturbance is not None:
            self.disturbance.hold(est.state.xdot, theta_true)
        thrust = thr.thrust * math.cos(att.roll) * math.cos(att.pitch) if self.angle_boost else thr.thrust
        mode = self.torque_setpoint
        if cmd.theta_d is None and mode == "rates":
            lead = cmd.u2 / self.params.J * cfg.attitude.rate_lead_s
            sp = self._rates_setpoint(est, att, pitch.thetadot_ref + lead, thrust)
        elif cmd.theta_d is None and mode == "attitude_rates":
            rates = body_rates_from_euler_rates(att.roll, att.pitch, 0.0, pitch.thetadot_ref, 0.0)
            sp = AttitudeSetpoint.built_attitude_rates_thrust(att.q_frd_ned, rates, thrust)
        else:
            sp = AttitudeSetpoint.built_attitude_thrust(att.q_frd_ned, thrust)
        accel = self._model_acceleration(est, thr.thrust, roll_true, theta_true) if reckon else None
        return PipelineOutput(cmd, sp, thr.clamped, pitch.theta_ref, error, accel)

    def _model_acceleration(self, est: PlanarEstimate, thrust: float, roll: float,
                            theta: float) -> tuple[float, float, float]:
        """The PVTOL model's acceleration for ``thrust`` (as sent before any angle boost: what the vehicle makes) at
        the true attitude (``offboard.coast``): the heading from the mocap's yaw when there is one."""
        g = self.params.g
        yaw = est.yaw_mocap if est.yaw_mocap is not None else est.yaw
        d_x = 0.0 if self.disturbance is None else self.disturbance.d
        return thrust_acceleration(g * thrust / self.thrust_map.hover_thrust, roll, theta,
                                   math.remainder(yaw - self.cfg.psi_line, math.tau), g, d_x)

    def _rates_setpoint(self, est: PlanarEstimate, att, pitch_rate: float, thrust: float) -> AttitudeSetpoint:
        """Body rates + thrust for a torque law: the integrated pitch rate, and P loops holding roll and yaw at
        their setpoints (the autopilot's attitude loop is bypassed in rate mode, so we close these two here). No P
        loop on pitch: the law closes its own loop on the measured pitch, and a second one on the integrated pitch
        doubled NLB's action (pitch to 35 deg and a crash on the simulated PX4 with SIH's motors)."""
        k = self.cfg.attitude.attitude_gain_per_s
        roll_rate = k * (att.roll - est.roll)
        yaw_rate = k * math.remainder(att.yaw - est.yaw, 2 * math.pi)
        rates = body_rates_from_euler_rates(est.roll, est.state.theta, roll_rate, pitch_rate, yaw_rate)
        return AttitudeSetpoint.built_body_rates_thrust(rates, thrust, att.q_frd_ned)
