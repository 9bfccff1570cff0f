"""Replies to what ground stations and SDKs ask besides flying: PING, the mission protocol, MAVLink FTP (ArduPilot's
``@PARAM/param.pck``), SET_GPS_GLOBAL_ORIGIN (``sim_bridge.home``).

``GroundStationServices(vehicle).handlers`` maps message ids to handlers the vehicle registers; each sends its
replies through the vehicle's endpoint. The protocol rules live in ``sim_bridge.mission_protocol`` and
``sim_bridge.ftp_server``.

PING (PX4 ``src/modules/mavlink/mavlink_receiver.cpp`` ``MavlinkReceiver::handle_message_ping``): a request has
``target_system`` = ``target_component`` = 0 and is returned unchanged (``time_usec``, ``seq``) addressed to its
sender; a PING addressed to someone is not answered. ArduPilot's GCS_MAVLINK has no PING handler
(``libraries/GCS_MAVLink/GCS_Common.cpp`` ``handle_message``): silence.
"""

from __future__ import annotations

from interfaces.frames import ned_from_planar
from interfaces.mavlink import mavlink
from sim_bridge.ftp_server import FtpServer
from sim_bridge.mission_protocol import MissionProtocol
from sim_bridge.param_pack import param_pack

__all__ = ["GroundStationServices"]

M = mavlink


class GroundStationServices:
    def __init__(self, vehicle) -> None:
        self._v = vehicle
        enc = vehicle.endpoint.encoder
        self._enc = enc
        self.counters = {"pings": 0, "mission": 0, "ftp": 0}
        self.mission = MissionProtocol(vehicle.flavour.name, enc)
        files = {}
        if vehicle.flavour.name == "ardupilot":
            files["@PARAM/param.pck"] = self._param_pck
        self.ftp = FtpServer(enc, files)
        self.handlers = {mid: self._mission_handler(h) for mid, h in self.mission.handlers.items()}
        self.handlers[M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL] = self._on_ftp
        self.handlers[M.MAVLINK_MSG_ID_SET_GPS_GLOBAL_ORIGIN] = self._on_set_origin
        if vehicle.flavour.name == "px4":
            self.handlers[M.MAVLINK_MSG_ID_PING] = self._on_ping

    def _param_pck(self, query: str) -> bytes:
        return param_pack(self._v.params, with_defaults="withdefaults=1" in query.split("&"))

    def _send(self, replies: list) -> None:
        ep = self._v.endpoint
        for r in replies:
            ep.send(r)

    def _mission_handler(self, handler):
        def on_message(m) -> None:
            if self._v.for_us(m):
                self.counters["mission"] += 1
                self._send(handler(m))

        return on_message

    def _on_ftp(self, m) -> None:
        if m.target_system in (0, self._v.sysid) and m.target_component in (0, self._v.compid):
            self.counters["ftp"] += 1
            self._send(self.ftp.handle(m))

    def _on_set_origin(self, m) -> None:
        """SET_GPS_GLOBAL_ORIGIN (``sim_bridge.home``): the EKF origin, then home while disarmed."""
        v = self._v
        if m.target_system not in (0, v.sysid):
            return
        if not v.home.set_origin(m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3):
            return
        if v.flavour.name == "ardupilot":
            self._send([self._enc.gps_global_origin_encode(m.latitude, m.longitude, m.altitude, v.sim.t_ns // 1000)])
        self.home_update()

    def home_update(self, *, arming: bool = False) -> None:
        """Set home at the current position where the autopilot does; ArduPilot then sends HOME_POSITION."""
        v = self._v
        sim = v.sim
        view = sim.telemetry_view()
        n, e, d = ned_from_planar(view.x, 0.0, view.z, sim.psi_line)
        if v.home.update(n, e, d, armed=v.autopilot.armed, arming=arming) and v.flavour.name == "ardupilot":
            self._send([v.messages.builders[M.MAVLINK_MSG_ID_HOME_POSITION]()])

    def _on_ping(self, m) -> None:
        if m.target_system == 0 and m.target_component == 0:
            self.counters["pings"] += 1
            self._send([self._enc.ping_encode(m.time_usec, m.seq, m.get_srcSystem(), m.get_srcComponent())])
