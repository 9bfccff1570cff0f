"""The link's TIMESYNC: answer the vehicle's requests at once, and estimate offset and RTT from our own.

A request (``tc1 == 0``) addressed to us or broadcast is answered with ``tc1`` = our wire clock (``time.time_ns``:
the CLOCK_REALTIME of mocap ``t_capture_ns``), so PX4 can map the vision ``time_usec`` we forward onto its own
clock; one addressed to another system or component is counted in ``wrong_target``. An answer to our own request
(``request()``; periodic when the link has ``timesync_period_s``) gives ``rtt_s`` and ``offset_ns`` (vehicle clock -
our wire clock), which the snapshot shows. Runs on the reader thread, outside the telemetry lock.
"""

from __future__ import annotations

from collections.abc import Callable

from interfaces.mavlink import mavlink
from offboard.link_types import LinkError


class Timesync:
    """``link.timesync``; ``send`` is the link's ``send_message``, ``lock`` the telemetry lock (the snapshot reads
    ``rtt_s`` / ``offset_ns`` under it)."""

    def __init__(self, send: Callable[[object], int], wire_clock_ns: Callable[[], int], counters, lock, *,
                 source_system: int, source_component: int) -> None:
        self._send = send
        self._wire_clock_ns = wire_clock_ns
        self._c = counters
        self._lock = lock
        self._sysid = source_system
        self._compid = source_component
        self._pending: int | None = None
        self.rtt_s: float | None = None
        self.offset_ns: int | None = None

    def request(self) -> None:
        """Send a TIMESYNC request (tc1 = 0); the answer updates ``rtt_s`` / ``offset_ns``."""
        ts1 = self._wire_clock_ns()
        with self._lock:
            self._pending = ts1
        self._send(mavlink.MAVLink_timesync_message(0, ts1))

    def on_message(self, msg) -> None:
        """One TIMESYNC of the target (reader thread)."""
        if msg.tc1 == 0:
            self._answer(msg)
            return
        now = self._wire_clock_ns()
        with self._lock:
            if self._pending is None or msg.ts1 != self._pending:
                return
            self._pending = None
            rtt = now - msg.ts1
            self.rtt_s = rtt * 1e-9
            self.offset_ns = int(msg.tc1 - (msg.ts1 + now) // 2)
            self._c.timesync_responses += 1

    def _answer(self, msg) -> None:
        tsys = getattr(msg, "target_system", 0)
        tcomp = getattr(msg, "target_component", 0)
        if tsys not in (0, self._sysid) or tcomp not in (0, self._compid):
            self._c.wrong_target += 1
            return
        reply = mavlink.MAVLink_timesync_message(self._wire_clock_ns(), msg.ts1)
        if "target_system" in reply.fieldnames:  # dialects with the v2 timesync fields
            reply.target_system = msg.get_srcSystem()
            reply.target_component = msg.get_srcComponent()
        try:
            self._send(reply)
            self._c.timesync_answered += 1
        except LinkError:
            pass
