"""The emulated autopilot's state machine: arming, modes, preflight checks, offboard loss, LAND, auto-disarm.

Pure: no sockets, no clock. Every method takes the vehicle's time ``t`` [s] (the simulated clock, which in real-time
runs follows the monotonic wall clock); ``update`` runs every physics step and returns the :class:`Demand` the
attitude controller and the motors act on.

Behaviour per mode (flavour modes map onto these in ``sim_bridge.flavours``):

- ``offboard`` (PX4 OFFBOARD, ArduPilot GUIDED_NOGPS): fly the newest accepted SET_ATTITUDE_TARGET. PX4 reads thrust
  as collective thrust. ArduPilot reads it as thrust only with ``GUID_OPTIONS`` bit 3; otherwise as a climb-rate
  demand (0.5 = hold, 1.0 = ``WPNAV_SPEED_UP``, 0.0 = ``-WPNAV_SPEED_DN``), as ``GCS_MAVLINK_Copter`` does.
  ArduPilot ignores setpoints sent outside its guided modes and starts GUIDED_NOGPS levelled with climb rate 0.
- ``hold`` (PX4 AUTO.LOITER "Hold", ArduPilot ALT_HOLD with centred sticks): level, climb rate 0; idle on the ground.
- ``land`` (PX4 AUTO.LAND, ArduPilot LAND): level, descend at ``MPC_LAND_SPEED`` / ``LAND_SPEED``; once landed,
  disarm (PX4 after ``COM_DISARM_LAND``, ArduPilot at once).
- ``manual`` (ArduPilot STABILIZE): there is no RC, so throttle is zero.

The state and the commands (arming, modes, setpoints, the offboard signal and its loss) are
``sim_bridge.autopilot_state.AutopilotState``; this module adds the per-step update.
"""

from __future__ import annotations

from interfaces.mavlink import mavlink
from sim_bridge.ap_attitude import angle_boost
from sim_bridge.autopilot_state import AutopilotState, Demand, EmulationParams
from sim_bridge.flavours import PX4

__all__ = ["Autopilot", "Demand", "EmulationParams"]

_SEV_INFO = mavlink.MAV_SEVERITY_INFO
_SEV_WARNING = mavlink.MAV_SEVERITY_WARNING


