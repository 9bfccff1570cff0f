"""What the emulated PX4 and ArduPilot Copter put on the wire differently: ids, modes, results, magic numbers.

The facts both ends share live in ``interfaces`` (one copy): ``autopilot_modes`` (names, HEARTBEAT ids, PX4
``custom_mode = main << 16 | sub << 24``, ArduCopter mode numbers), ``force_arm`` (the COMPONENT_ARM_DISARM magic
numbers, and that PX4's force-arm over MAVLink still runs the checks), ``param_encoding`` (integer parameters PX4
bytewise, ArduPilot C-cast), ``autopilot_params`` (hover thrust, offboard timeout). This module adds what only the
vehicle needs:

- ``base_mode``: PX4 (``get_mavlink_navigation_mode``) CUSTOM_MODE_ENABLED, SAFETY_ARMED when armed, and AUTO |
  GUIDED | STABILIZE in the auto and offboard modes; ArduPilot (``GCS_MAVLINK_Copter::base_mode``)
  CUSTOM_MODE_ENABLED | STABILIZE_ENABLED | MANUAL_INPUT_ENABLED, plus SAFETY_ARMED.
- DO_SET_MODE: ``param1`` must have MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; PX4 ``param2`` = main, ``param3`` = sub
  (Commander ``VEHICLE_CMD_DO_SET_MODE``), a refused change is TEMPORARILY_REJECTED, as is a refused arm; ArduPilot
  ``param2`` = mode number, a refused change or arm is FAILED.
- Capabilities (AUTOPILOT_VERSION): MAVLink 2, the flavour's parameter encoding, SET_ATTITUDE_TARGET, COMMAND_INT.

Only the modes this vehicle can fly are accepted (the rest is refused with the flavour's result): PX4 AUTO.LOITER
("Hold", the boot mode), AUTO.LAND, OFFBOARD; ArduPilot STABILIZE (boot mode), ALT_HOLD, LAND, GUIDED_NOGPS.
"""

from __future__ import annotations

from dataclasses import dataclass

from interfaces import autopilot_modes as am
from interfaces import force_arm
from interfaces.autopilot_params import HOVER_THRUST_PARAM, OFFBOARD_TIMEOUT_PARAM
from interfaces.mavlink import mavlink
from interfaces.param_encoding import uses_bytewise_params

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
                cm_main = am.px4_main_mode(m.custom_mode)
                cm_sub = am.px4_sub_mode(m.custom_mode)
                if main == cm_main and (sub == cm_sub or main == am.PX4_MAIN_MODE_OFFBOARD):
                    return m.key, _F.MAV_RESULT_ACCEPTED
            return None, self.mode_rejected
        for m in self.modes:
            if main == m.custom_mode:
                return m.key, _F.MAV_RESULT_ACCEPTED
        return None, self.mode_rejected

    def decode_custom_mode(self, custom_mode: int) -> tuple[str | None, int]:
        """Mode key of a SET_MODE message's ``custom_mode``."""
        if self is PX4:
            return self.decode_set_mode(_CUSTOM, am.px4_main_mode(custom_mode), am.px4_sub_mode(custom_mode))
        return self.decode_set_mode(_CUSTOM, custom_mode, 0)


def _force_arm_magic(name: str) -> float | None:
    return force_arm.force_magic(name, arm=True) if force_arm.force_arm_skips_checks(name) else None


_PX4_AUTO_FLAGS = _F.MAV_MODE_FLAG_AUTO_ENABLED | _F.MAV_MODE_FLAG_GUIDED_ENABLED | _F.MAV_MODE_FLAG_STABILIZE_ENABLED

