"""The link's in-memory transport: ``offboard.link_transport``'s datagram interface on one end of an
``interfaces.memory_channel.DatagramPipe`` (campaign flights in one process, ``tools.memory_flight``).

It behaves as ``UdpTransport`` with ``udpin:`` does: datagrams, the vehicle's address learnt from its first frame
(sends before that raise ``NotConnectedError``, as the heartbeat expects), nothing merged or split. pymavlink still
packs and parses every frame (``offboard.mavlink_link``); only the socket is gone. The link's reader
(``offboard.link_reader``) ``attach``es its parser, so datagrams are parsed as they are sent (in lockstep: by the
vehicle's coroutine, ``interfaces.memory_channel``); the reader thread is left with the heartbeat.
"""

from __future__ import annotations

from interfaces.memory_channel import PipeEnd
from offboard.link_types import NotConnectedError


class MemoryTransport:
    datagram = True

    def __init__(self, end: PipeEnd) -> None:
        self.end = end
        self.peer = None
        self.learn_peer = True

    def attach(self, ingest, timeout_s: float = 2.0) -> None:
        """Bind: the link's parser takes each datagram on the sender's thread (``ingest(data, address)``), no
        reader thread in between. Returns once the vehicle's first datagram came (its lockstep re-send: what it sent
        before is lost, as over UDP) or after ``timeout_s``."""
        self.end.deliver_to(ingest)
        self.end.wait_first(timeout_s)

    def wait_readable(self, timeout: float) -> bool:
        if self.end.closed:
            raise OSError("in-memory transport closed")  # the reader stops as on a closed socket
        return self.end.wait(timeout)

    def read(self) -> list[tuple[bytes, object]]:
        out = []
        recv = self.end.recv
        address = self.end.peer_address
        for _ in range(256):
            data = recv()
            if data is None:
                break
            out.append((data, address))
        return out

    def write(self, buf: bytes) -> None:
        if self.peer is None:
            raise NotConnectedError("no vehicle address yet: nothing received from the target system/component")
        self.end.send(buf)

    def close(self) -> None:
        self.end.close()
