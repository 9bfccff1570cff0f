"""One tick's law -> setpoint pipeline, without I/O: the law, the torque -> attitude interface, the lateral and
heading hold, the thrust map, and the SET_ATTITUDE_TARGET setpoint.

The offboard loop runs it every tick in TAKEOFF/MISSION/LAND; ``pvtol replay --offline`` runs the same object on a
logged flight, so both produce the same commands from the same inputs (``tests/tools/test_offline_replay.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controllers.registry import get as get_law
from controllers.types import Command, Reference
from interfaces.frames import body_rates_from_euler_rates
from offboard.attitude_interface import TorqueToAttitude
from offboard.config import OffboardConfig
from offboard.estimator import PlanarEstimate
from offboard.failsafe import fallback_descent_setpoint
from offboard.hover_thrust import HoverThrustEstimator
from offboard.longitudinal import compose_attitude, roll_compensated_force
from offboard.setpoint import AttitudeSetpoint
from offboard.thrust import ThrustMap

LAW_ERRORS = (ValueError, ZeroDivisionError, OverflowError)
"""What a law may raise on a hostile state; the tick then counts a NaN command instead of crashing the loop."""


@dataclass(frozen=True, slots=True)
class PipelineOutput:
    """``setpoint`` is always sendable: a non-finite command gives the level, descending fallback instead.
    ``theta_sp`` [rad]: the pitch reference sent (``None`` for a non-finite command); ``law_error``: the law's
    exception message, if it raised."""

    command: Command
    setpoint: AttitudeSetpoint
    thrust_clamped: bool
    theta_sp: float | None
    law_error: str | None = None

    @property
    def finite(self) -> bool:
        return self.theta_sp is not None


class CommandPipeline:
    """The pipeline for one configuration and hover thrust (``ThrustMap`` rejects limits that exclude it)."""

    def __init__(self, cfg: OffboardConfig, hover_thrust: float, *, law=None, params=None) -> None:
        self.cfg = cfg
        self.law = law if law is not None else get_law(cfg.controller)
        self.params = params if params is not None else cfg.law_params()
        self.hover_thrust = float(hover_thrust)
        self.torque_to_attitude = TorqueToAttitude(self.params.J, cfg.attitude.tilt_max, cfg.attitude.pitch_rate_max)
        t = cfg.thrust
        self.thrust_map = ThrustMap(self.params.m, self.params.g, self.hover_thrust, t.thrust_min, t.thrust_max)
        self.hover_estimator: HoverThrustEstimator | None = None
        if t.estimate_hover:
            span = t.thrust_max - t.thrust_min
            bounds = (max(0.1, t.thrust_min + 0.05 * span), min(0.9, t.thrust_max - 0.05 * span))
            self.hover_estimator = HoverThrustEstimator(self.hover_thrust, self.params.g,
                                                        tau_s=t.hover_estimate_tau_s, bounds=bounds)

    def engage(self, est: PlanarEstimate) -> None:
        """Seed the torque -> attitude integrator from the measured attitude (entering TAKEOFF)."""
        self.torque_to_attitude.reset(est.state.theta, est.state.thetadot)

    def step(self, t_phase: float, dt: float, est: PlanarEstimate, ref: Reference) -> PipelineOutput:
        cfg = self.cfg
        if not self.torque_to_attitude.engaged:
            self.engage(est)
        error = None
        try:
            cmd = self.law.compute(t_phase, est.state, ref, self.params)
        except LAW_ERRORS as exc:
            error = str(exc)
            cmd = Command(math.nan, math.nan)
        if not cmd.is_finite():
            # Never send NaN: level and a descending thrust until the failsafe takes over next tick.
            sp = fallback_descent_setpoint(self.thrust_map.hover_thrust, cfg.psi_line,
                                           cfg.failsafe.fallback_thrust_ratio)
            return PipelineOutput(cmd, sp, False, None, error)
        pitch = self.torque_to_attitude.step(cmd, dt)
        yaw_offset = 0.0
        if est.yaw_mocap is not None:
            # Command the heading in the autopilot's frame so that the physical heading is the flight line.
            yaw_offset = math.remainder(est.yaw - est.yaw_mocap, 2 * math.pi)
        att = compose_attitude(pitch.theta_ref, est.y_lat, est.y_lat_dot, cfg.psi_line, cfg.lateral,
                               cfg.attitude.tilt_max, yaw_offset)
        u1 = roll_compensated_force(cmd.u1, att.roll) if cfg.thrust.roll_compensation else cmd.u1
        thr = self.thrust_map(u1)
        if self.hover_estimator is not None:  # learns from what this tick sends; used from the next tick on
            self.thrust_map.hover_thrust = self.hover_estimator.update(
                dt, est.state.z, est.state.zdot, thr.thrust, est.state.theta, est.roll, thr.clamped)
        if cmd.theta_d is None and cfg.attitude.torque_setpoint == "rates":
            lead = cmd.u2 / self.params.J * cfg.attitude.rate_lead_s
            sp = self._rates_setpoint(est, att, pitch.thetadot_ref + lead, thr.thrust)
        else:
            sp = AttitudeSetpoint.attitude_thrust(att.q_frd_ned, thr.thrust)
        return PipelineOutput(cmd, sp, thr.clamped, pitch.theta_ref, error)

    def _rates_setpoint(self, est: PlanarEstimate, att, pitch_rate: float, thrust: float) -> AttitudeSetpoint:
        """Body rates + thrust for a torque law: the integrated pitch rate, and P loops holding roll and yaw at
        their setpoints (the autopilot's attitude loop is bypassed in rate mode, so we close these two here)."""
        k = self.cfg.attitude.attitude_gain_per_s
        roll_rate = k * (att.roll - est.roll)
        yaw_rate = k * math.remainder(att.yaw - est.yaw, 2 * math.pi)
        rates = body_rates_from_euler_rates(est.roll, est.state.theta, roll_rate, pitch_rate, yaw_rate)
        return AttitudeSetpoint.body_rates_thrust(rates, thrust, att.q_frd_ned)
