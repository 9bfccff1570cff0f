"""Telemetry ground stations and SDKs ask for besides the flight streams: BATTERY_STATUS, VFR_HUD, ALTITUDE,
GLOBAL_POSITION_INT, EKF_STATUS_REPORT (builders registered by ``sim_bridge.telemetry_messages``).

Which flavour has which (``FLAVOUR_ONLY``), as the real autopilots do indoors without GPS:

- BATTERY_STATUS, VFR_HUD: both (PX4 ``src/modules/mavlink/streams/BATTERY_STATUS.hpp``, ``VFR_HUD.hpp``; ArduPilot
  ``GCS_MAVLINK::send_battery_status`` in the EXTRA3 group, ``send_vfr_hud`` in EXTRA2).
- ALTITUDE: PX4 only (``streams/ALTITUDE.hpp``, in the onboard list at 10 Hz); ArduPilot has no ap_message for it, so
  SET_MESSAGE_INTERVAL is DENIED ("No ap_message for mavlink id", ``GCS_Common.cpp`` ``set_message_interval``).
- GLOBAL_POSITION_INT: ArduPilot sends it in the POSITION group whatever the position estimate
  (``GCS_MAVLINK::send_global_position_int``: the location stays zero without an origin, ``relative_alt`` and the
  velocities are the EKF's); PX4's stream (50 Hz on the onboard link) sends only while a global position is valid
  (``GLOBAL_POSITION_INT.hpp``), i.e. indoors only once a client set the global origin (``sim_bridge.home``).
- HOME_POSITION: both, once home is set (``sim_bridge.home``); PX4 streams it at 0.5 Hz on the onboard link.
- EKF_STATUS_REPORT: ArduPilot only (``AP_NavEKF3_Outputs.cpp`` ``NavEKF3_core::send_status_report``, EXTRA3
  group): attitude, vertical velocity and position valid, constant-position mode (no horizontal aiding, as in
  GUIDED_NOGPS); MAVSDK asks for it with ``set_rate_health`` on ArduPilot.

Values: VFR_HUD airspeed = groundspeed (no airspeed sensor; PX4 sends the groundspeed then), heading [deg, 0..360),
throttle [%] = the collective thrust command, alt = climb = the estimate's (up); BATTERY_STATUS one battery, its
cells' voltages (``sim_bridge.sensors.Battery``), current [cA], consumed [mAh], remaining [%].
"""

from __future__ import annotations

import math

from interfaces.frames import ned_from_planar
from interfaces.mavlink import mavlink

__all__ = ["ExtraTelemetry", "FLAVOUR_ONLY", "EXTRA_STREAM_IDS"]

M = mavlink
ID_BATTERY_STATUS = M.MAVLINK_MSG_ID_BATTERY_STATUS
ID_VFR_HUD = M.MAVLINK_MSG_ID_VFR_HUD
ID_ALTITUDE = M.MAVLINK_MSG_ID_ALTITUDE
ID_GLOBAL_POSITION_INT = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
ID_EKF_STATUS_REPORT = M.MAVLINK_MSG_ID_EKF_STATUS_REPORT
ID_HOME_POSITION = M.MAVLINK_MSG_ID_HOME_POSITION

EXTRA_STREAM_IDS = {
    "battery_status_hz": (ID_BATTERY_STATUS, "BATTERY_STATUS"),
    "vfr_hud_hz": (ID_VFR_HUD, "VFR_HUD"),
    "altitude_hz": (ID_ALTITUDE, "ALTITUDE"),
    "global_position_int_hz": (ID_GLOBAL_POSITION_INT, "GLOBAL_POSITION_INT"),
    "ekf_status_report_hz": (ID_EKF_STATUS_REPORT, "EKF_STATUS_REPORT"),
    "home_position_hz": (ID_HOME_POSITION, "HOME_POSITION"),
}
FLAVOUR_ONLY = {ID_ALTITUDE: "px4", ID_EKF_STATUS_REPORT: "ardupilot"}
"""Streams only one flavour has; the other DENIES SET_MESSAGE_INTERVAL and REQUEST_MESSAGE for them."""

_EKF_FLAGS = M.EKF_ATTITUDE | M.EKF_VELOCITY_VERT | M.EKF_POS_VERT_ABS | M.EKF_CONST_POS_MODE


class ExtraTelemetry:
    def __init__(self, vehicle) -> None:
        self._v = vehicle
        self._enc = vehicle.endpoint.encoder
        self.builders = {
            ID_BATTERY_STATUS: self.battery_status,
            ID_VFR_HUD: self.vfr_hud,
            ID_ALTITUDE: self.altitude,
            ID_GLOBAL_POSITION_INT: self.global_position_int,
            ID_EKF_STATUS_REPORT: self.ekf_status_report,
            ID_HOME_POSITION: self.home_position,
        }

    def _t_ms(self) -> int:
        return (self._v.sim.t_ns // 1_000_000) & 0xFFFFFFFF

    def _heading(self, v) -> float:
        return math.remainder(self._v.sim.psi_line + v.yaw_off, math.tau)

    def battery_status(self):
        b = self._v.sim.battery
        cells = b._p.cells
        cell_mv = min(65534, int(b.voltage_v / cells * 1000))
        volts = [cell_mv] * min(cells, 10) + [65535] * (10 - min(cells, 10))
        return self._enc.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, volts, int(b.current_a * 100),
            int(b.consumed_mah), -1, int(round(b.remaining * 100)),
        )

    def vfr_hud(self):
        sim = self._v.sim
        v = sim.telemetry_view()
        speed = abs(v.xd)
        heading = round(math.degrees(self._heading(v))) % 360
        return self._enc.vfr_hud_encode(speed, speed, heading, int(round(sim.thrust_cmd * 100)), v.z, v.zd)

    def altitude(self):
        v = self._v.sim.telemetry_view()
        nan = float("nan")
        return self._enc.altitude_encode(self._v.sim.t_ns // 1000, v.z, v.z, v.z, v.z, nan, nan)

    def global_position_int(self):
        sim = self._v.sim
        v = sim.telemetry_view()
        n, e, d = ned_from_planar(v.x, 0.0, v.z, sim.psi_line)
        pos = self._v.home.global_position(n, e, d)
        if pos is None and self._v.flavour.name == "px4":
            return None  # PX4: no global position, nothing sent
        lat, lon, alt = pos if pos is not None else (0.0, 0.0, 0.0)
        home = self._v.home.home
        rel = -(d - home[5]) if home is not None else -d
        vn, ve, vd = ned_from_planar(v.xd, 0.0, v.zd, sim.psi_line)
        hdg = round(math.degrees(self._heading(v)) * 100) % 36000
        return self._enc.global_position_int_encode(
            self._t_ms(), round(lat * 1e7), round(lon * 1e7), round(alt * 1000), round(rel * 1000), int(vn * 100),
            int(ve * 100), int(vd * 100), hdg,
        )

    def home_position(self):
        home = self._v.home.home
        if home is None:
            return None
        lat, lon, alt, n, e, d = home
        return self._enc.home_position_encode(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            self._v.sim.t_ns // 1000,
        )

    def ekf_status_report(self):
        return self._enc.ekf_status_report_encode(_EKF_FLAGS, 0.01, 0.0, 0.01, 0.01, 0.0, 0.0)
