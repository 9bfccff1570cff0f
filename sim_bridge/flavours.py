"""What the emulated PX4 and ArduPilot Copter put on the wire differently: ids, modes, results, magic numbers.

Facts and where they come from:

- HEARTBEAT ``autopilot``: PX4 = MAV_AUTOPILOT_PX4 (12), ArduPilot = MAV_AUTOPILOT_ARDUPILOTMEGA (3); ``type``
  MAV_TYPE_QUADROTOR for both.
- PX4 ``custom_mode`` = ``main << 16 | sub << 24`` (``px4_custom_mode.h``: a union of a u16 reserved, u8 main,
  u8 sub); ``mavutil.interpret_px4_mode`` decodes it. ``base_mode`` (PX4 ``get_mavlink_navigation_mode``):
  CUSTOM_MODE_ENABLED, SAFETY_ARMED when armed, and AUTO | GUIDED | STABILIZE in the auto and offboard modes.
  DO_SET_MODE: ``param1`` must have MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ``param2`` = main, ``param3`` = sub
  (Commander ``VEHICLE_CMD_DO_SET_MODE``); a refused change is TEMPORARILY_REJECTED, as is a refused arm.
- ArduPilot Copter ``custom_mode`` = the mode number (STABILIZE 0, ALT_HOLD 2, LAND 9, GUIDED_NOGPS 20, ...);
  ``base_mode`` (``GCS_MAVLINK_Copter::base_mode``): CUSTOM_MODE_ENABLED | STABILIZE_ENABLED | MANUAL_INPUT_ENABLED,
  plus SAFETY_ARMED. DO_SET_MODE ``param2`` = mode number; a refused change or arm is FAILED.
- Force magic numbers (COMPONENT_ARM_DISARM ``param2``): PX4 21196 for both directions, but PX4's Commander calls
  ``arm(reason, cmd.from_external || !forced)``, so a *MAVLink* force-arm still runs the arming checks; only the
  forced disarm (in flight) takes effect. ArduPilot: ``magic_force_arm_value`` 2989 skips the pre-arm checks,
  ``magic_force_disarm_value`` 21196 allows disarming in flight (GCS.h).
- Integer parameters in PARAM_VALUE: PX4 bytewise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), ArduPilot C-cast
  (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST).

Only the modes this vehicle can fly are accepted (the rest is refused with the flavour's result): PX4 AUTO.LOITER
("Hold", the boot mode), AUTO.LAND, OFFBOARD; ArduPilot STABILIZE (boot mode), ALT_HOLD, LAND, GUIDED_NOGPS.
"""

from __future__ import annotations

from dataclasses import dataclass

from interfaces.mavlink import mavlink

__all__ = ["ModeDef", "Flavour", "PX4", "ARDUPILOT", "flavour_by_name", "BEHAVIOURS", "mode_refusal_text"]

BEHAVIOURS = ("offboard", "hold", "land", "manual")
"""What the emulated autopilot does in a mode: follow SET_ATTITUDE_TARGET; level and hold the climb rate at zero
(idle on the ground); level and descend to the ground, then disarm; pilot control without an RC (zero throttle)."""

_F = mavlink
_CUSTOM = _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_ARMED = _F.MAV_MODE_FLAG_SAFETY_ARMED


@dataclass(frozen=True, slots=True)
class ModeDef:
    key: str
    """Short stable name used in code, logs and STATUSTEXT ("HOLD", "LAND", "OFFBOARD", ...)."""
    behaviour: str
    custom_mode: int
    base_flags: int
    armable: bool = True

    def __post_init__(self) -> None:
        if self.behaviour not in BEHAVIOURS:
            raise ValueError(f"behaviour {self.behaviour!r} must be one of {BEHAVIOURS}")


def _px4_custom(main: int, sub: int = 0) -> int:
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


