"""Telemetry rate scheduler: which stream is due at a given vehicle time, with SET_MESSAGE_INTERVAL semantics.

Each stream has a default interval (from the configuration; 0 = off by default) and a current one. Intervals follow
MAV_CMD_SET_MESSAGE_INTERVAL: ``-1`` disables the stream, ``0`` restores the default, ``> 0`` is the interval [us].
Intervals shorter than one physics step are raised to one step (a stream cannot outrun the simulation). Due times
are kept on the vehicle's clock: after an emission at ``t`` the next is due at the previous due time plus the
interval (the average rate is exact even when the interval is not a multiple of the physics step); a stream that
fell more than one interval behind restarts from ``t``. A changed interval takes effect from the stream's last
emission, so the rate a client asks for starts at once.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Stream", "RateScheduler"]


@dataclass(slots=True)
class Stream:
    msg_id: int
    name: str
    default_interval_ns: int
    interval_ns: int
    """0 = off."""
    next_due_ns: int
    last_ns: int | None = None


class RateScheduler:
    def __init__(
        self,
        defaults_hz: dict[int, tuple[str, float]],
        min_interval_ns: int,
        t0_ns: int = 0,
        sync_id: int | None = None,
    ) -> None:
        """``defaults_hz``: msg_id -> (name, default rate [Hz], 0 = off). Streams are reported in this order.

        ``sync_id``: a stream whose due time is checked on its own (lockstep's ATTITUDE); ``next_due_other_ns`` is
        the earliest due time of the others, so a sync point with nothing else due costs one comparison.
        """
        self.min_interval_ns = int(min_interval_ns)
        self.sync_id = sync_id
        self.next_due_other_ns = 0
        self._streams: dict[int, Stream] = {}
        for msg_id, (name, hz) in defaults_hz.items():
            iv = self._interval_from_hz(hz)
            self._streams[msg_id] = Stream(msg_id, name, iv, iv, t0_ns)
        self._order = tuple(self._streams.values())
        self.next_due_ns = self._compute_next()

    def _interval_from_hz(self, hz: float) -> int:
        if hz <= 0:
            return 0
        return max(self.min_interval_ns, round(1e9 / hz))

    def _compute_next(self) -> int:
        far = 1 << 62
        best = other = far
        sync_id = self.sync_id
        for s in self._order:
            if s.interval_ns > 0:
                d = s.next_due_ns
                if d < best:
                    best = d
                if d < other and s.msg_id != sync_id:
                    other = d
        self.next_due_other_ns = other
        return best

    # -- queries ----------------------------------------------------------------------------------------------------
    def __contains__(self, msg_id: int) -> bool:
        return msg_id in self._streams

    def stream(self, msg_id: int) -> Stream:
        return self._streams[msg_id]

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: -1 disabled, 0 not available, > 0 the interval."""
        s = self._streams.get(msg_id)
        if s is None:
            return 0
        return -1 if s.interval_ns == 0 else s.interval_ns // 1000

    def rates_hz(self) -> dict[str, float]:
        return {s.name: (1e9 / s.interval_ns if s.interval_ns else 0.0) for s in self._order}

    # -- changes ----------------------------------------------------------------------------------------------------
    def set_interval(self, msg_id: int, interval_us: float, t_ns: int) -> bool:
        """Apply a SET_MESSAGE_INTERVAL; ``False`` if the message is not a stream of this vehicle."""
        s = self._streams.get(msg_id)
        if s is None:
            return False
        if interval_us < 0:
            s.interval_ns = 0
        elif interval_us == 0:
            s.interval_ns = s.default_interval_ns
        else:
            s.interval_ns = max(self.min_interval_ns, round(interval_us * 1000.0))
        if s.interval_ns > 0:
            s.next_due_ns = t_ns if s.last_ns is None else max(t_ns, s.last_ns + s.interval_ns)
        self.next_due_ns = self._compute_next()
        return True

    # -- the per-step question --------------------------------------------------------------------------------------
    def is_due(self, msg_id: int, t_ns: int) -> bool:
        s = self._streams[msg_id]
        return s.interval_ns > 0 and t_ns >= s.next_due_ns

    def pop_due(self, t_ns: int, exclude: int | None = None) -> list[int]:
        """Streams due at ``t_ns`` (in configuration order), marked as emitted at ``t_ns``."""
        out = []
        for s in self._order:
            if s.interval_ns == 0 or t_ns < s.next_due_ns or s.msg_id == exclude:
                continue
            out.append(s.msg_id)
            self._emitted(s, t_ns)
        self.next_due_ns = self._compute_next()
        return out

    def mark_emitted(self, msg_id: int, t_ns: int) -> None:
        s = self._streams[msg_id]
        self._emitted(s, t_ns)
        if msg_id == self.sync_id:
            # the sync stream (every sync point): the others' earliest due time is unchanged, no need to scan them
            d = s.next_due_ns if s.interval_ns > 0 else 1 << 62
            other = self.next_due_other_ns
            self.next_due_ns = d if d < other else other
            return
        self.next_due_ns = self._compute_next()

    @staticmethod
    def _emitted(s: Stream, t_ns: int) -> None:
        s.last_ns = t_ns
        nxt = s.next_due_ns + s.interval_ns
        s.next_due_ns = nxt if nxt > t_ns else t_ns + s.interval_ns
