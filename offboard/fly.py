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
from offboard.ticker import LockstepTicker, RealtimeTicker

SWITCH_INTERVAL_S = 0.0005


def run(cfg: OffboardConfig, *, mission: Mission | None = None, log_path: str | Path | None = None,
        abort_requested: Callable[[], bool] = lambda: False, stop_requested: Callable[[], bool] = lambda: False,
        on_status: Callable[[dict], None] | None = None,
        on_ready: Callable[[], None] | None = None, max_duration_s: float | None = None,
        zenoh_config_file: str | None = None, transport=None, session=None) -> FlightResult:
    """Fly ``cfg`` (see ``offboard.config``) and return the result; the flight log is at ``result.log_path``.

    ``transport`` / ``session``: a MAVLink transport and a Zenoh-shaped session to use instead of opening
    ``cfg.mavlink.connstr`` and ``cfg.zenoh`` (``tools.memory_flight``: both in memory); the caller closes them.
    """
    # The loop shares the GIL with the link reader, the Zenoh callback and the log writer: a short switch interval
    # bounds how long a send waits to get it back (5 ms by default, a whole tick at 250 Hz).
    sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
    mission = mission if mission is not None else build_mission(cfg.mission)
    path = Path(log_path) if log_path else (Path(cfg.log.path) if cfg.log.path else default_log_path())
    key = load_signing_key(cfg.mavlink.signing_key_file) if cfg.mavlink.signing_key_file else None
    m = cfg.mavlink
    connect = cfg.zenoh.connect or (() if cfg.zenoh.listen else DEFAULT_CONNECT)
    with contextlib.ExitStack() as stack:
        log = FlightLogWriter.open(path, queue_size=cfg.log.queue_size, flush_interval_s=cfg.log.flush_interval_s,
                                   min_free_bytes=int(cfg.log.min_free_mb * 1024 * 1024))
        stack.callback(log.close)
        cfg_dict = config_to_dict(cfg)
        cfg_dict["mission_repr"] = repr(mission)
        log.log_config(cfg_dict)
        if session is None:
            session = stack.enter_context(open_session(listen=cfg.zenoh.listen, connect=connect,
                                                       config_file=zenoh_config_file))
        mocap = stack.enter_context(MocapInput(session, cfg.body, fmt=cfg.zenoh.pose_format,
                                               ros2_key=cfg.zenoh.ros2_key or None, clock_ns=time.time_ns))
        link = stack.enter_context(MavlinkLink(
            m.connstr, source_system=m.system_id, source_component=m.component_id, target_system=m.target_system,
            target_component=m.target_component, flavour=m.flavour, signing_key=key,
            require_signing=m.require_signing, transport=transport))
        if cfg.lockstep:
            ticker = LockstepTicker(link, mocap, cfg.dt_min_s, cfg.dt_max_s, resend_s=cfg.lockstep_resend_s)
        else:
            ticker = RealtimeTicker(cfg.rate_hz, cfg.dt_min_s, cfg.dt_max_s)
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


def _counters_dict(counters) -> dict:
    if hasattr(counters, "__dataclass_fields__"):
        return {k: getattr(counters, k) for k in counters.__dataclass_fields__}
    return dict(counters)
