"""The autopilot-reboot fault (``[sim] reboot_at_s``, ``reboot_duration_s``) of the simulated vehicle.

At ``reboot_at_s`` (the autopilot's clock) the autopilot goes down for ``reboot_duration_s`` and then boots afresh;
the world goes on meanwhile. While down: no MAVLink leaves the vehicle and what arrives is read and dropped
(counted, ``dropped_while_down``); the motors are off, so a flying vehicle falls (ground contact as always); the
mocap keeps publishing. Real time: the silent time passes on the wall clock. Lockstep: there is nobody to sync
with, so the world runs through the silent time in sim time as fast as it can (deterministic: no wall clock is
involved), and the boot starts a new handshake at T = 0 (docs/contracts.md; before its first answer the vehicle
waits indefinitely). The boot (``VehicleServer.boot_autopilot``, ``VehicleModel.boot``): time_boot_ms from 0,
parameters and stream rates from the config, disarmed, default mode, same system id; the mocap clock (the world's)
is not restarted.
"""

from __future__ import annotations

import logging
import time

__all__ = ["RebootFault", "NEVER_NS"]

log = logging.getLogger("sim_bridge.vehicle")

NEVER_NS = 1 << 62


class RebootFault:
    """``due_ns``: autopilot-clock time of the reboot (``NEVER_NS`` once done or when none is configured)."""

    __slots__ = ("_v", "due_ns")

    def __init__(self, vehicle, reboot_at_s: float | None) -> None:
        self._v = vehicle
        self.due_ns = NEVER_NS if reboot_at_s is None else round(reboot_at_s * 1e9)

    def run(self) -> None:
        """Go down now, run the world through the silent time, then boot afresh."""
        v = self._v
        sim = v.sim
        duration_s = v.cfg.sim.reboot_duration_s
        self.due_ns = NEVER_NS
        v.counters["reboots"] += 1
        t_world = (sim.t_ns + v.world_offset_ns) * 1e-9
        log.warning("fault: autopilot reboot at t = %.3f s (world): silent for %.3f s", t_world, duration_s)
        sim.power_off()
        self._silent(sim.t_ns + round(duration_s * 1e9))
        v.boot_autopilot()
        log.warning("fault: autopilot rebooted at t = %.3f s (world): time_boot_ms from 0, disarmed, %s",
                    v.world_offset_ns * 1e-9, v.autopilot.mode.key)

    def _silent(self, end_ns: int) -> None:
        v = self._v
        sim = v.sim
        ep = v.endpoint
        stop = v.stop_event
        counters = v.counters
        feed = v.mocap_feed.feed
        wall0 = time.monotonic()
        k0 = sim.steps
        dt = sim.dt
        n = 0
        while sim.t_ns < end_ns and not stop.is_set():
            if v.lockstep:
                if n % 50 == 0:
                    counters["dropped_while_down"] += len(ep.poll())
            else:
                deadline = wall0 + (sim.steps - k0 + 1) * dt
                while True:
                    counters["dropped_while_down"] += len(ep.poll())
                    now = time.monotonic()
                    if now >= deadline:
                        break
                    ep.wait(deadline - now)
            sim.step()
            feed()
            n += 1
