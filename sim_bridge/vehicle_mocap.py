"""The simulated vehicle's mocap stream: open the emulator the config asks for, and feed it the true pose.

``open_mocap(cfg, session, lockstep)`` returns the emulator (Zenoh ``MocapEmulator``, NatNet or QTM) and the Zenoh
session it opened (None when the caller gave one or none is needed). ``MocapFeed.feed()`` gives the emulator the
true pose at a step where it has something due (``MocapSampler.next_event_ns``: the steps in between would not
change anything it does). The mocap is its own system: it runs on the world clock (``vehicle.world_offset_ns``
ahead of the autopilot's), which a reboot of the autopilot does not restart. ``MocapFeed.on_mocap``, when set, sees
every update (the live view: ``pvtol vehicle --foxglove``).
"""

from __future__ import annotations

import logging
import time

from interfaces.zenoh_session import open_session, wait_for_subscribers

try:  # the mocap engineer's module; the vehicle runs without mocap if it is missing
    from sim_bridge.mocap_emulator import MocapEmulator
except ImportError:  # pragma: no cover
    MocapEmulator = None

__all__ = ["open_mocap", "MocapFeed", "ROUTE_SETTLE_S"]

log = logging.getLogger("sim_bridge.vehicle")

ROUTE_SETTLE_S = 0.05
"""Lockstep: wall time between the subscriber match and the first pose."""


def open_mocap(cfg, session, lockstep: bool):
    """(emulator or None, the Zenoh session opened here or None) for ``cfg.mocap`` (``transport`` natnet/qtm/zenoh)."""
    if MocapEmulator is None:  # pragma: no cover
        log.warning("sim_bridge.mocap_emulator is not available: running without mocap")
        return None, None
    if cfg.mocap.transport == "natnet":
        from sim_bridge.natnet_server import open_vehicle_natnet

        return open_vehicle_natnet(cfg), None
    if cfg.mocap.transport == "qtm":
        from sim_bridge.qtm_server import open_vehicle_qtm

        return open_vehicle_qtm(cfg), None
    z = cfg.zenoh
    opened = None
    if session is None:
        try:
            session = opened = open_session(listen=z.listen, connect=z.connect, config_file=z.config_file)
        except Exception as exc:  # zenoh raises its own error types
            raise ValueError(
                f"zenoh.listen/connect {list(z.listen)}/{list(z.connect)}: cannot open session: {exc}"
            ) from None
    mc = cfg.mocap
    try:
        mocap = MocapEmulator(
            session,
            mc.body,
            rate_hz=mc.rate_hz,
            latency_s=mc.latency_s,
            position_noise_m=mc.position_noise_m,
            attitude_noise_rad=mc.attitude_noise_rad,
            dropouts=mc.dropouts,
            seed=mc.seed,
            occlusion_rate_hz=mc.occlusion_rate_hz,
            occlusion_mean_s=mc.occlusion_mean_s,
            occlusion_max_s=mc.occlusion_max_s,
            occlusion_mode=mc.occlusion_mode,
            jumps=mc.pose_jumps(),
            psi_line_rad=cfg.psi_line_rad,
            # lockstep: a full Zenoh queue waits instead of dropping the pose (a drop would make the flight depend
            # on the wall clock; the sim clock stands still meanwhile)
            block_on_congestion=lockstep,
        )
    except BaseException:
        if opened is not None:
            opened.close()
        raise
    log.info("mocap: publishing %s at %.0f Hz on zenoh %s", mocap.key, mc.rate_hz, list(z.listen) or list(z.connect))
    return mocap, opened


class MocapFeed:
    """Feeds ``vehicle.mocap`` the true pose of ``vehicle.sim`` when it has a capture or a release due."""

    __slots__ = ("_v", "next_ns", "on_mocap")

    def __init__(self, vehicle) -> None:
        self._v = vehicle
        self.next_ns = 0
        """Autopilot-clock time of the emulator's next event (0: call at the next step)."""
        self.on_mocap = None
        """``on_mocap(samples, t_world_ns, true_position_ned, true_q_frd_ned)``, on the vehicle thread after every
        update (``tools.foxglove_live``'s ``vehicle_tap``); it must not raise."""

    def feed(self) -> None:
        v = self._v
        mocap = v.mocap
        if mocap is None:
            return
        t_ns = v.sim.t_ns
        if t_ns < self.next_ns:
            return
        pos, q = v.sim.true_pose()
        offset = v.world_offset_ns
        world_ns = t_ns + offset
        stamp = world_ns if v.lockstep else time.time_ns()
        samples = mocap.update(world_ns, pos, q, stamp)
        if self.on_mocap is not None:
            self.on_mocap(samples, world_ns, pos, q)
        self.next_ns = mocap.sampler.next_event_ns() - offset

    def await_subscriber(self, timeout_s: float = 1.0) -> None:
        """Lockstep: wait (wall clock, bounded below the client's 2 s sync timeout) for a mocap subscriber."""
        mocap = self._v.mocap
        if mocap is None:
            return
        waiter = getattr(mocap, "wait_for_subscriber", None)  # NatNet: a client connected
        if not (waiter(timeout_s) if waiter else wait_for_subscribers(mocap.publisher, timeout_s)):
            log.warning("lockstep: no mocap subscriber after %.1f s; starting the mocap stream anyway", timeout_s)
            return
        # The match is reported when the subscriber's declaration arrives; the route of the first put can still be
        # on its way (pose 0 lost under load: the flight then starts 8 ms later). The sim clock stands still here.
        time.sleep(ROUTE_SETTLE_S)
