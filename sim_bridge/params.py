"""The emulated autopilot's MAVLink parameters: each flavour exposes its own names (and only those).

PX4: ``MPC_THR_HOVER`` (hover thrust the autopilot believes, REAL32), ``COM_OF_LOSS_T`` (offboard-loss timeout [s]),
``COM_OBL_RC_ACT`` (offboard-loss action, INT32), ``MPC_LAND_SPEED`` [m/s], ``COM_DISARM_LAND`` and
``COM_DISARM_PRFLT`` (auto-disarm delays after landing / without take-off [s], < 0 disables).
ArduPilot: ``MOT_THST_HOVER`` (REAL32), ``GUID_TIMEOUT`` [s], ``GUID_OPTIONS`` (INT32 bitmask; bit 3 = thrust is
thrust), ``LAND_SPEED`` [cm/s] (INT16), ``WPNAV_SPEED_UP`` / ``WPNAV_SPEED_DN`` [cm/s] (scale of the
thrust-as-climb-rate reading), ``DISARM_DELAY`` [s] (INT8, 0 disables), ``MAV1_EXT_STAT`` / ``MAV1_POSITION`` /
``MAV1_EXTRA1`` (INT16 stream group rates [Hz] at boot, 0 as on Copter; ``sim_bridge.streams``).

The hover parameters default to the real ones, which are NOT the simulated airframes' true hover thrust, as on
the real SITLs: MPC_THR_HOVER 0.5 (SIH hovers at 0.4905), MOT_THST_HOVER 0.39 (copter.parm; the SITL quad hovers at
~0.367). The thrust curves: PX4 ``THR_MDL_FAC`` (0, linear), ArduPilot ``MOT_THST_EXPO`` 0.65, ``MOT_SPIN_MIN``
0.15, ``MOT_SPIN_MAX`` 0.95 (``sim_bridge.thrust_curve``).

Deviation from the real defaults, on purpose: ``COM_OBL_RC_ACT`` defaults to 4 (Land) instead of PX4's 0
(Position), which needs RC and a position estimate this vehicle does not have.

PARAM_SET (``ParamTable.store``) stores any finite value, as both autopilots do (PX4 ``param_set`` in
``src/modules/mavlink/mavlink_parameters.cpp`` checks no range; ArduPilot ``AP_Param::set_float`` neither, integers
rounded and held in their type's range), and the reply carries it. The emulation *flies* the value clamped into the
``[minimum, maximum]`` below (``get``): a zero hover thrust would only crash it. The config file's ``[params]`` are
checked strictly against that range.

Wire encoding of integer parameters follows the flavour (``interfaces.param_encoding``, shared with the offboard
link): PX4 bytewise (the int's bytes in the float field), ArduPilot C-cast (``float(value)``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from interfaces.mavlink import mavlink
from interfaces.param_encoding import bytewise_float, bytewise_int, int_param_range, is_integer_param_type

__all__ = ["ParamDef", "ParamTable", "PX4_PARAMS", "ARDUPILOT_PARAMS", "param_defs"]

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT8 = mavlink.MAV_PARAM_TYPE_INT8


@dataclass(frozen=True, slots=True)
class ParamDef:
    name: str
    param_type: int
    default: float
    minimum: float
    maximum: float
    doc: str

    @property
    def is_int(self) -> bool:
        return is_integer_param_type(self.param_type)


PX4_PARAMS = (
    ParamDef("MPC_THR_HOVER", REAL32, 0.5, 0.05, 0.95, "hover thrust the autopilot assumes (normalized)"),
    # mixer_module/motor_params.c; FunctionMotors::updateValues: 0 = thrust is linear in the motor command
    ParamDef("THR_MDL_FAC", REAL32, 0.0, 0.0, 1.0, "thrust model factor: rel_thrust = f u^2 + (1 - f) u"),
    ParamDef("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "offboard signal loss timeout [s]"),
    ParamDef("COM_OBL_RC_ACT", INT32, 4, 0, 7, "offboard loss action: 0-3 -> Land (no RC), 4 Land, 5 Hold, 6-7 off"),
    ParamDef("MPC_LAND_SPEED", REAL32, 0.7, 0.1, 5.0, "descent rate of LAND [m/s]"),
    ParamDef("COM_DISARM_LAND", REAL32, 2.0, -1.0, 20.0, "auto-disarm delay after landing [s], < 0 off"),
    ParamDef("COM_DISARM_PRFLT", REAL32, 10.0, -1.0, 60.0, "auto-disarm delay when not taking off [s], < 0 off"),
    # commander_params.c: the preflight auto-disarm waits COM_SPOOLUP_TIME + COM_DISARM_PRFLT after arming
    ParamDef("COM_SPOOLUP_TIME", REAL32, 1.0, 0.0, 30.0, "motor spool-up time after arming [s]"),
    # land detector (MulticopterLandDetector.cpp): multicopter_position_control_limits_params.c,
    # multicopter_stabilized_mode_params.c, land_detector_params_mc.c
    ParamDef("MPC_THR_MIN", REAL32, 0.12, 0.05, 0.5, "minimum collective thrust in climb-rate modes"),
    ParamDef("MPC_MANTHR_MIN", REAL32, 0.08, 0.0, 1.0, "minimum manual thrust (the land detector's no-thrust mark)"),
    ParamDef("LNDMC_Z_VEL_MAX", REAL32, 0.25, 0.01, 2.0, "land detector: max vertical speed on the ground [m/s]"),
    ParamDef("LNDMC_XY_VEL_MAX", REAL32, 1.5, 0.01, 10.0, "land detector: max horizontal speed [m/s]"),
    ParamDef("LNDMC_ROT_MAX", REAL32, 20.0, 0.1, 180.0, "land detector: max rotation rate [deg/s]"),
    # read by ground stations (not flown here): mavlink_params.c, airframes/10040_sihsim_quadx, commander_params.c,
    # geofence_params.c, navigator_params.c, mission_params.c (v1.15 defaults)
    ParamDef("MAV_SYS_ID", INT32, 1, 1, 250, "MAVLink system id (the [mavlink] system_id flies)"),
    ParamDef("SYS_AUTOSTART", INT32, 10040, 0, 9999999, "airframe (10040: SIH quadrotor X)"),
    ParamDef("COM_ARM_WO_GPS", INT32, 1, 0, 1, "allow arming without GPS"),
    ParamDef("GF_ACTION", INT32, 2, 0, 5, "geofence breach action (2 Hold); no geofence is flown here"),
    ParamDef("GF_MAX_HOR_DIST", REAL32, 0.0, 0.0, 10000.0, "geofence max horizontal distance [m], 0 off"),
    ParamDef("GF_MAX_VER_DIST", REAL32, 0.0, 0.0, 1000.0, "geofence max vertical distance [m], 0 off"),
    ParamDef("NAV_RCL_ACT", INT32, 2, 0, 6, "RC loss action (no RC here)"),
    ParamDef("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 80.0, "takeoff altitude [m] (no takeoff mode here)"),
)

ARDUPILOT_PARAMS = (
    # Tools/autotest/default_params/copter.parm (the SITL's defaults; the firmware's AP_MOTORS_THST_HOVER_DEFAULT
    # is 0.35): the SITL quad really hovers at ~0.367
    ParamDef("MOT_THST_HOVER", REAL32, 0.39, 0.05, 0.95, "hover thrust the autopilot assumes (normalized)"),
    # AP_Motors_Thrust_Linearization.cpp THRST_LIN_*_DEFAULT (copter.parm sets MOT_THST_EXPO 0.65 too)
    ParamDef("MOT_THST_EXPO", REAL32, 0.65, -1.0, 1.0, "thrust curve exponent (0 linear, 1 second order)"),
    ParamDef("MOT_SPIN_MIN", REAL32, 0.15, 0.0, 0.45, "motor command where thrust starts (of the output range)"),
    ParamDef("MOT_SPIN_MAX", REAL32, 0.95, 0.5, 1.0, "motor command where thrust saturates (of the output range)"),
    # AC_AttitudeControl.cpp var_info (defaults AC_ATTITUDE_CONTROL_*_DEFAULT; the INPUT_TC and ANG_*_P of Copter)
    ParamDef("ATC_ANGLE_BOOST", INT8, 1, 0, 1, "angle boost: SET_ATTITUDE_TARGET thrust / cos(target tilt)"),
    ParamDef("ATC_ACCEL_P_MAX", REAL32, 110000.0, 0.0, 180000.0, "pitch acceleration limit [cdeg/s^2], 0 off"),
    ParamDef("ATC_ACCEL_R_MAX", REAL32, 110000.0, 0.0, 180000.0, "roll acceleration limit [cdeg/s^2] (no roll here)"),
    ParamDef("ATC_ACCEL_Y_MAX", REAL32, 27000.0, 0.0, 72000.0, "yaw acceleration limit [cdeg/s^2] (no yaw here)"),
    ParamDef("ATC_RATE_P_MAX", REAL32, 0.0, 0.0, 1080.0, "pitch rate limit [deg/s], 0 off"),
    ParamDef("ATC_RATE_FF_ENAB", INT8, 1, 0, 1, "body-frame rate feed-forward / input shaping enabled"),
    ParamDef("ATC_INPUT_TC", REAL32, 0.15, 0.0, 1.0, "attitude input time constant [s]"),
    ParamDef("ATC_ANG_PIT_P", REAL32, 4.5, 0.0, 12.0, "pitch angle P [1/s] (sqrt controller)"),
    # AC_AttitudeControl_Multi.cpp THR_MIX_MIN / THR_MIX_MAX (the land detector needs the mix at its minimum)
    ParamDef("ATC_THR_MIX_MIN", REAL32, 0.1, 0.1, 0.25, "throttle vs attitude priority when landing"),
    ParamDef("ATC_THR_MIX_MAX", REAL32, 0.5, 0.5, 0.9, "throttle vs attitude priority in active flight"),
    ParamDef("GUID_TIMEOUT", REAL32, 3.0, 0.1, 5.0, "guided setpoint timeout [s]"),
    ParamDef("GUID_OPTIONS", INT32, 0, 0, 2**31 - 1, "guided options bitmask; bit 3 (8): SET_ATTITUDE_TARGET thrust"),
    ParamDef("LAND_SPEED", INT16, 50, 10, 500, "descent rate of LAND [cm/s]"),
    ParamDef("WPNAV_SPEED_UP", REAL32, 250.0, 10.0, 1000.0, "climb rate at thrust 1.0 (climb-rate reading) [cm/s]"),
    ParamDef("WPNAV_SPEED_DN", REAL32, 150.0, 10.0, 500.0, "descent rate at thrust 0.0 (climb-rate reading) [cm/s]"),
    ParamDef("DISARM_DELAY", INT8, 10, 0, 127, "auto-disarm delay on the ground [s], 0 off"),
    # GCS_MAVLink_Parameters.cpp: stream group rates of the first MAVLink link (SERIAL0), AP_Int16 [Hz], 0 for
    # Copter (AP_MAV_DEFAULT_STREAM_RATE_*), read at boot (@RebootRequired); REQUEST_DATA_STREAM sets them.
    ParamDef("MAV1_EXT_STAT", INT16, 0, 0, 32767, "EXTENDED_STATUS group rate (SYS_STATUS) at boot [Hz]"),
    ParamDef("MAV1_POSITION", INT16, 0, 0, 32767, "POSITION group rate (LOCAL_POSITION_NED) at boot [Hz]"),
    ParamDef("MAV1_EXTRA1", INT16, 0, 0, 32767, "EXTRA1 group rate (ATTITUDE) at boot [Hz]"),
    ParamDef("MAV1_EXTRA2", INT16, 0, 0, 32767, "EXTRA2 group rate (VFR_HUD) at boot [Hz]"),
    ParamDef("MAV1_EXTRA3", INT16, 0, 0, 32767, "EXTRA3 group rate (BATTERY_STATUS, EKF_STATUS_REPORT) [Hz]"),
    # read by ground stations (MAVProxy's arm module reads ARMING_CHECK, its fence module the SYS_STATUS fence bits
    # that FENCE_TYPE / FENCE_ENABLE decide; sim_bridge.health): AP_Arming.cpp (AP_Int32 CHECK, ARMING_CHECK_ALL),
    # AC_Fence.cpp (Copter defaults), GCS_MAVLink_Parameters / Parameters.cpp, AP_Motors_Class.cpp (copter.parm)
    ParamDef("ARMING_CHECK", INT32, 1, 0, 2**31 - 1, "arming checks bitmask (1 = all); 0 clears SYS_STATUS PREARM"),
    ParamDef("FENCE_ENABLE", INT8, 0, 0, 1, "fence enabled (no fence is flown here)"),
    ParamDef("FENCE_TYPE", INT8, 7, 0, 15, "fence types: 1 max altitude, 2 circle, 4 polygon, 8 min altitude"),
    ParamDef("FENCE_ACTION", INT8, 1, 0, 7, "fence breach action (1 RTL or land)"),
    ParamDef("FENCE_ALT_MAX", REAL32, 100.0, 10.0, 1000.0, "fence max altitude [m]"),
    ParamDef("FENCE_RADIUS", REAL32, 300.0, 30.0, 10000.0, "fence circle radius [m]"),
    ParamDef("FENCE_MARGIN", REAL32, 2.0, 1.0, 10.0, "fence margin [m]"),
    ParamDef("SYSID_THISMAV", INT16, 1, 1, 255, "MAVLink system id (the [mavlink] system_id flies)"),
    ParamDef("FRAME_CLASS", INT8, 1, 0, 15, "frame class (1 quad)"),
    ParamDef("FRAME_TYPE", INT8, 1, 0, 19, "frame type (1 X)"),
    ParamDef("FS_THR_ENABLE", INT8, 1, 0, 7, "throttle (RC) failsafe (no RC here)"),
    ParamDef("RTL_ALT", INT32, 1500, 30, 300000, "RTL altitude [cm] (no RTL here)"),
    ParamDef("COMPASS_USE", INT8, 1, 0, 1, "use the first compass for yaw"),
)

_DEFS = {"px4": PX4_PARAMS, "ardupilot": ARDUPILOT_PARAMS}


def param_defs(flavour: str) -> tuple[ParamDef, ...]:
    try:
        return _DEFS[flavour]
    except KeyError:
        raise ValueError(f"autopilot must be one of {', '.join(_DEFS)}, got {flavour!r}") from None


class ParamTable:
    """Values of one flavour's parameters; ``version`` increments on every change (cheap cache invalidation)."""

    def __init__(
        self,
        flavour: str,
        bytewise: bool,
        overrides: Mapping[str, float] | Iterable[tuple[str, float]] = (),
        defaults: Mapping[str, float] | None = None,
    ) -> None:
        self.flavour = flavour
        self.bytewise = bytewise
        self._defs = {d.name: d for d in param_defs(flavour)}
        self._order = tuple(self._defs)
        self._values: dict[str, float | int] = {}
        for d in self._defs.values():
            self._values[d.name] = self._coerce(d, d.default if defaults is None else defaults.get(d.name, d.default))
        items = overrides.items() if isinstance(overrides, Mapping) else overrides
        for name, value in items:
            d = self._defs.get(name)
            if d is None:
                raise ValueError(
                    f"params.{name}: not a {flavour} parameter of this vehicle (known: {', '.join(self._order)})"
                )
            problem = self._problem(d, value)
            if problem:
                raise ValueError(f"params.{name}: {problem}")
            self._values[name] = self._coerce(d, value)
        self.version = 0

    # -- lookup -----------------------------------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return self._order

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: str) -> bool:
        return name in self._defs

    def definition(self, name: str) -> ParamDef:
        return self._defs[name]

    def index(self, name: str) -> int:
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def get(self, name: str) -> float | int:
        """The value the emulation flies: the stored one, clamped into the definition's range."""
        d = self._defs[name]
        v = self._values[name]
        if d.minimum <= v <= d.maximum:
            return v
        return type(v)(min(max(v, d.minimum), d.maximum))

    def stored(self, name: str) -> float | int:
        """The value as stored (what PARAM_VALUE reports)."""
        return self._values[name]

    def as_dict(self) -> dict[str, float | int]:
        return dict(self._values)

    # -- change -----------------------------------------------------------------------------------------------------
    def set(self, name: str, value: float) -> str | None:
        """Store ``value``; returns ``None`` on success or the reason it was refused (value unchanged)."""
        d = self._defs.get(name)
        if d is None:
            return f"unknown parameter {name!r}"
        problem = self._problem(d, value)
        if problem:
            return problem
        new = self._coerce(d, value)
        if new != self._values[name]:
            self._values[name] = new
            self.version += 1
        return None

    def store(self, name: str, value: float) -> bool:
        """PARAM_SET: store a finite ``value`` whatever its range (integers as ``AP_Param::set_float`` makes them:
        0.01 added away from zero, held in the type's range, truncated); returns whether it is inside the flown
        range."""
        d = self._defs[name]
        if d.is_int:
            lo, hi = int_param_range(d.param_type)
            new = int(min(max(value + (0.01 if value >= 0 else -0.01), lo), hi))
        else:
            new = self._coerce(d, value)
        if new != self._values[name]:
            self._values[name] = new
            self.version += 1
        return d.minimum <= new <= d.maximum

    @staticmethod
    def _problem(d: ParamDef, value) -> str | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"must be a number, got {value!r}"
        if not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if d.is_int and float(value) != int(value):
            return f"must be an integer, got {value!r}"
        if not d.minimum <= value <= d.maximum:
            return f"must be in [{d.minimum:g}, {d.maximum:g}], got {value!r}"
        return None

    @staticmethod
    def _coerce(d: ParamDef, value) -> float | int:
        return int(value) if d.is_int else float(struct.unpack("<f", struct.pack("<f", float(value)))[0])

    # -- wire -------------------------------------------------------------------------------------------------------
    def wire_value(self, name: str) -> float:
        """The float that goes into PARAM_VALUE.param_value for ``name`` (bytewise or C-cast for integers)."""
        d = self._defs[name]
        v = self._values[name]
        if not d.is_int:
            return float(v)
        if not self.bytewise:
            return float(v)
        return bytewise_float(int(v), d.param_type)

    def decode_wire(self, name: str, wire: float) -> float | int | None:
        """Value a PARAM_SET's float field carries for ``name`` (``None`` if it cannot be decoded)."""
        d = self._defs[name]
        if not d.is_int:
            return float(wire)
        if not self.bytewise:
            # C-cast: the float itself; ``store`` rounds it as AP_Param::set_float does
            return float(wire) if math.isfinite(wire) else None
        try:
            raw = struct.pack("<f", wire)
        except (OverflowError, struct.error):
            return None
        return bytewise_int(raw, d.param_type)
