"""A lossy UDP relay between the simulated vehicle and the offboard loop: MAVLink faults without touching either side.

Topology (the vehicle is ``udpout``, the offboard loop ``udpin``, as in ``tools.demo``)::

    vehicle --(udpout to listen_port)--> [relay] --(from its own socket)--> offboard udpin at forward_to
    vehicle <--(back to the vehicle's source address)-- [relay] <--(replies to the relay's socket)-- offboard

Directions: ``down`` = vehicle -> offboard (telemetry, lockstep sync), ``up`` = offboard -> vehicle (setpoints,
commands, answers). Per direction: loss probability, added latency (``latency_s`` + uniform ``[0, jitter_s)``),
duplication (the copy goes out right after the original) and reordering (the datagram is held back and sent right
after the next datagram of the same direction, or after ``REORDER_HOLD_S`` if none comes).

Randomness and determinism. Each decision is drawn from a generator seeded with ``(seed, direction, key)`` where
``key`` is the datagram's content with each frame's sequence byte, checksum and signature masked (they count and
stamp a frame; they do not say anything), plus how many times that same content was seen before in the current sync
window. So the fate of a datagram depends on what it says, not on wall-clock timing or on how many other datagrams
passed before it. In lockstep every message the physics depends on carries the sim time (ATTITUDE, NAMED_VALUE_INT,
SET_ATTITUDE_TARGET with ``time_boot_ms``), so the drop pattern of the sync/answer exchange is a function of the
seed and the flight alone; a re-sent sync (same content, next occurrence) gets a fresh draw, so nothing is dropped
forever. What does *not* hold: messages whose count depends on wall time (heartbeats sent on a wall clock, re-sends
themselves) shift the occurrence index of their own identical copies only; and latency/jitter in lockstep only cost
wall time (the vehicle waits for the answer), they do not change the physics. Loss in lockstep likewise costs wall
time (the vehicle re-sends its pending sync every ``lockstep.resend_s``) unless it makes a side silent for longer
than ``lockstep.timeout_s``, after which the vehicle drops to real time and the flight is no longer deterministic.
"""

from __future__ import annotations

import hashlib
import heapq
import itertools
import random
import select
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

REORDER_HOLD_S = 0.05
DIRECTIONS = ("up", "down")


@dataclass
class RelayCounters:
    """What the relay did, per direction ``up``/``down``."""

    received: Counter = field(default_factory=Counter)
    forwarded: Counter = field(default_factory=Counter)
    dropped: Counter = field(default_factory=Counter)
    duplicated: Counter = field(default_factory=Counter)
    reordered: Counter = field(default_factory=Counter)
    blocked: Counter = field(default_factory=Counter)

    def as_dict(self) -> dict:
        return {name: {d: getattr(self, name)[d] for d in DIRECTIONS}
                for name in ("received", "forwarded", "dropped", "duplicated", "reordered", "blocked")}


def frame_msg_id(data: bytes) -> int | None:
    """The message id of the MAVLink frame a datagram starts with (``None`` if it is not one)."""
    for _, msg_id, _ in _frames(data):
        return msg_id
    return None


