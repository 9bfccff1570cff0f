"""``run(cfg)``: one offboard flight, from opening the log to closing the links (the body of ``pvtol fly``).

Order matters for safety: the flight log is opened first (an unwritable path or a full disk fails here, before
anything talks to the vehicle), then the mocap input and the MAVLink link; the loop arms only once inputs are fresh.
Every resource is a context manager and is closed on the way out, whatever happens.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

from interfaces.signing_key import load_signing_key
from interfaces.zenoh_session import DEFAULT_CONNECT, open_session
from offboard.config import OffboardConfig, config_to_dict
from offboard.flight_log import FlightLogWriter, default_log_path
from offboard.flight_result import FlightResult
from offboard.loop import OffboardLoop
from offboard.mavlink_link import MavlinkLink
from offboard.missions import Mission, build_mission
from offboard.mocap_input import MocapInput
from offboard.trigger import make_ticker

SWITCH_INTERVAL_S = 0.0005
LOCKSTEP_PEER_WAIT_S = 5.0
"""Lockstep: how long to wait for the Zenoh session to reach the vehicle before the first sync is answered."""


def run(cfg: OffboardConfig, *, mission: Mission | None = None, log_path: str | Path | None = None,
        abort_requested: Callable[[], bool] = lambda: False, stop_requested: Callable[[], bool] = lambda: False,
        on_status: Callable[[dict], None] | None = None,
        on_ready: Callable[[], None] | None = None, max_duration_s: float | None = None,
        zenoh_config_file: str | None = None, log_tee=None, transport=None, session=None) -> FlightResult:
    """Fly ``cfg`` (see ``offboard.config``) and return the result; the flight log is at ``result.log_path``.

    ``log_tee``: mirrors every flight-log message (``FlightLogWriter`` ``tee``, e.g. ``tools.foxglove_live``).
    ``transport`` / ``session``: a MAVLink transport and a Zenoh-shaped session to use instead of opening
    ``cfg.mavlink.connstr`` and ``cfg.zenoh`` (``tools.memory_flight``: both in memory); the caller closes them.
    """
    mission = mission if mission is not None else build_mission(cfg.mission)
    path = Path(log_path) if log_path else (Path(cfg.log.path) if cfg.log.path else default_log_path())
    key = load_signing_key(cfg.mavlink.signing_key_file) if cfg.mavlink.signing_key_file else None
    m = cfg.mavlink
    connect = cfg.zenoh.connect or (() if cfg.zenoh.listen else DEFAULT_CONNECT)
    with contextlib.ExitStack() as stack:
        # The loop shares the GIL with the link reader, the Zenoh callback and the log writer: a short switch interval
        # bounds how long a send waits to get it back (5 ms by default, a whole tick at 250 Hz). Restored after the
        # flight: a process that flies in-process (tests, campaigns) must not keep another thread schedule.
        stack.callback(sys.setswitchinterval, sys.getswitchinterval())
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
        log = FlightLogWriter.open(path, queue_size=cfg.log.queue_size, flush_interval_s=cfg.log.flush_interval_s,
                                   min_free_bytes=int(cfg.log.min_free_mb * 1024 * 1024), tee=log_tee)
        stack.callback(log.close)
        cfg_dict = config_to_dict(cfg)
        cfg_dict["mission_repr"] = repr(mission)
        log.log_config(cfg_dict)
        if session is None:
            session = stack.enter_context(open_session(listen=cfg.zenoh.listen, connect=connect,
                                                       config_file=zenoh_config_file))
            if cfg.lockstep and connect:
                _wait_for_peer(session, LOCKSTEP_PEER_WAIT_S)
        mocap = stack.enter_context(MocapInput(session, cfg.body, fmt=cfg.zenoh.pose_format,
                                               ros2_key=cfg.zenoh.ros2_key or None, clock_ns=time.time_ns))
        link = stack.enter_context(MavlinkLink(
            m.connstr, source_system=m.system_id, source_component=m.component_id, target_system=m.target_system,
            target_component=m.target_component, flavour=m.flavour, signing_key=key,
            require_signing=m.require_signing, transport=transport))
        ticker = make_ticker(cfg, link, mocap)
        loop = OffboardLoop(cfg, link=link, mocap=mocap, ticker=ticker, mission=mission, log=log,
                            abort_requested=abort_requested, stop_requested=stop_requested, on_status=on_status,
                            max_duration_s=max_duration_s)
        if on_ready is not None:
            on_ready()
        result = loop.run()
        result.counters["link"] = _counters_dict(link.counters())
        result.counters["flavour"] = link.flavour
        result.log_path = str(path)
    return result


def _wait_for_peer(session, timeout_s: float) -> bool:
    """Lockstep: block (wall clock) until the session is connected to a peer or router; ``False`` on timeout.

    The vehicle starts its mocap stream at the first answered sync and waits only briefly for our subscriber; a
    session still retrying its connect (the vehicle was not listening yet when we opened it: Zenoh retries after
    1 s, then 2 s...) would miss the first poses, and the flight would start at a wall-clock-dependent sim time.
    """
    deadline = time.monotonic() + timeout_s
    info = session.info
    while not (any(True for _ in info.peers_zid()) or any(True for _ in info.routers_zid())):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.002)
    return True


def _counters_dict(counters) -> dict:
    if hasattr(counters, "__dataclass_fields__"):
        return {k: getattr(counters, k) for k in counters.__dataclass_fields__}
    return dict(counters)
