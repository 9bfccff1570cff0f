"""The simulated vehicle on the wire, as a MAVLink 2 system and a mocap source: ``run(cfg)`` and ``VehicleServer``.

The pair: ``sim_bridge.vehicle_model.VehicleModel`` is the vehicle itself (physics + emulated autopilot, no I/O);
``VehicleServer`` (here) serves that model over MAVLink and mocap, paced in real time or in lockstep. (The old name
``SimVehicle`` stays importable: scripts outside this repository construct it.)

``VehicleServer(cfg)`` opens the MAVLink links and the Zenoh session (errors surface here, naming the key),
``start()`` runs the loop in a thread (``with VehicleServer(cfg) as v:`` does both and always closes),
``run_forever()`` runs it in the calling thread until ``stop()`` or the ``stop_event``. ``run(cfg, *,
stop_event=None)`` is the importable entry point of ``pvtol vehicle``; it returns the run's statistics.

A small facade over modules named for what they hold:

- ``sim_bridge.vehicle_loop``: the loop, real-time pacing (``Pacer``);
- ``sim_bridge.lockstep``: the handshake's state machine and the sync point (docs/contracts.md "Lockstep
  handshake"); all vehicle clocks (``time_boot_ms``, TIMESYNC, mocap stamps) are then the simulated clock;
- ``sim_bridge.vehicle_handlers``: what each incoming message does (plus ``param_protocol``, ``ground_station``);
- ``sim_bridge.telemetry_messages`` (telemetry encoding), ``sim_bridge.downlink`` (streams and STATUSTEXT out),
  ``sim_bridge.streams`` (stream rates);
- ``sim_bridge.vehicle_mocap``: the mocap emulator and its feed, on the world clock;
- ``sim_bridge.reboot_fault``: the ``[sim] reboot_at_s`` fault; the mocap runs on the world clock, which the
  reboot does not restart.
"""

from __future__ import annotations

import gc
import logging
import threading
import time

from interfaces.frames import ned_from_planar
from interfaces.mavlink import mavlink
from sim_bridge.config import VehicleConfig
from sim_bridge.downlink import Downlink
from sim_bridge.ground_station import GroundStationServices
from sim_bridge.home import HomeState
from sim_bridge.lockstep import LockstepSync
from sim_bridge.mavlink_endpoint import MavlinkEndpoint
from sim_bridge.param_protocol import ParamProtocol
from sim_bridge.reboot_fault import RebootFault
from sim_bridge.streams import StreamControl
from sim_bridge.telemetry import RateScheduler
from sim_bridge.telemetry_messages import LK_POSE_SEQ_NAME, LK_POSE_SEQ_WIRE, STREAM_IDS, TelemetryMessages
from sim_bridge.vehicle_handlers import MessageHandlers
from sim_bridge.vehicle_loop import Pacer, run_loop
from sim_bridge.vehicle_mocap import ROUTE_SETTLE_S, MocapFeed, open_mocap
from sim_bridge.vehicle_model import VehicleModel

__all__ = ["VehicleServer", "SimVehicle", "run", "STREAM_IDS", "LK_POSE_SEQ_NAME", "LK_POSE_SEQ_WIRE",
           "ROUTE_SETTLE_S"]

log = logging.getLogger("sim_bridge.vehicle")

M = mavlink
UNSIGNED_ACCEPTED = {
    # PX4 src/modules/mavlink/mavlink_sign_control.cpp, unsigned_messages[]
    "px4": (M.MAVLINK_MSG_ID_RADIO_STATUS, M.MAVLINK_MSG_ID_ADSB_VEHICLE, M.MAVLINK_MSG_ID_COLLISION),
    # ArduPilot libraries/GCS_MAVLink/GCS_Signing.cpp, accept_list[]
    "ardupilot": (M.MAVLINK_MSG_ID_RADIO_STATUS, M.MAVLINK_MSG_ID_RADIO),
}
"""Messages each autopilot accepts unsigned (or badly signed) even when signing is required."""

COUNTERS = (
    "unhandled_messages", "wrong_target", "commands", "commands_unsupported", "timesync", "params_set",
    "dropped_steps", "statustext", "handler_errors", "reboots", "dropped_while_down", "setup_signing",
    "setup_signing_refused",
)
"""The vehicle's own counters (``stats()["vehicle_counters"]``)."""