def _check_p(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return value


def _frames(data: bytes):
    """``(start, msg_id, payload)`` of each MAVLink frame in a datagram (a lockstep sync packs several); stops at
    anything that is not a whole frame."""
    i, n = 0, len(data)
    while i < n:
        if data[i] == 0xFD and i + 10 <= n:
            length = data[i + 1]
            end = i + 10 + length + 2 + (13 if data[i + 2] & 0x01 else 0)
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            payload = data[i + 10:i + 10 + length]
        elif data[i] == 0xFE and i + 6 <= n:
            length = data[i + 1]
            end = i + 6 + length + 2
            msg_id = data[i + 5]
            payload = data[i + 6:i + 6 + length]
        else:
            return
        if end > n:
            return
        yield i, msg_id, payload
        i = end


def _content_key(data: bytes) -> bytes:
    # What a frame says, without what only counts or stamps it: the per-sender sequence number (MAVLink 2, magic
    # 0xFD: byte 4; MAVLink 1, 0xFE: byte 2), which differs between re-sends, and everything after the payload, the
    # checksum (it covers the sequence number) and a signature (its timestamp follows the wall clock). With the
    # checksum kept, a frame's fate depended on how many frames its sender had sent before, wall-clock re-sends
    # included.
    out = bytearray(data)
    for start, _, payload in _frames(data):
        v2 = data[start] == 0xFD
        out[start + (4 if v2 else 2)] = 0
        tail = start + (10 if v2 else 6) + len(payload)
        end = tail + 2 + (13 if v2 and data[start + 2] & 0x01 else 0)
        out[tail:end] = bytes(end - tail)
    return bytes(out)


def sync_time_ms(data: bytes) -> int | None:
    """``time_boot_ms`` of the ATTITUDE (the lockstep sync message) in a datagram, if it holds one."""
    for _, msg_id, payload in _frames(data):
        if msg_id == 30:  # ATTITUDE: time_boot_ms (uint32) first; MAVLink 2 may have truncated trailing zeros
            return int.from_bytes(payload[:4].ljust(4, b"\x00"), "little")
    return None


class RelayFates:
    """The fate of each datagram, drawn as the module docstring says (seeded by content and occurrence): what
    :class:`LossyRelay` does between sockets and ``sim_bridge.memory_relay.MemoryRelay`` in memory, with the same
    arguments and counters."""

    def __init__(self, *, loss_up: float = 0.0, loss_down: float = 0.0, duplicate_p: float = 0.0,
                 reorder_p: float = 0.0, seed: int = 0) -> None:
        self.loss = {"up": _check_p("loss_up", loss_up), "down": _check_p("loss_down", loss_down)}
        self.duplicate_p = _check_p("duplicate_p", duplicate_p)
        self.reorder_p = _check_p("reorder_p", reorder_p)
        self.seed = int(seed)
        self.counters = RelayCounters()
        self._seen: dict[str, Counter] = {d: Counter() for d in DIRECTIONS}
        self._sync_ms = -1
        """time_boot_ms of the newest lockstep sync seen downlink (-1: none yet, or not a lockstep vehicle)."""
        self._blocked: dict[str, frozenset[int]] = {d: frozenset() for d in DIRECTIONS}

    def block(self, direction: str, msg_ids) -> None:
        """From now on drop every frame of these message ids in ``direction`` (counted in ``blocked``); an empty set
        lifts the block. A link that loses one stream only (e.g. a router filtering HEARTBEAT) is a real failure
        that random loss does not produce."""
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
        self._blocked[direction] = frozenset(int(m) for m in msg_ids)

    def _rng(self, direction: str, data: bytes) -> random.Random:
        if direction == "down" and (t_ms := sync_time_ms(data)) is not None and t_ms != self._sync_ms:
            # a new sync point: occurrences are counted per sync window (see the module docstring)
            self._sync_ms = t_ms
            for seen in self._seen.values():
                seen.clear()
        key = _content_key(data)
        digest = hashlib.blake2b(key, digest_size=16).hexdigest()
        n = self._seen[direction][digest]
        self._seen[direction][digest] = n + 1
        return random.Random(f"{self.seed}:{direction}:{self._sync_ms}:{digest}:{n}")

    def decide(self, direction: str, data: bytes) -> tuple[int, bool, float]:
        """A datagram arrived: (copies to forward, 0 if dropped or blocked; whether it may be held back for
        reordering; its jitter draw in [0, 1)), counted in ``received``/``blocked``/``dropped``/``duplicated``."""
        c = self.counters
        c.received[direction] += 1
        if self._blocked[direction] and frame_msg_id(data) in self._blocked[direction]:
            c.blocked[direction] += 1
            return 0, False, 0.0
        rng = self._rng(direction, data)
        # Always draw all four numbers so each decision is independent of the others' configuration.
        r_loss, r_dup, r_reo, r_jit = rng.random(), rng.random(), rng.random(), rng.random()
        if r_loss < self.loss[direction]:
            c.dropped[direction] += 1
            return 0, False, 0.0
        copies = 2 if r_dup < self.duplicate_p else 1
        if copies == 2:
            c.duplicated[direction] += 1
        return copies, r_reo < self.reorder_p, r_jit


class LossyRelay:
    """Relay UDP datagrams between a vehicle (sending to ``listen_port``) and an offboard endpoint (``forward_to``).

    A context manager: ``with LossyRelay(...) as relay:`` starts the relay thread, leaving stops it.
    ``loss_up``/``loss_down``: drop probability per direction; ``latency_s``/``jitter_s``: added one-way delay [s]
    (both directions); ``duplicate_p``/``reorder_p``: per-datagram probabilities (both directions); ``seed``: see the
    module docstring.
    """

    def __init__(self, listen_port: int, forward_to: tuple[str, int], *, loss_up: float = 0.0,
                 loss_down: float = 0.0, latency_s: float = 0.0, jitter_s: float = 0.0, duplicate_p: float = 0.0,
                 reorder_p: float = 0.0, seed: int = 0, host: str = "127.0.0.1") -> None:
        self.fates = RelayFates(loss_up=loss_up, loss_down=loss_down, duplicate_p=duplicate_p, reorder_p=reorder_p,
                                seed=seed)
        if not (latency_s >= 0 and jitter_s >= 0):
            raise ValueError(f"latency_s and jitter_s must be >= 0, got {latency_s!r}, {jitter_s!r}")
        self.latency_s, self.jitter_s = float(latency_s), float(jitter_s)
        self.forward_to = forward_to
        self.counters = self.fates.counters
        # Socket facing the vehicle (it sends to listen_port) and socket facing the offboard side.
        self._vsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vsock.bind((host, listen_port))
        self._osock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._osock.bind((host, 0))
        for s in (self._vsock, self._osock):  # bursts (a lockstep sync is several datagrams) must not overflow
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._vehicle_addr: tuple[str, int] | None = None
        self._queue: list = []  # heap of (release_time, order, direction, data)
        self._order = itertools.count()
        self._held: dict[str, tuple[float, bytes] | None] = {d: None for d in DIRECTIONS}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def listen_port(self) -> int:
        return self._vsock.getsockname()[1]

    # ------------------------------------------------------------------------------------------------ lifecycle
    def __enter__(self) -> LossyRelay:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="lossy-relay", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        self._vsock.close()
        self._osock.close()

    def block(self, direction: str, msg_ids) -> None:
        """See :meth:`RelayFates.block`."""
        self.fates.block(direction, msg_ids)

    # ------------------------------------------------------------------------------------------------ decisions
    def _accept(self, direction: str, data: bytes, now: float) -> None:
        c = self.counters
        copies, hold, r_jit = self.fates.decide(direction, data)
        if copies == 0:
            return
        release = now + self.latency_s + r_jit * self.jitter_s
        if hold and self._held[direction] is None:
            c.reordered[direction] += 1
            self._held[direction] = (release + REORDER_HOLD_S, data)
            if copies == 2:
                self._push(release, direction, data)
            return
        for _ in range(copies):
            self._push(release, direction, data)
        held = self._held[direction]
        if held is not None:  # the held-back datagram goes right after this one
            self._held[direction] = None
            self._push(release, direction, held[1])

    def _push(self, release: float, direction: str, data: bytes) -> None:
        heapq.heappush(self._queue, (release, next(self._order), direction, data))

    def _send(self, direction: str, data: bytes) -> None:
        try:
            if direction == "down":
                self._osock.sendto(data, self.forward_to)
            elif self._vehicle_addr is not None:
                self._vsock.sendto(data, self._vehicle_addr)
            else:
                self.counters.dropped[direction] += 1
                return
        except OSError:
            self.counters.dropped[direction] += 1
            return
        self.counters.forwarded[direction] += 1

    # ------------------------------------------------------------------------------------------------ thread
    def _run(self) -> None:
        socks = [self._vsock, self._osock]
        while not self._stop.is_set():
            now = time.monotonic()
            for d in DIRECTIONS:
                held = self._held[d]
                if held is not None and held[0] <= now:
                    self._held[d] = None
                    self._push(held[0], d, held[1])
            while self._queue and self._queue[0][0] <= now:
                _, _, d, data = heapq.heappop(self._queue)
                self._send(d, data)
            deadlines = [q[0] for q in self._queue[:1]] + [h[0] for h in self._held.values() if h is not None]
            timeout = max(0.0, min(deadlines) - now) if deadlines else 0.05
            try:
                ready, _, _ = select.select(socks, [], [], min(timeout, 0.05))
            except (OSError, ValueError):
                return
            now = time.monotonic()
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self._vsock:
                    self._vehicle_addr = addr
                    self._accept("down", data, now)
                else:
                    self._accept("up", data, now)
