"""The link's reader: one background thread that parses every datagram and hands on what the target sent.

The thread waits on the transport (``select``, 50 ms tick), parses with its own pymavlink parser (sends use the
other one, ``offboard.link_sender``) and passes each frame through ``Reader.handle``: garbage, truncated datagrams,
bad CRCs, unknown ids, rejected signatures, messages of other systems or components and values that fail
``offboard.link_checks`` are counted in ``LinkCounters`` and dropped; the rest goes to ``deliver(msg, msg_id)`` (the
link: telemetry, mailboxes, timesync). It never raises. Between reads it sends our HEARTBEAT (1 Hz by default, wall
clock; the first as soon as the vehicle is known) and, if configured, our TIMESYNC requests.

A transport that delivers by itself (``offboard.memory_transport``) calls ``ingest`` on its own thread instead.

With ``udpin:`` the reader teaches the transport the vehicle's address from the first datagram that carries a frame
from ``target_system``/``target_component``; with ``require_signing`` only a correctly signed frame can.

The signature check is ``interfaces.mavlink_signing``'s, with its two departures from pymavlink 2.4's own (checked
by ``tests/offboard/test_signing_link.py``): the signature first, then the timestamp rule, and a stream's timestamp
recorded only for a correctly signed frame. Timestamp-rule rejects are also counted in ``signature_old_timestamp``.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable

from interfaces import mavlink_signing
from interfaces.mavlink import mavlink
from offboard.link_checks import VALUE_CHECKS
from offboard.link_types import LinkError, MutableCounters

TICK_S = 0.05


class Reader:
    """Parser, filter and thread of one link. ``target``: (system, component) of the autopilot we accept.

    ``send_heartbeat`` / ``timesync_request`` are the link's; ``timesync_period_s`` None sends no requests.
    """

    def __init__(self, transport, counters: MutableCounters, deliver: Callable[[object, int], None], *,
                 target: tuple[int, int], source: tuple[int, int], require_signing: bool,
                 heartbeat_period_s: float, send_heartbeat: Callable[[], None],
                 timesync_period_s: float | None, timesync_request: Callable[[], None]) -> None:
        self.transport = transport
        self._c = self.counters = counters  # the live counters it increments (the link freezes them)
        self._deliver = deliver
        self._target_system, self._target_component = target
        self._require_signing = bool(require_signing)
        self._hb_period = heartbeat_period_s
        self._send_heartbeat = send_heartbeat
        self._ts_period = timesync_period_s
        self._timesync_request = timesync_request
        self.mav = mavlink.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
        self.mav.robust_parsing = True
        # the signature check of interfaces.mavlink_signing (module docstring); idle without a key
        self._signature_check = mavlink_signing.SignatureCheck(self._accept_failed_frame)
        self._signature_check.attach(self.mav)
        self.last_error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-link-reader", daemon=True)

    # ------------------------------------------------------------------ thread

    def start(self) -> None:
        attach = getattr(self.transport, "attach", None)
        if attach is not None:  # a transport that delivers by itself (in memory) feeds the parser on its own thread
            attach(self.ingest)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (joined unless called from it). Idempotent."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)

    @property
    def alive(self) -> bool:
        """Whether the reader thread is running (it survives anything but ``stop``)."""
        return self._thread.is_alive()

    def _run(self) -> None:
        next_hb = time.monotonic()
        next_ts = time.monotonic() if self._ts_period else math.inf
        transport = self.transport
        while not self._stop.is_set():
            try:
                now = time.monotonic()
                connected = transport.peer is not None
                if connected and now >= next_hb:  # the first one as soon as the vehicle is known
                    next_hb = now + self._hb_period
                    with contextlib.suppress(LinkError):
                        self._send_heartbeat()
                if connected and now >= next_ts:
                    next_ts = now + self._ts_period
                    with contextlib.suppress(LinkError):
                        self._timesync_request()
                timeout = TICK_S
                if connected:
                    timeout = max(0.0, min(timeout, next_hb - now, next_ts - now))
                if not transport.wait_readable(timeout):
                    continue
                for data, addr in transport.read():
                    self.ingest(data, addr)
            except (OSError, ValueError) as exc:  # socket closed under us, select on a closed fd
                if self._stop.is_set():
                    return
                self.last_error = repr(exc)
                time.sleep(TICK_S)
            except Exception as exc:  # never let the reader die
                self._c.handler_errors += 1
                self.last_error = repr(exc)

    # ------------------------------------------------------------------ parsing

    def _accept_failed_frame(self, msg_id: int, reason: str) -> bool:
        # interfaces.mavlink_signing calls this for unsigned frames and for frames that failed the check: a bad
        # signature or an old timestamp is never accepted, an unsigned frame only when signing is not required.
        if reason == mavlink_signing.OLD_TIMESTAMP:
            self._c.signature_old_timestamp += 1
        return reason == mavlink_signing.UNSIGNED and not self._require_signing

    def _reset_parser(self) -> None:
        p = self.mav
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mavlink.HEADER_LEN_V1 + 2
        p.have_prefix_error = False

    def ingest(self, data: bytes, addr) -> None:
        """Parse one datagram (or stream chunk) from ``addr`` and handle every frame in it; never raises."""
        c = self._c
        c.rx_bytes += len(data)
        try:
            msgs = self.mav.parse_buffer(data) or ()
        except Exception:
            c.parse_errors += 1
            self._reset_parser()
            return
        transport = self.transport
        if transport.datagram and self.mav.buf_len() > 0:
            c.parse_errors += 1  # a frame cut off at the end of the datagram never completes
            self._reset_parser()
        for msg in msgs:
            try:
                if transport.learn_peer and addr is not None and self._is_target(msg):
                    transport.peer = addr
                self.handle(msg)
            except Exception as exc:
                c.handler_errors += 1
                self.last_error = repr(exc)

    def _is_target(self, msg) -> bool:
        return (
            msg.get_srcSystem() == self._target_system
            and msg.get_srcComponent() == self._target_component
            and msg.get_msgId() >= 0
        )

    def handle(self, msg) -> None:
        """Count and drop what we do not accept (module docstring); deliver the rest."""
        msg_id = self._accepted_id(msg)
        if msg_id is None:
            return
        c = self._c
        c.rx_messages += 1
        if getattr(msg, "_signed", False):
            c.signed_accepted += 1
        self._deliver(msg, msg_id)

    def _accepted_id(self, msg) -> int | None:
        c = self._c
        if isinstance(msg, mavlink.MAVLink_unknown):
            c.unknown_messages += 1
            return None
        msg_id = msg.get_msgId()
        if msg_id < 0:  # MAVLink_bad_data
            reason = getattr(msg, "reason", "")
            if "CRC" in reason:
                c.bad_crc += 1
            elif "signature" in reason:
                c.signature_rejected += 1
            else:
                c.parse_errors += 1
            return None
        sysid = msg.get_srcSystem()
        compid = msg.get_srcComponent()
        if sysid != self._target_system or compid != self._target_component:
            if sysid != self._target_system:
                c.other_system += 1
            else:
                c.other_component += 1
            if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                c.ignored_heartbeats += 1
            return None
        check = VALUE_CHECKS.get(msg_id)
        if check is not None and not check(msg):
            c.invalid_values += 1
            return None
        return msg_id
