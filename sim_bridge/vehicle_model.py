"""The simulated vehicle as a model, without any I/O: airframe + emulated autopilot + attitude controller + sensors +
battery.

The pair: ``VehicleModel`` (here) is what the vehicle *is* (physics and autopilot, stepped by whoever holds it, no
sockets, no clock); ``sim_bridge.vehicle_main.VehicleServer`` is that model *on the wire* (MAVLink and mocap
servers, real-time pacing or lockstep, faults). Tests and benchmarks that need no wire step a ``VehicleModel``.

``VehicleModel.step()`` advances one physics step on the vehicle's own clock (integer nanoseconds since boot,
``t_ns``), in this order: the autopilot's demand from the current estimate, the attitude controller, the motors and
the airframe (ground contact included), the battery, then the new estimate (what the next step controls on and
what telemetry reports). ``VehicleServer`` calls it and reads the views.

Vehicle 3D pose for telemetry and mocap (DESIGN.md): the PVTOL's ``x`` runs along a flight line of heading
``psi_line`` (0 = north), lateral offset 0, yaw = ``psi_line``, roll 0, pitch = ``theta``.
"""

from __future__ import annotations

import math

from interfaces.frames import ned_from_planar, quat_from_euler
from sim_bridge.airframe import Airframe
from sim_bridge.attitude_control import PitchRateController, rate_i_limit
from sim_bridge.autopilot import Autopilot
from sim_bridge.config import VehicleConfig
from sim_bridge.flavours import flavour_by_name
from sim_bridge.sensors import AttitudeEstimator, Battery, DelayLine

__all__ = ["VehicleModel", "TelemetryView"]

_BATTERY_EVERY = 10
"""The battery integrates every 10 physics steps (100 Hz at the default rate): it changes over minutes."""


class TelemetryView:
    """What attitude/position telemetry reports at one instant (the autopilot's estimate, possibly delayed)."""

    __slots__ = ("x", "xd", "z", "zd", "roll", "pitch", "yaw_off", "rate", "xdd", "zdd", "on_ground")

    def __init__(self, x, xd, z, zd, roll, pitch, yaw_off, rate, xdd, zdd, on_ground) -> None:
        self.x = x
        self.xd = xd
        self.z = z
        self.zd = zd
        self.roll = roll
        self.pitch = pitch
        self.yaw_off = yaw_off
        self.rate = rate
        self.xdd = xdd
        self.zdd = zdd
        self.on_ground = on_ground


