"""The vehicle's MAVLink 2 I/O: one pymavlink encoder, the main link (any pymavlink connection string) and an
optional TCP server for a ground station. Every byte is packed and parsed by pymavlink.

Links (``sim_bridge.mavlink_links``): the main link, default ``udpout:127.0.0.1:14540`` (the PX4 SITL layout; it also
answers whoever talks to it), or any pymavlink connection string.

TCP server (``tcp_port``): a pymavlink ``tcpin`` link (one client at a time, a new one after a disconnect), so
MAVProxy (``--master=tcp:127.0.0.1:PORT``) or QGroundControl can attach while the offboard program flies.

Signing (MAVLink 2): one pymavlink signing state is shared by the encoder and every link's parser (one key, one
timestamp, one table of stream timestamps, as PX4 shares its streams between links). While a key is installed every
outgoing frame is signed, with a timestamp that follows the wall clock, and every incoming frame is checked by
``interfaces.mavlink_signing`` (signature, then the timestamp rule). A frame that fails (unsigned, bad signature, old
timestamp) is offered to the policy, as the MAVLink C library offers it to ``accept_unsigned_callback``: accepted
when signing is not required or its message id is one of the autopilot's exceptions (``unsigned_allowed``);
otherwise dropped, counted by reason and logged (the first of each reason, then every power of ten). The key comes
from ``signing_key_file`` (a missing file or an all-zero key: no key yet) or from :meth:`install_signing_key`,
which also saves it there. The key is never logged, put in a repr, a statistic or an error.
"""

from __future__ import annotations

import logging
import os
import select
import time
from collections.abc import Iterable

from interfaces import mavlink_signing
from interfaces.mavlink import mavlink, mavutil
from interfaces.signing_key import load_signing_key, save_signing_key
from sim_bridge.mavlink_links import Link, open_main_link

__all__ = ["MavlinkEndpoint", "Link"]

log = logging.getLogger("sim_bridge.mavlink")


