"""``pvtol natnet-server``: a mocap log played over real UDP as OptiTrack Motive streams it (``NatNetServer``).

The records captured at one time (all bodies of one mocap frame) become one NAT_FRAMEOFDATA; the bodies get
streaming ids 1, 2, ... in the log's order (``RigidBodyDescription``s answer NAT_REQUEST_MODELDEF with their names,
or the Motive names given);
frame numbers count the frames from ``first_frame``. Poses go out in Motive's axes (``frame``, default Y-up, float32 on
the wire); an untracked record is a body with the tracking-valid flag clear.

Stamps (``stamps``): ``log`` puts the log's capture and publish times on the host clock as they are (a 1 GHz clock
makes them exact: ``--stamp server`` on the bridge gets them back bit for bit); ``now`` re-stamps with the server's
clock at the time of sending, keeping the log's capture-to-publish latency as Motive's latency figure.
Pacing: ``speed`` times real time between capture times (0: as fast as possible).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

from interfaces.frames import MocapFrame
from interfaces.natnet.frame import FrameOfData
from interfaces.natnet.messages import RigidBodyDescription
from sim_bridge.natnet_server import NatNetServer, rigid_body_from_ned, stamped_frame
from tools.mocap_log import MocapRecord, read_mocap_log

STAMPS = ("log", "now")


def body_ids(records: list[MocapRecord]) -> dict[str, int]:
    """Streaming ids 1, 2, ... of the bodies in the order they first appear."""
    ids: dict[str, int] = {}
    for r in records:
        ids.setdefault(r.body, len(ids) + 1)
    return ids


def body_descriptions(ids: dict[str, int], names: dict[str, str] | None = None) -> list[RigidBodyDescription]:
    """The data descriptions: each log body under its Motive name (``names``: log body -> Motive name, which may
    hold characters a body key cannot, as "Rigid Body 1")."""
    names = names or {}
    return [RigidBodyDescription(names.get(body, body), i) for body, i in ids.items()]


def frames_of(records: list[MocapRecord]) -> Iterator[list[MocapRecord]]:
    """Records grouped by capture time, in time order (one group per mocap frame)."""
    group: list[MocapRecord] = []
    for r in sorted(records, key=lambda r: r.t_capture_ns):
        if group and r.t_capture_ns != group[0].t_capture_ns:
            yield group
            group = []
        group.append(r)
    if group:
        yield group


def build_frame(server: NatNetServer, frame_number: int, group: list[MocapRecord], ids: dict[str, int],
                frame: MocapFrame, t_now_ns: int | None) -> FrameOfData:
    rbs = tuple(rigid_body_from_ned(ids[r.body], frame, r.position_ned or (0.0, 0.0, 0.0),
                                    r.q_frd_ned or (1.0, 0.0, 0.0, 0.0), r.tracked) for r in group)
    t_cap, t_pub = group[0].t_capture_ns, group[0].t_publish_ns
    if t_now_ns is not None:
        t_cap, t_pub = t_now_ns - (t_pub - t_cap), t_now_ns
    return stamped_frame(server, frame_number, rbs, t_cap, t_pub)


def play(records: list[MocapRecord], server: NatNetServer, *, frame: MocapFrame | None = None, speed: float = 1.0,
         stamps: str = "now", loop: bool = False, first_frame: int = 0, stop: threading.Event | None = None,
         wall_ns=time.time_ns) -> dict:
    """Stream the records (module docstring); returns ``{"frames": n, "loops": k}``."""
    if stamps not in STAMPS:
        raise ValueError(f"natnet play stamps {stamps!r} must be one of {', '.join(STAMPS)}")
    frame = frame or MocapFrame("yup")
    ids = body_ids(records)
    groups = list(frames_of(records))
    n = loops = 0
    number = first_frame
    while groups and not (stop is not None and stop.is_set()):
        t0_log = groups[0][0].t_capture_ns
        t0_wall = time.monotonic()
        for group in groups:
            if stop is not None and stop.is_set():
                break
            if speed > 0:
                delay = t0_wall + (group[0].t_capture_ns - t0_log) * 1e-9 / speed - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            t_now = wall_ns() if stamps == "now" else None
            server.send_frame(build_frame(server, number % (1 << 31), group, ids, frame, t_now))
            number += 1
            n += 1
        loops += 1
        if not loop:
            break
    return {"frames": n, "loops": loops}


def serve_log(path: str | Path, names: dict[str, str] | None = None,
              **server_options) -> tuple[NatNetServer, list[MocapRecord]]:
    """A server describing the log's bodies, and the log's records (the caller plays and closes)."""
    log = read_mocap_log(path)
    if not log.records:
        raise ValueError(f"{path}: no mocap records")
    return NatNetServer(body_descriptions(body_ids(log.records), names), **server_options), log.records
