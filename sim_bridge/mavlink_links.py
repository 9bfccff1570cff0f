"""The simulated vehicle's MAVLink transports: ``Link`` (one connection with its own parser) and the main link.

Main link, default ``udpout:127.0.0.1:14540`` — the PX4 SITL layout: the vehicle binds a local UDP port
(``udp_local_port``, PX4 SITL's 14580 by default, 0 = any) and sends to the offboard program listening on 14540
(``pvtol fly`` defaults to ``udpin:0.0.0.0:14540``; MAVSDK's ``udp://:14540`` is the same). It also *answers
whoever talks to it*: every address a datagram came from within ``peer_timeout_s`` receives the vehicle's traffic
too, so a second client (a ground station, a test) that sends to the vehicle's port gets telemetry and replies
without any configuration. (PX4 switches its single partner to the first sender instead; sending to all keeps the
offboard program's telemetry when a GCS joins.) pymavlink's own ``udpout`` neither binds a chosen port nor records
senders, so for ``udpout:`` the link reads and writes the pymavlink connection's socket itself; any other
connection string (``udpin:``, ``tcp:``, ``tcpin:``, serial, ...) behaves exactly as pymavlink makes it.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import socket
import time

from interfaces.mavlink import mavlink, mavutil

__all__ = ["Link", "open_main_link"]

log = logging.getLogger("sim_bridge.mavlink")

_UDP_MAX = 65535


class Link:
    """One transport with its own parser (``mavlink.MAVLink`` with robust parsing)."""

    __slots__ = (
        "name",
        "rx_bytes",
        "conn",
        "parser",
        "answering",
        "sock",
        "dest",
        "peers",
        "peer_timeout_s",
        "rx",
        "tx",
        "bad",
        "_timed",
    )

    def __init__(self, name: str, conn, *, answering: bool = False, peer_timeout_s: float = 10.0) -> None:
        self.name = name
        self.conn = conn
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.answering = answering
        self.sock: socket.socket | None = conn.port if answering else None
        self.dest = conn.destination_addr if answering else None
        self.peers: dict[tuple, float] = {}
        self.peer_timeout_s = peer_timeout_s
        self.rx = 0
        self.tx = 0
        self.bad = 0
        self.rx_bytes = 0
        """Bytes read (every datagram or chunk, whatever it held)."""
        self._timed = False

    def fileno(self) -> int | None:
        if self.sock is not None:
            return self.sock.fileno()
        conn = self.conn
        if isinstance(conn, mavutil.mavtcpin):
            return conn.port.fileno() if conn.port is not None else conn.listen.fileno()
        fd = getattr(conn, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    def read(self) -> bytes | None:
        """One chunk of received bytes, or None when nothing is waiting."""
        if self.sock is not None:
            if self._timed:
                self.sock.settimeout(0.0)
                self._timed = False
            return self._recv()
        conn = self.conn
        try:
            data = conn.recv(4096)
        except OSError:
            return None
        if isinstance(conn, mavutil.mavtcpin) and isinstance(data, bytes) and not data and conn.port is not None:
            # pymavlink returns "" for "nothing yet" and b"" at end of stream: the GCS went away, listen again.
            log.info("MAVLink TCP client disconnected")
            conn.port.close()
            conn.port = None
            conn.fd = conn.listen.fileno()
            return None
        return data or None

    def _peer(self, addr) -> None:
        if addr not in self.peers:
            log.info("MAVLink peer %s:%d talks to the vehicle; it gets telemetry too", addr[0], addr[1])
        self.peers[addr] = time.monotonic()

    def read_blocking(self, timeout_s: float) -> bytes | None:
        """(answering UDP link) One datagram, waiting at most ``timeout_s``; None on timeout."""
        self.sock.settimeout(timeout_s if timeout_s > 0.0 else 0.0)
        self._timed = True
        return self._recv()

    def _recv(self) -> bytes | None:
        """One datagram from the answering UDP socket (its timeout as set), noting its sender; None if none came."""
        try:
            data, addr = self.sock.recvfrom(_UDP_MAX)
        except (TimeoutError, BlockingIOError):
            return None
        except OSError as exc:
            if exc.errno in (errno.ECONNREFUSED, errno.EAGAIN, errno.EWOULDBLOCK):
                return None
            raise
        if addr != self.dest:
            self._peer(addr)
        return data

    def write(self, buf: bytes) -> None:
        self.tx += 1
        sock = self.sock
        if sock is None:
            self.conn.write(buf)
            return
        try:  # noqa: SIM105 - hot path, no context manager
            sock.sendto(buf, self.dest)
        except OSError:
            pass
        if self.peers:
            now = time.monotonic()
            stale = None
            for addr, seen in self.peers.items():
                if now - seen > self.peer_timeout_s:
                    stale = (stale or []) + [addr]
                    continue
                try:  # noqa: SIM105 - hot path
                    sock.sendto(buf, addr)
                except OSError:
                    pass
            if stale:
                for addr in stale:
                    del self.peers[addr]

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()


def open_main_link(connstr: str, local_port: int, peer_timeout_s: float, sysid: int, compid: int) -> Link:
    """The vehicle's main link for ``mavlink.connstr`` (errors name the key)."""
    if connstr.startswith("udpout:"):
        conn = mavutil.mavlink_connection(connstr, source_system=sysid, source_component=compid)
        host = conn.destination_addr[0]
        try:
            dest_ip = socket.gethostbyname(host)
        except OSError as exc:
            conn.close()
            raise ValueError(f"mavlink.connstr {connstr!r}: cannot resolve {host!r}: {exc}") from None
        conn.destination_addr = (dest_ip, conn.destination_addr[1])
        bind_host = "127.0.0.1" if dest_ip.startswith("127.") else "0.0.0.0"
        try:
            conn.port.bind((bind_host, int(local_port)))
        except OSError as exc:
            conn.close()
            raise ValueError(
                f"mavlink.udp_local_port {local_port}: cannot bind {bind_host}:{local_port} ({exc.strerror}); "
                "another vehicle may use it, choose another port or 0"
            ) from None
        link = Link("udp", conn, answering=True, peer_timeout_s=peer_timeout_s)
        addr = conn.port.getsockname()
        log.info("MAVLink UDP: sending to %s:%d from %s:%d", dest_ip, conn.destination_addr[1], addr[0], addr[1])
        return link
    try:
        conn = mavutil.mavlink_connection(connstr, source_system=sysid, source_component=compid)
    except (OSError, ValueError) as exc:
        raise ValueError(f"mavlink.connstr {connstr!r}: {exc}") from None
    log.info("MAVLink link %s", connstr)
    return Link(connstr.split(":", 1)[0], conn)
