"""The vehicle's in-memory main link: a ``sim_bridge.mavlink_links.Link`` on one end of an
``interfaces.memory_channel.DatagramPipe`` (campaign flights in one process, ``tools.memory_flight``).

To the endpoint it is the answering UDP link: datagrams in and out (each whole MAVLink 2 frames that pymavlink
packed and decodes, signed or not), one ``recv`` per datagram, a blocking read with a timeout for the lockstep wait.
It has one peer, the offboard loop, and no address or file descriptor.
"""

from __future__ import annotations

from interfaces.memory_channel import PipeEnd
from sim_bridge.mavlink_links import Link

__all__ = ["MemoryLink"]


class _NoConnection:
    def close(self) -> None:
        pass


class MemoryLink(Link):
    __slots__ = ("end",)

    def __init__(self, end: PipeEnd) -> None:
        super().__init__("memory", _NoConnection())
        self.end = end
        # A datagram link for the endpoint: whole-frame decoding and the one-link lockstep wait, as for UDP.
        self.sock = end

    def fileno(self) -> int | None:
        return None

    def read(self) -> bytes | None:
        return self.end.recv()

    def read_blocking(self, timeout_s: float) -> bytes | None:
        end = self.end
        data = end.recv()
        if data is None and end.wait(timeout_s):
            data = end.recv()
        return data

    def write(self, buf: bytes) -> None:
        self.tx += 1
        self.end.send(buf)

    def close(self) -> None:
        self.end.close()
