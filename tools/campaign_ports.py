"""Loopback ports and Zenoh endpoints for socket flights, one block per campaign worker.

A socket flight (``tools.fault_flight``, ``transport="udp"``) needs four: the offboard loop's UDP port, the
vehicle's own UDP port, the relay's (for MAVLink faults) and a TCP port for the Zenoh endpoint the vehicle listens
on. Free ports asked of the kernel one at a time (bind to 0, close, hand the number on) can be handed to two flights
that start at the same moment on one machine; workers of one campaign therefore draw from disjoint blocks
(``PortBlock(slot)``: ports ``base + slot * size`` ..), each port checked free before use.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

BASE_PORT = 21000
BLOCK_SIZE = 64
MAX_SLOTS = 600
"""``BASE_PORT + MAX_SLOTS * BLOCK_SIZE`` stays below Linux's ephemeral range (32768 and up)."""


@dataclass(frozen=True)
class Ports:
    offboard_udp: int
    vehicle_udp: int
    relay_udp: int
    zenoh_tcp: int

    @property
    def zenoh_endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.zenoh_tcp}"


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _kernel_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_ports() -> Ports:
    """Four ports the kernel says are free now (a single flight, or a test)."""
    udp = socket.SOCK_DGRAM
    return Ports(_kernel_port(udp), _kernel_port(udp), _kernel_port(udp), _kernel_port(socket.SOCK_STREAM))


class PortBlock:
    """The ports of campaign worker ``slot`` (0 .. MAX_SLOTS - 1): ``next()`` gives a flight's four, cycling
    through the block and skipping ports in use (by anything: a flight that has not let go yet, another program)."""

    def __init__(self, slot: int, *, base: int = BASE_PORT, size: int = BLOCK_SIZE) -> None:
        if not 0 <= slot < MAX_SLOTS:
            raise ValueError(f"port block slot must be in [0, {MAX_SLOTS}), got {slot!r}")
        if size < 8:
            raise ValueError(f"port block size must be >= 8, got {size!r}")
        self.first = base + slot * size
        self.size = size
        self._i = 0

    def __contains__(self, port: int) -> bool:
        return self.first <= port < self.first + self.size

    def _take(self, kind: int) -> int:
        for _ in range(self.size):
            port = self.first + self._i % self.size
            self._i += 1
            if _port_free(port, kind):
                return port
        raise OSError(f"no free port in {self.first}..{self.first + self.size - 1}")

    def next(self) -> Ports:
        udp = socket.SOCK_DGRAM
        return Ports(self._take(udp), self._take(udp), self._take(udp), self._take(socket.SOCK_STREAM))
