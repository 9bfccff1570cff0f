"""Global origin and home: indoors under mocap neither autopilot has one until a client sets the global origin.

- No origin (the default): no global position, no home. PX4's HOME_POSITION and GLOBAL_POSITION_INT streams send
  nothing (``src/modules/mavlink/streams/HOME_POSITION.hpp`` needs ``valid_hpos``, ``GLOBAL_POSITION_INT.hpp`` a
  global position) and REQUEST_MESSAGE(HOME_POSITION) is DENIED (the stream sent nothing,
  ``mavlink_receiver.cpp``); ArduPilot ACCEPTS the request and sends nothing (``GCS_Common.cpp``
  ``handle_command_request_message`` queues MSG_HOME, ``send_home_position`` returns while ``!home_is_set()``) and
  sends GLOBAL_POSITION_INT with a zero location.
- SET_GPS_GLOBAL_ORIGIN (what MAVROS / a mocap bridge sends indoors): PX4's EKF2 takes it as its origin when it has
  none (``EKF2::UpdateCommand`` via ``VEHICLE_CMD_SET_GPS_GLOBAL_ORIGIN``), ArduPilot's EKF too
  (``GCS_MAVLINK::handle_set_gps_global_origin`` -> ``AP_AHRS::set_origin``), which then sends GPS_GLOBAL_ORIGIN.
  With an origin there is a global position (origin + the local NED position on a flat earth) and home is set at
  the current position while disarmed (PX4 ``src/modules/commander/HomePosition.cpp`` ``HomePosition::update``;
  ArduCopter ``Copter::update_home_from_EKF`` -> ``set_home_to_current_location``) and again at arming (both),
  ArduPilot then sending HOME_POSITION at once (``send_home_all``).
"""

from __future__ import annotations

import math

__all__ = ["HomeState"]

_R_EARTH_M = 6_378_137.0


class HomeState:
    def __init__(self, gps_location: tuple[float, float, float] | None = None,
                 boot_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """``gps_location`` (``[sim] gps_location``): a GPS fix from boot, so the origin and home are set at once at
        the boot position ``boot_ned`` (PX4 EKF2 takes the origin from the first good GPS fix,
        ``src/modules/ekf2/EKF/gps_control.cpp``; Commander then sets home, ``HomePosition.cpp``)."""
        self.origin: tuple[float, float, float] | None = None
        """(lat [deg], lon [deg], alt AMSL [m])."""
        self.home: tuple[float, float, float, float, float, float] | None = None
        """(lat [deg], lon [deg], alt [m], north, east, down [m])."""
        if gps_location is not None:
            lat, lon, alt = gps_location
            n, e, d = boot_ned
            self.set_origin(lat - math.degrees(n / _R_EARTH_M),
                            lon - math.degrees(e / (_R_EARTH_M * math.cos(math.radians(lat)))), alt + d)
            self.update(n, e, d, armed=False)

    def set_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """A SET_GPS_GLOBAL_ORIGIN; ``False`` (ignored) if one is already set or the values are not a location."""
        if self.origin is not None:
            return False
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg) and math.isfinite(alt_m)):
            return False
        if abs(lat_deg) > 90 or abs(lon_deg) > 180:
            return False
        self.origin = (lat_deg, lon_deg, alt_m)
        return True

    def global_position(self, n: float, e: float, d: float) -> tuple[float, float, float] | None:
        """(lat, lon, alt AMSL) of a local NED position, ``None`` without an origin."""
        if self.origin is None:
            return None
        lat0, lon0, alt0 = self.origin
        lat = lat0 + math.degrees(n / _R_EARTH_M)
        lon = lon0 + math.degrees(e / (_R_EARTH_M * math.cos(math.radians(lat0))))
        return lat, lon, alt0 - d

    def update(self, n: float, e: float, d: float, *, armed: bool, arming: bool = False) -> bool:
        """Set home at the current position where the autopilots do (disarmed without a home, or arming);
        returns whether it was set now."""
        if self.origin is None or not (arming or (not armed and self.home is None)):
            return False
        lat, lon, alt = self.global_position(n, e, d)
        self.home = (lat, lon, alt, n, e, d)
        return True
