"""Arrival counts and rates per MAVLink message id, as the link hears them (``offboard.link_telemetry``).

Why: a stream that was requested is not a stream that arrives. ArduCopter streams nothing on a port whose SRn_*
rates are 0 (its default) until SET_MESSAGE_INTERVAL reaches it, a serial link can carry less than was asked, and a
PX4 instance may be configured in another MAVLink mode; the loop checks what actually arrives before it arms
(``offboard.stream_requests``).

The rate is the number of arrivals in the last ``window_s`` divided by the window, so a stream that stops reads 0
within one window. Not thread-safe on its own: the link updates and reads it under its own lock.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

DEFAULT_WINDOW_S = 1.0
_MAX_KEPT = 2048  # arrivals kept per id: 1 s at 2 kHz


@dataclass(frozen=True, slots=True)
class MessageRate:
    """One message id: ``count`` since the link opened, ``rate_hz`` over the window, ``age_s`` of the newest
    arrival (``None`` if none came)."""

    msg_id: int
    count: int
    rate_hz: float
    age_s: float | None


class MessageRates:
    """Per-id arrival bookkeeping; ``arrived(msg_id, t)`` from the reader, ``rate(msg_id, now)`` from anyone."""

    def __init__(self, window_s: float = DEFAULT_WINDOW_S) -> None:
        if not window_s > 0:
            raise ValueError(f"window_s must be > 0, got {window_s!r}")
        self.window_s = float(window_s)
        self._times: dict[int, collections.deque[float]] = {}
        self._counts: dict[int, int] = {}
        self._last: dict[int, float] = {}

    def arrived(self, msg_id: int, t: float) -> None:
        times = self._times.get(msg_id)
        if times is None:
            times = self._times[msg_id] = collections.deque(maxlen=_MAX_KEPT)
        times.append(t)
        self._counts[msg_id] = self._counts.get(msg_id, 0) + 1
        self._last[msg_id] = t

    def rate(self, msg_id: int, now: float) -> MessageRate:
        times = self._times.get(msg_id)
        if times is None:
            return MessageRate(msg_id, 0, 0.0, None)
        start = now - self.window_s
        while times and times[0] <= start:
            times.popleft()
        return MessageRate(msg_id, self._counts[msg_id], len(times) / self.window_s, now - self._last[msg_id])
