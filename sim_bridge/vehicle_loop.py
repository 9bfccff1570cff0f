"""The simulated vehicle's loop: physics steps paced by the wall clock, or by the lockstep handshake.

Real time (default): physics steps (``physics.rate_hz``, default 1000 Hz) are paced by the monotonic clock
(``Pacer``); incoming MAVLink is handled between steps; telemetry streams are emitted when due; the mocap emulator
gets the true pose at every step where it has a sample due. Lockstep: at each sync point (an ATTITUDE emission,
``sim_bridge.lockstep.sync_point``) the vehicle waits for the client's answer, then runs the physics up to the next
sync point in one tight loop; after a timeout it runs paced in real time until answers resume. The reboot fault
(``sim_bridge.reboot_fault``) interrupts either when due.
"""

from __future__ import annotations

import logging
import time

from interfaces.lockstep_wire import SYNC_MESSAGE_ID
from sim_bridge.lockstep import sync_point

__all__ = ["Pacer", "run_loop"]

log = logging.getLogger("sim_bridge.vehicle")


class Pacer:
    """Real time: steps ``k0``, ``k0 + 1``, ... are due at ``wall0``, ``wall0 + dt``, ... (monotonic clock)."""

    __slots__ = ("_v", "wall0", "k0", "wall_start")

    def __init__(self, vehicle) -> None:
        self._v = vehicle
        self.wall0 = 0.0
        self.k0 = 0
        self.wall_start = 0.0
        """Wall time the loop started (0: not started)."""

    def restart(self, wall: float, k: int) -> None:
        """Step ``k`` is due at ``wall`` (after a pause of the pacing: start, lockstep timeout, reboot)."""
        self.wall0 = wall
        self.k0 = k

    def pace(self) -> None:
        """Handle messages until the wall-clock time of the next step."""
        v = self._v
        sim = v.sim
        ep = v.endpoint
        dt = sim.dt
        deadline = self.wall0 + (sim.steps - self.k0 + 1) * dt
        handle = v.handlers.handle
        while True:
            for m in ep.poll():
                handle(m)
            now = time.monotonic()
            if now >= deadline:
                lag = now - deadline
                if lag > v.cfg.physics.max_lag_s:
                    dropped = int(lag / dt)
                    v.counters["dropped_steps"] += dropped
                    self.restart(now, sim.steps + 1)
                    log.warning("physics fell %.3f s behind the wall clock; %d steps dropped", lag, dropped)
                return
            if v.lockstep and not v.sync.realtime:
                return  # an answer arrived: back to lockstep
            ep.wait(deadline - now)


def _send_due_streams(v) -> None:
    sched = v.scheduler
    t_ns = v.sim.t_ns
    if sched.next_due_ns <= t_ns:
        ep = v.endpoint
        ep.begin_batch()
        for mid in sched.pop_due(t_ns):
            v.downlink.send_stream(mid)
        ep.flush()
    if v.autopilot.events:
        v.downlink.flush_events()


def run_loop(v) -> dict:
    """Run ``v`` (a ``VehicleServer``) until its stop event is set; returns its statistics."""
    sim = v.sim
    sched = v.scheduler
    stop = v.stop_event
    pacer = v.pacer
    pacer.wall_start = now = time.monotonic()
    pacer.restart(now, sim.steps)
    lockstep = v.lockstep
    fault = v.reboot_fault
    feed = v.mocap_feed
    mocap_started = not lockstep
    if mocap_started:
        feed.feed()
    log.info("vehicle up: %s, sys %d comp %d, %s, physics %.0f Hz", v.flavour.name, v.sysid, v.compid,
             "lockstep" if lockstep else "real time", v.cfg.physics.rate_hz)
    sync = v.sync
    att = sched.stream(SYNC_MESSAGE_ID)
    step = sim.step
    while not stop.is_set():
        if sim.t_ns >= fault.due_ns:
            fault.run()
            mocap_started = True
            sched, sync = v.scheduler, v.sync
            att = sched.stream(SYNC_MESSAGE_ID)
            continue
        if lockstep:
            if sched.is_due(SYNC_MESSAGE_ID, sim.t_ns):
                sync_point(v)
                if stop.is_set():
                    break
                if not mocap_started:
                    # the mocap stream starts with the clock, at the first answered sync point: a client that
                    # subscribed before answering T = 0 misses no pose, once its subscription has reached our
                    # publisher (Zenoh drops samples put before that: pose 0 lost under load made the start,
                    # and so the whole flight, depend on the wall clock)
                    mocap_started = True
                    feed.await_subscriber()
                    feed.feed()
            if sync.realtime:
                pacer.pace()
            else:
                # answered: run the physics up to the next sync point in one tight loop
                target = min(att.next_due_ns, fault.due_ns)
                while sim.t_ns < target:
                    step()
                    if sim.t_ns >= feed.next_ns:
                        feed.feed()
                continue
        else:
            pacer.pace()
            _send_due_streams(v)
        sim.step()
        feed.feed()
    log.info("vehicle stopping at t = %.3f s", sim.t)
    return v.stats()
