"""The bridge's loop: source -> publisher until stopped, with the status line and the "nothing arrives" error.

``run(cfg, *, session=None, stop=None, on_status=print, library=None)`` returns the counters (JSON-able). It raises
``MocapBridgeError`` (one line, for the CLI) when the source cannot open, when no frame arrives within
``cfg.timeout_s`` of the start (the message says what was heard: no server info, server info but no frames, frames
that do not decode), or for an unsupported NatNet version. After the first frame, a silent mocap is not an error:
the source reconnects (NatNet: NAT_CONNECT every second) and the status line says how long it has been silent; a
source that cannot reconnect (libmotioncapture's) raises ``MocapBridgeError`` after ``cfg.timeout_s`` of silence.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import zenoh

from interfaces.frames import system_frame
from interfaces.zenoh_session import DEFAULT_LISTEN, open_session, wait_for_subscribers
from tools.mocap_bridge.config import MocapBridgeConfig, MocapBridgeError
from tools.mocap_bridge.publisher import PosePublisher
from tools.mocap_bridge.sources import open_source
from tools.mocap_bridge.stats import status_line


def _open_session(cfg: MocapBridgeConfig) -> zenoh.Session:
    listen = cfg.zenoh_listen or (() if cfg.zenoh_connect else DEFAULT_LISTEN)
    try:
        return open_session(listen, cfg.zenoh_connect, cfg.zenoh_config)
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own types
        reason = str(exc).split(" at /")[0]  # zenoh appends its Rust source locations
        raise MocapBridgeError(f"zenoh listen {list(listen)} connect {list(cfg.zenoh_connect)}: {reason}") from None


def _wait_subscribers(publisher: PosePublisher, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    for pub in publisher.publishers():
        wait_for_subscribers(pub, max(0.0, deadline - time.monotonic()))


def run(cfg: MocapBridgeConfig, *, session: zenoh.Session | None = None, stop: threading.Event | None = None,
        on_status: Callable[[str], None] | None = print, library=None) -> dict:
    """Bridge until ``stop``, ``cfg.duration_s`` or Ctrl-C (module docstring)."""
    own = session is None
    session = _open_session(cfg) if own else session
    source = None
    publisher = None
    try:
        frame = system_frame(cfg.system, cfg.up, cfg.yaw_offset_rad)
        publisher = PosePublisher(session, frame, cfg.bodies, reorder_window=cfg.reorder_window,
                                  block_on_congestion=cfg.block_on_congestion)
        if cfg.wait_subscriber_s > 0:
            _wait_subscribers(publisher, cfg.wait_subscriber_s)
        source = open_source(cfg, library)
        return _loop(cfg, source, publisher, stop, on_status)
    finally:
        if source is not None:
            source.close()
        if publisher is not None:
            publisher.close()
        if own:
            session.close()


def _loop(cfg, source, publisher: PosePublisher, stop, on_status) -> dict:
    t0 = time.monotonic()
    deadline = None if cfg.duration_s is None else t0 + cfg.duration_s
    t_status = t0
    t_last_frame: float | None = None
    frames = 0
    try:
        while not (stop is not None and stop.is_set()):
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                break
            batch = source.poll(0.05)
            now = time.monotonic()
            for observations in batch:
                publisher.publish(observations)
            if batch:
                frames += len(batch)
                t_last_frame = now
            elif t_last_frame is None and now - t0 >= cfg.timeout_s:
                raise MocapBridgeError(f"nothing within {cfg.timeout_s:g} s: {source.diagnose()}")
            elif t_last_frame is not None and not source.reconnects and now - t_last_frame >= cfg.timeout_s:
                raise MocapBridgeError(source.diagnose_lost(now - t_last_frame))
            if cfg.status_s > 0 and on_status is not None and now - t_status >= cfg.status_s:
                silent = now - t_last_frame if t_last_frame is not None and now - t_last_frame >= 1.0 else None
                on_status(_status(source, publisher, now - t_status, silent))
                t_status = now
    except KeyboardInterrupt:
        pass
    return _result(cfg, source, publisher, frames, time.monotonic() - t0)


def _decode_errors(source) -> int:
    return sum(source.counters().get("decode_errors", {}).values())


def _status(source, publisher: PosePublisher, interval_s: float, silent_s: float | None) -> str:
    windows = {name: b.stats.window(interval_s) for name, b in publisher.bodies.items()}
    totals = {name: b.stats for name, b in publisher.bodies.items()}
    return status_line(f"mocap-bridge {source.describe()}", windows, totals, _decode_errors(source), silent_s,
                       source.reconnects)


def _result(cfg, source, publisher: PosePublisher, frames: int, wall_s: float) -> dict:
    return {
        "system": cfg.system,
        "server": source.describe(),
        "frames": frames,
        "wall_s": wall_s,
        "unnamed": publisher.unnamed,
        "bodies": {name: b.stats.as_dict() | {"last_seq": b.seq} for name, b in publisher.bodies.items()},
        "source": source.counters(),
    }