class MavlinkEndpoint:
    """Encoder + links. ``send(msg)`` packs once and writes to every link; ``poll()`` returns parsed messages."""

    def __init__(
        self,
        connstr: str = "udpout:127.0.0.1:14540",
        *,
        system_id: int = 1,
        component_id: int = 1,
        udp_local_port: int = 14580,
        tcp_port: int | None = None,
        tcp_bind: str = "127.0.0.1",
        peer_timeout_s: float = 10.0,
        signing_key_file: str | None = None,
        require_signing: bool = False,
        unsigned_allowed: Iterable[int] = (),
        main_link: Link | None = None,
    ) -> None:
        """``main_link``: a ready link to use instead of opening ``connstr`` (e.g. ``sim_bridge.memory_link``)."""
        self.encoder = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.signing = self.encoder.signing
        """The signing state shared by the encoder and every link's parser (see the module docstring)."""
        self.require_signing = bool(require_signing)
        self.unsigned_allowed = frozenset(int(i) for i in unsigned_allowed)
        """Message ids accepted unsigned (or badly signed) even when signing is required: the autopilot's list."""
        self.signing_key_file = signing_key_file
        self.signature_check = mavlink_signing.SignatureCheck(self._accept_failed_frame)
        self.links: list[Link] = []
        key = self._load_key(signing_key_file) if signing_key_file else None
        try:
            self._add_link(main_link if main_link is not None else
                           open_main_link(connstr, udp_local_port, peer_timeout_s, system_id, component_id))
            if tcp_port is not None:
                conn = mavutil.mavlink_connection(
                    f"tcpin:{tcp_bind}:{int(tcp_port)}", source_system=system_id, source_component=component_id
                )
                self._add_link(Link("tcp", conn))
                log.info("MAVLink TCP server on %s:%d", tcp_bind, int(tcp_port))
        except BaseException:
            self.close()
            raise
        if key is not None:
            self._set_key(key, None)
            log.info("MAVLink signing on (key from %s), %s", signing_key_file, self.policy_text())
        elif self.require_signing:
            log.warning("MAVLink signing required, but no key yet: every frame is accepted until a SETUP_SIGNING "
                        "installs one%s", f" (saved to {signing_key_file})" if signing_key_file else "")
        del key
        self.sent = 0
        self.received = 0
        self.datagrams = 0
        self.batch_max_bytes = 1200
        self.spin_s = 0.0
        """Busy-poll this long in ``wait_and_poll`` before blocking (lockstep sets it; 0 = always block)."""
        self._batch: list[bytes] | None = None
        self._batch_len = 0

    def _add_link(self, link: Link) -> None:
        link.parser.signing = self.signing
        self.signature_check.attach(link.parser)
        self.links.append(link)

    # -- signing ----------------------------------------------------------------------------------------------------
    @staticmethod
    def _load_key(path: str) -> bytes | None:
        """The key in ``path``; None if the file does not exist yet or holds an all-zero key (PX4's rule for its
        stored key). A file that exists but is not a key is an error naming ``mavlink.signing_key_file``."""
        if not os.path.exists(path):
            log.warning("MAVLink signing key file %s does not exist yet: no key until a SETUP_SIGNING installs one",
                        path)
            return None
        try:
            key = load_signing_key(path)
        except ValueError as exc:
            raise ValueError(f"mavlink.signing_key_file: {exc}") from None
        if not any(key):
            log.info("MAVLink signing key file %s holds the all-zero key: signing off", path)
            return None
        return key

    def policy_text(self) -> str:
        if not self.require_signing:
            return "unsigned frames accepted (signing not required)"
        names = sorted(_msg_name(i) for i in self.unsigned_allowed)
        return "unsigned and badly signed frames refused" + (f" except {', '.join(names)}" if names else "")

    def _set_key(self, key: bytes | None, timestamp: int | None) -> None:
        s = self.signing
        if key is None:
            s.sign_outgoing = False
            s.secret_key = None
            return
        s.secret_key = bytes(key)
        s.timestamp = mavlink_signing.timestamp_now() if timestamp is None else int(timestamp)
        s.sign_outgoing = True

    @property
    def signing_enabled(self) -> bool:
        return self.signing.secret_key is not None

    def install_signing_key(self, key: bytes, timestamp: int | None = None) -> str | None:
        """Install ``key`` (32 bytes; all zeros = signing off) with the signing ``timestamp`` (default now; outgoing
        timestamps then follow the wall clock) and save it to ``signing_key_file`` if one is configured. Returns
        None, or why saving failed (the key is in use anyway; the message names the file, never the key)."""
        if len(key) != mavlink_signing.KEY_BYTES:
            raise ValueError("a signing key must be 32 bytes")
        blank = not any(key)
        self._set_key(None if blank else key, timestamp)
        if not self.signing_key_file:
            return None
        try:
            save_signing_key(self.signing_key_file, bytes(key))
        except (OSError, ValueError) as exc:
            return f"cannot save the signing key to {self.signing_key_file}: {getattr(exc, 'strerror', None) or exc}"
        return None

    def _accept_failed_frame(self, msg_id: int, reason: str) -> bool:
        return not self.require_signing or msg_id in self.unsigned_allowed

    def _signature_rejected(self, link: Link, frame) -> None:
        check = self.signature_check
        reason = check.last_reason or mavlink_signing.UNSIGNED
        n = check.rejected[reason]
        if _is_power_of_ten(n):
            sysid, compid, msg_id = _frame_source(frame)
            log.warning(
                "MAVLink signing: refused %s %s from sys %d comp %d on %s (%d %s refused so far)",
                reason.replace("_", " "), _msg_name(msg_id), sysid, compid, link.name, n, reason,
            )

    def signing_stats(self) -> dict:
        s = self.signing
        check = self.signature_check
        return {
            "enabled": self.signing_enabled,
            "required": self.require_signing,
            "signed_accepted": s.goodsig_count,
            "rejected": dict(check.rejected),
            "accepted_unverified": dict(check.let_through),
        }

    # -- addresses --------------------------------------------------------------------------------------------------
    @property
    def udp_address(self) -> tuple[str, int] | None:
        """(host, port) the main UDP link is bound to, for a ``udpout`` main link."""
        link = self.links[0] if self.links else None
        if link is None or link.sock is None:
            return None
        return link.sock.getsockname()[:2]

    @property
    def tcp_port(self) -> int | None:
        for link in self.links:
            if isinstance(link.conn, mavutil.mavtcpin):
                return link.conn.listen.getsockname()[1]
        return None

    # -- I/O --------------------------------------------------------------------------------------------------------
    def send(self, msg) -> None:
        enc = self.encoder
        if enc.signing.sign_outgoing:  # follow the wall clock (interfaces.mavlink_signing)
            mavlink_signing.refresh_outgoing_timestamp(enc.signing)
        buf = msg.pack(enc)
        enc.seq = (enc.seq + 1) & 0xFF  # what MAVLink.send() does after packing
        self.sent += 1
        batch = self._batch
        if batch is not None:
            batch.append(buf)
            self._batch_len += len(buf)
            if self._batch_len >= self.batch_max_bytes:
                self._write_batch()
            return
        for link in self.links:
            link.write(buf)

    def begin_batch(self) -> None:
        """Collect the next messages into as few datagrams as possible (until :meth:`flush`).

        Several MAVLink packets in one UDP datagram is legal and what PX4 does; it saves a system call and a
        receiver wake-up per message, which is most of the lockstep round trip. Order is kept.
        """
        if self._batch is None:
            self._batch = []
            self._batch_len = 0

    def flush(self) -> None:
        if self._batch is not None:
            self._write_batch()
            self._batch = None

    def _write_batch(self) -> None:
        batch = self._batch
        if batch:
            data = batch[0] if len(batch) == 1 else b"".join(batch)
            self.datagrams += 1
            for link in self.links:
                link.write(data)
        self._batch = []
        self._batch_len = 0

    def poll(self, limit: int = 256) -> list:
        """Every message waiting now (non-blocking), at most ``limit`` reads per link."""
        out = []
        for link in self.links:
            for _ in range(limit):
                data = link.read()
                if data is None:
                    break
                out.extend(self._parse(link, data))
        self.received += len(out)
        return out

    def wait_and_poll(self, timeout_s: float) -> list:
        """Block up to ``timeout_s`` for traffic and return what arrived (``poll`` after ``wait``, cheaper).

        With only the main ``udpout`` link the socket's own timeout does the waiting: one ``recvfrom`` per datagram
        instead of ``select`` plus a failing non-blocking read (further datagrams come with the next call).
        """
        links = self.links
        if len(links) == 1 and links[0].sock is not None:
            link = links[0]
            data = None
            spin = self.spin_s
            if spin > 0.0:
                # busy-poll briefly before sleeping: an answer that comes within ``spin_s`` finds a hot core
                # (a wake-up from a blocking read costs more than the poll loop on a virtual machine)
                deadline = time.perf_counter() + (spin if spin < timeout_s else timeout_s)
                read = link.read
                while data is None and time.perf_counter() < deadline:
                    data = read()
            if data is None:
                data = link.read_blocking(timeout_s)
            if data is None:
                return []
            out = self._parse(link, data)
            self.received += len(out)
            return out
        self.wait(timeout_s)
        return self.poll()

    def _parse(self, link: Link, data: bytes) -> list:
        link.rx_bytes += len(data)
        if link.sock is not None and data and data[0] == 0xFD:
            msgs = self._decode_datagram(link, data)
            if msgs is not None:
                return msgs
        parser = link.parser
        try:
            msgs = parser.parse_buffer(data)
        except Exception:  # noqa: BLE001 - robust_parsing should not raise; never let bytes kill the loop
            link.bad += 1
            msgs = None
        if link.sock is not None and parser.buf_len() > 0:
            # a datagram transport: a frame never continues in the next datagram, drop the cut-off rest
            link.bad += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink.HEADER_LEN_V1 + 2
            parser.have_prefix_error = False
        out = []
        if msgs:
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    if "signature" in getattr(m, "reason", ""):
                        self._signature_rejected(link, getattr(m, "data", b""))
                    else:
                        link.bad += 1
                    continue
                link.rx += 1
                out.append(m)
        return out

    def _decode_datagram(self, link: Link, data: bytes) -> list | None:
        """A UDP datagram of whole MAVLink 2 frames, each decoded by pymavlink's ``MAVLink.decode`` (CRC, signature,
        fields); splitting at the frame lengths skips the byte-stream parser. None: not whole v2 frames (then the
        stream parser takes the datagram)."""
        n = len(data)
        i = 0
        frames = []
        while i < n:
            if data[i] != 0xFD or i + 10 > n:
                return None
            end = i + 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
            if end > n:
                return None
            frames.append(data[i:end])
            i = end
        out = []
        decode = link.parser.decode
        for f in frames:
            try:
                m = decode(bytearray(f))
            except Exception as exc:  # noqa: BLE001 - pymavlink raises MAVError (CRC, length, signature, unknown id)
                if "signature" in str(exc):
                    self._signature_rejected(link, f)
                else:
                    link.bad += 1
                continue
            if m is None or m.get_type() == "BAD_DATA":
                link.bad += 1
                continue
            link.rx += 1
            out.append(m)
        return out

    def wait(self, timeout_s: float) -> None:
        """Block until a link is readable or ``timeout_s`` passed."""
        fds = [fd for fd in (link.fileno() for link in self.links) if fd is not None]
        if timeout_s <= 0:
            return
        if not fds:
            time.sleep(timeout_s)
            return
        try:
            select.select(fds, [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(min(timeout_s, 0.001))

    def stats(self) -> dict:
        return {
            "sent": self.sent,
            "batched_datagrams": self.datagrams,
            "received": self.received,
            "links": {
                link.name: {"rx": link.rx, "tx": link.tx, "bad": link.bad, "rx_bytes": link.rx_bytes,
                            "peers": len(link.peers)}
                for link in self.links
            },
            "signing": self.signing_stats(),
        }

    def close(self) -> None:
        for link in self.links:
            link.close()
        self.links = []


def _msg_name(msg_id: int) -> str:
    cls = mavlink.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else f"message {msg_id}"


def _frame_source(frame) -> tuple[int, int, int]:
    """(system, component, message id) from a frame's header (MAVLink 2 or 1); zeros when too short."""
    b = bytes(frame[:10])
    if len(b) >= 10 and b[0] == mavlink.PROTOCOL_MARKER_V2:
        return b[5], b[6], b[7] | (b[8] << 8) | (b[9] << 16)
    if len(b) >= 6:
        return b[3], b[4], b[5]
    return 0, 0, 0


def _is_power_of_ten(n: int) -> bool:
    while n >= 10 and n % 10 == 0:
        n //= 10
    return n == 1
