"""The simulated vehicle as a MAVLink 2 system and a mocap source: ``run(cfg)`` and the ``SimVehicle`` handle.

``SimVehicle(cfg)`` opens the MAVLink links and the Zenoh session (errors surface here, naming the key), ``start()``
runs the loop in a thread (``with SimVehicle(cfg) as v:`` does both and always closes), ``run_forever()`` runs it in
the calling thread until ``stop()`` or the ``stop_event``. ``run(cfg, *, stop_event=None)`` is the importable entry
point of ``pvtol vehicle``; it returns the run's statistics.

Real time (default): physics steps (``physics.rate_hz``, default 1000 Hz) are paced by the monotonic clock; incoming
MAVLink is handled between steps; telemetry streams are emitted when due; the mocap emulator gets the true pose at
every step where it has a sample due (the steps in between would not change anything it does).

Lockstep (``lockstep.enabled``): exactly docs/contracts.md "Lockstep handshake". Sync points are the ATTITUDE
stream's emission times. At a sync point ``T`` the mocap poses due up to ``T`` have been published (the mocap stream
starts with the clock, at the first answered sync point), then every other telemetry due is sent (and the
STATUSTEXTs of events since the last sync point), then ``NAMED_VALUE_INT(time_boot_ms=T_ms, "lk_pose_seq", newest
published seq or -1)`` (the name arrives as "lk_pose_se": the field is char[10]), then ``ATTITUDE(time_boot_ms=T_ms)``,
in this order and in one datagram. The vehicle then handles incoming messages (commands are acknowledged at once) and
advances physics to the next sync point only after a SET_ATTITUDE_TARGET with ``time_boot_ms >= T_ms``; while it
waits it re-sends the pending NAMED_VALUE_INT + ATTITUDE every ``lockstep.resend_s`` of wall time (until a client
first answers, with a HEARTBEAT in front, so a client that waits for a heartbeat before answering can start). After
``lockstep.timeout_s`` of silence from a client that had answered it runs in real time (sync messages continue) until
answers resume. All vehicle clocks (``time_boot_ms``, TIMESYNC, mocap ``t_capture_ns``/``t_publish_ns``) are then
the simulated clock.

Reboot fault (``[sim] reboot_at_s``, ``SimVehicle._reboot``): the autopilot goes silent with the motors off for
``reboot_duration_s`` while the world (physics, mocap) goes on, in sim time without syncs in lockstep, then boots
afresh with ``time_boot_ms`` from 0. The mocap runs on the world clock, which the reboot does not restart.
"""

from __future__ import annotations

import gc
import logging
import math
import threading
import time

from interfaces.mavlink import mavlink
from interfaces.zenoh_session import open_session, wait_for_subscribers
from sim_bridge.config import VehicleConfig
from sim_bridge.flavours import mode_refusal_text
from sim_bridge.ground_station import GroundStationServices
from sim_bridge.home import HomeState
from sim_bridge.lockstep import LockstepSync
from sim_bridge.mavlink_endpoint import MavlinkEndpoint
from sim_bridge.param_protocol import ParamProtocol
from sim_bridge.setpoints import decode_attitude_target
from sim_bridge.statustext import StatustextChunker
from sim_bridge.streams import StreamControl
from sim_bridge.telemetry import RateScheduler
from sim_bridge.telemetry_messages import LK_POSE_SEQ_NAME, LK_POSE_SEQ_WIRE, STREAM_IDS, TelemetryMessages
from sim_bridge.vehicle_sim import VehicleSim

try:  # the mocap engineer's module; the vehicle runs without mocap if it is missing
    from sim_bridge.mocap_emulator import MocapEmulator
except ImportError:  # pragma: no cover
    MocapEmulator = None

__all__ = ["SimVehicle", "run", "STREAM_IDS", "LK_POSE_SEQ_NAME", "LK_POSE_SEQ_WIRE"]

log = logging.getLogger("sim_bridge.vehicle")

M = mavlink
ID_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
ID_ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
ID_AUTOPILOT_VERSION = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
ID_MESSAGE_INTERVAL = M.MAVLINK_MSG_ID_MESSAGE_INTERVAL