class VehicleModel:
    def __init__(self, cfg: VehicleConfig) -> None:
        self.cfg = cfg
        self.flavour = flavour_by_name(cfg.autopilot)
        self.params = cfg.param_table()
        self.dt_ns = cfg.physics.dt_ns
        self.dt = self.dt_ns * 1e-9
        self.t_ns = 0
        self.steps = 0
        state = cfg.sim.initial_state if cfg.sim.initial_state is not None else (0.0,) * 6
        frame = self.frame = cfg.true_airframe
        plant_params = frame.plant_params()
        in_air = state[2] > 0.0
        hover_f = 0.5 * plant_params.m * plant_params.g
        motors = (hover_f, hover_f) if (in_air and cfg.sim.start_in_offboard) else (0.0, 0.0)
        self.airframe = Airframe(
            plant_params, frame.hover_thrust, state, motors,
            (frame.motor_thrust_expo, frame.motor_spin_min, frame.motor_spin_max),
        )
        self._J = frame.autopilot_inertia_kgm2
        """The torque scale of the attitude loop: the inertia it is tuned for (the true one unless configured)."""
        f_full = frame.mass_kg * frame.g_m_s2 / (2 * frame.hover_thrust)
        self._i_limit = rate_i_limit(cfg.attitude_control, self.flavour.name, plant_params.l * f_full / self._J)
        """The rate integrator's limit: a fraction of full torque, as the autopilots' (``rate_i_limit``)."""
        self.controller = PitchRateController(cfg.attitude_control, self._i_limit)
        self.psi_line = cfg.psi_line_rad
        self.yaw_line = math.remainder(self.psi_line, math.tau)
        """The yaw telemetry reports without yaw noise: psi_line wrapped to (-pi, pi]."""
        self.autopilot = Autopilot(
            self.flavour,
            self.params,
            emulation=cfg.emulation,
            vertical=cfg.vertical_control,
            g=plant_params.g,
            psi_line=self.psi_line,
            t0=0.0,
            on_ground=self.airframe.on_ground,
            start_in_offboard=cfg.sim.start_in_offboard,
        )
        self._vertical = self.autopilot.vertical
        self.autopilot.set_step(self.dt)
        self.estimator = AttitudeEstimator(cfg.sensors, self.dt)
        self._bias = cfg.sensors.attitude_bias_rad
        self.battery = Battery(cfg.battery)
        self._thrust_scale = self.battery.thrust_scale()
        self._mg = plant_params.m * plant_params.g
        self._fmax = plant_params.f_max
        self._l = plant_params.l
        self._keep_collective = self.flavour.name == "ardupilot"
        """ArduPilot desaturates its mixer keeping the collective (PX4's sequential desaturation, airmode off, ends
        with one motor at each limit for the PVTOL's two motors, which the plant's per-motor clip reproduces)."""
        self._desat = False
        self.powered = True
        """False while the autopilot is down (``[sim] reboot_at_s``): motors off, no demand computed."""
        self.boots = 1
        self.u1_cmd = 0.0
        self.u2_cmd = 0.0
        self.thrust_cmd = 0.0
        af = self.airframe
        self.est = self.estimator.estimate(af.th, af.thd)
        """(roll, pitch, yaw offset from psi_line, pitch rate): the autopilot's current estimate."""
        n_delay = self._delay_n = round(cfg.sensors.telemetry_latency_s / self.dt)
        self._delay = DelayLine(n_delay) if n_delay > 0 else None
        self._delayed: TelemetryView | None = None
        self._impacts = 0
        self.hard_landing_m_s = 2.0
        if self._delay is not None:
            self._delayed = self._delay.push(self._view_now())

    # -- the step ---------------------------------------------------------------------------------------------------
    def step(self) -> None:
        af = self.airframe
        dt = self.dt
        roll, pitch, yawo, rate = self.est
        ctrl = self.controller
        d = (self.autopilot.update(self.t_ns * 1e-9, dt, af.z, af.zd, pitch, af.on_ground, af.xd, rate)
             if self.powered else None)
        if d is not None and d.motors_on:
            thrust = d.thrust
            u1 = af.motor.force(self.autopilot.actuator(thrust)) * self._thrust_scale
            if af.on_ground:
                # resting on its legs: the ground holds the attitude, so no torque is commanded (and the integral is
                # reset, as PX4 does while landed); the attitude loop takes over at lift-off
                ctrl.reset()
                u2 = 0.0
            else:
                rate_sp = d.rate_sp if d.use_rate else ctrl.rate_setpoint(d.theta_sp, pitch)
                u2 = self._J * ctrl.angular_accel(rate_sp, rate, dt)
                fmax = self._fmax
                if fmax is not None and self._keep_collective:
                    # ArduPilot's mixer (AP_MotorsMatrix::output_armed_stabilizing): when the pitch demand does
                    # not fit between the motor limits it is scaled down (rpy_scale) and the collective kept, instead
                    # of one motor clipping and the collective jumping up with the torque
                    half = 0.5 * u1
                    room = half if half < fmax - half else fmax - half
                    lim = 2.0 * self._l * (room if room > 0.0 else 0.0)
                    if u2 > lim:
                        u2, self._desat = lim, True
                    elif u2 < -lim:
                        u2, self._desat = -lim, True
        else:
            ctrl.reset()
            thrust = u1 = u2 = 0.0
        af.step(u1, u2, dt)
        ctrl.saturated = self._vertical.saturated = af.clipped or self._desat
        self._desat = False
        self.thrust_cmd = thrust
        self.u1_cmd = u1
        self.u2_cmd = u2
        self.t_ns += self.dt_ns
        steps = self.steps = self.steps + 1
        if steps % _BATTERY_EVERY == 0:
            self.battery.update(dt * _BATTERY_EVERY, (af.f1 + af.f2) / self._mg, d is not None and d.motors_on)
            self._thrust_scale = self.battery.thrust_scale()
        est = self.estimator
        self.est = (0.0, af.th + self._bias, 0.0, af.thd) if not est.noisy else est.estimate(af.th, af.thd)
        if af.impacts != self._impacts:
            self._impacts = af.impacts
            if af.last_impact_speed_m_s > self.hard_landing_m_s:
                self.autopilot.events.append((4, f"Hard landing: {af.last_impact_speed_m_s:.1f} m/s"))
        if self.battery.critical != self.autopilot.battery_critical:
            self.autopilot.battery_critical = self.battery.critical
            if self.battery.critical:
                self.autopilot.events.append((2, "Battery critical"))
        if self._delay is not None:
            self._delayed = self._delay.push(self._view_now())

    # -- reboot (fault) ---------------------------------------------------------------------------------------------
    def power_off(self) -> None:
        """The autopilot goes down: from the next step the motors are off and nothing is controlled."""
        self.powered = False
        self.controller.reset()
        self.thrust_cmd = self.u1_cmd = self.u2_cmd = 0.0

    def boot(self) -> None:
        """A fresh boot of the emulated autopilot on the same airframe: its clock (``t_ns``) restarts at 0, the
        parameters come from the config again, disarmed in the flavour's default mode. The world (airframe state,
        battery, sensor errors) is untouched; the caller keeps the world clock."""
        cfg = self.cfg
        self.t_ns = 0
        self.params = cfg.param_table()
        self.controller = PitchRateController(cfg.attitude_control, self._i_limit)
        self.autopilot = Autopilot(
            self.flavour,
            self.params,
            emulation=cfg.emulation,
            vertical=cfg.vertical_control,
            g=self.airframe.params.g,
            psi_line=self.psi_line,
            t0=0.0,
            on_ground=self.airframe.on_ground,
            start_in_offboard=False,
        )
        self._vertical = self.autopilot.vertical
        self.autopilot.set_step(self.dt)
        self.thrust_cmd = self.u1_cmd = self.u2_cmd = 0.0
        if self._delay is not None:
            self._delay = DelayLine(self._delay_n)
            self._delayed = self._delay.push(self._view_now())
        self.powered = True
        self.boots += 1

    # -- views ------------------------------------------------------------------------------------------------------
    def _view_now(self) -> TelemetryView:
        af = self.airframe
        roll, pitch, yawo, rate = self.est
        xdd, zdd, _ = af.accelerations()
        return TelemetryView(af.x, af.xd, af.z, af.zd, roll, pitch, yawo, rate, xdd, zdd, af.on_ground)

    def telemetry_view(self) -> TelemetryView:
        """The estimate telemetry reports now (``telemetry_latency_s`` old when configured)."""
        return self._delayed if self._delayed is not None else self._view_now()

    @property
    def t(self) -> float:
        return self.t_ns * 1e-9

    @property
    def time_boot_ms(self) -> int:
        return self.t_ns // 1_000_000

    def true_pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """(position NED [m], quaternion w, x, y, z body FRD -> NED) of the true state (``interfaces.frames``)."""
        af = self.airframe
        return ned_from_planar(af.x, 0.0, af.z, self.psi_line), quat_from_euler(0.0, af.th, self.psi_line)
