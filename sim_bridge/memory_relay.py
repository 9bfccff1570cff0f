"""MAVLink faults between the two ends of an in-memory flight (``interfaces.memory_channel.DatagramPipe``): what
``sim_bridge.udp_relay.LossyRelay`` does between sockets, with the same arguments, the same draws
(``udp_relay.RelayFates``: a datagram's fate follows from the seed, its content and its occurrence) and counters.

Loss and duplication are the UDP relay's. Reordering holds a datagram back until the next one of the same direction
has gone, or until the vehicle's side would wait (``release_held``): over UDP the held datagram goes after
``REORDER_HOLD_S`` of wall time, and in lockstep nothing else crosses in between (each side waits for the other), so
both orders are the same. Latency and jitter are wall time only: they cost nothing here and change nothing, as in a
lockstep flight over UDP.
"""

from __future__ import annotations

from sim_bridge.udp_relay import DIRECTIONS, RelayFates

__all__ = ["MemoryRelay"]

_DIRECTION = {"vehicle": "down", "offboard": "up"}
"""Sender end -> direction (``down`` = vehicle -> offboard, as the UDP relay names them)."""


class MemoryRelay:
    def __init__(self, *, loss_up: float = 0.0, loss_down: float = 0.0, latency_s: float = 0.0,
                 jitter_s: float = 0.0, duplicate_p: float = 0.0, reorder_p: float = 0.0, seed: int = 0) -> None:
        if not (latency_s >= 0 and jitter_s >= 0):
            raise ValueError(f"latency_s and jitter_s must be >= 0, got {latency_s!r}, {jitter_s!r}")
        self.fates = RelayFates(loss_up=loss_up, loss_down=loss_down, duplicate_p=duplicate_p, reorder_p=reorder_p,
                                seed=seed)
        self.counters = self.fates.counters
        self._held: dict[str, bytes | None] = dict.fromkeys(DIRECTIONS)

    def block(self, direction: str, msg_ids) -> None:
        self.fates.block(direction, msg_ids)

    def forward(self, sender: str, data: bytes) -> list[bytes]:
        """The datagrams to deliver now for one that ``sender`` (``"vehicle"``/``"offboard"``) sent."""
        direction = _DIRECTION[sender]
        copies, hold, _ = self.fates.decide(direction, data)
        out: list[bytes] = []
        if copies:
            if hold and self._held[direction] is None:
                self.counters.reordered[direction] += 1
                self._held[direction] = data
                out = [data] * (copies - 1)
            else:
                out = [data] * copies
                held = self._held[direction]
                if held is not None:  # the held-back datagram goes right after this one
                    self._held[direction] = None
                    out.append(held)
        self.counters.forwarded[direction] += len(out)
        return out

    def release_held(self) -> list[tuple[str, bytes]]:
        """The held-back datagrams, as (receiving end, data): the vehicle is about to wait."""
        out = []
        for direction, receiver in (("up", "vehicle"), ("down", "offboard")):
            held = self._held[direction]
            if held is not None:
                self._held[direction] = None
                self.counters.forwarded[direction] += 1
                out.append((receiver, held))
        return out
