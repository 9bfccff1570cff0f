"""Publish a mocap log on Zenoh with its original timing (``pvtol replay``).

Timing: the schedule is the log's capture times (``t_capture_ns``), relative to the first sample of the window,
divided by the speed, against a monotonic clock started once at the beginning (no drift accumulates). The replay
sleeps until ``spin_s`` before a sample is due and then spins, so it publishes within microseconds of the due time;
the lateness of every publish is measured and reported (p50/p99/max). ``spin_s`` defaults to 1 ms: a sleep
overshoots by ~0.05-0.4 ms (more on a loaded machine), and the spin costs ~25 % of one core at 240 Hz;
``pvtol bench replay`` compares it with sleeping only and with a shorter spin.
``speed=None`` is "max": no schedule, publishers with congestion control BLOCK and reliable delivery, so a slow
subscriber slows the replay down instead of losing samples.

Start: by default the replay waits (up to ``wait_subscriber_s``, 10 s) until a subscriber has matched every body's
publisher, or until one has matched and no further one matched for ``MATCH_GRACE_S`` (a consumer of one body of a
multi-body log), before the first sample: Zenoh routes a put only to subscribers whose declaration has reached the
publisher's session, so publishing at once (``--speed max`` above all) loses the start of the log to a subscriber
that is already listening but not yet matched. The wait, its outcome and the bodies nobody subscribed to are in
``ReplayStats``; ``wait_subscriber_s=0`` starts at once.

Re-stamping on publish (what a subscriber sees):

- ``t_capture_ns`` = replay start (CLOCK_REALTIME) + the sample's capture offset in the log (+ one log period per
  completed loop). The log's spacing between samples is kept exactly, at every speed, so estimators that take ``dt``
  from the capture times see the original ``dt``; at ``--speed 1`` it tracks the wall clock, at other speeds it
  deliberately does not.
- ``t_publish_ns`` = CLOCK_REALTIME at the moment of publishing.
- ``seq`` per body starts at 0 and keeps the log's seq gaps (lost samples in the recording stay visible as gaps);
  it continues monotonically across loops.

Untracked samples are published as untracked payloads (zeros, identity quaternion, tracked flag clear).

Live view (``pvtol replay --foxglove``): ``on_bodies(bodies)`` is called once the window is known and
``on_publish(body, sample)`` right after each put, on the replay thread, with the sample as published. A direct call
and not a Zenoh subscription of our own, which would match our publishers and so end the wait for a subscriber
before the real one has matched.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from interfaces.pose_wire import PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import make_config
from tools.mocap_log import MocapRecord, read_mocap_log

DEFAULT_SPIN_S = 0.001
DEFAULT_WAIT_SUBSCRIBER_S = 10.0
"""Longest wait [s] for a matched subscriber before the first sample (0 = start at once)."""
MATCH_GRACE_S = 0.5
"""Once one body's publisher has matched, how long [s] to wait for the others before starting anyway."""
SEND_BUFFER_BYTES = 65536
"""TCP send buffer of a replay's own session (Zenoh ``transport/link/tcp/so_sndbuf``). Loopback autotuning lets
~44 000 samples sit in buffers with the subscriber stalled (measured), and Zenoh's close drains for only ~2.5 s: a
slow subscriber then loses the tail of a ``--speed max`` replay. With 64 KB, puts block after ~4 200 samples
(measured), so the publish rate follows the subscriber and the drain time below is bounded."""
IN_FLIGHT_SAMPLES = 5000
"""Upper bound of samples between a returned ``put`` and the subscriber, with ``SEND_BUFFER_BYTES`` (measured 4 225)."""
MAX_DRAIN_S = 10.0
DRAIN_FLOOR_RATE = 10_000.0
"""Subscriber rate [samples/s] assumed when the puts never blocked (so the subscriber's own rate is unknown)."""
"""Longest the session stays open after the last ``--speed max`` sample for the in-flight ones to arrive."""
LATENESS_WINDOW = 1_000_000
"""Publishes kept for the lateness percentiles (a looping replay runs for hours; memory stays bounded)."""


