"""The emulated autopilot's state and commands: arming, mode changes, setpoints, the offboard signal, failsafes.

``AutopilotState`` holds what the autopilot knows (mode, armed, landed, the newest setpoint, its cached
parameters) and answers the commands the vehicle decodes from MAVLink; ``sim_bridge.autopilot.Autopilot`` adds the
per-step update (the demand, land detection, auto-disarm). Pure: no sockets, no clock; every method takes the
vehicle's time ``t`` [s].

Offboard signal (PX4 ``COM_OF_LOSS_T``, ArduPilot ``GUID_TIMEOUT``): the signal is *valid* while the newest accepted
setpoint is younger than the timeout. PX4 takes any mode while disarmed (``UserModeIntention::change``: "Always
allow mode change while disarmed"); armed, OFFBOARD needs the signal (``OffboardChecks::checkAndReport``: an
offboard_control_mode younger than COM_OF_LOSS_T), and so does arming in OFFBOARD (a mode requirement). There is no
minimum streaming time in PX4 (``offboard_stream_min_s``, default 0, adds one). Loss while armed in offboard:

- PX4: ``COM_OBL_RC_ACT`` -> 4 Land (default here), 5 Hold, 6/7 disarm; 0-3 need RC or a position estimate and fall
  back to Land. The mode changes (the heartbeat shows it), a STATUSTEXT tells, and the failsafe holds until the next
  mode command or disarm. Regaining the signal does not return to OFFBOARD by itself.
- ArduPilot: level and climb rate 0 in GUIDED_NOGPS (``ModeGuided::angle_control_run`` timeout); the mode stays, a
  STATUSTEXT tells, and the next setpoint resumes control. An invalid setpoint has the same effect at once
  (``mode_guided.init``).

Arming checks: PX4 refuses to arm in OFFBOARD without a valid offboard signal; neither flavour arms in LAND (a
mandatory check, also for a forced arm); both refuse with a critical battery. Forced arm (``interfaces.force_arm``):
ArduPilot 2989 skips the checks except the mandatory ones; PX4's 21196 does not skip them over MAVLink. Disarming
in the air needs the force value (21196, both flavours). Auto-disarm: PX4 ``COM_DISARM_LAND`` after a landing,
``COM_DISARM_PRFLT`` when armed without taking off; ArduPilot ``DISARM_DELAY`` while landed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.autopilot_params import AP_GUID_OPTIONS, AP_GUID_OPTIONS_THRUST_AS_THRUST
from interfaces.mavlink import mavlink
from sim_bridge.ap_attitude import AttitudeTargetShaper
from sim_bridge.flavours import PX4, Flavour, ModeDef
from sim_bridge.land_detector import ArduCopterLandDetector, Px4LandDetector
from sim_bridge.params import ParamTable
from sim_bridge.setpoints import OffboardSetpoint
from sim_bridge.thrust_curve import ardupilot_actuator, px4_actuator
from sim_bridge.vertical_control import ClimbRateController, VerticalControlParams

__all__ = ["AutopilotState", "Demand", "EmulationParams"]

_SEV_INFO = mavlink.MAV_SEVERITY_INFO
_SEV_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


@dataclass(frozen=True, slots=True)
class EmulationParams:
    """Autopilot behaviour that is not a MAVLink parameter."""

    ardupilot_init_vz_m_s: float = 0.0
    """ArduPilot: added to the vertical velocity (up) that pos_control's ``init_U_controller`` freezes as its
    desired velocity (``sim_bridge.land_detector``). The real EKF's vz there is noise of either sign; the emulated
    estimate's is exactly 0 on the ground. < 0 lets GUIDED_NOGPS with thrust detect a landing at thrust 0."""
    offboard_stream_min_s: float = 0.0
    """PX4: setpoints must also have streamed this long before an armed vehicle accepts OFFBOARD [s] (0, as PX4:
    a recent setpoint is enough; the folklore "stream for 1 s first" is a client-side habit)."""
    roll_yaw_tolerance_rad: float = 0.01
    """A setpoint whose roll, or yaw off the flight line, exceeds this is counted as ``roll_yaw_ignored``."""

    def __post_init__(self) -> None:
        for name in ("offboard_stream_min_s", "roll_yaw_tolerance_rad"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        v = self.ardupilot_init_vz_m_s
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > 10:
            raise ValueError(f"ardupilot_init_vz_m_s must be a finite number in [-10, 10], got {v!r}")


class Demand:
    """What the autopilot asks of the attitude controller and motors at this step (one reused object)."""

    __slots__ = ("motors_on", "use_rate", "theta_sp", "rate_sp", "thrust")

    def __init__(self) -> None:
        self.motors_on = False
        self.use_rate = False
        self.theta_sp = 0.0
        self.rate_sp = 0.0
        self.thrust = 0.0


class AutopilotState:
    """The autopilot's state and its answers to commands (see the module docstring)."""

    def __init__(
        self,
        flavour: Flavour,
        params: ParamTable,
        *,
        emulation: EmulationParams | None = None,
        vertical: VerticalControlParams | None = None,
        g: float = 9.81,
        psi_line: float = 0.0,
        t0: float = 0.0,
        on_ground: bool = True,
        start_in_offboard: bool = False,
    ) -> None:
        self.flavour = flavour
        self.params = params
        self.emulation = emulation if emulation is not None else EmulationParams()
        self.psi_line = psi_line
        self._vel = ClimbRateController(vertical, g)
        self.vertical = self._vel
        """The climb-rate loop (its ``saturated`` flag is set by the vehicle from the motors)."""
        self.demand = Demand()
        self.events: list[tuple[int | None, str]] = []
        """(MAV_SEVERITY or None for log-only, text); the vehicle drains it into STATUSTEXT and the log."""
        self.counters: dict[str, int] = {
            "setpoints_accepted": 0,
            "setpoints_rejected": 0,
            "thrust_clipped": 0,
            "roll_yaw_ignored": 0,
            "arm_denied": 0,
            "mode_rejected": 0,
            "failsafes": 0,
            "auto_disarms": 0,
        }
        self.reject_counts: dict[str, int] = {}
        self.battery_critical = False
        self.mode: ModeDef = flavour.mode(flavour.boot_mode)
        self.armed = False
        self.armed_t = t0
        self.failsafe: str | None = None
        self.landed = on_ground
        """The land detector's verdict (PX4 ``landed``, ArduPilot ``land_complete``), not the physical contact."""
        self.took_off = not on_ground
        self._landed_since: float | None = t0 if on_ground else None
        self.detector = Px4LandDetector(on_ground) if flavour is PX4 else ArduCopterLandDetector(on_ground)
        self._ap_vel_desired = 0.0
        """ArduPilot: pos_control's desired vertical velocity (up) [m/s]: frozen at the last init_U_controller while
        GUIDED flies thrust, the climb-rate loop's reference otherwise (``sim_bridge.land_detector``)."""
        self._ap_u_active = False
        """ArduPilot: pos_control's U controller ran at the last step (``is_active_U``)."""
        self._zdot = 0.0
        self._ld_every = 1
        """Steps per land-detector run: PX4 runs it on every vehicle_local_position (EKF2, 100 Hz), ArduCopter in
        its 400 Hz main loop (FAST_TASK update_land_and_crash_detectors); set by ``set_step``."""
        self._ld_k = 0
        self._att_every = 1
        """ArduPilot: steps per attitude-controller run (the 400 Hz main loop); the rate setpoint is held between."""
        self._att_k = 0
        self._att_rate_sp = 0.0
        self.setpoint: OffboardSetpoint | None = None
        self.setpoint_t: float | None = None
        self._stream_start: float | None = None
        self._entry_t = t0
        self._ap_timed_out = False
        self._ap_climb = False
        self._ap_vz_sp = 0.0
        self.att = AttitudeTargetShaper()
        """ArduPilot: the attitude controller's own target (``sim_bridge.ap_attitude``)."""
        self._ap_desired = 0.0
        """ArduPilot: GUIDED's stored desired pitch (``guided_angle_state.attitude_quat``), dead-reckoned along the
        setpoint's rate feed-forward until the next setpoint."""
        self._pversion = -1
        self._load_params()
        if start_in_offboard:
            self.mode = flavour.mode(flavour.offboard_mode)
            self.armed = True
            self.setpoint_t = t0
            self._stream_start = t0 - self.emulation.offboard_stream_min_s
            self.took_off = not on_ground

    # -- parameters (cached; re-read when the table changes) --------------------------------------------------------
    def _load_params(self) -> None:
        p = self.params
        f = self.flavour
        self._pversion = p.version
        self._hover = float(p.get(f.hover_param))
        self._timeout = float(p.get(f.offboard_timeout_param))
        if f is PX4:
            self._land_speed = float(p.get("MPC_LAND_SPEED"))
            self._obl_action = int(p.get("COM_OBL_RC_ACT"))
            self._disarm_land = float(p.get("COM_DISARM_LAND"))
            self._disarm_prflt = float(p.get("COM_DISARM_PRFLT"))
            self._spoolup = float(p.get("COM_SPOOLUP_TIME"))
            self._thr_mdl_fac = float(p.get("THR_MDL_FAC"))
            self._lnd = {k: float(p.get(k)) for k in ("MPC_THR_MIN", "MPC_THR_HOVER", "MPC_MANTHR_MIN",
                                                        "LNDMC_Z_VEL_MAX", "LNDMC_XY_VEL_MAX", "LNDMC_ROT_MAX")}
            self._thrust_as_thrust = True
            self._speed_up = self._speed_dn = 0.0
            self._disarm_delay = -1.0
        else:
            self._land_speed = float(p.get("LAND_SPEED")) / 100.0
            self._thrust_as_thrust = bool(int(p.get(AP_GUID_OPTIONS)) & AP_GUID_OPTIONS_THRUST_AS_THRUST)
            self._speed_up = float(p.get("WPNAV_SPEED_UP")) / 100.0
            self._speed_dn = float(p.get("WPNAV_SPEED_DN")) / 100.0
            d = float(p.get("DISARM_DELAY"))
            self._disarm_delay = d if d > 0 else -1.0
            self._obl_action = 0
            self._disarm_land = self._disarm_prflt = -1.0
            self._mot_expo = float(p.get("MOT_THST_EXPO"))
            self._spin_min = float(p.get("MOT_SPIN_MIN"))
            self._spin_max = float(p.get("MOT_SPIN_MAX"))
            self._angle_boost = bool(int(p.get("ATC_ANGLE_BOOST")))
            self.detector.mix_min = float(p.get("ATC_THR_MIX_MIN"))
            self.detector.mix_max = float(p.get("ATC_THR_MIX_MAX"))
            self.att.configure(
                float(p.get("ATC_ACCEL_P_MAX")),
                float(p.get("ATC_INPUT_TC")),
                float(p.get("ATC_ANG_PIT_P")),
                float(p.get("ATC_RATE_P_MAX")),
                bool(int(p.get("ATC_RATE_FF_ENAB"))),
            )

    def set_step(self, dt: float) -> None:
        """The physics step [s]: the land detector and ArduPilot's attitude controller run at their own rates."""
        period = 0.01 if self.flavour is PX4 else 0.0025
        self._ld_every = max(1, int(period / dt + 0.5))
        self._att_every = max(1, int(0.0025 / dt + 0.5))

    def actuator(self, thrust: float) -> float:
        """The collective motor command [0, 1] for a thrust demand: the flavour's thrust linearisation
        (``sim_bridge.thrust_curve``: ArduPilot ``Thrust_Linearization::thrust_to_actuator`` with MOT_THST_EXPO,
        MOT_SPIN_MIN, MOT_SPIN_MAX; PX4 ``FunctionMotors::updateValues`` with THR_MDL_FAC)."""
        if self.params.version != self._pversion:
            self._load_params()
        if self.flavour is PX4:
            return px4_actuator(thrust, self._thr_mdl_fac)
        return ardupilot_actuator(thrust, self._mot_expo, self._spin_min, self._spin_max)

    @property
    def hover_thrust_param(self) -> float:
        if self.params.version != self._pversion:
            self._load_params()
        return self._hover

    # -- events -----------------------------------------------------------------------------------------------------
    def _event(self, severity: int | None, text: str) -> None:
        self.events.append((severity, text))

    # -- offboard signal --------------------------------------------------------------------------------------------
    def signal_valid(self, t: float) -> bool:
        """The newest accepted setpoint is younger than the offboard timeout."""
        if self.params.version != self._pversion:
            self._load_params()
        return self.setpoint_t is not None and t - self.setpoint_t <= self._timeout

    def offboard_available(self, t: float) -> bool:
        """PX4: the signal is valid and has been for ``offboard_stream_min_s``."""
        return (
            self.signal_valid(t)
            and self._stream_start is not None
            and t - self._stream_start >= self.emulation.offboard_stream_min_s - 1e-9
        )

    def on_setpoint(self, t: float, sp: OffboardSetpoint) -> None:
        """An accepted (validated) SET_ATTITUDE_TARGET addressed to this vehicle."""
        c = self.counters
        c["setpoints_accepted"] += 1
        if sp.thrust_clipped:
            c["thrust_clipped"] += 1
        if sp.kind == "attitude":
            tol = self.emulation.roll_yaw_tolerance_rad
            dyaw = math.remainder(sp.yaw_sp - self.psi_line, math.tau)
            if abs(sp.roll_sp) > tol or abs(dyaw) > tol:
                c["roll_yaw_ignored"] += 1
        elif abs(sp.rates[0]) > 1e-6 or abs(sp.rates[2]) > 1e-6:
            c["roll_yaw_ignored"] += 1
        if self.flavour is not PX4 and self.mode.behaviour != "offboard":
            return  # ArduPilot: "exit if vehicle is not in Guided mode"
        if self.setpoint_t is None or self._stream_start is None or t - self.setpoint_t > self._timeout:
            self._stream_start = t
        self.setpoint = sp
        self.setpoint_t = t
        if sp.kind == "attitude":
            self._ap_desired = sp.theta_sp
        if self._ap_timed_out:
            self._ap_timed_out = False
            self._event(_SEV_INFO, "Guided: setpoints resumed")

    def on_setpoint_rejected(self, t: float, reason: str) -> None:
        self.counters["setpoints_rejected"] += 1
        self.reject_counts[reason] = self.reject_counts.get(reason, 0) + 1
        if self.flavour is not PX4 and self.mode.behaviour == "offboard":
            # ArduPilot answers an ill-defined setpoint with copter.mode_guided.init(true): velaccel_control_start ->
            # pva_control_start re-initialises the vertical controller (init_U_controller), but GUIDED_NOGPS's run()
            # keeps calling angle_control_run on the unchanged guided_angle_state: the previous setpoint goes on
            # being flown, not refreshed, until GUID_TIMEOUT after it (mode_guided.cpp, mode_guided_nogps.cpp).
            self._vel.reset()
            self._ap_init_u()

    # -- commands ---------------------------------------------------------------------------------------------------
    def arming_problem(self, t: float) -> str | None:
        if self.battery_critical:
            return "battery critical"
        if self.flavour is PX4 and self.mode.behaviour == "offboard" and not self.signal_valid(t):
            return "no offboard signal"
        return None

    def command_arm(self, t: float, arm: bool, param2: float, on_ground: bool) -> int:
        f = self.flavour
        magic = round(param2) if math.isfinite(param2) else None
        if arm:
            if self.armed:
                return _ACCEPTED
            forced = f.force_arm_magic is not None and magic == f.force_arm_magic
            if not self.mode.armable:
                self.counters["arm_denied"] += 1
                self._event(_SEV_CRITICAL, f"Arming denied: not possible in {self.mode.key}")
                return f.arm_denied
            if not forced:
                problem = self.arming_problem(t)
                if problem:
                    self.counters["arm_denied"] += 1
                    self._event(_SEV_CRITICAL, f"Arming denied: {problem}")
                    return f.arm_denied
            self.armed = True
            self.armed_t = t
            self.took_off = not self.landed
            self._vel.reset()
            self._event(_SEV_INFO, "Armed by external command" + (" (forced)" if forced else ""))
            return _ACCEPTED
        if not self.armed:
            return _ACCEPTED
        forced = magic == f.force_disarm_magic
        if not forced and not self.disarm_allowed():
            # PX4 Commander::disarm: "Disarming denied: not landed"; AP_Arming_Copter::disarm refuses a GCS disarm
            # while not land_complete (no STATUSTEXT)
            if f is PX4:
                self._event(_SEV_CRITICAL, "Disarming denied: not landed")
            return f.arm_denied
        self._disarm(t, "external command" + (" (forced)" if forced else ""))
        return _ACCEPTED

    def command_mode(self, t: float, key: str | None, refused_result: int) -> int:
        """DO_SET_MODE / SET_MODE / NAV_LAND after decoding: ``key`` is a mode of this flavour (or None)."""
        f = self.flavour
        if key is None:
            self.counters["mode_rejected"] += 1
            return refused_result
        target = f.mode(key)
        if target.behaviour == "offboard" and target is not self.mode:
            if f is PX4 and self.armed and not self.offboard_available(t):
                self.counters["mode_rejected"] += 1
                self._event(_SEV_CRITICAL, "Offboard not possible: no setpoint stream")
                return f.mode_rejected
            if f is not PX4:
                self.setpoint = None
                self._entry_t = t
                self._ap_timed_out = False
                if not self._ap_u_active:  # ModeGuided::angle_control_start: init_U_controller if not active
                    self._ap_init_u()
        if target is not self.mode or self.failsafe is not None:
            self._event(None, f"mode {self.mode.key} -> {target.key}")
        self.mode = target
        self.failsafe = None
        self._vel.reset()
        return _ACCEPTED

    def disarm_allowed(self) -> bool:
        """A non-forced MAVLink disarm is accepted: PX4 landed or maybe landed (Commander::disarm), ArduPilot
        land_complete (AP_Arming_Copter::disarm)."""
        if self.flavour is PX4:
            return self.detector.landed.state or self.detector.maybe_landed.state
        return self.detector.land_complete

    def _disarm(self, t: float, why: str) -> None:
        self.armed = False
        self._vel.reset()
        self._event(_SEV_INFO, f"Disarmed by {why}")

    def _failsafe(self, t: float) -> None:
        f = self.flavour
        self.counters["failsafes"] += 1
        action = self._obl_action
        if action in (6, 7):
            self.failsafe = "offboard signal lost"
            self._event(_SEV_CRITICAL, "Failsafe: offboard signal lost, disarming")
            self._disarm(t, "failsafe")
            return
        key = f.hold_mode if action == 5 else f.land_mode
        self._event(_SEV_CRITICAL, f"Failsafe: offboard signal lost, switching to {key}")
        self.mode = f.mode(key)
        self.failsafe = "offboard signal lost"
        self._vel.reset()

    def _ap_init_u(self) -> None:
        """``AC_PosControl::init_U_controller``: the desired vertical velocity := the estimate's (+ the offset)."""
        self._ap_vel_desired = self._zdot + self.emulation.ardupilot_init_vz_m_s

    # -- reporting --------------------------------------------------------------------------------------------------
    def landed_state(self) -> int:
        if self.landed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.mode.behaviour == "land":
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def system_status(self) -> int:
        if (self.failsafe is not None and self.armed) or self.battery_critical:
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def custom_mode(self) -> int:
        return self.mode.custom_mode

    def base_mode(self) -> int:
        return self.flavour.base_mode(self.mode, self.armed)
