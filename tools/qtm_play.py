"""``pvtol qtm-server``: a mocap log played over the QTM RT protocol as Qualisys Track Manager streams it.

The records captured at one time (all bodies of one mocap frame) become one QTM frame; the bodies are the log's, in
the order they first appear (``GetParameters 6D`` names them). Poses go out in QTM's axes (``frame``, Z-up by
default); a body missing from a frame or untracked is NaN, as QTM sends it. Frame numbers count from
``first_frame``; the timestamp is the log's capture time since its first frame [µs], as QTM stamps a measurement.
Pacing: ``speed`` times real time between capture times (0: as fast as possible).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from interfaces.frames import MocapFrame
from sim_bridge.qtm_server import QtmServer, qtm_pose_from_ned
from tools.mocap_log import MocapRecord, read_mocap_log
from tools.natnet_play import body_ids, frames_of


def play(records: list[MocapRecord], server: QtmServer, *, frame: MocapFrame | None = None, speed: float = 1.0,
         loop: bool = False, first_frame: int = 1, stop: threading.Event | None = None) -> dict:
    """Stream the records (module docstring); returns ``{"frames": n, "loops": k}``."""
    frame = frame or MocapFrame("zup")
    index = {b: i for i, b in enumerate(server.bodies)}
    groups = list(frames_of(records))
    n = loops = 0
    number = first_frame
    t_first = groups[0][0].t_capture_ns if groups else 0
    span_ns = groups[-1][0].t_capture_ns - t_first if groups else 0
    period_ns = span_ns // max(len(groups) - 1, 1)
    while groups and not (stop is not None and stop.is_set()):
        t0_wall = time.monotonic()
        offset_ns = loops * (span_ns + period_ns)
        for group in groups:
            if stop is not None and stop.is_set():
                break
            if speed > 0:
                delay = t0_wall + (group[0].t_capture_ns - t_first) * 1e-9 / speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            poses = [None] * len(server.bodies)
            for r in group:
                if r.tracked:
                    poses[index[r.body]] = qtm_pose_from_ned(frame, r.position_ned, r.q_frd_ned)
            stamp_us = (group[0].t_capture_ns - t_first + offset_ns) // 1000
            server.send_frame(number % (1 << 32), stamp_us, poses)
            number += 1
            n += 1
        loops += 1
        if not loop:
            break
    return {"frames": n, "loops": loops}


def serve_log(path: str | Path, **server_options) -> tuple[QtmServer, list[MocapRecord]]:
    """A server describing the log's bodies, and the log's records (the caller plays and closes)."""
    log = read_mocap_log(path)
    if not log.records:
        raise ValueError(f"{path}: no mocap records")
    return QtmServer(list(body_ids(log.records)), **server_options), log.records