def _open_endpoint(cfg: VehicleConfig, flavour: str, main_link) -> MavlinkEndpoint:
    m = cfg.mavlink
    return MavlinkEndpoint(
        m.connstr,
        system_id=m.system_id,
        component_id=m.component_id,
        udp_local_port=m.udp_local_port,
        tcp_port=m.tcp_port,
        tcp_bind=m.tcp_bind,
        peer_timeout_s=m.peer_timeout_s,
        signing_key_file=m.signing_key_file,
        require_signing=m.require_signing,
        unsigned_allowed=UNSIGNED_ACCEPTED.get(flavour, ()),
        main_link=main_link,
    )


class VehicleServer:
    """A running simulated vehicle (see the module docstring)."""

    def __init__(self, cfg: VehicleConfig, *, stop_event: threading.Event | None = None, main_link=None,
                 session=None) -> None:
        """``main_link`` / ``session``: a MAVLink link and a Zenoh-shaped session to use instead of opening
        ``cfg.mavlink.connstr`` and ``cfg.zenoh`` (``tools.memory_flight``: both in memory; the session stays the
        caller's)."""
        self.cfg = cfg
        self.stop_event = stop_event if stop_event is not None else threading.Event()
        self.sim = VehicleModel(cfg)
        self.flavour = self.sim.flavour
        self.autopilot = self.sim.autopilot
        self.params = self.sim.params
        self.sysid = cfg.mavlink.system_id
        self.compid = cfg.mavlink.component_id
        self.lockstep = cfg.lockstep.enabled
        self.scheduler, self.sync = self._fresh_streams()
        self.reboot_fault = RebootFault(self, cfg.sim.reboot_at_s)
        self.world_offset_ns = 0
        """World clock (physics, mocap) minus the autopilot's clock: 0 until a reboot restarts the latter."""
        self.pacer = Pacer(self)
        self.mocap_feed = MocapFeed(self)
        self.counters = dict.fromkeys(COUNTERS, 0)
        self._thread: threading.Thread | None = None
        self._session = None
        self.mocap = None
        self.endpoint: MavlinkEndpoint | None = None
        self._closed = False
        self._error: BaseException | None = None
        try:
            self.endpoint = _open_endpoint(cfg, self.flavour.name, main_link)
            if cfg.mocap.enabled:
                self.mocap, self._session = open_mocap(cfg, session, self.lockstep)
        except BaseException:
            self.close()
            raise
        if self.lockstep:
            self.endpoint.spin_s = cfg.lockstep.spin_s
        self.messages = TelemetryMessages(self)
        self.downlink = Downlink(self)
        self.handlers = MessageHandlers(self)
        self.param_protocol = ParamProtocol(self)
        self.services = GroundStationServices(self)
        self.handlers.table.update(self.param_protocol.handlers)
        self.handlers.table.update(self.services.handlers)

    def _fresh_streams(self) -> tuple[RateScheduler, LockstepSync]:
        """Stream rates, lockstep state and home as at boot (the flavour's defaults, nothing asked, no answer seen, no
        global origin)."""
        cfg = self.cfg
        view = self.sim.telemetry_view()  # a GPS fix from boot sets origin and home here (sim_bridge.home)
        self.home = HomeState(cfg.sim.gps_location, ned_from_planar(view.x, 0.0, view.z, self.sim.psi_line))
        self.streams = StreamControl(
            cfg, self.sim.params, min_interval_ns=max(self.sim.dt_ns, 1_000_000 if self.lockstep else 0),
            lockstep=self.lockstep, on_text=lambda sev, text: self.autopilot.events.append((sev, text)),
        )
        return self.streams.scheduler, LockstepSync(cfg.lockstep.timeout_s, cfg.lockstep.resend_s)

    def boot_autopilot(self) -> None:
        """A fresh boot of the autopilot (the reboot fault): its clock restarts, the world's does not."""
        sim = self.sim
        self.world_offset_ns += sim.t_ns
        self.mocap_feed.next_ns -= sim.t_ns
        sim.boot()
        self.autopilot = sim.autopilot
        self.params = sim.params
        self.scheduler, self.sync = self._fresh_streams()
        self.handlers.reset()
        self.pacer.restart(time.monotonic(), sim.steps)

    # -- lifecycle --------------------------------------------------------------------------------------------------
    @property
    def udp_address(self) -> tuple[str, int] | None:
        return self.endpoint.udp_address if self.endpoint else None

    @property
    def tcp_port(self) -> int | None:
        return self.endpoint.tcp_port if self.endpoint else None

    def start(self) -> VehicleServer:
        if self._thread is not None:
            raise RuntimeError("vehicle already started")
        self._thread = threading.Thread(target=self._thread_main, name="sim-vehicle", daemon=True)
        self._thread.start()
        return self

    def _thread_main(self) -> None:
        try:
            self.run_forever()
        except BaseException as exc:  # surfaced by stop()/join()
            self._error = exc
            log.exception("vehicle loop failed")

    def stop(self, timeout_s: float = 5.0) -> None:
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        if self._error is not None:
            err, self._error = self._error, None
            raise RuntimeError("vehicle loop failed") from err

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.mocap is not None:
            try:
                self.mocap.close()
            except Exception:  # noqa: BLE001 - closing must not mask the real error
                log.debug("mocap close failed", exc_info=True)
        if self._session is not None:
            try:
                self._session.close()
            except Exception:  # noqa: BLE001
                log.debug("zenoh close failed", exc_info=True)
        if self.endpoint is not None:
            self.endpoint.close()

    def __enter__(self) -> VehicleServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        try:
            self.stop()
        finally:
            self.close()

    # -- the loop and what others call ------------------------------------------------------------------------------
    def run_forever(self) -> dict:
        return run_loop(self)

    def for_us(self, m) -> bool:
        """``m`` targets this vehicle (or everyone); counted as ``wrong_target`` otherwise."""
        return self.handlers.for_us(m)

    def flush_events_now(self) -> None:
        """Send pending STATUSTEXTs now (real time; in lockstep they go out at the next sync point)."""
        if self.autopilot.events and not self.lockstep:
            self.downlink.flush_events()

    # -- statistics -------------------------------------------------------------------------------------------------
    def stats(self) -> dict:
        sim = self.sim
        t0 = self.pacer.wall_start
        wall = time.monotonic() - t0 if t0 else 0.0
        out = {
            "autopilot": self.flavour.name,
            "sim_time_s": sim.t,
            "world_time_s": (sim.t_ns + self.world_offset_ns) * 1e-9,
            "wall_time_s": wall,
            "realtime_factor": sim.t / wall if wall > 0 else None,
            "steps": sim.steps,
            "armed": self.autopilot.armed,
            "mode": self.autopilot.mode.key,
            "autopilot_counters": dict(self.autopilot.counters),
            "setpoint_rejects": dict(self.autopilot.reject_counts),
            "vehicle_counters": dict(self.counters),
            "mavlink": self.endpoint.stats() if self.endpoint else {},
            "motor_clip_steps": sim.airframe.clip_count,
            "max_touchdown_speed_m_s": sim.airframe.max_impact_speed_m_s,
            "rates_hz": self.scheduler.rates_hz(),
        }
        if self.lockstep:
            s = self.sync
            out["lockstep"] = {"answers": s.answers, "resends": s.resends, "dropouts": s.dropouts,
                               "realtime": s.realtime}
        if self.mocap is not None:
            out["mocap"] = {"last_seq": self.mocap.last_seq, "published": self.mocap.sampler.published}
        return out

    def truth(self) -> tuple[float, tuple[float, ...]]:
        """(sim time [s], true state (x, xdot, z, zdot, theta, thetadot)); for in-process observers."""
        return self.sim.t, self.sim.airframe.state6


SimVehicle = VehicleServer
"""The old name of ``VehicleServer`` (documented in earlier READMEs; scripts outside the repository use it)."""


def run(cfg: VehicleConfig, *, stop_event: threading.Event | None = None, on_mocap=None) -> dict:
    """Run the vehicle in the calling thread until ``stop_event`` is set; returns its statistics.

    Meant for a process of its own (``pvtol vehicle``): after setup it freezes the garbage collector's view of the
    objects that exist (``gc.freeze``), so a full collection no longer walks the ~40 000 module-level objects of
    pymavlink, Zenoh and numpy (14 ms each time otherwise, a visible hiccup in a lockstep run).
    ``on_mocap``: see ``MocapFeed.on_mocap`` (sim_bridge/vehicle_mocap.py).
    """
    vehicle = VehicleServer(cfg, stop_event=stop_event)
    vehicle.mocap_feed.on_mocap = on_mocap
    try:
        gc.collect()
        gc.freeze()
        return vehicle.run_forever()
    finally:
        vehicle.close()
