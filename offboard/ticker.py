"""Where the loop's time comes from: a fixed-rate wall-clock ticker, or the vehicle's lockstep sync.

Both are ``offboard.protocols.Ticker``s and give the loop one ``Tick`` per period: the loop time ``t`` [s], the
measured and clamped ``dt``, and for lockstep the vehicle time to answer (docs/contracts.md "Lockstep handshake").
Nothing else in the loop reads a clock for control purposes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from interfaces.records import one_call_init

if TYPE_CHECKING:
    from offboard.protocols import LockstepLink, PoseInput


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class Tick:
    """``t``: loop time [s] (monotonic, or the vehicle's sim time in lockstep); ``dt``: measured since the previous
    tick, clamped to the configured range; ``dt_raw``: unclamped; ``late_s``: how far past its deadline the tick
    started (0 in lockstep); ``answer_ms``: lockstep only, the ``time_boot_ms`` the setpoint must carry."""

    index: int
    t: float
    dt: float
    dt_raw: float
    late_s: float
    answer_ms: int | None = None
    attitude: object | None = None


class RealtimeTicker:
    """Fixed-rate ticks on a monotonic clock.

    Deadlines are absolute (``t0 + k * period``), so a late tick does not shift the following ones. A tick that
    starts more than one period late is an overrun; the deadlines it skipped are dropped (no catch-up burst).
    Sleeping is coarse (``sleep`` to ``spin_s`` before the deadline) then a short spin, because a plain sleep on a
    loaded VM can wake milliseconds late.
    """

    def __init__(self, rate_hz: float, dt_min_s: float, dt_max_s: float, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, spin_s: float = 0.0006) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.period = 1.0 / rate_hz
        self.dt_min, self.dt_max = dt_min_s, dt_max_s
        self.clock, self.sleep, self.spin_s = clock, sleep, spin_s
        self.index = -1
        self.overruns = 0
        self.timeouts = 0  # a deadline always comes
        self._deadline: float | None = None
        self._t_prev: float | None = None

    def set_resend(self, resend: Callable[[], None]) -> None:
        """Nothing to re-send: real-time ticks never wait for the vehicle."""

    def counters(self) -> dict[str, int]:
        return {}

    def next(self) -> Tick:
        now = self.clock()
        if self._deadline is None:
            self._deadline = now
        else:
            self._deadline += self.period
            if now > self._deadline + self.period:
                # Missed at least one whole period: count it and re-anchor instead of bursting to catch up.
                self.overruns += 1
                skipped = math.floor((now - self._deadline) / self.period)
                self._deadline += skipped * self.period
            remaining = self._deadline - now
            if remaining > self.spin_s:
                self.sleep(remaining - self.spin_s)
            while self.clock() < self._deadline:
                pass
            now = self.clock()
        late = max(0.0, now - self._deadline)
        dt_raw = self.period if self._t_prev is None else now - self._t_prev
        self._t_prev = now
        self.index += 1
        return Tick(self.index, now, clamp(dt_raw, self.dt_min, self.dt_max), dt_raw, late)


REBOOT_BACKSTEP_MS = 1000
"""The vehicle's newest ATTITUDE going back by more than this from the last tick's is a reboot of the vehicle (a
smaller step back is a late, duplicated or reordered old sync, which is ignored)."""


class LockstepTicker:
    """Ticks driven by the vehicle's sync ATTITUDE (docs/contracts.md): one tick per sync point, ``t`` = its
    ``time_boot_ms``; before the tick runs, waits until the mocap input holds the pose the vehicle announced.

    A vehicle reboot (its ``time_boot_ms`` restarts near 0; see ``REBOOT_BACKSTEP_MS``) is followed, counted in
    ``reboots``: the ticks answer the new clock (``answer_ms``) while the loop time ``t`` goes on from where it was
    (``t`` = the new ``time_boot_ms`` + an offset), so the loop's clock never runs backwards and its state machine
    and failsafes see the rebooted vehicle (disarmed, out of offboard) instead of the sync stopping. The last answer
    is not re-sent to the new boot.
    """

    def __init__(self, link: LockstepLink, mocap: PoseInput, dt_min_s: float, dt_max_s: float, *,
                 timeout_s: float = 2.0, pose_timeout_s: float = 0.5, resend_s: float = 0.15) -> None:
        self.link, self.mocap = link, mocap
        self.dt_min, self.dt_max = dt_min_s, dt_max_s
        self.timeout_s = timeout_s
        # Below the vehicle's lockstep timeout (1 s of silence drops it to real time): a pose that has not come
        # in 0.5 s is lost, and the tick goes on without it (counted) rather than letting the vehicle run away.
        self.pose_timeout_s = pose_timeout_s
        self.resend_s = resend_s
        self.resend = None
        """Callable re-sending the last answer (the loop sets it); ``None``: never re-send."""
        self.resends = 0
        self.index = -1
        self.overruns = 0
        self.timeouts = 0
        self.pose_waits_failed = 0
        self.reboots = 0
        self._last_ms = -1
        self._t_prev: float | None = None
        self._epoch_s = 0.0
        """Loop time minus the vehicle's time_boot_ms [s]: 0 until a reboot restarts the vehicle's clock."""
        self._rebooted = False

    def set_resend(self, resend: Callable[[], None]) -> None:
        self.resend = resend

    def counters(self) -> dict[str, int]:
        return {"lockstep_timeouts": self.timeouts, "lockstep_pose_waits_failed": self.pose_waits_failed,
                "lockstep_resends": self.resends, "lockstep_reboots": self.reboots}

    def next(self) -> Tick | None:
        """The next tick, or ``None`` if the vehicle sent no sync within ``timeout_s`` (counted).

        While waiting, every ``resend_s`` the last answer is sent again (``resend``, set by the loop): if it was
        lost on the way, the vehicle is still waiting for it and re-sending its sync. A duplicate of an answer that
        did arrive is harmless: the vehicle only takes an answer with ``time_boot_ms`` >= its pending sync.
        """
        deadline = time.monotonic() + self.timeout_s
        while True:
            remaining = deadline - time.monotonic()
            att = self.link.wait_attitude_after(self._last_ms, max(0.0, min(self.resend_s, remaining)))
            if att is not None:
                break
            if self._vehicle_rebooted():
                continue
            if time.monotonic() >= deadline:
                self.timeouts += 1
                return None
            if self._last_ms >= 0 and self.resend is not None:
                self.resend()
                self.resends += 1
        self._last_ms = att.time_boot_ms
        seq = att.lk_pose_seq
        if seq is not None and seq >= 0 and not self.mocap.wait_for_seq(seq, self.pose_timeout_s):
            self.pose_waits_failed += 1
        if self._rebooted:  # the first tick of the new boot: the loop time goes on one short tick later
            self._rebooted = False
            t_prev = self._t_prev if self._t_prev is not None else 0.0
            self._epoch_s = t_prev + self.dt_min - att.time_boot_ms / 1000.0
        t = self._epoch_s + att.time_boot_ms / 1000.0
        dt_raw = (t - self._t_prev) if self._t_prev is not None else 0.0
        if self._t_prev is None or dt_raw <= 0.0:
            dt_raw = self.dt_min if self._t_prev is not None else 0.004
        self._t_prev = t
        self.index += 1
        return Tick(self.index, t, clamp(dt_raw, self.dt_min, self.dt_max), dt_raw, 0.0, att.time_boot_ms, att)

    def _vehicle_rebooted(self) -> bool:
        """True (once per reboot) when the vehicle's newest ATTITUDE is far older than the last tick's: from now on
        follow the new clock (``wait_attitude_after(-1)``)."""
        if self._last_ms < 0:
            return False
        newest = self.link.snapshot().attitude
        if newest is None or newest.time_boot_ms + REBOOT_BACKSTEP_MS >= self._last_ms:
            return False
        self.reboots += 1
        self._last_ms = -1
        self._rebooted = True
        return True


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v
