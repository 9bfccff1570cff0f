"""What the simulated vehicle sends besides replies: telemetry streams when due and STATUSTEXT of autopilot events.

``Downlink(vehicle)``: ``send_stream(mid)`` builds one stream's message (``sim_bridge.telemetry_messages``) and sends
it; ``flush_events()`` drains the autopilot's events (replaced by a reboot: always read through the vehicle) into
the log and into STATUSTEXT, chunked as the flavour does (``sim_bridge.statustext``).
"""

from __future__ import annotations

import logging

from interfaces.mavlink import mavlink
from sim_bridge.statustext import StatustextChunker

__all__ = ["Downlink"]

log = logging.getLogger("sim_bridge.vehicle")
M = mavlink


class Downlink:
    def __init__(self, vehicle) -> None:
        self._v = vehicle
        self._enc = vehicle.endpoint.encoder
        self._builders = vehicle.messages.builders
        self._texts = StatustextChunker(vehicle.flavour.name)

    def send_stream(self, mid: int) -> None:
        msg = self._builders[mid]()
        if msg is not None:  # a stream with nothing to say (HOME_POSITION without a home, ...)
            self._v.endpoint.send(msg)

    def flush_events(self) -> None:
        ap = self._v.autopilot
        events = ap.events
        ap.events = []
        for severity, text in events:
            if severity is None:
                log.info("%s", text)
                continue
            log.log(logging.WARNING if severity <= M.MAV_SEVERITY_WARNING else logging.INFO, "STATUSTEXT: %s", text)
            self.statustext(severity, text)

    def statustext(self, severity: int, text: str) -> None:
        v = self._v
        v.counters["statustext"] += 1
        for msg in self._texts.messages(self._enc, severity, text):
            v.endpoint.send(msg)
