"""Autopilot names and flight modes as both ends put them on the wire (HEARTBEAT, SET_MODE, DO_SET_MODE).

- Flavour names (the config's ``autopilot``) and their ``HEARTBEAT.autopilot``: ``"px4"`` = MAV_AUTOPILOT_PX4 (12),
  ``"ardupilot"`` = MAV_AUTOPILOT_ARDUPILOTMEGA (3).
- PX4: ``custom_mode = main << 16 | sub << 24`` (``src/modules/commander/px4_custom_mode.h``: a union of a u16
  reserved, a u8 main mode and a u8 sub mode; ``mavutil.interpret_px4_mode`` decodes it). DO_SET_MODE takes
  ``param2`` = main, ``param3`` = sub (Commander ``VEHICLE_CMD_DO_SET_MODE``). Main modes AUTO 4, OFFBOARD 6; AUTO
  sub modes LOITER 3 ("Hold"), LAND 6.
- ArduPilot Copter: ``custom_mode`` is the mode number (``ArduCopter/mode.h`` ``enum class Number``, as
  ``mavutil.mode_mapping_acm``); DO_SET_MODE ``param2`` = mode number (``GCS_MAVLINK::_set_mode_common``).
  STABILIZE 0, ALT_HOLD 2, LAND 9, GUIDED_NOGPS 20 (the mode that flies SET_ATTITUDE_TARGET without a position
  estimate).
- Both: a mode change by DO_SET_MODE / SET_MODE needs ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` in the base mode.
"""

from __future__ import annotations

from interfaces.mavlink import mavlink, mavutil

__all__ = [
    "PX4", "ARDUPILOT", "FLAVOURS", "AUTOPILOT_IDS", "CUSTOM_MODE_FLAG",
    "PX4_MAIN_MODE_AUTO", "PX4_MAIN_MODE_OFFBOARD", "PX4_SUB_MODE_AUTO_LOITER", "PX4_SUB_MODE_AUTO_LAND",
    "px4_custom_mode", "px4_main_mode", "px4_sub_mode",
    "AP_MODE_STABILIZE", "AP_MODE_ALT_HOLD", "AP_MODE_LAND", "AP_MODE_GUIDED_NOGPS", "AP_POSITION_MODES",
]

PX4 = "px4"
ARDUPILOT = "ardupilot"
FLAVOURS = (PX4, ARDUPILOT)
AUTOPILOT_IDS = {PX4: mavlink.MAV_AUTOPILOT_PX4, ARDUPILOT: mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}
"""``HEARTBEAT.autopilot`` of each flavour."""

CUSTOM_MODE_FLAG = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

PX4_MAIN_MODE_AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO  # 4
PX4_MAIN_MODE_OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD  # 6
PX4_SUB_MODE_AUTO_LOITER = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER  # 3
PX4_SUB_MODE_AUTO_LAND = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND  # 6


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT/SET_MODE ``custom_mode`` of a PX4 main/sub mode: ``main << 16 | sub << 24``."""
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


def px4_main_mode(custom_mode: int) -> int:
    """The main mode byte of a PX4 ``custom_mode``."""
    return (custom_mode >> 16) & 0xFF


def px4_sub_mode(custom_mode: int) -> int:
    """The sub mode byte of a PX4 ``custom_mode``."""
    return (custom_mode >> 24) & 0xFF


AP_MODE_STABILIZE = 0
AP_MODE_ALT_HOLD = 2
AP_MODE_LAND = 9
AP_MODE_GUIDED_NOGPS = 20

AP_POSITION_MODES = {3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 7: "CIRCLE", 16: "POSHOLD", 17: "BRAKE",
                     21: "SMARTRTL"}
"""ArduCopter modes whose ``requires_GPS()`` is true (``ArduCopter/mode.h``), by number, with ``Mode::name()``."""
