"""One lockstep flight in this process with the wires in memory: the campaign's fast flight.

The same pieces as ``tools.demo`` / ``tools.faults.fly_faulted`` fly, built from the same settings: the vehicle is
``sim_bridge.vehicle_main.VehicleServer`` (its autopilot, physics, telemetry, lockstep handshake and mocap emulator)
on a thread of its own, the loop is ``offboard.fly.run`` (estimator, command pipeline, failsafes, state machine,
flight log). Only the transports change: MAVLink datagrams, still packed, signed and parsed by pymavlink, travel
through an ``interfaces.memory_channel.DatagramPipe`` (``sim_bridge.memory_link`` / ``offboard.memory_transport``,
with an optional ``sim_bridge.memory_relay`` for MAVLink faults), and the native pose payloads through a
``MemoryBus`` instead of Zenoh. The lockstep handshake is unchanged, so the flight is the UDP + Zenoh flight, bit for
bit (``tests/tools/test_memory_flight.py``); the socket path stays the reference and what ``pvtol demo`` / ``pvtol
fly`` use.

The vehicle's log lines are kept per flight (``vehicle_log``) instead of going to this process's stderr.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from dataclasses import dataclass, field, replace

from interfaces.memory_channel import DatagramPipe, MemoryBus
from offboard.config import OffboardConfig

MEMORY_LABEL = "memory"


@dataclass
class MemoryFlight:
    """What :func:`fly_memory` returns: the loop's ``FlightResult``, the vehicle's statistics and log lines, the
    relay's counters (or None) and the wall time of the flight [s]."""

    result: object
    vehicle_stats: dict
    vehicle_log: list[str] = field(default_factory=list)
    relay: dict | None = None
    wall_s: float = 0.0


class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []
        self.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        if len(self.lines) < 2000:
            self.lines.append(self.format(record))


@contextlib.contextmanager
def _vehicle_log():
    """The vehicle's log lines into a list for the flight (not propagated: a campaign prints its own progress)."""
    logger = logging.getLogger("sim_bridge")
    handler = _Lines()
    old_level, old_propagate = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    try:
        yield handler.lines
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
        logger.propagate = old_propagate


def memory_config(cfg: OffboardConfig) -> OffboardConfig:
    """``cfg`` with its MAVLink connection string and Zenoh endpoints replaced by the in-memory label (both are
    only names here; the flight log records them)."""
    return replace(cfg, mavlink=replace(cfg.mavlink, connstr=MEMORY_LABEL), zenoh=replace(cfg.zenoh, connect=(),
                                                                                         listen=()))


NEVER_S = 1e9
"""The vehicle's lockstep timeout in memory: it never drops to real time. Over UDP it does after ``timeout_s`` of a
silent client (its own failsafe must then act); in memory nothing but this thread's own slowness could be silent, and
a real-time vehicle would hold the only thread."""


RESEND_S = 0.001
"""The vehicle's lockstep re-send period in memory [s of wall time]. A re-sent sync is a copy of the pending one, so
how often it comes changes wall time only; the loop waits for the first one at its start (what the vehicle sent
before the loop's end was bound is lost, as over UDP)."""


def fly_memory(cfg: OffboardConfig, vehicle_settings: dict, *, mission, log_path, relay: dict | None = None,
               max_duration_s: float | None = None) -> MemoryFlight:
    """Fly ``cfg`` (lockstep) against a vehicle configured by ``vehicle_settings`` (the mapping ``pvtol vehicle``
    reads as TOML; its ``mavlink.connstr`` and ``zenoh`` endpoints are not used), both ends in memory, in this
    thread. ``relay``: ``sim_bridge.memory_relay.MemoryRelay`` arguments (``sim_bridge.udp_relay.LossyRelay``'s)."""
    from offboard.fly import run as fly_run
    from offboard.memory_transport import MemoryTransport
    from sim_bridge.config import config_from_dict
    from sim_bridge.memory_link import MemoryLink
    from sim_bridge.vehicle_main import VehicleServer

    if not cfg.lockstep:
        raise ValueError("an in-memory flight runs in lockstep (cfg.lockstep = true)")
    vcfg = config_from_dict(vehicle_settings)
    if not vcfg.lockstep.enabled:
        raise ValueError("an in-memory flight runs in lockstep (vehicle lockstep.enabled = true)")
    # Busy-polling a socket keeps a core hot for the other process; here there is no other process.
    vcfg = vcfg.with_overrides(lockstep={"spin_s": 0.0, "timeout_s": NEVER_S,
                                         "resend_s": min(vcfg.lockstep.resend_s, RESEND_S)})
    relay_obj = None
    if relay is not None:
        from sim_bridge.memory_relay import MemoryRelay

        relay_obj = MemoryRelay(**relay)
    pipe = DatagramPipe(relay_obj)
    bus = MemoryBus()
    stop = threading.Event()
    with contextlib.ExitStack() as stack:
        stack.callback(pipe.close)
        lines = stack.enter_context(_vehicle_log())
        vehicle = VehicleServer(vcfg, stop_event=stop, main_link=MemoryLink(pipe.vehicle), session=bus)
        stack.callback(vehicle.close)
        t0 = time.perf_counter()
        pipe.drive(pipe.vehicle, vehicle.run_forever)
        try:
            result = fly_run(memory_config(cfg), mission=mission, log_path=log_path, max_duration_s=max_duration_s,
                             transport=MemoryTransport(pipe.offboard), session=bus)
        finally:
            stop.set()
            stats = pipe.finish() or vehicle.stats()
        wall = time.perf_counter() - t0
        if pipe.error is not None:
            raise RuntimeError(f"simulated vehicle failed: {pipe.error!r}") from pipe.error
    return MemoryFlight(result, stats, lines, None if relay_obj is None else relay_obj.counters.as_dict(), wall)
