"""The link's send side: one pymavlink encoder behind one lock, and the MAVLink 2 signing keys.

Every frame we send goes through ``Sender.send`` (serialised, so sequence numbers and signing timestamps stay
consistent; any thread may call it) and leaves through the transport (``offboard.link_transport``). The return value
is the wire clock right after the send, so capture-to-socket latency is ``ret - t_capture_ns``.

Signing (``interfaces.mavlink_signing``, shared with the simulated vehicle): with a key every outgoing frame is
signed, its timestamp following the wall clock (``max(previous + 1, now)``; pymavlink only adds 1 per frame, so a
freshly started peer would refuse us after a long run). ``setup_signing`` sends SETUP_SIGNING and may switch both
this encoder and the reader's parser to the new key. The key lives only in pymavlink's signing state: it is never
logged, put in a repr, an error or a snapshot.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from interfaces import mavlink_signing
from interfaces.mavlink import mavlink
from offboard.link_types import LinkError, MutableCounters, NotConnectedError


class Sender:
    """The encoder (``mav``), its lock and the transport; ``closed`` (set by the link) refuses further sends."""

    def __init__(self, transport, counters: MutableCounters, wire_clock_ns: Callable[[], int], *,
                 source_system: int, source_component: int) -> None:
        self.transport = transport
        self._c = counters
        self._wire_clock_ns = wire_clock_ns
        self.mav = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.lock = threading.RLock()  # re-entered by setup_signing (send, then switch keys)
        self.signing = False
        self.closed = False

    def enable_signing(self, key: bytes, link_id: int, rx_signing) -> None:
        """Sign every outgoing frame with ``key``; ``rx_signing`` (the reader parser's) checks incoming ones."""
        tx = self.mav.signing
        tx.secret_key = key
        tx.sign_outgoing = True
        tx.link_id = link_id
        tx.timestamp = mavlink_signing.timestamp_now()
        rx_signing.secret_key = key
        rx_signing.timestamp = tx.timestamp
        self.signing = True

    def send(self, msg) -> int:
        """Encode and send one pymavlink message object; ``wire_clock_ns()`` right after the send."""
        if self.closed:
            raise NotConnectedError("link is closed")
        c = self._c
        with self.lock:
            if self.signing:  # follow the wall clock; pymavlink only adds 1 per frame
                mavlink_signing.refresh_outgoing_timestamp(self.mav.signing)
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
            try:
                self.transport.write(buf)
            except NotConnectedError:
                c.tx_no_peer += 1
                raise
            except OSError as exc:
                c.tx_errors += 1
                raise LinkError(f"send of {msg.get_type()} failed: {exc}") from exc
            t = self._wire_clock_ns()
            c.tx_messages += 1
        return t

    def setup_signing(self, key: bytes, target: tuple[int, int], rx_signing, *, initial_timestamp: int | None,
                      adopt: bool, require_signing: bool) -> None:
        """SETUP_SIGNING to ``target`` (system, component); see ``MavlinkLink.send_setup_signing``."""
        if not isinstance(key, bytes | bytearray) or len(key) != mavlink_signing.KEY_BYTES:
            raise ValueError("SETUP_SIGNING needs a 32-byte key")  # never echo the value
        key = bytes(key)
        blank = mavlink_signing.is_blank(key)
        if initial_timestamp is not None:
            stamp = int(initial_timestamp)
        else:
            stamp = 0 if blank else mavlink_signing.timestamp_now()
        if adopt and blank and require_signing:
            raise ValueError("cannot switch signing off on a link that requires signing")
        msg = mavlink.MAVLink_setup_signing_message(target[0], target[1], key, stamp)
        with self.lock:  # no frame of ours leaves between the SETUP_SIGNING and the switch
            self.send(msg)
            if not adopt:
                return
            tx, rx = self.mav.signing, rx_signing
            if blank:
                tx.sign_outgoing = False
                tx.secret_key = rx.secret_key = None
            else:
                tx.secret_key = rx.secret_key = key
                tx.sign_outgoing = True
                tx.timestamp = max(tx.timestamp, stamp, mavlink_signing.timestamp_now())
                rx.timestamp = max(rx.timestamp, tx.timestamp)
            self.signing = not blank
        del key