@dataclass(frozen=True, slots=True)
class Flavour:
    name: str
    autopilot: int
    modes: tuple[ModeDef, ...]
    boot_mode: str
    offboard_mode: str
    land_mode: str
    hold_mode: str
    mode_rejected: int
    arm_denied: int
    force_arm_magic: float | None
    """COMPONENT_ARM_DISARM param2 that skips the arming checks (None: no value does, over MAVLink)."""
    force_disarm_magic: float
    param_bytewise: bool
    hover_param: str
    offboard_timeout_param: str
    capabilities: int

    def mode(self, key: str) -> ModeDef:
        for m in self.modes:
            if m.key == key:
                return m
        raise KeyError(f"{self.name} has no mode {key!r}")

    def base_mode(self, mode: ModeDef, armed: bool) -> int:
        return _CUSTOM | mode.base_flags | (_ARMED if armed else 0)

    def decode_set_mode(self, base_mode: float, p2: float, p3: float) -> tuple[str | None, int]:
        """Mode key requested by DO_SET_MODE (or SET_MODE), or ``(None, result)`` when it cannot be honoured."""
        try:
            base = int(base_mode)
            main = int(p2)
            sub = int(p3)
        except (ValueError, OverflowError):
            return None, _F.MAV_RESULT_DENIED
        if not base & _CUSTOM:
            # Both flavours fly custom modes only here; PX4's base-mode-only mapping is not emulated.
            return None, self.mode_rejected if self is PX4 else _F.MAV_RESULT_UNSUPPORTED
        if self is PX4:
            for m in self.modes:
                cm_main = (m.custom_mode >> 16) & 0xFF
                cm_sub = (m.custom_mode >> 24) & 0xFF
                if main == cm_main and (sub == cm_sub or main == 6):
                    return m.key, _F.MAV_RESULT_ACCEPTED
            return None, self.mode_rejected
        for m in self.modes:
            if main == m.custom_mode:
                return m.key, _F.MAV_RESULT_ACCEPTED
        return None, self.mode_rejected

    def decode_custom_mode(self, custom_mode: int) -> tuple[str | None, int]:
        """Mode key of a SET_MODE message's ``custom_mode``."""
        if self is PX4:
            return self.decode_set_mode(_CUSTOM, (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
        return self.decode_set_mode(_CUSTOM, custom_mode, 0)


_PX4_AUTO_FLAGS = _F.MAV_MODE_FLAG_AUTO_ENABLED | _F.MAV_MODE_FLAG_GUIDED_ENABLED | _F.MAV_MODE_FLAG_STABILIZE_ENABLED

PX4 = Flavour(
    name="px4",
    autopilot=_F.MAV_AUTOPILOT_PX4,
    modes=(
        ModeDef("HOLD", "hold", _px4_custom(4, 3), _PX4_AUTO_FLAGS),  # AUTO.LOITER
        ModeDef("LAND", "land", _px4_custom(4, 6), _PX4_AUTO_FLAGS, armable=False),  # AUTO.LAND
        ModeDef("OFFBOARD", "offboard", _px4_custom(6, 0), _PX4_AUTO_FLAGS),
    ),
    boot_mode="HOLD",
    offboard_mode="OFFBOARD",
    land_mode="LAND",
    hold_mode="HOLD",
    mode_rejected=_F.MAV_RESULT_TEMPORARILY_REJECTED,
    arm_denied=_F.MAV_RESULT_TEMPORARILY_REJECTED,
    force_arm_magic=None,
    force_disarm_magic=21196.0,
    param_bytewise=True,
    hover_param="MPC_THR_HOVER",
    offboard_timeout_param="COM_OF_LOSS_T",
    capabilities=(
        _F.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | _F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | _F.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | _F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    ),
)

_AP_FLAGS = _F.MAV_MODE_FLAG_STABILIZE_ENABLED | _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED

ARDUPILOT = Flavour(
    name="ardupilot",
    autopilot=_F.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=(
        ModeDef("STABILIZE", "manual", 0, _AP_FLAGS),
        ModeDef("ALT_HOLD", "hold", 2, _AP_FLAGS),
        ModeDef("LAND", "land", 9, _AP_FLAGS, armable=False),
        ModeDef("GUIDED_NOGPS", "offboard", 20, _AP_FLAGS),
    ),
    boot_mode="STABILIZE",
    offboard_mode="GUIDED_NOGPS",
    land_mode="LAND",
    hold_mode="ALT_HOLD",
    mode_rejected=_F.MAV_RESULT_FAILED,
    arm_denied=_F.MAV_RESULT_FAILED,
    force_arm_magic=2989.0,
    force_disarm_magic=21196.0,
    param_bytewise=False,
    hover_param="MOT_THST_HOVER",
    offboard_timeout_param="GUID_TIMEOUT",
    capabilities=(
        _F.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | _F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | _F.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | _F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    ),
)

_BY_NAME = {PX4.name: PX4, ARDUPILOT.name: ARDUPILOT}

ARDUPILOT_POSITION_MODES = {3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 7: "CIRCLE", 16: "POSHOLD", 17: "BRAKE",
                            21: "SMARTRTL"}
"""ArduCopter modes whose ``requires_GPS()`` is true (``ArduCopter/mode.h``), by number, with ``Mode::name()``."""


def mode_refusal_text(flavour: Flavour, custom_mode: float) -> str | None:
    """The STATUSTEXT a refused mode change gets, where the real autopilot sends one: ArduCopter refuses a mode that
    needs a position estimate without one (``Copter::set_mode`` -> ``mode_change_failed``, ``ArduCopter/mode.cpp``:
    "Mode change to GUIDED failed: requires position"). This is how MAVSDK's ``offboard.start()`` (GUIDED, 4) ends
    on the ArduPilot flavour, which flies GUIDED_NOGPS."""
    if flavour is not ARDUPILOT:
        return None
    try:
        name = ARDUPILOT_POSITION_MODES.get(int(custom_mode))
    except (ValueError, OverflowError):
        return None
    return None if name is None else f"Mode change to {name} failed: requires position"


def flavour_by_name(name: str) -> Flavour:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"autopilot must be one of {', '.join(_BY_NAME)}, got {name!r}") from None
