"""Lockstep replay (``pvtol replay LOG --lockstep``): the replay publishes a log on Zenoh and the offboard-side
consumer runs one tick per sync point, so the two advance together, deterministically, however loaded the machine.

The handshake is docs/contracts.md "Replay lockstep handshake". In short, on ``pvtol/lockstep/<name>/sync`` (replay
-> consumer) and ``pvtol/lockstep/<name>/ack`` (consumer -> replay), JSON payloads:

1. consumer: ``{"hello": <body>}`` (re-sent every 0.1 s) -> replay: sync ``{"k": -1, ...}`` (ready), or
   ``{"k": -1, "error": ...}`` (e.g. no such body in the log);
2. consumer: ack ``{"k": k - 1, "next_t_ns": T}`` -> replay publishes, on ``mocap/<body>/pose``, every pose of the
   window with ``t_capture_ns <= T`` not yet published, then sync ``{"k": k, "t_ns": T, "seq": {body: newest seq
   or -1}, "published": n}``;
3. the consumer waits until its ``MocapInput`` holds the announced seq, feeds what it received, runs its tick, and
   acks with its next request; ack ``{"k": k, "done": true}`` ends the run (answered by sync ``{"k": k + 1,
   "done": true}``).

Who defines the schedule: the consumer, in its acks. It is the offline replay engine
(``tools.offline_replay.replay_offline``) with a ``PoseSource`` fed from Zenoh: the engine reads the log for what
the offboard side knows anyway in a regression run (the config, ticks, references and events of a flight log; the
tick grid of a mocap-only log) and says which poses each tick is due, by their capture times; this module requests
those capture times as sync points and feeds the estimator the samples *as received* by the offboard's own
subscriber (``offboard.mocap_input.MocapInput``, with its reject checks), never the file's records. A tick with
several poses due gets one sync per pose (the input keeps only its newest sample); a tick with none still syncs,
with the previous ``T``. So the tick schedule and the poses every tick sees are exactly the offline replay's, and
the output is bit for bit the same (tested).

The clock is the log's own capture clock: poses keep the log's ``seq``, ``t_capture_ns`` and ``t_publish_ns``
(nothing is re-stamped, as the vehicle lockstep uses sim time for both stamps), and the receive time the output
records for a pose is the ``T`` of the sync that delivered it.

``tools.replay_lockstep_run.run_lockstep(LockstepConfig(...), stop_event=..., progress=...) -> LockstepResult``
runs both sides in one process: two Zenoh sessions (peer mode; the replay listens or connects as ``pvtol replay``
does, the consumer connects to it), the replay in a thread. ``LockstepPublisher`` and ``LockstepPoses`` are the two
sides on their own.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from interfaces.pose_wire import encode_pose, pose_key
from interfaces.zenoh_session import wait_for_subscribers
from offboard.mocap_input import MocapInput
from tools.mocap_log import MocapRecord, read_mocap_log
from tools.replay import ReplayConfig, _window

__all__ = ["LockstepPublisher", "LockstepPoses", "LockstepTimeout", "LockstepStopped", "PublisherStats",
           "ConsumerStats", "sync_key", "ack_key", "default_out_path", "DEFAULT_NAME"]

DEFAULT_NAME = "replay"
RESEND_S = 0.1
"""A pending hello, sync or ack is sent again after this much wall time without an answer."""


class LockstepTimeout(TimeoutError):
    """The other side did not answer within the wall-clock bound; the message names what was not answered."""


class LockstepStopped(Exception):
    """The run was stopped (``stop_event``) before the end."""


def _check_name(name: str) -> str:
    pose_key(name)  # same alphabet as body names
    return name


def sync_key(name: str = DEFAULT_NAME) -> str:
    """``pvtol/lockstep/<name>/sync``: replay -> consumer."""
    return f"pvtol/lockstep/{_check_name(name)}/sync"


def ack_key(name: str = DEFAULT_NAME) -> str:
    """``pvtol/lockstep/<name>/ack``: consumer -> replay."""
    return f"pvtol/lockstep/{_check_name(name)}/ack"


def default_out_path(log_path: str | Path, controller: str) -> Path:
    """``<log stem>-lockstep-<law>.mcap`` beside the log."""
    p = Path(log_path)
    return p.with_name(f"{p.stem}-lockstep-{controller}.mcap")


def _declare_reliable(session: zenoh.Session, key: str) -> zenoh.Publisher:
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE, express=True)


class _Slot:
    """The newest JSON message of a key (by ``k``), under a condition: a late duplicate never replaces it."""

    def __init__(self) -> None:
        self.cond = threading.Condition(threading.Lock())
        self.msg: dict | None = None
        self.hello: str | None = None
        self.malformed = 0

    def __call__(self, sample: zenoh.Sample) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
            if not isinstance(msg, dict):
                raise ValueError("not an object")
        except ValueError:
            with self.cond:
                self.malformed += 1
            return
        with self.cond:
            if "hello" in msg:
                self.hello = str(msg["hello"])
            elif isinstance(msg.get("k"), int) and (self.msg is None or msg["k"] > self.msg["k"]):
                self.msg = msg
            else:
                return
            self.cond.notify_all()

    def newest_k(self) -> int | None:
        return None if self.msg is None else self.msg["k"]


def _put(pub: zenoh.Publisher, msg: dict) -> None:
    pub.put(json.dumps(msg, separators=(",", ":")).encode())


def _never() -> bool:
    return False


def _wait_newest(slot: _Slot, k: int, timeout_s: float, resend: Callable[[], None], halt: Callable[[], bool],
                 what: Callable[[], str]) -> dict:
    """Block until ``slot`` holds a message with ``k`` >= ``k``; ``resend()`` every ``RESEND_S`` meanwhile.
    ``LockstepTimeout(what())`` after ``timeout_s`` of wall time, ``LockstepStopped`` as soon as ``halt()``."""
    now = time.monotonic()
    deadline, again = now + timeout_s, now + RESEND_S
    with slot.cond:
        while True:
            m = slot.msg
            if m is not None and m["k"] >= k:
                return m
            if halt():
                raise LockstepStopped("lockstep replay stopped")
            now = time.monotonic()
            if now >= deadline:
                raise LockstepTimeout(what())
            if now >= again:
                slot.cond.release()
                try:
                    resend()
                finally:
                    slot.cond.acquire()
                again = now + RESEND_S
                continue
            slot.cond.wait(min(deadline, again) - now)


# ---------------------------------------------------------------------------------------------------- replay
@dataclass
class PublisherStats:
    """What the replay side did. ``sync_points``: syncs answered with the poses up to a requested T (the ready and
    bye syncs not counted); ``position_s``: the newest requested T, in seconds from the window's first sample."""

    sync_points: int = 0
    published: int = 0
    untracked: int = 0
    per_body: dict[str, int] = field(default_factory=dict)
    window_samples: int = 0
    window_s: float = 0.0
    position_s: float = 0.0
    wall_s: float = 0.0
    """From the consumer's hello to its done [s]."""
    log_truncated: bool = False
    finished: bool = False
    """The consumer said done (a complete run)."""

    @property
    def sync_rate_hz(self) -> float:
        return self.sync_points / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def realtime_factor(self) -> float:
        """Log time advanced per wall time."""
        return self.position_s / self.wall_s if self.wall_s > 0 else 0.0

    def progress_line(self, width: int = 30) -> str:
        frac = 0.0 if self.window_s <= 0 else min(1.0, self.position_s / self.window_s)
        bar = "#" * int(round(frac * width))
        return (f"[{bar:<{width}}] {100 * frac:5.1f}%  {self.position_s:7.2f}/{self.window_s:.2f} s  "
                f"{self.published} samples  lockstep  {self.sync_points} syncs  {self.realtime_factor:.1f}x")


