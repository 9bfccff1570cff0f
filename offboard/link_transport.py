"""The link's byte transports: UDP (datagrams, learns the vehicle's address with ``udpin:``) and stream (TCP or
serial through the pymavlink connection object; frames may span reads). The link's reader (``offboard.link_reader``)
reads and its sender (``offboard.link_sender``) writes through one of them; nothing else does.
"""

from __future__ import annotations

import select
import time

from offboard.link_types import NotConnectedError

_UDP_MAX = 65535

# --------------------------------------------------------------------------------------------------- transports


class UdpTransport:
    datagram = True

    def __init__(self, sock, dest, learn_peer: bool) -> None:
        self.sock = sock
        self.peer = dest
        self.learn_peer = learn_peer

    def wait_readable(self, timeout: float) -> bool:
        readable, _, _ = select.select([self.sock], [], [], timeout)
        return bool(readable)

    def read(self) -> list[tuple[bytes, object]]:
        out = []
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(_UDP_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ECONNREFUSED reported for an earlier send
                break
            out.append((data, addr))
        return out

    def write(self, buf: bytes) -> None:
        peer = self.peer
        if peer is None:
            raise NotConnectedError("no vehicle address yet: nothing received from the target system/component")
        self.sock.sendto(buf, peer)

    def close(self) -> None:
        self.sock.close()


class StreamTransport:
    """TCP / serial through the mavutil connection object (frames may span reads)."""

    datagram = False
    learn_peer = False

    def __init__(self, conn) -> None:
        self.conn = conn
        self.peer = True

    def wait_readable(self, timeout: float) -> bool:
        fd = getattr(self.conn, "fd", None)
        if fd is None:
            time.sleep(min(timeout, 0.005))
            return True
        readable, _, _ = select.select([fd], [], [], timeout)
        return bool(readable)

    def read(self) -> list[tuple[bytes, object]]:
        data = self.conn.recv(4096)
        if not data:
            return []
        if isinstance(data, str):
            data = data.encode("latin-1")
        return [(bytes(data), None)]

    def write(self, buf: bytes) -> None:
        self.conn.write(buf)

    def close(self) -> None:
        self.conn.close()
