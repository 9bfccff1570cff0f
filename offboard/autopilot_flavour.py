"""What differs between PX4 and ArduPilot on the wire, as the offboard side reads and writes it (no I/O).

Used by ``offboard.mavlink_link``. The wire facts themselves live in ``interfaces`` (one copy, shared with the
simulated vehicle) and are re-exported here under the names the offboard code has always used:

- ``interfaces.autopilot_modes``: flavour names, PX4 ``custom_mode = main << 16 | sub << 24``, ArduCopter mode
  numbers;
- ``interfaces.force_arm``: COMPONENT_ARM_DISARM force values (PX4 21196; ArduPilot 2989 to arm, 21196 to disarm);
- ``interfaces.param_encoding``: integer parameters bytewise (PX4) or C-cast (ArduPilot);
- ``interfaces.autopilot_params``: the hover thrust parameter, ArduPilot's ``GUID_OPTIONS`` bit 3.

What is the offboard side's own: the flavour from ``HEARTBEAT.autopilot`` (``"unknown"`` for anything else), the
mode name and "in offboard" of a heartbeat (PX4 main mode 6 OFFBOARD, ArduPilot 20 GUIDED_NOGPS, decoded by
``mavutil``), and the DO_SET_MODE parameters (``param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``) that enter OFFBOARD /
GUIDED_NOGPS or the autopilot's own landing mode.
"""

from __future__ import annotations

from interfaces.autopilot_modes import (
    AP_MODE_GUIDED_NOGPS,
    AP_MODE_LAND,
    ARDUPILOT,
    AUTOPILOT_IDS,
    FLAVOURS,
    PX4,
    PX4_MAIN_MODE_AUTO,
    PX4_MAIN_MODE_OFFBOARD,
    PX4_SUB_MODE_AUTO_LAND,
    px4_custom_mode,
    px4_main_mode,
)
from interfaces.autopilot_params import AP_GUID_OPTIONS, AP_GUID_OPTIONS_THRUST_AS_THRUST, HOVER_THRUST_PARAM
from interfaces.force_arm import AP_FORCE_ARM_MAGIC, AP_FORCE_DISARM_MAGIC, PX4_FORCE_MAGIC, force_magic
from interfaces.mavlink import mavlink, mavutil
from interfaces.param_encoding import (
    decode_param_value,
    encode_param_value,
    is_integer_param_type,
    uses_bytewise_params,
)

__all__ = [
    "PX4", "ARDUPILOT", "UNKNOWN", "FLAVOURS",
    "PX4_MAIN_MODE_AUTO", "PX4_MAIN_MODE_OFFBOARD", "PX4_SUB_MODE_AUTO_LAND", "AP_MODE_LAND", "AP_MODE_GUIDED_NOGPS",
    "PX4_FORCE_MAGIC", "AP_FORCE_ARM_MAGIC", "AP_FORCE_DISARM_MAGIC",
    "HOVER_THRUST_PARAM", "AP_GUID_OPTIONS", "AP_GUID_OPTIONS_THRUST_AS_THRUST", "LANDED_STATE_NAMES",
    "detect_flavour", "px4_custom_mode", "decode_mode", "offboard_mode_params", "land_mode_params", "force_magic",
    "uses_bytewise_params", "is_integer_param_type", "decode_param_value", "encode_param_value",
]

UNKNOWN = "unknown"

LANDED_STATE_NAMES = {
    mavlink.MAV_LANDED_STATE_UNDEFINED: "UNDEFINED",
    mavlink.MAV_LANDED_STATE_ON_GROUND: "ON_GROUND",
    mavlink.MAV_LANDED_STATE_IN_AIR: "IN_AIR",
    mavlink.MAV_LANDED_STATE_TAKEOFF: "TAKEOFF",
    mavlink.MAV_LANDED_STATE_LANDING: "LANDING",
}

_BY_AUTOPILOT_ID = {mav_id: name for name, mav_id in AUTOPILOT_IDS.items()}


def detect_flavour(autopilot: int) -> str:
    """``"px4"``, ``"ardupilot"`` or ``"unknown"`` from ``HEARTBEAT.autopilot``."""
    return _BY_AUTOPILOT_ID.get(autopilot, UNKNOWN)


def decode_mode(flavour: str, base_mode: int, custom_mode: int, vehicle_type: int | None = None) -> tuple[str, bool]:
    """``(mode name, in_offboard)`` of a heartbeat.

    ``in_offboard`` is True in the mode that accepts our SET_ATTITUDE_TARGET stream: PX4 OFFBOARD, ArduPilot
    GUIDED_NOGPS.
    """
    if flavour == PX4:
        name = mavutil.interpret_px4_mode(base_mode, custom_mode)
        return name, px4_main_mode(custom_mode) == PX4_MAIN_MODE_OFFBOARD
    if flavour == ARDUPILOT:
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return f"Mode(0x{base_mode:02x})", False
        mapping = None
        if vehicle_type is not None:
            mapping = mavutil.mode_mapping_bynumber(vehicle_type)
        if mapping is None:
            mapping = mavutil.mode_mapping_acm
        name = mapping.get(custom_mode, f"Mode({custom_mode})")
        return name, custom_mode == AP_MODE_GUIDED_NOGPS
    return f"Mode({custom_mode})", False


def offboard_mode_params(flavour: str) -> tuple[float, float, float]:
    """DO_SET_MODE (param1, param2, param3) that enters OFFBOARD (PX4) / GUIDED_NOGPS (ArduPilot)."""
    flag = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if flavour == PX4:
        return flag, float(PX4_MAIN_MODE_OFFBOARD), 0.0
    if flavour == ARDUPILOT:
        return flag, float(AP_MODE_GUIDED_NOGPS), 0.0
    raise ValueError(f"flavour must be one of {FLAVOURS}, got {flavour!r}")


def land_mode_params(flavour: str) -> tuple[float, float, float]:
    """DO_SET_MODE (param1, param2, param3) that enters the autopilot's own landing mode (PX4 AUTO.LAND, AP LAND)."""
    flag = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if flavour == PX4:
        return flag, float(PX4_MAIN_MODE_AUTO), float(PX4_SUB_MODE_AUTO_LAND)
    if flavour == ARDUPILOT:
        return flag, float(AP_MODE_LAND), 0.0
    raise ValueError(f"flavour must be one of {FLAVOURS}, got {flavour!r}")
