"""The last step of each tick (STYLE.md 7, "log"): the flight log, the loop's events and its status line.

Events (mode changes, failsafes, rejected inputs...) are kept for the ``FlightResult`` and written to the flight log
with the tick records and the poses. In lockstep every record carries the sim time as its log time, so a flight's
log is the same bit for bit however fast it ran; in real time the writer stamps it. ``on_status`` (``pvtol fly``'s
status line) gets a small dict at most every ``STATUS_PERIOD_S`` of loop time.
"""

from __future__ import annotations

from collections.abc import Callable

from offboard.tick_record import tick_record

STATUS_PERIOD_S = 0.5


class LoopOutput:
    """``log``: the ``FlightLogWriter`` or None; ``body``: the mocap body name of logged poses."""

    def __init__(self, log, *, lockstep: bool, body: str, on_status: Callable[[dict], None] | None) -> None:
        self.log = log
        self.lockstep = lockstep
        self.body = body
        self.on_status = on_status
        self.events: list[dict] = []
        self._last_status = -1.0

    def log_time_ns(self, t: float) -> int | None:
        return int(round(t * 1e9)) if self.lockstep else None

    def event(self, t: float, event: dict) -> None:
        event = {"t": t, **event}
        self.events.append(event)
        if self.log is not None:
            self.log.log_event(event, log_time_ns=self.log_time_ns(t))

    def pose(self, t: float, pose, t_rx_ns: int) -> None:
        self.log.log_pose(self.body, pose, int(round(t * 1e9)) if self.lockstep else t_rx_ns)

    def tick(self, tick, state, est, ref, cmd, sp, t_phase, compute_us, latency_ms, thrust_clamped, snap, pose, *,
             mission: bool, assist: bool, pipeline) -> None:
        """One tick record (``offboard.tick_record``)."""
        if self.log is None:
            return
        rec = tick_record(tick, state.value, est, ref, cmd, sp, t_phase, compute_us, latency_ms, thrust_clamped,
                          snap, pose, mission=mission, assist=assist, pipeline=pipeline)
        self.log.log_tick(rec, log_time_ns=self.log_time_ns(tick.t))

    def status(self, t: float, state, est, latency_ms, *, stats, ticker, mocap) -> None:
        if self.on_status is None or t - self._last_status < STATUS_PERIOD_S:
            return
        self._last_status = t
        self.on_status({"t": t, "state": state.value, "x": None if est is None else est.state.x,
                        "z": None if est is None else est.state.z, "latency_ms": latency_ms,
                        "ticks": stats.ticks, "overruns": ticker.overruns,
                        "mocap_rejects": sum(mocap.rejects.values())})