class LockstepPublisher:
    """The replay side on an open session; ``run()`` blocks until the consumer is done, or raises.

    Publishes the poses of the ``start_s`` .. ``end_s`` window (``pvtol replay``'s window) of every body, as logged
    (seq, capture and publish times), only when a consumer asks (docs/contracts.md "Replay lockstep handshake").
    ``hello_timeout_s``: how long to wait for a consumer's hello; ``timeout_s``: for each ack (wall clock).
    ``halt()`` true abandons the run (``LockstepStopped``). ``progress(stats)`` is called about every
    ``progress_interval_s``, between syncs.
    """

    def __init__(self, session: zenoh.Session, log: str | Path, *, name: str = DEFAULT_NAME,
                 start_s: float | None = None, end_s: float | None = None, timeout_s: float = 5.0,
                 hello_timeout_s: float = 30.0, halt: Callable[[], bool] = _never,
                 progress: Callable[[PublisherStats], None] | None = None,
                 progress_interval_s: float = 0.25) -> None:
        if not (timeout_s > 0 and hello_timeout_s > 0):
            raise ValueError("lockstep timeouts must be > 0 s")
        self.session = session
        self.log = Path(log)
        self.sync_key, self.ack_key = sync_key(name), ack_key(name)
        self.window = ReplayConfig(log=self.log, speed=None, start_s=start_s, end_s=end_s)  # checks the window
        self.timeout_s, self.hello_timeout_s = timeout_s, hello_timeout_s
        self.halt = halt
        self.progress, self.progress_interval_s = progress, progress_interval_s
        self.stats = PublisherStats()

    def run(self) -> PublisherStats:
        log = read_mocap_log(self.log)
        items, _, _ = _window(log.records, self.window)
        st = self.stats
        st.window_samples, st.window_s, st.log_truncated = len(items), items[-1].offset_ns / 1e9, log.truncated
        t_w0 = items[0].record.t_capture_ns
        bodies = list(dict.fromkeys(it.body for it in items))
        st.per_body = dict.fromkeys(bodies, 0)
        acks = _Slot()
        sub = self.session.declare_subscriber(self.ack_key, acks)
        sync_pub = _declare_reliable(self.session, self.sync_key)
        pubs = {b: _declare_reliable(self.session, pose_key(b)) for b in bodies}
        try:
            self._hello(acks, sync_pub, pubs)
            seqs = dict.fromkeys(bodies, -1)
            pending = {"k": -1, "t_ns": None, "seq": dict(seqs), "published": 0}
            _put(sync_pub, pending)
            wall0 = time.perf_counter()
            next_prog = wall0 + self.progress_interval_s
            k, i, n = 0, 0, len(items)
            while True:
                ack = self._wait_ack(acks, k - 1, sync_pub, pending)
                if ack.get("done"):
                    st.wall_s = time.perf_counter() - wall0
                    _put(sync_pub, {"k": k, "done": True})
                    st.finished = True
                    if self.progress is not None:
                        self.progress(st)
                    break
                t_ns = ack.get("next_t_ns")
                if not isinstance(t_ns, int) or isinstance(t_ns, bool):
                    raise ValueError(f"lockstep replay: ack {k - 1} on {self.ack_key} has no integer next_t_ns "
                                     f"(got {t_ns!r})")
                while i < n and items[i].record.t_capture_ns <= t_ns:
                    it = items[i]
                    rec: MocapRecord = it.record
                    sample = rec.to_sample()
                    pubs[it.body].put(encode_pose(sample))
                    seqs[it.body] = sample.seq & 0xFFFFFFFF
                    st.published += 1
                    st.per_body[it.body] += 1
                    st.untracked += not rec.tracked
                    i += 1
                pending = {"k": k, "t_ns": t_ns, "seq": dict(seqs), "published": st.published}
                _put(sync_pub, pending)
                st.sync_points += 1
                st.position_s = max(st.position_s, (t_ns - t_w0) / 1e9)
                k += 1
                if self.progress is not None:
                    now = time.perf_counter()
                    if now >= next_prog:
                        st.wall_s = now - wall0
                        self.progress(st)
                        next_prog = now + self.progress_interval_s
        finally:
            time.sleep(0.05)  # let the last sync leave the socket before undeclaring
            for p in (*pubs.values(), sync_pub):
                p.undeclare()
            sub.undeclare()
        return st

    def _hello(self, acks: _Slot, sync_pub: zenoh.Publisher, pubs: dict[str, zenoh.Publisher]) -> str:
        deadline = time.monotonic() + self.hello_timeout_s
        with acks.cond:
            while acks.hello is None:
                if self.halt():
                    raise LockstepStopped("lockstep replay stopped")
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise LockstepTimeout(
                        f"lockstep replay: no consumer said hello on {self.ack_key} within {self.hello_timeout_s:g} "
                        "s (is it running, on the same Zenoh network, with the same lockstep name?)")
                acks.cond.wait(min(remaining, RESEND_S))
            body = acks.hello
        if body not in pubs:
            error = f"the consumer asks for body {body!r}; the log's window has {', '.join(pubs)}"
            wait_for_subscribers(sync_pub, self.timeout_s)
            _put(sync_pub, {"k": -1, "error": error})
            raise ValueError(f"lockstep replay: {error}")
        for key, pub in ((pose_key(body), pubs[body]), (self.sync_key, sync_pub)):
            if not wait_for_subscribers(pub, self.timeout_s):
                raise LockstepTimeout(f"lockstep replay: the consumer said hello but its subscriber on {key} did "
                                      f"not match within {self.timeout_s:g} s")
        return body

    def _wait_ack(self, acks: _Slot, k: int, sync_pub: zenoh.Publisher, pending: dict) -> dict:
        """The consumer's ack of sync ``k``, re-sending sync ``k`` while it is missing."""
        def what() -> str:
            when = "the ready sync" if k < 0 else f"sync {k} (T = {pending['t_ns']} ns on the log's capture clock)"
            return (f"lockstep replay: no ack of {when} on {self.ack_key} within {self.timeout_s:g} s: the consumer "
                    "stopped answering")

        return _wait_newest(acks, k, self.timeout_s, lambda: _put(sync_pub, pending), self.halt, what)


