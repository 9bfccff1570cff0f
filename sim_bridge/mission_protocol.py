"""The mission protocol as an autopilot with nothing planned answers it: lists, reads, clears, empty uploads.

This vehicle flies no missions, fences or rally points; what a ground station asks is answered as the real
autopilot answers on a fresh boot, so ``wp list`` / ``fence list`` / ``rally list`` (MAVProxy) and
``mission_raw.download_mission`` (MAVSDK) return at once instead of timing out:

- MISSION_REQUEST_LIST -> MISSION_COUNT for its ``mission_type``. PX4 (``src/modules/mavlink/mavlink_mission.cpp``
  ``MavlinkMissionManager::handle_mission_request_list``): the stored count, 0 for every type on a fresh vehicle.
  ArduPilot (``libraries/GCS_MAVLink/MissionItemProtocol.cpp`` ``handle_mission_request_list`` with
  ``MissionItemProtocol_Waypoints::item_count`` = ``AP_Mission::num_commands()``): the mission always holds the
  home location at seq 0, so its count is 1; fence (``MissionItemProtocol_Fence``) and rally 0.
- MISSION_REQUEST_INT / MISSION_REQUEST for an existing seq -> MISSION_ITEM_INT / MISSION_ITEM (ArduPilot's home:
  MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, all zero while no home is set); any other seq -> MISSION_ACK
  MAV_MISSION_INVALID_SEQUENCE.
- MISSION_CLEAR_ALL -> MISSION_ACK ACCEPTED (nothing to clear); MISSION_COUNT 0 (an empty upload) -> MISSION_ACK
  ACCEPTED. A non-empty upload is refused with MISSION_ACK MAV_MISSION_DENIED (a deliberate departure: the real
  autopilots store it; this vehicle could not fly it).
"""

from __future__ import annotations

from interfaces.mavlink import mavlink

__all__ = ["MissionProtocol"]

M = mavlink
_TYPES = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY)


class MissionProtocol:
    """Mission-protocol replies of one flavour; ``handlers`` maps message ids to methods ``(m) -> [replies]``."""

    def __init__(self, flavour: str, encoder) -> None:
        self.flavour = flavour
        self._enc = encoder
        self.handlers = {
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self.request_list,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self.request_item,
            M.MAVLINK_MSG_ID_MISSION_REQUEST: self.request_item,
            M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self.clear_all,
            M.MAVLINK_MSG_ID_MISSION_COUNT: self.upload,
        }

    def count(self, mission_type: int) -> int:
        if self.flavour == "ardupilot" and mission_type == M.MAV_MISSION_TYPE_MISSION:
            return 1  # home at seq 0
        return 0

    def _ack(self, m, result: int):
        return self._enc.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), result, m.mission_type)

    def request_list(self, m) -> list:
        if m.mission_type not in _TYPES:
            return [self._ack(m, M.MAV_MISSION_UNSUPPORTED)]
        return [self._enc.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(), self.count(m.mission_type),
                                               m.mission_type)]

    def request_item(self, m) -> list:
        if m.mission_type not in _TYPES or not 0 <= m.seq < self.count(m.mission_type):
            return [self._ack(m, M.MAV_MISSION_INVALID_SEQUENCE)]
        # ArduPilot's home item (no home set: zeros), as MissionItemProtocol_Waypoints::get_item sends it
        args = (m.get_srcSystem(), m.get_srcComponent(), m.seq, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                0.0, 0.0, 0.0, 0.0)
        if m.get_msgId() == M.MAVLINK_MSG_ID_MISSION_REQUEST_INT:
            return [self._enc.mission_item_int_encode(*args, 0, 0, 0.0, m.mission_type)]
        return [self._enc.mission_item_encode(*args, 0.0, 0.0, 0.0, m.mission_type)]

    def clear_all(self, m) -> list:
        known = m.mission_type in _TYPES or m.mission_type == M.MAV_MISSION_TYPE_ALL
        return [self._ack(m, M.MAV_MISSION_ACCEPTED if known else M.MAV_MISSION_UNSUPPORTED)]

    def upload(self, m) -> list:
        if m.mission_type not in _TYPES:
            return [self._ack(m, M.MAV_MISSION_UNSUPPORTED)]
        return [self._ack(m, M.MAV_MISSION_ACCEPTED if m.count == 0 else M.MAV_MISSION_DENIED)]
