"""Vehicle side of the lockstep handshake of docs/contracts.md, as a small state machine (wall clock passed in).

At each sync point (an ATTITUDE emission at sim time ``T``) the vehicle calls :meth:`begin` and then waits until
:meth:`answered` (a SET_ATTITUDE_TARGET with ``time_boot_ms >= T_ms`` arrived), re-sending the pending
NAMED_VALUE_INT + ATTITUDE whenever :meth:`resend_due` says so (every ``resend_s`` of wall time). Before any client
has answered, the vehicle waits indefinitely. Once a client has answered, ``timeout_s`` of wall-clock silence drops
the vehicle to real time (:attr:`realtime` becomes True) so its own offboard-loss failsafe can act; an answer to one
of the two newest sync points brings it back to lockstep at the next sync point.

Any SET_ATTITUDE_TARGET addressed to the vehicle counts as an answer, whether or not it is a valid setpoint: the
handshake is about time, validity is the autopilot's business (a rejected setpoint is counted and reported there).

:func:`sync_point` is the vehicle's side of one sync point, exactly docs/contracts.md "Lockstep handshake": at sim
time ``T`` the mocap poses due up to ``T`` have been published, then every other telemetry due is sent (and the
STATUSTEXTs of events since the last sync point), then ``NAMED_VALUE_INT(time_boot_ms=T_ms, "lk_pose_seq", newest
published seq or -1)`` (``interfaces.lockstep_wire``), then ``ATTITUDE(time_boot_ms=T_ms)``, in this order and in
one datagram. It then handles incoming messages (commands are acknowledged at once) until the answer, re-sending
the pending NAMED_VALUE_INT + ATTITUDE every ``lockstep.resend_s`` of wall time (until a client first answers, with
a HEARTBEAT in front, so a client that waits for a heartbeat before answering can start), or until ``timeout_s`` of
silence from a client that had answered drops it to real time.
"""

from __future__ import annotations

import logging
import time

from interfaces.lockstep_wire import SYNC_MESSAGE_ID

__all__ = ["LockstepSync", "sync_point"]

log = logging.getLogger("sim_bridge.vehicle")


class LockstepSync:
    __slots__ = (
        "timeout_s",
        "resend_s",
        "pending_ms",
        "previous_ms",
        "had_answer",
        "realtime",
        "_last_answer_wall",
        "_last_send_wall",
        "answers",
        "resends",
        "dropouts",
    )

    def __init__(self, timeout_s: float = 1.0, resend_s: float = 0.1) -> None:
        if not timeout_s > 0 or not resend_s > 0:
            raise ValueError("lockstep timeout_s and resend_s must be > 0")
        self.timeout_s = timeout_s
        self.resend_s = resend_s
        self.pending_ms: int | None = None
        """T_ms of the sync point waiting for its answer (None: nothing pending)."""
        self.previous_ms: int | None = None
        self.had_answer = False
        self.realtime = False
        self._last_answer_wall = 0.0
        self._last_send_wall = 0.0
        self.answers = 0
        self.resends = 0
        self.dropouts = 0
        """Times the vehicle dropped to real time."""

    def begin(self, t_ms: int, wall: float) -> None:
        """A sync point was sent (NAMED_VALUE_INT + ATTITUDE with ``time_boot_ms = t_ms``)."""
        if self.pending_ms is not None:
            self.previous_ms = self.pending_ms
        self.pending_ms = t_ms
        self._last_send_wall = wall

    @property
    def waiting(self) -> bool:
        """The vehicle must not advance: lockstep, and the newest sync point is unanswered."""
        return not self.realtime and self.pending_ms is not None

    def on_setpoint(self, time_boot_ms: int, wall: float) -> bool:
        """A SET_ATTITUDE_TARGET for this vehicle arrived; True if it answers the pending sync point."""
        pending = self.pending_ms
        if pending is None:
            return False
        if self.realtime:
            floor = self.previous_ms if self.previous_ms is not None else pending
            if time_boot_ms >= floor:
                self.realtime = False  # resume: the next sync point waits again
                self._last_answer_wall = wall
                self.pending_ms = None
                self.answers += 1
                return True
            return False
        if time_boot_ms >= pending:
            self.had_answer = True
            self._last_answer_wall = wall
            self.previous_ms = pending
            self.pending_ms = None
            self.answers += 1
            return True
        return False

    def resend_due(self, wall: float) -> bool:
        if wall - self._last_send_wall >= self.resend_s:
            self._last_send_wall = wall
            self.resends += 1
            return True
        return False

    def check_timeout(self, wall: float) -> bool:
        """True (once) when a client that had answered has been silent for ``timeout_s``: drop to real time."""
        if self.realtime or not self.had_answer or self.pending_ms is None:
            return False
        if wall - self._last_answer_wall >= self.timeout_s:
            self.realtime = True
            self.dropouts += 1
            return True
        return False

    def next_wall_deadline(self, wall: float) -> float:
        """Wall time of the next resend or timeout check."""
        d = self._last_send_wall + self.resend_s
        if self.had_answer:
            d = min(d, self._last_answer_wall + self.timeout_s)
        return max(d, wall)


def sync_point(v) -> None:
    """One sync point of ``v`` (a ``VehicleServer`` in lockstep) at its current sim time (see the module docstring)."""
    sim = v.sim
    sched = v.scheduler
    ep = v.endpoint
    downlink = v.downlink
    t_ns = sim.t_ns
    ep.begin_batch()
    if sched.next_due_other_ns <= t_ns:
        for mid in sched.pop_due(t_ns, exclude=SYNC_MESSAGE_ID):
            downlink.send_stream(mid)
    if v.autopilot.events:
        downlink.flush_events()
    sched.mark_emitted(SYNC_MESSAGE_ID, t_ns)
    t_ms = t_ns // 1_000_000
    messages = v.messages
    ep.send(messages.lk_seq(t_ms))
    ep.send(messages.attitude())
    ep.flush()
    sync = v.sync
    sync.begin(t_ms, time.monotonic())
    if not sync.realtime:
        _await_answer(v, sync, t_ms)


def _await_answer(v, sync: LockstepSync, t_ms: int) -> None:
    """Handle incoming messages until the pending sync point is answered, re-sending it when due."""
    ep = v.endpoint
    messages = v.messages
    handle = v.handlers.handle
    stop = v.stop_event
    wait_and_poll = ep.wait_and_poll
    timeout = min(0.05, v.cfg.lockstep.resend_s)
    while True:
        for m in wait_and_poll(timeout):
            handle(m)
        if not sync.waiting:
            return
        now = time.monotonic()
        if stop.is_set():
            return
        if sync.check_timeout(now):
            log.warning("lockstep: no answer for %.2f s at T = %d ms; running in real time until answers resume",
                        v.cfg.lockstep.timeout_s, t_ms)
            v.pacer.restart(now, v.sim.steps)
            return
        if sync.resend_due(now):
            ep.begin_batch()
            if not sync.had_answer:
                # Until a client first answers, the re-sent sync carries a HEARTBEAT (a client that waits for one
                # before answering can start). In the sync's datagram, not on a wall clock of its own: a wall-clock
                # heartbeat would reach the client at a wall-timed sim time with the armed / mode state it acts on,
                # and the flight would no longer be deterministic (found by the fault campaign); after the first
                # answer the heartbeat stream is the scheduled one, in sim time.
                ep.send(messages.heartbeat())
            ep.send(messages.lk_seq(t_ms))
            ep.send(messages.attitude())
            ep.flush()
        timeout = min(sync.next_wall_deadline(now), now + 0.05) - now
