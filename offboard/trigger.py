"""What starts a real-time tick: each new pose (``trigger = "pose"``), or a fixed-rate timer (``"timer"``).

A fixed-rate ticker samples an unsynchronised mocap stream: each setpoint uses a pose that has waited up to a whole
tick for it (at 250 Hz against 120 Hz mocap, half the capture -> setpoint latency). The pose trigger runs the tick
the moment a new pose arrives (the loop reads the newest ATTITUDE as always), so the setpoint leaves at once.
Between poses the autopilot is kept fed: when no pose has come one loop period (``1 / rate_hz``) after the last
tick, a timer tick runs as the fixed-rate ticker's would (the estimator predicts the pose forward to now), so the
setpoint stream never falls below ``rate_hz``. A pose stream that stops leaves exactly the fixed-rate ticker, and
the stale-mocap failsafe judges it as before. Each tick's ``dt`` is the measured time since the previous one.

Lockstep runs are driven by the vehicle's sync (``offboard.ticker.LockstepTicker``), whatever the trigger: there the
vehicle's clock decides when a tick happens.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from offboard.ticker import LockstepTicker, RealtimeTicker, Tick, clamp

if TYPE_CHECKING:
    from offboard.protocols import PoseInput

TRIGGERS = ("pose", "timer")


@dataclass(frozen=True, slots=True)
class LoopConfig:
    """``[loop]``: ``trigger`` = ``"pose"`` (a tick per new pose, fed at ``rate_hz`` between poses) or ``"timer"``
    (fixed-rate ticks at ``rate_hz``). Real time only; lockstep ticks on the vehicle's sync."""

    trigger: str = "pose"  # at least as good as "timer" in every real-SITL flight (docs/flying/the-loop.md)

    def __post_init__(self) -> None:
        if self.trigger not in TRIGGERS:
            raise ValueError(f"trigger must be one of {', '.join(TRIGGERS)}, got {self.trigger!r}")


class PoseTicker:
    """Ticks at each new pose of ``mocap`` (an ``offboard.protocols.PoseInput``), and at the latest one period after
    the previous tick (a timer tick: the feed between poses, or the fixed rate when the stream stops).

    A timer tick that starts more than one period late is an overrun (as ``RealtimeTicker`` counts them); a pose
    tick is never late. ``pose_ticks`` / ``timer_ticks`` count the two kinds.
    """

    def __init__(self, mocap: PoseInput, rate_hz: float, dt_min_s: float, dt_max_s: float, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.mocap = mocap
        self.period = 1.0 / rate_hz
        self.dt_min, self.dt_max = dt_min_s, dt_max_s
        self.clock = clock
        self.index = -1
        self.overruns = 0
        self.pose_ticks = 0
        self.timer_ticks = 0
        self.timeouts = 0  # a timer tick always comes
        self._seq = -1
        self._t_prev: float | None = None

    def set_resend(self, resend: Callable[[], None]) -> None:
        """Nothing to re-send: real-time ticks never wait for the vehicle."""

    def counters(self) -> dict[str, int]:
        return {"trigger_pose_ticks": self.pose_ticks, "trigger_timer_ticks": self.timer_ticks}

    def next(self) -> Tick:
        mocap = self.mocap
        if self._t_prev is None:
            now = self.clock()
            self._seq = mocap.last_seq
            return self._tick(now, 0.0, pose=False)
        deadline = self._t_prev + self.period
        remaining = deadline - self.clock()
        seq = self._seq
        # a valid sample newer than the last tick's (tracked or not: an untracked one is news for the failsafes);
        # one that came while the last tick ran (remaining <= 0: a late tick) is found without waiting
        if mocap.wait_for_seq(seq + 1 if seq >= 0 else 0, max(remaining, 0.0)):
            now = self.clock()
            self._seq = mocap.last_seq
            return self._tick(now, 0.0, pose=True)
        now = self.clock()
        late = max(0.0, now - deadline)
        if late > self.period:
            self.overruns += 1
        self._seq = mocap.last_seq
        return self._tick(now, late, pose=False)

    def _tick(self, now: float, late: float, *, pose: bool) -> Tick:
        dt_raw = self.period if self._t_prev is None else now - self._t_prev
        self._t_prev = now
        self.index += 1
        if pose:
            self.pose_ticks += 1
        else:
            self.timer_ticks += 1
        return Tick(self.index, now, clamp(dt_raw, self.dt_min, self.dt_max), dt_raw, late)


def make_ticker(cfg, link, mocap):
    """The ticker of a run of ``cfg`` (``offboard.config.OffboardConfig``)."""
    if cfg.lockstep:
        return LockstepTicker(link, mocap, cfg.dt_min_s, cfg.dt_max_s, resend_s=cfg.lockstep_resend_s,
                              pose_timeout_s=cfg.lockstep_pose_timeout_s)
    if cfg.loop.trigger == "pose":
        return PoseTicker(mocap, cfg.rate_hz, cfg.dt_min_s, cfg.dt_max_s)
    return RealtimeTicker(cfg.rate_hz, cfg.dt_min_s, cfg.dt_max_s)