PX4 = Flavour(
    name=am.PX4,
    autopilot=am.AUTOPILOT_IDS[am.PX4],
    modes=(
        ModeDef("HOLD", "hold", am.px4_custom_mode(am.PX4_MAIN_MODE_AUTO, am.PX4_SUB_MODE_AUTO_LOITER),
                _PX4_AUTO_FLAGS),
        ModeDef("LAND", "land", am.px4_custom_mode(am.PX4_MAIN_MODE_AUTO, am.PX4_SUB_MODE_AUTO_LAND),
                _PX4_AUTO_FLAGS, armable=False),
        ModeDef("OFFBOARD", "offboard", am.px4_custom_mode(am.PX4_MAIN_MODE_OFFBOARD), _PX4_AUTO_FLAGS),
    ),
    boot_mode="HOLD",
    offboard_mode="OFFBOARD",
    land_mode="LAND",
    hold_mode="HOLD",
    mode_rejected=_F.MAV_RESULT_TEMPORARILY_REJECTED,
    arm_denied=_F.MAV_RESULT_TEMPORARILY_REJECTED,
    force_arm_magic=_force_arm_magic(am.PX4),
    force_disarm_magic=force_arm.force_magic(am.PX4, arm=False),
    param_bytewise=uses_bytewise_params(am.PX4),
    hover_param=HOVER_THRUST_PARAM[am.PX4],
    offboard_timeout_param=OFFBOARD_TIMEOUT_PARAM[am.PX4],
    capabilities=(
        _F.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | _F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | _F.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | _F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    ),
)

_AP_FLAGS = _F.MAV_MODE_FLAG_STABILIZE_ENABLED | _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED

ARDUPILOT = Flavour(
    name=am.ARDUPILOT,
    autopilot=am.AUTOPILOT_IDS[am.ARDUPILOT],
    modes=(
        ModeDef("STABILIZE", "manual", am.AP_MODE_STABILIZE, _AP_FLAGS),
        ModeDef("ALT_HOLD", "hold", am.AP_MODE_ALT_HOLD, _AP_FLAGS),
        ModeDef("LAND", "land", am.AP_MODE_LAND, _AP_FLAGS, armable=False),
        ModeDef("GUIDED_NOGPS", "offboard", am.AP_MODE_GUIDED_NOGPS, _AP_FLAGS),
    ),
    boot_mode="STABILIZE",
    offboard_mode="GUIDED_NOGPS",
    land_mode="LAND",
    hold_mode="ALT_HOLD",
    mode_rejected=_F.MAV_RESULT_FAILED,
    arm_denied=_F.MAV_RESULT_FAILED,
    force_arm_magic=_force_arm_magic(am.ARDUPILOT),
    force_disarm_magic=force_arm.force_magic(am.ARDUPILOT, arm=False),
    param_bytewise=uses_bytewise_params(am.ARDUPILOT),
    hover_param=HOVER_THRUST_PARAM[am.ARDUPILOT],
    offboard_timeout_param=OFFBOARD_TIMEOUT_PARAM[am.ARDUPILOT],
    capabilities=(
        _F.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | _F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | _F.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | _F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    ),
)

_BY_NAME = {PX4.name: PX4, ARDUPILOT.name: ARDUPILOT}


def mode_refusal_text(flavour: Flavour, custom_mode: float) -> str | None:
    """The STATUSTEXT a refused mode change gets, where the real autopilot sends one: ArduCopter refuses a mode that
    needs a position estimate without one (``Copter::set_mode`` -> ``mode_change_failed``, ``ArduCopter/mode.cpp``:
    "Mode change to GUIDED failed: requires position"). This is how MAVSDK's ``offboard.start()`` (GUIDED, 4) ends
    on the ArduPilot flavour, which flies GUIDED_NOGPS."""
    if flavour is not ARDUPILOT:
        return None
    try:
        name = am.AP_POSITION_MODES.get(int(custom_mode))
    except (ValueError, OverflowError):
        return None
    return None if name is None else f"Mode change to {name} failed: requires position"


def flavour_by_name(name: str) -> Flavour:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"autopilot must be one of {', '.join(_BY_NAME)}, got {name!r}") from None