class Autopilot(AutopilotState):
    """The emulated autopilot: its state and commands, and ``update`` every physics step."""

    # -- the per-step update ----------------------------------------------------------------------------------------
    def update(
        self, t: float, dt: float, z: float, zdot: float, theta: float, on_ground: bool, xdot: float = 0.0,
        rate: float = 0.0,
    ) -> Demand:
        """One step. ``z``, ``zdot``, ``theta`` (and ``xdot``, ``rate`` = pitch rate) are the estimate; ``on_ground``
        the physical contact (the land detector decides ``landed``)."""
        self._ap_climb = False
        d = self._update(t, dt, z, zdot, theta, on_ground, xdot, rate)
        if self.flavour is not PX4:
            if d.motors_on:
                self._ardupilot_attitude(d, dt, theta, on_ground)
            if self._ap_climb:
                ref = self._vel.reference
                self._ap_vel_desired = ref if ref is not None else self._ap_vz_sp
            self._ap_u_active = self._ap_climb
        return d

    def _land_detect(self, t: float, dt: float, xdot: float, zdot: float, theta: float, rate: float) -> None:
        """Run the flavour's land detector on the last step's outputs (``sim_bridge.land_detector``)."""
        d = self.demand
        thrust = d.thrust if (self.armed and d.motors_on) else 0.0
        behaviour = self.mode.behaviour
        det = self.detector
        was = self.landed
        if self.flavour is PX4:
            climb = behaviour in ("hold", "land")
            landed = det.update(t, dt, armed=self.armed, thrust=thrust, climb_rate_control=climb,
                                in_descend=behaviour == "land", vx=xdot, vz=zdot, rate=rate, theta=theta,
                                p=self._lnd)
        else:
            att = self.att
            landed = det.update(dt, armed=self.armed, throttle=thrust, hover=self._hover,
                                manual_throttle=behaviour == "manual", landing=behaviour == "land",
                                angle_target=att.theta_t, angle_error=att.thrust_error, vx=xdot, vz=zdot,
                                vel_desired_up=self._ap_vel_desired)
        if landed == was:
            return
        self.landed = landed
        if landed:
            self._landed_since = t
            if self.armed and self.took_off:
                # PX4 Commander: mavlink_log_info "Landing detected"; ArduPilot logs LAND_COMPLETE (no STATUSTEXT)
                self._event(_SEV_INFO if self.flavour is PX4 else None, "Landing detected")
        else:
            self._landed_since = None
            if self.armed:
                self.took_off = True
                self._event(_SEV_INFO if self.flavour is PX4 else None, "Takeoff detected")

    def _ap_take_off(self) -> None:
        """ModeGuided::angle_control_run: landed with a positive thrust or climb rate -> set_land_complete(false),
        init_U_controller (the spool-up to THROTTLE_UNLIMITED before it is not modelled)."""
        self.detector.take_off()
        self._ap_init_u()
        self.landed = False
        self._landed_since = None
        self.took_off = True
        self._event(None, "Takeoff detected")

    def _ardupilot_attitude(self, d: Demand, dt: float, theta: float, on_ground: bool) -> None:
        """ArduPilot flies its own attitude target (``sim_bridge.ap_attitude``): GUIDED body rates through
        ``input_rate_bf_roll_pitch_yaw_rads``, attitudes (with their rate feed-forward) through ``input_quaternion``
        (``ModeGuided::angle_control_run``), level flight (timeout, ALT_HOLD, LAND, no setpoint yet) as the level
        quaternion; the vehicle's rate loop gets the body-rate setpoint of ``attitude_controller_run_quat``. Angle
        boost on SET_ATTITUDE_TARGET thrust (``set_throttle_out(thrust, true, ...)``), ATC_ANGLE_BOOST."""
        att = self.att
        sp = self.setpoint
        guided = self.mode.behaviour == "offboard" and sp is not None and not self._ap_timed_out
        k = self._att_k + 1
        if k >= self._att_every:
            h = dt * k
            k = 0
            if on_ground:
                att.relax(theta)  # landed: make_safe_ground_handling / zero_throttle_and_relax_ac relax the target
            elif guided:
                if sp.kind == "rates":
                    att.rates(sp.pitch_rate_sp, h)
                else:
                    att.quaternion(self._ap_desired, sp.rate_ff, h)
                    self._ap_desired = att.theta_des
            else:
                att.quaternion(0.0, 0.0, h)
            self._att_rate_sp = att.rate_setpoint(theta, h)
        self._att_k = k
        if guided and not on_ground and self._thrust_as_thrust and self._angle_boost:
            d.thrust = angle_boost(d.thrust, att.theta_t, theta)
        d.use_rate = True
        d.rate_sp = self._att_rate_sp
        d.theta_sp = att.theta_t

    def _update(
        self, t: float, dt: float, z: float, zdot: float, theta: float, on_ground: bool, xdot: float, rate: float
    ) -> Demand:
        if self.params.version != self._pversion:
            self._load_params()
        self._zdot = zdot
        k = self._ld_k + 1
        if k >= self._ld_every:
            self._land_detect(t, dt * k, xdot, zdot, theta, rate)
            k = 0
        self._ld_k = k
        mode = self.mode
        behaviour = mode.behaviour
        d = self.demand
        if not self.armed:
            d.motors_on = False
            return d
        # offboard loss
        if behaviour == "offboard":
            if self.flavour is PX4:
                if self.setpoint_t is None or t - self.setpoint_t > self._timeout:
                    self._failsafe(t)
                    if not self.armed:
                        d.motors_on = False
                        return d
                    mode = self.mode
                    behaviour = mode.behaviour
            elif not self._ap_timed_out:
                last = self._entry_t if self.setpoint_t is None else max(self.setpoint_t, self._entry_t)
                if t - last > self._timeout:
                    self._ap_timed_out = True
                    self.setpoint = None
                    self._vel.reset()
                    self._ap_init_u()
                    self.counters["failsafes"] += 1
                    self._event(_SEV_WARNING, "Guided: setpoint timeout, levelling, climb rate 0")
        # auto-disarm
        if self.landed and self._auto_disarm_due(t, behaviour):
            d.motors_on = False
            return d
        if (
            self.flavour is PX4
            and not self.took_off
            and self._disarm_prflt > 0
            and t - self.armed_t >= self._spoolup + self._disarm_prflt - 1e-9
        ):
            self.counters["auto_disarms"] += 1
            self._disarm(t, "auto disarm (no takeoff)")
            d.motors_on = False
            return d
        d.motors_on = True
        if behaviour == "offboard":
            return self._offboard(d, dt, zdot, theta, on_ground)
        if behaviour == "hold":
            return self._hold(d, dt, zdot, theta, on_ground, 0.0)
        if behaviour == "land":
            return self._hold(d, dt, zdot, theta, on_ground, -self._land_speed)
        # manual without RC: zero throttle
        d.use_rate = False
        d.theta_sp = 0.0
        d.thrust = 0.0
        return d

    def _offboard(self, d: Demand, dt: float, zdot: float, theta: float, on_ground: bool) -> Demand:
        """The demand in the offboard mode, armed and flying: the newest setpoint (thrust as thrust, or as a climb
        rate for ArduPilot without GUID_OPTIONS bit 3)."""
        sp = self.setpoint
        if sp is None or (self.flavour is not PX4 and self._ap_timed_out):
            if self.flavour is PX4:  # started in offboard without a setpoint yet
                d.use_rate = False
                d.theta_sp = 0.0
                d.thrust = self._hover
                return d
            return self._hold(d, dt, zdot, theta, on_ground, 0.0)
        if sp.kind == "attitude":
            d.use_rate = False
            d.theta_sp = sp.theta_sp
        else:
            d.use_rate = True
            d.rate_sp = sp.pitch_rate_sp
        if self._thrust_as_thrust:
            if self.flavour is not PX4 and self.landed:
                if sp.thrust > 0.0:
                    self._ap_take_off()
                else:  # make_safe_ground_handling: ground idle; relax_U_controller re-initialises U
                    self._ap_init_u()
                    d.thrust = 0.0
                    return d
            d.thrust = sp.thrust
            return d
        thr = sp.thrust
        if thr == 0.5:
            vz_sp = 0.0
        elif thr > 0.5:
            vz_sp = (thr - 0.5) * 2.0 * self._speed_up
        else:
            vz_sp = (0.5 - thr) * 2.0 * -self._speed_dn
        if self.flavour is not PX4:
            self._ap_climb = True
            self._ap_vz_sp = vz_sp
            if self.landed and vz_sp > 0.0:
                self._ap_take_off()
        return self._climb_rate(d, dt, zdot, theta, on_ground, vz_sp)

    def _hold(self, d: Demand, dt: float, zdot: float, theta: float, on_ground: bool, vz_sp: float) -> Demand:
        d.use_rate = False
        d.theta_sp = 0.0
        self._ap_climb = True
        self._ap_vz_sp = vz_sp
        return self._climb_rate(d, dt, zdot, theta, on_ground, vz_sp)

    def _climb_rate(self, d: Demand, dt: float, zdot: float, theta: float, on_ground: bool, vz_sp: float) -> Demand:
        """The thrust of the climb-rate loop for ``vz_sp`` (up) [m/s]; idle on the ground unless climbing."""
        if on_ground and vz_sp <= 0.0:
            self._vel.reset()
            d.thrust = 0.0
            return d
        d.thrust = self._vel.thrust(vz_sp, zdot, theta, self._hover, dt)
        return d

    def _auto_disarm_due(self, t: float, behaviour: str) -> bool:
        since = self._landed_since if self._landed_since is not None else t
        if self.flavour is PX4:
            if not self.took_off or self._disarm_land <= 0:
                return False
            if t - since >= self._disarm_land - 1e-9:
                self.counters["auto_disarms"] += 1
                self._disarm(t, "auto disarm on land")
                return True
            return False
        if behaviour == "land" and self.took_off:
            self.counters["auto_disarms"] += 1
            self._disarm(t, "landing")
            return True
        if self._disarm_delay > 0 and t - max(since, self.armed_t) >= self._disarm_delay - 1e-9:
            self.counters["auto_disarms"] += 1
            self._disarm(t, "auto disarm (DISARM_DELAY)")
            return True
        return False