_STATUSTEXT_MIN_INTERVAL_S = 1.0
_NEVER = 1 << 62
UNSIGNED_ACCEPTED = {
    # PX4 src/modules/mavlink/mavlink_sign_control.cpp, unsigned_messages[]
    "px4": (M.MAVLINK_MSG_ID_RADIO_STATUS, M.MAVLINK_MSG_ID_ADSB_VEHICLE, M.MAVLINK_MSG_ID_COLLISION),
    # ArduPilot libraries/GCS_MAVLink/GCS_Signing.cpp, accept_list[]
    "ardupilot": (M.MAVLINK_MSG_ID_RADIO_STATUS, M.MAVLINK_MSG_ID_RADIO),
}
"""Messages each autopilot accepts unsigned (or badly signed) even when signing is required."""


class SimVehicle:
    """A running simulated vehicle (see the module docstring)."""

    def __init__(self, cfg: VehicleConfig, *, stop_event: threading.Event | None = None, main_link=None,
                 session=None) -> None:
        """``main_link`` / ``session``: a MAVLink link and a Zenoh-shaped session to use instead of opening
        ``cfg.mavlink.connstr`` and ``cfg.zenoh`` (``tools.memory_flight``: both in memory; the session stays the
        caller's)."""
        self.cfg = cfg
        self._stop = stop_event if stop_event is not None else threading.Event()
        self.sim = VehicleSim(cfg)
        self.flavour = self.sim.flavour
        self.autopilot = self.sim.autopilot
        self.params = self.sim.params
        self.sysid = cfg.mavlink.system_id
        self.compid = cfg.mavlink.component_id
        self.lockstep = cfg.lockstep.enabled
        self.scheduler, self.sync = self._fresh_streams()
        reboot = cfg.sim.reboot_at_s
        self._reboot_ns = _NEVER if reboot is None else round(reboot * 1e9)
        """Sim time of the ``[sim] reboot_at_s`` fault on the autopilot's clock (``sim.t_ns``)."""
        self._world_offset_ns = 0
        """World clock (physics, mocap) minus the autopilot's clock: 0 until a reboot restarts the latter."""
        self._thread: threading.Thread | None = None
        self._session = None
        self._given_session = session
        self.mocap = None
        self.endpoint: MavlinkEndpoint | None = None
        self.counters = {
            "unhandled_messages": 0,
            "wrong_target": 0,
            "commands": 0,
            "commands_unsupported": 0,
            "timesync": 0,
            "params_set": 0,
            "dropped_steps": 0,
            "statustext": 0,
            "handler_errors": 0,
            "reboots": 0,
            "dropped_while_down": 0,
            "setup_signing": 0,
            "setup_signing_refused": 0,
        }
        self._clients: set[tuple[int, int]] = set()
        self._reject_text_t: dict[str, float] = {}
        self._wall0 = 0.0
        self._k0 = 0
        self._wall_start = 0.0
        self._closed = False
        self._mocap_next_ns = 0
        self._error: BaseException | None = None
        self.on_mocap = None
        """``on_mocap(samples, t_world_ns, true_position_ned, true_q_frd_ned)``, on the vehicle thread after every
        mocap update (``tools.foxglove_live``'s ``vehicle_tap``); it must not raise."""
        self._handlers = {
            M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: self._on_set_attitude_target,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            M.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
        }
        try:
            m = cfg.mavlink
            self.endpoint = MavlinkEndpoint(
                m.connstr,
                system_id=m.system_id,
                component_id=m.component_id,
                udp_local_port=m.udp_local_port,
                tcp_port=m.tcp_port,
                tcp_bind=m.tcp_bind,
                peer_timeout_s=m.peer_timeout_s,
                signing_key_file=m.signing_key_file,
                require_signing=m.require_signing,
                unsigned_allowed=UNSIGNED_ACCEPTED.get(self.flavour.name, ()),
                main_link=main_link,
            )
            if cfg.mocap.enabled:
                self._open_mocap()
        except BaseException:
            self.close()
            raise
        if self.lockstep:
            self.endpoint.spin_s = cfg.lockstep.spin_s
        self._enc = self.endpoint.encoder
        self.messages = tm = TelemetryMessages(self)
        self._builders = tm.builders
        self._msg_heartbeat = tm.heartbeat
        self._msg_attitude = tm.attitude
        self._msg_lk_seq = tm.lk_seq
        self._texts = StatustextChunker(self.flavour.name)
        self.param_protocol = ParamProtocol(self)
        self.services = GroundStationServices(self)
        self._handlers.update(self.param_protocol.handlers)
        self._handlers.update(self.services.handlers)

    def _fresh_streams(self) -> tuple[RateScheduler, LockstepSync]:
        """Stream rates, lockstep state and home as at boot (the flavour's defaults, nothing asked, no answer seen, no
        global origin)."""
        cfg = self.cfg
        self.home = HomeState()
        self.streams = StreamControl(
            cfg, self.sim.params, min_interval_ns=max(self.sim.dt_ns, 1_000_000 if self.lockstep else 0),
            lockstep=self.lockstep, on_text=lambda sev, text: self.autopilot.events.append((sev, text)),
        )
        return self.streams.scheduler, LockstepSync(cfg.lockstep.timeout_s, cfg.lockstep.resend_s)

    def _open_mocap(self) -> None:
        cfg = self.cfg
        if MocapEmulator is None:  # pragma: no cover
            log.warning("sim_bridge.mocap_emulator is not available: running without mocap")
            return
        if cfg.mocap.transport == "natnet":
            from sim_bridge.natnet_server import open_vehicle_natnet

            self.mocap = open_vehicle_natnet(cfg)
            return
        if cfg.mocap.transport == "qtm":
            from sim_bridge.qtm_server import open_vehicle_qtm

            self.mocap = open_vehicle_qtm(cfg)
            return
        z = cfg.zenoh
        session = self._given_session
        if session is None:
            try:
                session = self._session = open_session(listen=z.listen, connect=z.connect, config_file=z.config_file)
            except Exception as exc:  # zenoh raises its own error types
                raise ValueError(
                    f"zenoh.listen/connect {list(z.listen)}/{list(z.connect)}: cannot open session: {exc}"
                ) from None
        mc = cfg.mocap
        self.mocap = MocapEmulator(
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
            block_on_congestion=self.lockstep,
        )
        log.info(
            "mocap: publishing %s at %.0f Hz on zenoh %s", self.mocap.key, mc.rate_hz, list(z.listen) or list(z.connect)
        )

    # -- lifecycle --------------------------------------------------------------------------------------------------
    @property
    def udp_address(self) -> tuple[str, int] | None:
        return self.endpoint.udp_address if self.endpoint else None

    @property
    def tcp_port(self) -> int | None:
        return self.endpoint.tcp_port if self.endpoint else None

    def start(self) -> SimVehicle:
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
        self._stop.set()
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

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc) -> None:
        try:
            self.stop()
        finally:
            self.close()

    # -- statistics -------------------------------------------------------------------------------------------------
    def stats(self) -> dict:
        sim = self.sim
        wall = time.monotonic() - self._wall_start if self._wall_start else 0.0
        out = {
            "autopilot": self.flavour.name,
            "sim_time_s": sim.t,
            "world_time_s": (sim.t_ns + self._world_offset_ns) * 1e-9,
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
            out["lockstep"] = {
                "answers": s.answers,
                "resends": s.resends,
                "dropouts": s.dropouts,
                "realtime": s.realtime,
            }
        if self.mocap is not None:
            out["mocap"] = {"last_seq": self.mocap.last_seq, "published": self.mocap.sampler.published}
        return out

    def truth(self) -> tuple[float, tuple[float, ...]]:
        """(sim time [s], true state (x, xdot, z, zdot, theta, thetadot)); for in-process observers."""
        return self.sim.t, self.sim.airframe.state6

    # -- the loop ---------------------------------------------------------------------------------------------------
    def run_forever(self) -> dict:
        sim = self.sim
        sched = self.scheduler
        stop = self._stop
        self._wall_start = self._wall0 = time.monotonic()
        self._k0 = sim.steps
        lockstep = self.lockstep
        mocap_started = not lockstep
        if mocap_started:
            self._feed_mocap()
        log.info(
            "vehicle up: %s, sys %d comp %d, %s, physics %.0f Hz",
            self.flavour.name,
            self.sysid,
            self.compid,
            "lockstep" if self.lockstep else "real time",
            self.cfg.physics.rate_hz,
        )
        sync = self.sync
        att = sched.stream(ID_ATTITUDE)
        step = sim.step
        while not stop.is_set():
            if sim.t_ns >= self._reboot_ns:
                self._reboot()
                mocap_started = True
                sched, sync = self.scheduler, self.sync
                att = sched.stream(ID_ATTITUDE)
                continue
            if lockstep:
                if sched.is_due(ID_ATTITUDE, sim.t_ns):
                    self._sync_point()
                    if stop.is_set():
                        break
                    if not mocap_started:
                        # the mocap stream starts with the clock, at the first answered sync point: a client that
                        # subscribed before answering T = 0 misses no pose, once its subscription has reached our
                        # publisher (Zenoh drops samples put before that: pose 0 lost under load made the start,
                        # and so the whole flight, depend on the wall clock)
                        mocap_started = True
                        self._await_mocap_subscriber()
                        self._feed_mocap()
                if sync.realtime:
                    self._pace()
                else:
                    # answered: run the physics up to the next sync point in one tight loop
                    target = min(att.next_due_ns, self._reboot_ns)
                    while sim.t_ns < target:
                        step()
                        if sim.t_ns >= self._mocap_next_ns:
                            self._feed_mocap()
                    continue
            else:
                self._pace()
                if sched.next_due_ns <= sim.t_ns:
                    ep = self.endpoint
                    ep.begin_batch()
                    for mid in sched.pop_due(sim.t_ns):
                        self._send_stream(mid)
                    ep.flush()
                if self.autopilot.events:
                    self._flush_events()
            sim.step()
            self._feed_mocap()
        log.info("vehicle stopping at t = %.3f s", sim.t)
        return self.stats()

    def _feed_mocap(self) -> None:
        mocap = self.mocap
        if mocap is None:
            return
        t_ns = self.sim.t_ns
        if t_ns < self._mocap_next_ns:
            return
        pos, q = self.sim.true_pose()
        # the mocap is its own system: it runs on the world clock, which a reboot of the autopilot does not restart
        offset = self._world_offset_ns
        world_ns = t_ns + offset
        stamp = world_ns if self.lockstep else time.time_ns()
        samples = mocap.update(world_ns, pos, q, stamp)
        if self.on_mocap is not None:
            self.on_mocap(samples, world_ns, pos, q)
        self._mocap_next_ns = _mocap_next_event_ns(mocap) - offset

    def _await_mocap_subscriber(self, timeout_s: float = 1.0) -> None:
        """Lockstep: wait (wall clock, bounded below the client's 2 s sync timeout) for a mocap subscriber."""
        if self.mocap is None:
            return
        waiter = getattr(self.mocap, "wait_for_subscriber", None)  # NatNet: a client connected
        if not (waiter(timeout_s) if waiter else wait_for_subscribers(self.mocap.publisher, timeout_s)):
            log.warning("lockstep: no mocap subscriber after %.1f s; starting the mocap stream anyway", timeout_s)
            return
        # The match is reported when the subscriber's declaration arrives; the route of the first put can still be
        # on its way (pose 0 lost under load: the flight then starts 8 ms later). The sim clock stands still here.
        time.sleep(ROUTE_SETTLE_S)

    # -- the reboot fault ([sim] reboot_at_s) -------------------------------------------------------------------------
    def _reboot(self) -> None:
        """The autopilot goes down for ``reboot_duration_s`` and boots afresh; the world goes on meanwhile.

        While down: no MAVLink leaves the vehicle and what arrives is read and dropped (counted); the motors are off,
        so a flying vehicle falls (ground contact as always); the mocap keeps publishing. Real time: the silent
        time passes on the wall clock. Lockstep: there is nobody to sync with, so the world runs through the
        silent time in sim time as fast as it can (deterministic: no wall clock is involved), and the boot starts a
        new handshake at T = 0 (docs/contracts.md; before its first answer the vehicle waits indefinitely). The boot
        (``VehicleSim.boot``): time_boot_ms from 0, parameters and stream rates from the config, disarmed, default
        mode, same system id; the mocap clock (the world's) is not restarted.
        """
        sim = self.sim
        cfg = self.cfg
        self._reboot_ns = _NEVER
        self.counters["reboots"] += 1
        t_world = (sim.t_ns + self._world_offset_ns) * 1e-9
        log.warning("fault: autopilot reboot at t = %.3f s (world): silent for %.3f s", t_world,
                    cfg.sim.reboot_duration_s)
        sim.power_off()
        end_ns = sim.t_ns + round(cfg.sim.reboot_duration_s * 1e9)
        ep = self.endpoint
        stop = self._stop
        wall0 = time.monotonic()
        k0 = sim.steps
        dt = sim.dt
        n = 0
        while sim.t_ns < end_ns and not stop.is_set():
            if self.lockstep:
                if n % 50 == 0:
                    self.counters["dropped_while_down"] += len(ep.poll())
            else:
                deadline = wall0 + (sim.steps - k0 + 1) * dt
                while True:
                    self.counters["dropped_while_down"] += len(ep.poll())
                    now = time.monotonic()
                    if now >= deadline:
                        break
                    ep.wait(deadline - now)
            sim.step()
            self._feed_mocap()
            n += 1
        # a fresh boot: the autopilot's clock restarts, the world's does not
        self._world_offset_ns += sim.t_ns
        self._mocap_next_ns -= sim.t_ns
        sim.boot()
        self.autopilot = sim.autopilot
        self.params = sim.params
        self.scheduler, self.sync = self._fresh_streams()
        self._clients.clear()
        self._reject_text_t.clear()
        self._wall0 = time.monotonic()
        self._k0 = sim.steps
        log.warning("fault: autopilot rebooted at t = %.3f s (world): time_boot_ms from 0, disarmed, %s",
                    self._world_offset_ns * 1e-9, self.autopilot.mode.key)

    def _pace(self) -> None:
        """Real time: handle messages until the wall-clock time of the next step."""
        sim = self.sim
        ep = self.endpoint
        dt = sim.dt
        deadline = self._wall0 + (sim.steps - self._k0 + 1) * dt
        handle = self._handle
        while True:
            for m in ep.poll():
                handle(m)
            now = time.monotonic()
            if now >= deadline:
                lag = now - deadline
                if lag > self.cfg.physics.max_lag_s:
                    dropped = int(lag / dt)
                    self.counters["dropped_steps"] += dropped
                    self._wall0 = now
                    self._k0 = sim.steps + 1
                    log.warning("physics fell %.3f s behind the wall clock; %d steps dropped", lag, dropped)
                return
            if self.lockstep and not self.sync.realtime:
                return  # an answer arrived: back to lockstep
            ep.wait(deadline - now)

    def _sync_point(self) -> None:
        sim = self.sim
        sched = self.scheduler
        ep = self.endpoint
        t_ns = sim.t_ns
        ep.begin_batch()
        if sched.next_due_other_ns <= t_ns:
            for mid in sched.pop_due(t_ns, exclude=ID_ATTITUDE):
                self._send_stream(mid)
        if self.autopilot.events:
            self._flush_events()
        sched.mark_emitted(ID_ATTITUDE, t_ns)
        t_ms = t_ns // 1_000_000
        ep.send(self._msg_lk_seq(t_ms))
        ep.send(self._msg_attitude())
        ep.flush()
        sync = self.sync
        now = time.monotonic()
        sync.begin(t_ms, now)
        if sync.realtime:
            return
        handle = self._handle
        stop = self._stop
        wait_and_poll = ep.wait_and_poll
        timeout = min(0.05, self.cfg.lockstep.resend_s)
        while True:
            for m in wait_and_poll(timeout):
                handle(m)
            if not sync.waiting:
                return
            now = time.monotonic()
            if stop.is_set():
                return
            if sync.check_timeout(now):
                log.warning(
                    "lockstep: no answer for %.2f s at T = %d ms; running in real time until answers resume",
                    self.cfg.lockstep.timeout_s,
                    t_ms,
                )
                self._wall0 = now
                self._k0 = sim.steps
                return
            if sync.resend_due(now):
                ep.begin_batch()
                if not sync.had_answer:
                    # Until a client first answers, the re-sent sync carries a HEARTBEAT (a client that waits for
                    # one before answering can start). In the sync's datagram, not on a wall clock of its own: a
                    # wall-clock heartbeat would reach the client at a wall-timed sim time with the armed / mode
                    # state it acts on, and the flight would no longer be deterministic (found by the fault
                    # campaign); after the first answer the heartbeat stream is the scheduled one, in sim time.
                    ep.send(self._msg_heartbeat())
                ep.send(self._msg_lk_seq(t_ms))
                ep.send(self._msg_attitude())
                ep.flush()
            timeout = min(sync.next_wall_deadline(now), now + 0.05) - now

    # -- outgoing ---------------------------------------------------------------------------------------------------
    def _send_stream(self, mid: int) -> None:
        msg = self._builders[mid]()
        if msg is not None:  # a stream with nothing to say (HOME_POSITION without a home, ...)
            self.endpoint.send(msg)

    def _flush_events(self) -> None:
        events = self.autopilot.events
        self.autopilot.events = []
        for severity, text in events:
            if severity is None:
                log.info("%s", text)
                continue
            log.log(logging.WARNING if severity <= M.MAV_SEVERITY_WARNING else logging.INFO, "STATUSTEXT: %s", text)
            self._statustext(severity, text)

    def _statustext(self, severity: int, text: str) -> None:
        self.counters["statustext"] += 1
        for msg in self._texts.messages(self._enc, severity, text):
            self.endpoint.send(msg)

    def flush_events_now(self) -> None:
        """Send pending STATUSTEXTs now (real time; in lockstep they go out at the next sync point)."""
        if self.autopilot.events and not self.lockstep:
            self._flush_events()

    # -- incoming ---------------------------------------------------------------------------------------------------
    def _handle(self, m) -> None:
        h = self._handlers.get(m.get_msgId())
        if h is None:
            self.counters["unhandled_messages"] += 1
            return
        try:
            h(m)
        except Exception:  # noqa: BLE001 - one hostile message must never end the vehicle: count it, log once
            self.counters["handler_errors"] += 1
            if self.counters["handler_errors"] <= 3:
                log.exception("error handling %s (counted; the vehicle goes on)", m.get_type())

    def _for_us(self, m) -> bool:
        ts = m.target_system
        tc = m.target_component
        if (ts == 0 or ts == self.sysid) and (tc == 0 or tc == self.compid):
            return True
        self.counters["wrong_target"] += 1
        return False

    def _on_heartbeat(self, m) -> None:
        key = (m.get_srcSystem(), m.get_srcComponent())
        if key not in self._clients:
            self._clients.add(key)
            log.info("MAVLink client sys %d comp %d (type %d) is talking to the vehicle", key[0], key[1], m.type)

    def _on_set_attitude_target(self, m) -> None:
        if not self._for_us(m):
            return
        sim = self.sim
        if self.lockstep:
            self.sync.on_setpoint(m.time_boot_ms, time.monotonic())
        sp = decode_attitude_target(
            m.time_boot_ms, m.type_mask, m.q, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust,
            self.flavour.name,
        )
        ap = self.autopilot
        if isinstance(sp, str):
            ap.on_setpoint_rejected(sim.t, sp)
            last = self._reject_text_t.get(sp)
            if last is None or sim.t - last >= _STATUSTEXT_MIN_INTERVAL_S:
                self._reject_text_t[sp] = sim.t
                n = ap.reject_counts.get(sp, 0)
                ap.events.append((M.MAV_SEVERITY_WARNING, f"Setpoint rejected: {sp} (n={n})"))
                if not self.lockstep:
                    self._flush_events()
            return
        ap.on_setpoint(sim.t, sp)

    def _ack(self, m, command: int, result: int) -> None:
        self.endpoint.send(self._enc.command_ack_encode(command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _on_command_long(self, m) -> None:
        if not self._for_us(m):
            return
        self._command(m, m.command, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7))

    def _on_command_int(self, m) -> None:
        if not self._for_us(m):
            return
        self._command(m, m.command, (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z))

    def _command(self, m, command: int, p: tuple) -> None:
        self.counters["commands"] += 1
        sim = self.sim
        ap = self.autopilot
        f = self.flavour
        result = M.MAV_RESULT_UNSUPPORTED
        after = None
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            action = round(p[0]) if math.isfinite(p[0]) else -1
            if action in (0, 1):
                was_armed = ap.armed
                result = ap.command_arm(sim.t, action == 1, p[1], sim.airframe.on_ground)
                if ap.armed and not was_armed:
                    self.services.home_update(arming=True)
        elif command == M.MAV_CMD_DO_SET_MODE:
            key, refused = f.decode_set_mode(p[0], p[1], p[2])
            result = ap.command_mode(sim.t, key, refused)
            self._mode_refusal(key, p[1])
        elif command == M.MAV_CMD_NAV_LAND:
            result = ap.command_mode(sim.t, f.land_mode, f.mode_rejected)
        elif command == M.MAV_CMD_NAV_TAKEOFF:
            # no takeoff mode here; indoors the real ones refuse it too: ArduCopter's do_user_takeoff fails outside
            # a position mode (FAILED), PX4 rejects AUTO.TAKEOFF without a position estimate (Commander)
            result = f.mode_rejected
        elif command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self.streams.set_message_interval(p[0], p[1], sim.t_ns)
        elif command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            result = M.MAV_RESULT_ACCEPTED
            after = self._enc.message_interval_encode(mid & 0xFFFF, self.scheduler.interval_us(mid))
        elif command == M.MAV_CMD_REQUEST_MESSAGE:
            result, after = self._request_message(p[0], p[1])
        elif command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, after = M.MAV_RESULT_ACCEPTED, self.messages.autopilot_version()
        else:
            self.counters["commands_unsupported"] += 1
        self._ack(m, command, result)
        if after is not None:
            self.endpoint.send(after)
        if ap.events and not self.lockstep:
            self._flush_events()

    def _mode_refusal(self, key: str | None, custom_mode: float) -> None:
        text = mode_refusal_text(self.flavour, custom_mode) if key is None else None
        if text is not None:
            self.autopilot.events.append((M.MAV_SEVERITY_WARNING, text))

    def _request_message(self, msg_id: float, p2: float):
        if not math.isfinite(msg_id):
            return M.MAV_RESULT_DENIED, None
        mid = int(msg_id)
        if mid in self._builders and self.streams.has_stream(mid):
            msg = self._builders[mid]()
            if msg is None and self.flavour.name == "px4":
                return M.MAV_RESULT_DENIED, None  # mavlink_receiver.cpp: the stream sent nothing
            return M.MAV_RESULT_ACCEPTED, msg
        if mid == ID_AUTOPILOT_VERSION:
            return M.MAV_RESULT_ACCEPTED, self.messages.autopilot_version()
        if mid == ID_MESSAGE_INTERVAL and math.isfinite(p2):
            target = int(p2)
            return M.MAV_RESULT_ACCEPTED, self._enc.message_interval_encode(
                target & 0xFFFF, self.scheduler.interval_us(target)
            )
        return M.MAV_RESULT_DENIED, None

    def _on_request_data_stream(self, m) -> None:
        if self._for_us(m):
            self.streams.request_data_stream(m.req_stream_id, m.req_message_rate, m.start_stop, self.sim.t_ns)

    def _on_set_mode(self, m) -> None:
        if m.target_system not in (0, self.sysid):
            self.counters["wrong_target"] += 1
            return
        key, refused = self.flavour.decode_custom_mode(m.custom_mode)
        if not m.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            key, refused = None, self.flavour.mode_rejected
        result = self.autopilot.command_mode(self.sim.t, key, refused)
        self._mode_refusal(key, m.custom_mode)
        self._ack(m, M.MAVLINK_MSG_ID_SET_MODE, result)
        if self.autopilot.events and not self.lockstep:
            self._flush_events()

    def _on_timesync(self, m) -> None:
        if m.tc1 != 0:
            return  # a reply to someone else's request, or our own
        self.counters["timesync"] += 1
        self.endpoint.send(self._enc.timesync_encode(self.sim.t_ns, m.ts1))

    # -- signing ----------------------------------------------------------------------------------------------------
    def _on_setup_signing(self, m) -> None:
        """SETUP_SIGNING (256): install the key and its initial timestamp, sign from now on, save the key to
        ``mavlink.signing_key_file`` if one is configured; an all-zero key switches signing off.

        It gets here only past the signing check (while a key is installed and signing is required: only a frame
        signed with the current key). As the autopilots do: ArduPilot refuses it while armed ("ERROR: Won't setup
        signing when armed") and starts its signing clock one minute after the given timestamp (GCS_Signing.cpp
        ``load_signing_key``); PX4 takes the timestamp as given and refuses to clear the key with a SETUP_SIGNING
        that is not correctly signed (mavlink_sign_control.cpp ``check_for_signing``). Neither answers it.
        """
        if not self._for_us(m):
            return
        ep = self.endpoint
        src = (m.get_srcSystem(), m.get_srcComponent())
        key = bytes(m.secret_key)
        stamp = int(m.initial_timestamp)
        blank = not any(key)  # interfaces.mavlink_signing.is_blank: signing off, whatever the timestamp
        refused = None
        if self.flavour.name == "ardupilot" and self.autopilot.armed:
            refused = "ERROR: Won't setup signing when armed"
        elif self.flavour.name == "px4" and blank and ep.signing_enabled and not m.get_signed():
            refused = "SETUP_SIGNING blank key rejected: message must be signed"
        if refused is not None:
            self.counters["setup_signing_refused"] += 1
            log.warning("SETUP_SIGNING from sys %d comp %d refused: %s", src[0], src[1], refused)
            self.autopilot.events.append((M.MAV_SEVERITY_WARNING, refused))
        else:
            if self.flavour.name == "ardupilot":
                stamp += 60 * 100_000
            problem = ep.install_signing_key(key, stamp)
            self.counters["setup_signing"] += 1
            saved = f", saved to {ep.signing_key_file}" if ep.signing_key_file and problem is None else ""
            if blank:
                log.info("MAVLink signing off: SETUP_SIGNING with the all-zero key from sys %d comp %d%s", *src, saved)
            else:
                log.info("MAVLink signing key installed by SETUP_SIGNING from sys %d comp %d%s; %s", *src, saved,
                         ep.policy_text())
            if problem is not None:
                log.warning("%s", problem)
                self.autopilot.events.append((M.MAV_SEVERITY_ERROR, "Failed to save signing key"))
        del key
        if self.autopilot.events and not self.lockstep:
            self._flush_events()


ROUTE_SETTLE_S = 0.05
"""Lockstep: wall time between the subscriber match and the first pose."""


def _mocap_next_event_ns(mocap) -> int:
    """Sim time of the emulator's next capture or release, so steps in between skip the call (0: call every step).

    Uses ``next_event_ns`` when the emulator offers it; otherwise reads the sampler's due time and latency queue.
    Skipping is exact: the sampler does nothing at a step before both.
    """
    nxt = getattr(mocap, "next_event_ns", None)
    if isinstance(nxt, int):
        return nxt
    try:
        s = mocap.sampler
        t = s._due_ns(s._k)
        if s._queue:
            t = min(t, s._queue[0].t_release_sim_ns)
        return int(t)
    except Exception:  # noqa: BLE001 - an emulator without these internals: feed it every step
        return 0


def run(cfg: VehicleConfig, *, stop_event: threading.Event | None = None, on_mocap=None) -> dict:
    """Run the vehicle in the calling thread until ``stop_event`` is set; returns its statistics.

    Meant for a process of its own (``pvtol vehicle``): after setup it freezes the garbage collector's view of the
    objects that exist (``gc.freeze``), so a full collection no longer walks the ~40 000 module-level objects of
    pymavlink, Zenoh and numpy (14 ms each time otherwise, a visible hiccup in a lockstep run).
    ``on_mocap``: see ``SimVehicle.on_mocap``.
    """
    vehicle = SimVehicle(cfg, stop_event=stop_event)
    vehicle.on_mocap = on_mocap
    try:
        gc.collect()
        gc.freeze()
        return vehicle.run_forever()
    finally:
        vehicle.close()