# ---------------------------------------------------------------------------------------------------- consumer
@dataclass
class ConsumerStats:
    """What the consumer side saw. ``received``: samples that arrived on its pose key (valid or not, hostile
    included); ``rejects``: ``MocapInput``'s counters by reason; ``consumed``: samples fed to the estimator."""

    sync_points: int = 0
    consumed: int = 0
    received: int = 0
    rejects: dict[str, int] = field(default_factory=dict)

    @property
    def rejected(self) -> int:
        """Rejected samples (an untracked sample is valid: not counted)."""
        return sum(v for r, v in self.rejects.items() if r != "untracked")


class LockstepPoses:
    """The consumer side: a ``tools.offline_replay.PoseSource`` whose poses come through Zenoh, one sync point
    per tick (and per extra pose due in a tick). Call ``finish()`` after a complete run, ``close()`` always."""

    def __init__(self, session: zenoh.Session, *, name: str = DEFAULT_NAME, timeout_s: float = 5.0,
                 hello_timeout_s: float = 30.0, halt: Callable[[], bool] = _never) -> None:
        if not (timeout_s > 0 and hello_timeout_s > 0):
            raise ValueError("lockstep timeouts must be > 0 s")
        self.session = session
        self.sync_key, self.ack_key = sync_key(name), ack_key(name)
        self.timeout_s, self.hello_timeout_s = timeout_s, hello_timeout_s
        self.halt = halt
        self.stats = ConsumerStats()
        self.body: str | None = None
        self.mocap: MocapInput | None = None
        self._syncs = _Slot()
        self._sub = None
        self._ack: zenoh.Publisher | None = None
        self._k = -1
        self._t_ns = -1
        self._due: list[int] = []
        self._fed_seq: int | None = None
        self._done = False

    @property
    def info(self) -> dict:
        return {"source": "zenoh lockstep", "pose_key": None if self.body is None else pose_key(self.body),
                "sync_key": self.sync_key, "ack_key": self.ack_key}

    # --- PoseSource --------------------------------------------------------------------------------------------
    def start(self, body: str) -> None:
        self.body = body
        self.mocap = MocapInput(self.session, body)
        self._sub = self.session.declare_subscriber(self.sync_key, self._syncs)
        self._ack = _declare_reliable(self.session, self.ack_key)
        if not wait_for_subscribers(self._ack, self.hello_timeout_s):
            raise LockstepTimeout(f"lockstep consumer: no lockstep replay subscribed to {self.ack_key} within "
                                  f"{self.hello_timeout_s:g} s (is it running, on the same Zenoh network?)")
        hello = {"hello": body}
        _put(self._ack, hello)
        ready = _wait_newest(self._syncs, -1, self.hello_timeout_s, lambda: _put(self._ack, hello), self.halt,
                             lambda: f"lockstep consumer: the replay did not answer the hello on {self.sync_key} "
                                     f"within {self.hello_timeout_s:g} s")
        if "error" in ready:
            raise ValueError(f"lockstep replay: {ready['error']}")

    def pose(self, rec: MocapRecord) -> Iterable:
        # Only the capture time is taken from the file: it is the sync point that delivers this pose.
        self._due.append(rec.t_capture_ns)
        return ()

    def tick(self) -> Iterable:
        due = self._due
        if not due:
            self._sync(self._t_ns)
            return ()
        fed = []
        for t_ns in due:
            self._sync(t_ns)
            got = self._take()
            if got is not None:
                fed.append(got)
        due.clear()
        return fed

    # --- end ----------------------------------------------------------------------------------------------------
    def finish(self) -> None:
        """Tell the replay the run is complete and wait for its answer."""
        if self._ack is None or self._done:
            return
        done = {"k": self._k, "done": True}
        _put(self._ack, done)
        _wait_newest(self._syncs, self._k + 1, self.timeout_s, lambda: _put(self._ack, done), self.halt,
                     lambda: f"lockstep consumer: the replay did not acknowledge the end on {self.sync_key} within "
                             f"{self.timeout_s:g} s")
        self._done = True

    def close(self) -> None:
        if self.mocap is not None:
            self.stats.received, self.stats.rejects = self.mocap.received, self.mocap.rejects
            self.mocap.close()
            self.mocap = None
        for d in (self._sub, self._ack):
            if d is not None:
                d.undeclare()
        self._sub = self._ack = None

    # --- internals ----------------------------------------------------------------------------------------------
    def _sync(self, t_ns: int) -> None:
        k = self._k + 1
        ack = {"k": self._k, "next_t_ns": t_ns}
        _put(self._ack, ack)
        msg = _wait_newest(self._syncs, k, self.timeout_s, lambda: _put(self._ack, ack), self.halt,
                           lambda: f"lockstep consumer: no sync {k} (T = {t_ns} ns) from the replay on "
                                   f"{self.sync_key} within {self.timeout_s:g} s: the replay stopped answering")
        if msg.get("done") or "seq" not in msg:
            raise ValueError(f"lockstep consumer: the replay ended the run at sync {k}")
        self._k, self._t_ns = k, t_ns
        self.stats.sync_points += 1
        seq = msg["seq"].get(self.body, -1)
        if seq >= 0 and not self.mocap.wait_for_seq(seq, self.timeout_s):
            raise LockstepTimeout(f"lockstep consumer: pose seq {seq} of body {self.body!r}, announced by sync {k}, "
                                  f"did not arrive on {pose_key(self.body)} within {self.timeout_s:g} s")

    def _take(self):
        newest = self.mocap.newest()
        if newest is None or newest[0].seq == self._fed_seq:
            return None  # nothing new (it was rejected, or a pose with the same capture time came with the last)
        pose = newest[0]
        self._fed_seq = pose.seq
        self.stats.consumed += 1
        return pose, self._t_ns  # receive time: the sync time that delivered it (the lockstep clock)
