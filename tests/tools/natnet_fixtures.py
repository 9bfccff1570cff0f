"""Helpers of the NatNet bridge tests: a bridge on a thread, a Zenoh collector, a mocap log, the expected poses."""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time

import zenoh

from interfaces.frames import MocapFrame
from interfaces.pose_wire import PoseSample, decode_pose, pose_key
from interfaces.zenoh_session import open_session
from tests.tools.mocap_fixtures import truth
from tools.mocap_bridge.config import MocapBridgeConfig, MocapBridgeError
from tools.mocap_bridge.run import run
from tools.mocap_log import MocapLogWriter, MocapRecord


class BridgeThread:
    """``tools.mocap_bridge.run.run`` on a thread; ``close()`` stops it and re-raises nothing (see ``error``)."""

    def __init__(self, cfg: MocapBridgeConfig, *, library=None) -> None:
        self.cfg = cfg
        self.stop = threading.Event()
        self.result: dict = {}
        self.error: MocapBridgeError | None = None
        self.status: list[str] = []
        self._thread = threading.Thread(target=self._run, args=(library,), daemon=True)
        self._thread.start()

    def _run(self, library) -> None:
        try:
            self.result = run(self.cfg, stop=self.stop, on_status=self.status.append, library=library)
        except MocapBridgeError as exc:
            self.error = exc

    def join(self, timeout_s: float = 10.0) -> None:
        self._thread.join(timeout_s)

    def close(self) -> None:
        self.stop.set()
        self.join()

    def __enter__(self) -> BridgeThread:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def session_to(endpoint: str, timeout_s: float = 15.0):
    """A Zenoh session connected to a bridge's endpoint once it listens (a peer that finds nobody retries only
    later, which a loaded machine turns into lost samples)."""
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection((host, int(port)), timeout=0.5).close()
            break
        except OSError:
            if time.monotonic() > deadline:
                raise AssertionError(f"nothing listens on {endpoint}") from None
            time.sleep(0.02)
    with open_session(connect=[endpoint]) as session:
        yield session


def wait_ready(server, timeout_s: float = 10.0) -> None:
    """The bridge connected and asked the data descriptions (then it can name the bodies)."""
    assert server.wait_for_client(timeout_s)
    deadline = time.monotonic() + timeout_s
    while server.counters["model_definitions"] == 0:
        assert time.monotonic() < deadline, "the bridge never asked the data descriptions"
        time.sleep(0.01)
    time.sleep(0.3)  # the answer is read at the bridge's next poll


class Collector:
    """Every decoded sample of some bodies, in arrival order (a plain subscriber: MocapInput keeps only one)."""

    def __init__(self, session: zenoh.Session, bodies: list[str]) -> None:
        self.samples: dict[str, list[PoseSample]] = {b: [] for b in bodies}
        self._lock = threading.Lock()
        self._subs = [session.declare_subscriber(pose_key(b), self._make(b)) for b in bodies]

    def _make(self, body: str):
        def on_sample(sample: zenoh.Sample) -> None:
            with self._lock:
                self.samples[body].append(decode_pose(sample.payload.to_bytes()))
        return on_sample

    def wait_for(self, body: str, n: int, timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.samples[body]) >= n:
                    return True
            time.sleep(0.01)
        return False

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def write_log(path, bodies=("quad", "body2", "ghost"), n: int = 120, rate_hz: float = 120.0,
              untracked=(10, 11, 12, 50), t0_ns: int = 1_700_000_000_000_000_000) -> list[MocapRecord]:
    """A log of ``n`` frames of every body (the known motion of ``mocap_fixtures.truth``); the frames in
    ``untracked`` lose the first body."""
    records = []
    with MocapLogWriter(path) as w:
        for k in range(n):
            t_cap = t0_ns + round(k * 1e9 / rate_hz)
            for i, body in enumerate(bodies):
                tracked = not (i == 0 and k in untracked)
                p, q = truth(k / rate_hz, i)
                r = MocapRecord(body, k, t_cap, t_cap + 4_000_000 + 1000 * i, t_cap + 5_000_000, tracked,
                                p if tracked else None, q if tracked else None)
                w.write(r)
                records.append(r)
    return records


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def expected_pose(record: MocapRecord, frame: MocapFrame):
    """What the bridge must publish for a record: the emulator's mapping to Motive's axes, float32 on the wire,
    the bridge's mapping back."""
    p, q = frame.from_ned(record.position_ned, record.q_frd_ned)
    p32 = tuple(_f32(v) for v in p)
    q32 = tuple(_f32(v) for v in q)
    return frame.to_ned(p32, q32)