@dataclass(frozen=True)
class ReplayConfig:
    log: Path
    speed: float | None = 1.0
    """Replay speed factor (1 = original timing); ``None`` = as fast as possible, no sample dropped."""
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    zenoh_config: Path | None = None
    loop: bool = False
    loops: int | None = None
    """Passes over the window when ``loop`` is set (``None`` = until stopped); without ``loop``, one pass."""
    start_s: float | None = None
    """Window start [s from the log's first capture time]."""
    end_s: float | None = None
    """Window end [s from the log's first capture time], inclusive."""
    rename: tuple[tuple[str, str], ...] = ()
    """``(old, new)`` body renames."""
    wait_subscriber_s: float = DEFAULT_WAIT_SUBSCRIBER_S
    """Before starting, wait up to this long [s] for a subscriber to match (0 = start at once)."""
    spin_s: float = DEFAULT_SPIN_S
    """Sleep until this long [s] before a due time, then spin."""
    progress_interval_s: float = 0.25
    linger_s: float = 0.1
    """Keep the session open this long [s] after the last publish so queued samples leave the socket."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "log", Path(self.log))
        if self.speed is not None and not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"speed must be a positive number or 'max', got {self.speed!r}")
        if self.loops is not None and self.loops < 1:
            raise ValueError(f"loops must be >= 1, got {self.loops}")
        for name in ("start_s", "end_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0 s, got {v!r}")
        if self.start_s is not None and self.end_s is not None and self.end_s < self.start_s:
            raise ValueError(f"end_s ({self.end_s}) is before start_s ({self.start_s})")
        for old, new in self.rename:
            pose_key(new)
            if not old:
                raise ValueError("rename: empty old body name")
        if not 0 <= self.spin_s <= 0.05:
            raise ValueError(f"spin_s must be in [0, 0.05] s, got {self.spin_s}")
        if self.wait_subscriber_s < 0 or self.linger_s < 0 or self.progress_interval_s <= 0:
            raise ValueError("wait_subscriber_s and linger_s must be >= 0, progress_interval_s > 0")


@dataclass
class ReplayStats:
    published: int = 0
    untracked: int = 0
    per_body: dict[str, int] = field(default_factory=dict)
    loops_done: int = 0
    window_samples: int = 0
    window_s: float = 0.0
    """Duration of the replayed window in log time [s]."""
    log_truncated: bool = False
    wall_s: float = 0.0
    position_s: float = 0.0
    """Log time of the newest published sample within the window [s] (for a progress bar)."""
    speed: float | None = 1.0
    lateness_ns: deque[int] = field(default_factory=lambda: deque(maxlen=LATENESS_WINDOW), repr=False)
    """Publish time minus due time [ns] of the last ``LATENESS_WINDOW`` scheduled samples (empty for speed max)."""
    lateness_max_ns: int = 0
    """Largest lateness over the whole run [ns]."""
    matched: bool = True
    """A subscriber matched before the first publish (always True when ``wait_subscriber_s`` is 0)."""
    waited_s: float = 0.0
    """How long the replay waited for subscribers before the first sample [s]."""
    wait_timeout_s: float = 0.0
    """The configured wait (``wait_subscriber_s``): 0 = started at once without waiting."""
    unmatched: list[str] = field(default_factory=list)
    """Bodies whose publisher had no matched subscriber when the replay started (after the wait)."""
    finished: bool = False
    drain_s: float = 0.0
    """How long the session stayed open after the last sample for the samples in flight [s]."""
    waiting: bool = False
    """True while the replay waits for subscribers (the progress line says so)."""

    @property
    def rate_hz(self) -> float:
        return self.published / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def realtime_factor(self) -> float:
        """Log time replayed per wall time."""
        if self.wall_s <= 0:
            return 0.0
        return self.window_s * max(self.loops_done, 1) / self.wall_s

    def timing_ms(self) -> dict[str, float]:
        """p50/p99/max lateness [ms] of the publishes against the schedule (NaN when unscheduled)."""
        if not self.lateness_ns:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}
        s = sorted(self.lateness_ns)
        return {"p50": _pct(s, 50) / 1e6, "p99": _pct(s, 99) / 1e6, "max": max(s[-1], self.lateness_max_ns) / 1e6}

    def progress_line(self, width: int = 30) -> str:
        if self.waiting:
            return f"waiting for a subscriber: {self.waited_s:.1f}/{self.wait_timeout_s:g} s"
        frac = 0.0 if self.window_s <= 0 else min(1.0, self.position_s / self.window_s)
        bar = "#" * int(round(frac * width))
        speed = "max" if self.speed is None else f"{self.speed:g}x"
        line = (
            f"[{bar:<{width}}] {100 * frac:5.1f}%  {self.position_s:7.2f}/{self.window_s:.2f} s  "
            f"{self.published} samples  {speed}"
        )
        if self.loops_done and not (self.finished and self.loops_done == 1):
            line += f"  pass {self.loops_done if self.finished else self.loops_done + 1}"
        if self.lateness_ns:
            line += f"  late p99 {self.timing_ms()['p99']:.3f} ms"
        return line


def _pct(sorted_values: list[int], p: float) -> float:
    if not sorted_values:
        return math.nan
    k = (len(sorted_values) - 1) * p / 100.0
    lo = math.floor(k)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (sorted_values[hi] - sorted_values[lo]) * (k - lo)


@dataclass(frozen=True, slots=True)
class _Item:
    offset_ns: int
    """Capture offset from the window start (log time)."""
    body: str
    seq_offset: int
    record: MocapRecord


def _window(records: list[MocapRecord], cfg: ReplayConfig) -> tuple[list[_Item], int, dict[str, int]]:
    """Schedule items of the window, the loop period [ns] and the seq span per body."""
    if not records:
        raise ValueError(f"log {str(cfg.log)!r} has no mocap samples")
    rename = dict(cfg.rename)
    unknown = set(rename) - {r.body for r in records}
    if unknown:
        have = sorted({r.body for r in records})
        raise ValueError(f"--body renames unknown bodies {sorted(unknown)}; the log has {have}")
    t_log0 = min(r.t_capture_ns for r in records)
    lo = t_log0 + (round(cfg.start_s * 1e9) if cfg.start_s is not None else 0)
    hi = t_log0 + round(cfg.end_s * 1e9) if cfg.end_s is not None else None
    chosen = [r for r in records if r.t_capture_ns >= lo and (hi is None or r.t_capture_ns <= hi)]
    if not chosen:
        span = (max(r.t_capture_ns for r in records) - t_log0) / 1e9
        raise ValueError(f"window [{cfg.start_s}, {cfg.end_s}] s holds no samples (the log spans 0 .. {span:.3f} s)")
    chosen.sort(key=lambda r: r.t_capture_ns)  # stable: keeps file order within a capture instant
    t_w0 = chosen[0].t_capture_ns
    first_seq: dict[str, int] = {}
    last_rel: dict[str, int] = {}
    items: list[_Item] = []
    for r in chosen:
        body = rename.get(r.body, r.body)
        pose_key(body)
        base = first_seq.setdefault(body, r.seq)
        rel = r.seq - base
        # Keep seq monotonic even if the log's is not (a recorder that saw a publisher restart).
        rel = max(rel, last_rel.get(body, -1) + 1)
        last_rel[body] = rel
        items.append(_Item(r.t_capture_ns - t_w0, body, rel, r))
    span_ns = items[-1].offset_ns
    # Loop period: the window plus one typical sample interval, so the seam keeps the cadence.
    times = sorted({it.offset_ns for it in items})
    gaps = sorted(b - a for a, b in zip(times, times[1:], strict=False))
    period_ns = span_ns + (gaps[len(gaps) // 2] if gaps else 10_000_000)
    return items, period_ns, {b: v + 1 for b, v in last_rel.items()}


def replay(
    cfg: ReplayConfig,
    *,
    stop_event: threading.Event | None = None,
    progress: Callable[[ReplayStats], None] | None = None,
    session: zenoh.Session | None = None,
    on_publish: Callable[[str, PoseSample], None] | None = None,
    on_bodies: Callable[[list[str]], None] | None = None,
) -> ReplayStats:
    """Replay ``cfg.log``; returns when the window (or the loops) is done or ``stop_event`` is set.

    ``progress`` is called from the replay thread every ``progress_interval_s``, only when the next sample is not
    due within 5 ms (so it never costs timing). ``session``: publish on an already open session instead of opening
    one from the config's endpoints. ``on_publish`` / ``on_bodies``: the live view's hooks (module docstring).
    """
    stop_event = stop_event if stop_event is not None else threading.Event()
    log = read_mocap_log(cfg.log)
    items, period_ns, seq_span = _window(log.records, cfg)
    stats = ReplayStats(
        window_samples=len(items), window_s=items[-1].offset_ns / 1e9, log_truncated=log.truncated, speed=cfg.speed
    )
    if on_bodies is not None:
        on_bodies(list(dict.fromkeys(it.body for it in items)))
    if session is not None:
        _run(cfg, session, items, period_ns, seq_span, stats, stop_event, progress, on_publish)
    else:
        try:
            zcfg = make_config(cfg.listen, cfg.connect, cfg.zenoh_config)
            if cfg.zenoh_config is None:
                zcfg.insert_json5("transport/link/tcp/so_sndbuf", str(SEND_BUFFER_BYTES))
            own = zenoh.open(zcfg)
        except ValueError:
            raise
        except Exception as exc:  # zenoh.ZError: address in use, bad config file, ...
            raise ValueError(f"cannot open the Zenoh session: {exc}") from None
        with own:
            _run(cfg, own, items, period_ns, seq_span, stats, stop_event, progress, on_publish)
    return stats


def _declare_publishers(session: zenoh.Session, bodies: list[str], express: bool) -> dict[str, zenoh.Publisher]:
    return {
        b: session.declare_publisher(
            pose_key(b),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            express=express,
        )
        for b in bodies
    }


def _wait_for_subscribers(pubs: Mapping[str, zenoh.Publisher], timeout_s: float, stats: ReplayStats,
                          stop_event: threading.Event, progress: Callable[[ReplayStats], None] | None,
                          progress_interval_s: float) -> None:
    """Wait until every publisher matched, or one did and ``MATCH_GRACE_S`` passed without another, or time-out."""
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    last_new = next_prog = t0
    seen: set[str] = set()
    stats.waiting = True
    while not stop_event.is_set():
        now = time.monotonic()
        if progress is not None and now >= next_prog:
            stats.waited_s = now - t0
            progress(stats)
            next_prog = now + progress_interval_s
        matched = {b for b, p in pubs.items() if p.matching_status.matching}
        if matched - seen:
            seen |= matched
            last_new = now
        if len(matched) == len(pubs) or now >= deadline or (matched and now - last_new >= MATCH_GRACE_S):
            break
        time.sleep(0.002)
    stats.waiting = False
    stats.waited_s = time.monotonic() - t0
    stats.unmatched = [b for b, p in pubs.items() if not p.matching_status.matching]
    stats.matched = len(stats.unmatched) < len(pubs)


def _drain_s(checkpoints: deque[tuple[int, int]], published: int) -> float:
    """Time for the samples still in flight after the last put to reach a subscriber, from the recent put rate.

    With blocking publishers and a bounded send buffer the put rate is the subscriber's rate once the buffers are
    full; a replay too short to fill them does not show that rate, so ``DRAIN_FLOOR_RATE`` stands in for it.
    """
    t_end, n_end = time.perf_counter_ns(), published
    t_ref, n_ref = checkpoints[0]
    for t, n in reversed(checkpoints):
        t_ref, n_ref = t, n
        if n_end - n >= IN_FLIGHT_SAMPLES:
            break
    rate = (n_end - n_ref) / max((t_end - t_ref) / 1e9, 1e-6)
    return min(MAX_DRAIN_S, 2.0 * min(published, IN_FLIGHT_SAMPLES) / max(min(rate, DRAIN_FLOOR_RATE), 1.0))


def _run(
    cfg: ReplayConfig,
    session: zenoh.Session,
    items: list[_Item],
    period_ns: int,
    seq_span: Mapping[str, int],
    stats: ReplayStats,
    stop_event: threading.Event,
    progress: Callable[[ReplayStats], None] | None,
    on_publish: Callable[[str, PoseSample], None] | None = None,
) -> None:
    bodies = list(dict.fromkeys(it.body for it in items))
    # Express (no batching) for timed replays: each sample leaves at once. Batching for max speed: throughput.
    pubs = _declare_publishers(session, bodies, express=cfg.speed is not None)
    mono0: int | None = None
    checkpoints: deque[tuple[int, int]] = deque(maxlen=64)
    try:
        stats.wait_timeout_s = cfg.wait_subscriber_s
        if cfg.wait_subscriber_s > 0:
            _wait_for_subscribers(pubs, cfg.wait_subscriber_s, stats, stop_event, progress, cfg.progress_interval_s)
            if stop_event.is_set():
                return
        per_body = dict.fromkeys(bodies, 0)
        stats.per_body = per_body
        passes = (cfg.loops if cfg.loops is not None else None) if cfg.loop else 1
        inv_speed = 0.0 if cfg.speed is None else 1.0 / cfg.speed
        spin_ns = int(cfg.spin_s * 1e9)
        prog_ns = int(cfg.progress_interval_s * 1e9)
        lateness = stats.lateness_ns
        perf_ns = time.perf_counter_ns
        now_rt = time.time_ns
        mono0 = perf_ns()
        rt0 = now_rt()
        next_prog = mono0 + prog_ns
        checkpoints.append((mono0, 0))
        loop_idx = 0
        while passes is None or loop_idx < passes:
            loop_log_ns = loop_idx * period_ns
            seq_base = {b: loop_idx * seq_span[b] for b in bodies}
            for it in items:
                log_ns = loop_log_ns + it.offset_ns
                if cfg.speed is not None:
                    due = mono0 + int(log_ns * inv_speed)
                    while True:
                        now = perf_ns()
                        remaining = due - now
                        if remaining <= 0:
                            break
                        if remaining > spin_ns:
                            if progress is not None and now >= next_prog and remaining > 5_000_000:
                                stats.wall_s = (now - mono0) / 1e9
                                progress(stats)
                                next_prog = now + prog_ns
                                continue
                            if stop_event.is_set():
                                return
                            time.sleep(min(remaining - spin_ns, 50_000_000) / 1e9)
                    late = perf_ns() - due
                    lateness.append(late)
                    if late > stats.lateness_max_ns:
                        stats.lateness_max_ns = late
                else:
                    if progress is not None:
                        now = perf_ns()
                        if now >= next_prog:
                            if stop_event.is_set():
                                return
                            stats.wall_s = (now - mono0) / 1e9
                            progress(stats)
                            next_prog = now + prog_ns
                    elif stats.published & 0x3FF == 0 and stop_event.is_set():
                        return
                rec = it.record
                sample = rec.to_sample(
                    seq=(seq_base[it.body] + it.seq_offset) & 0xFFFFFFFF,
                    t_capture_ns=rt0 + log_ns,
                    t_publish_ns=now_rt(),
                )
                pubs[it.body].put(encode_pose(sample))
                if on_publish is not None:
                    on_publish(it.body, sample)
                stats.published += 1
                if stats.published & 0x1FF == 0:
                    checkpoints.append((perf_ns(), stats.published))
                per_body[it.body] += 1
                if not rec.tracked:
                    stats.untracked += 1
                stats.position_s = it.offset_ns / 1e9
            loop_idx += 1
            stats.loops_done = loop_idx
            if stop_event.is_set():
                break
    finally:
        stats.finished = True
        if mono0 is not None:
            stats.wall_s = (time.perf_counter_ns() - mono0) / 1e9
        if progress is not None:
            progress(stats)
        stats.drain_s = cfg.linger_s
        if cfg.speed is None and stats.matched and checkpoints:
            stats.drain_s = max(cfg.linger_s, _drain_s(checkpoints, stats.published))
        if stats.drain_s > 0:
            time.sleep(stats.drain_s)
        for p in pubs.values():
            p.undeclare()
