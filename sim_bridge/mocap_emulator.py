"""Mocap emulator: the simulated vehicle's true pose published as a motion-capture system would (native v1 on Zenoh).

Two layers:

- ``MocapSampler``: pure stepping logic, no transport. Called every physics step with the true pose, it captures a
  sample whenever one is due at ``rate_hz`` of sim time (the capture time is that step), holds it ``latency_s`` of sim
  time in a small queue, adds seeded Gaussian noise (position per axis; attitude as a small random body-frame
  rotation, renormalised) and applies the faults of a real mocap (each a vehicle-config option, ``[mocap]``):

  - dropout episodes (``untracked``: the sample is published with the tracked flag clear; ``silent``: nothing is
    published and no seq is used; ``frozen``: a stuck rigid body, the last tracked pose is published again with
    fresh timestamps and increasing seq, tracked);
  - occlusion bursts: random short episodes (a few frames) of one of those modes, a renewal process in sim time
    (gaps exponential with mean ``1 / occlusion_rate_hz``, lengths exponential with mean ``occlusion_mean_s``,
    capped at ``occlusion_max_s``) drawn from their own generator seeded by ``seed``, so the bursts do not depend
    on the noise settings and fall at the same sim times run after run;
  - pose jumps (:class:`PoseJump`): from ``t_start_s`` the published pose is offset by a step along the flight
    line / lateral / up and in pitch / yaw, for ``duration_s`` (a marker swap) or for good (a re-zeroed body).

  Returns the samples to publish at this step.
- ``MocapEmulator``: the sampler plus one declared Zenoh publisher on ``mocap/<body>/pose``.

Clock domains: ``t_sim_ns`` (sim time) drives due times, latency and dropouts. ``stamp_ns`` is what goes on the wire
as ``t_capture_ns`` for a sample captured at this step, and ``publish_stamp_ns`` (default: ``stamp_ns`` of the
publishing step) as its ``t_publish_ns``. In lockstep pass sim time for both (``stamp_ns = t_sim_ns``), so
``t_publish_ns - t_capture_ns`` is exactly the emulated latency; in real time pass ``time.time_ns()``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import zenoh

from interfaces.frames import (
    Quat,
    Vec3,
    ned_from_planar,
    quat_from_euler,
    quat_from_rotation_vector,
    quat_multiply,
    quat_normalize,
)
from interfaces.pose_wire import SEQ_MODULUS, PoseSample, encode_pose, pose_key

DROPOUT_MODES = ("untracked", "silent", "frozen")


@dataclass(frozen=True, slots=True)
class Dropout:
    """A tracking loss episode in sim time: samples captured in ``[t_start_s, t_start_s + duration_s)``."""

    t_start_s: float
    duration_s: float
    mode: str = "untracked"

    def __post_init__(self) -> None:
        if not math.isfinite(self.t_start_s) or self.t_start_s < 0:
            raise ValueError(f"dropout t_start_s {self.t_start_s!r} must be finite and >= 0")
        if not math.isfinite(self.duration_s) or self.duration_s <= 0:
            raise ValueError(f"dropout duration_s {self.duration_s!r} must be finite and > 0")
        if self.mode not in DROPOUT_MODES:
            raise ValueError(f"dropout mode {self.mode!r} must be one of {', '.join(DROPOUT_MODES)}")

    def contains(self, t_ns: int) -> bool:
        start = round(self.t_start_s * 1e9)
        return start <= t_ns < start + round(self.duration_s * 1e9)


def _as_dropouts(dropouts: Iterable[Dropout | Sequence]) -> tuple[Dropout, ...]:
    out = []
    for d in dropouts:
        out.append(d if isinstance(d, Dropout) else Dropout(*d))
    return tuple(out)


@dataclass(frozen=True, slots=True)
class PoseJump:
    """A step in the published pose from ``t_start_s`` (sim time) on: for ``duration_s`` (a marker swap) or, with
    ``None``, for good (a rigid body re-zeroed mid-flight). Offsets: ``dx_m`` along the flight line, ``dy_m``
    lateral (right of it), ``dz_m`` up [m]; ``dpitch_rad`` about the body's pitch axis (nose-up positive),
    ``dyaw_rad`` about the vertical [rad]. Jumps that overlap add up."""

    t_start_s: float
    duration_s: float | None = None
    dx_m: float = 0.0
    dy_m: float = 0.0
    dz_m: float = 0.0
    dpitch_rad: float = 0.0
    dyaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.t_start_s) or self.t_start_s < 0:
            raise ValueError(f"jump t_start_s {self.t_start_s!r} must be finite and >= 0")
        if self.duration_s is not None and (not math.isfinite(self.duration_s) or self.duration_s <= 0):
            raise ValueError(f"jump duration_s {self.duration_s!r} must be finite and > 0 (or None: for good)")
        for name in ("dx_m", "dy_m", "dz_m", "dpitch_rad", "dyaw_rad"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"jump {name} {getattr(self, name)!r} must be finite")

    def contains(self, t_ns: int) -> bool:
        start = round(self.t_start_s * 1e9)
        return t_ns >= start and (self.duration_s is None or t_ns < start + round(self.duration_s * 1e9))


def _as_jumps(jumps: Iterable) -> tuple[PoseJump, ...]:
    out = []
    for j in jumps:
        if isinstance(j, PoseJump):
            out.append(j)
        elif isinstance(j, Sequence):
            out.append(PoseJump(*j))
        else:
            raise ValueError(f"a pose jump must be a PoseJump or (t_start_s, duration_s, dx_m, ...), got {j!r}")
    return tuple(out)


class OcclusionBursts:
    """Random short tracking losses in sim time: a renewal process, deterministic for a seed.

    Burst ``k`` starts ``gap_k`` after the end of burst ``k - 1`` (the first after sim time 0), ``gap ~ Exp(mean
    1 / rate_hz)``, and lasts ``min(max_s, Exp(mean_s))`` (at least 1 ns). Generated lazily as time advances; the
    sequence depends only on the seed, not on how often it is asked.
    """

    def __init__(self, rate_hz: float, mean_s: float, max_s: float, mode: str = "untracked", seed: int = 0) -> None:
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            raise ValueError(f"mocap occlusion_rate_hz {rate_hz!r} must be > 0")
        if not math.isfinite(mean_s) or mean_s <= 0:
            raise ValueError(f"mocap occlusion_mean_s {mean_s!r} must be > 0")
        if not math.isfinite(max_s) or max_s < mean_s:
            raise ValueError(f"mocap occlusion_max_s {max_s!r} must be >= occlusion_mean_s {mean_s!r}")
        if mode not in DROPOUT_MODES:
            raise ValueError(f"mocap occlusion_mode {mode!r} must be one of {', '.join(DROPOUT_MODES)}")
        self.rate_hz, self.mean_s, self.max_s, self.mode = float(rate_hz), float(mean_s), float(max_s), mode
        self.seed = int(seed)
        # their own stream (not the noise generator's), from the same seed
        self._rng = np.random.default_rng([self.seed % (1 << 64), 0x0CC1])
        self._start_ns = 0
        self._end_ns = 0
        self.bursts = 0
        """Bursts generated so far (the current one included)."""
        self._next(0)

    def _next(self, after_ns: int) -> None:
        gap = self._rng.exponential(1.0 / self.rate_hz)
        length = min(self.max_s, self._rng.exponential(self.mean_s))
        self._start_ns = after_ns + max(1, round(gap * 1e9))
        self._end_ns = self._start_ns + max(1, round(length * 1e9))
        self.bursts += 1

    def mode_at(self, t_ns: int) -> str | None:
        """The mode if ``t_ns`` falls in a burst, else None. ``t_ns`` must not decrease between calls."""
        while t_ns >= self._end_ns:
            self._next(self._end_ns)
        return self.mode if t_ns >= self._start_ns else None

    def episodes(self, t_end_s: float) -> list[tuple[float, float]]:
        """``(t_start_s, duration_s)`` of the bursts starting before ``t_end_s`` (a fresh copy; for docs/tests)."""
        twin = OcclusionBursts(self.rate_hz, self.mean_s, self.max_s, self.mode, self.seed)
        out = []
        while twin._start_ns < t_end_s * 1e9:
            out.append((twin._start_ns * 1e-9, (twin._end_ns - twin._start_ns) * 1e-9))
            twin._next(twin._end_ns)
        return out


@dataclass(slots=True)
class _Captured:
    t_release_sim_ns: int
    t_capture_ns: int
    tracked: bool
    position_ned: Vec3
    q_frd_ned: Quat


class MocapSampler:
    """Due times, latency queue, noise and dropouts of an emulated mocap stream (no I/O)."""

    def __init__(
        self,
        rate_hz: float = 120.0,
        latency_s: float = 0.0,
        position_noise_m: float = 0.0,
        attitude_noise_rad: float = 0.0,
        dropouts: Iterable[Dropout | Sequence] = (),
        seed: int = 0,
        *,
        first_seq: int = 0,
        occlusion_rate_hz: float = 0.0,
        occlusion_mean_s: float = 0.05,
        occlusion_max_s: float = 0.15,
        occlusion_mode: str = "untracked",
        jumps: Iterable[PoseJump | Sequence] = (),
        psi_line_rad: float = 0.0,
    ) -> None:
        """``occlusion_rate_hz`` 0 = no occlusion bursts. ``psi_line_rad``: heading of the flight line, to turn a
        jump's along-line / lateral offsets into NED."""
        if not math.isfinite(rate_hz) or not (0 < rate_hz <= 10_000):
            raise ValueError(f"mocap rate_hz {rate_hz!r} must be in (0, 10000]")
        if not math.isfinite(latency_s) or not (0 <= latency_s <= 10):
            raise ValueError(f"mocap latency_s {latency_s!r} must be in [0, 10]")
        if not math.isfinite(position_noise_m) or position_noise_m < 0:
            raise ValueError(f"mocap position_noise_m {position_noise_m!r} must be finite and >= 0")
        if not math.isfinite(attitude_noise_rad) or not (0 <= attitude_noise_rad <= 1):
            raise ValueError(f"mocap attitude_noise_rad {attitude_noise_rad!r} must be in [0, 1]")
        if not (0 <= first_seq < SEQ_MODULUS):
            raise ValueError(f"mocap first_seq {first_seq!r} must be a u32")
        self.rate_hz = float(rate_hz)
        self.latency_ns = round(latency_s * 1e9)
        self.position_noise_m = float(position_noise_m)
        self.attitude_noise_rad = float(attitude_noise_rad)
        self.dropouts = _as_dropouts(dropouts)
        if not math.isfinite(occlusion_rate_hz) or occlusion_rate_hz < 0:
            raise ValueError(f"mocap occlusion_rate_hz {occlusion_rate_hz!r} must be finite and >= 0")
        self.occlusions = (
            OcclusionBursts(occlusion_rate_hz, occlusion_mean_s, occlusion_max_s, occlusion_mode, seed)
            if occlusion_rate_hz > 0
            else None
        )
        self.jumps = _as_jumps(jumps)
        if not math.isfinite(psi_line_rad):
            raise ValueError(f"mocap psi_line_rad {psi_line_rad!r} must be finite")
        self.psi_line_rad = float(psi_line_rad)
        self._held: tuple[Vec3, Quat] | None = None
        """The last tracked pose captured (what a frozen episode repeats)."""
        self._rng = np.random.default_rng(seed)
        self._queue: deque[_Captured] = deque()
        self._t0_ns: int | None = None
        self._k = 0  # index of the next due capture
        self._t_last_ns: int | None = None
        self._next_seq = first_seq
        self.last_seq = -1
        """Wire seq of the newest published sample, -1 before the first."""
        self.captured = 0
        self.published = 0
        self.untracked = 0
        self.silent = 0
        self.frozen = 0
        self.occluded = 0
        """Captures that fell in an occlusion burst (also counted as untracked / silent / frozen)."""
        self.jumped = 0
        """Tracked captures with a pose jump applied."""
        self.missed = 0
        """Due times that fell inside one long step (only one sample is captured per step)."""

    @property
    def queued(self) -> int:
        """Captured samples waiting for their latency to elapse."""
        return len(self._queue)

    def _due_ns(self, k: int) -> int:
        assert self._t0_ns is not None
        return self._t0_ns + round(k * 1e9 / self.rate_hz)

    def next_event_ns(self) -> int:
        """Sim time of the next capture or release: a ``step`` before it captures and publishes nothing, so a caller
        may skip those steps (0 before the first step: its time sets the clock, call it then)."""
        if self._t0_ns is None:
            return 0
        t = self._due_ns(self._k)
        if self._queue:
            t = min(t, self._queue[0].t_release_sim_ns)
        return t

    def _dropout_mode(self, t_sim_ns: int) -> str | None:
        for d in self.dropouts:
            if d.contains(t_sim_ns):
                return d.mode
        if self.occlusions is not None:
            mode = self.occlusions.mode_at(t_sim_ns)
            if mode is not None:
                self.occluded += 1
                return mode
        return None

    def _jumped(self, t_sim_ns: int, position_ned: Vec3, q_frd_ned: Quat) -> tuple[Vec3, Quat]:
        dx = dy = dz = dpitch = dyaw = 0.0
        active = False
        for j in self.jumps:
            if j.contains(t_sim_ns):
                active = True
                dx += j.dx_m
                dy += j.dy_m
                dz += j.dz_m
                dpitch += j.dpitch_rad
                dyaw += j.dyaw_rad
        if not active:
            return position_ned, q_frd_ned
        self.jumped += 1
        on, oe, od = ned_from_planar(dx, dy, dz, self.psi_line_rad)
        p = (float(position_ned[0]) + on, float(position_ned[1]) + oe, float(position_ned[2]) + od)
        q = (float(q_frd_ned[0]), float(q_frd_ned[1]), float(q_frd_ned[2]), float(q_frd_ned[3]))
        if dpitch:
            q = quat_multiply(q, quat_from_euler(0.0, dpitch, 0.0))  # about the body's pitch axis
        if dyaw:
            q = quat_multiply(quat_from_euler(0.0, 0.0, dyaw), q)  # about the vertical
        return p, q

    def _noisy(self, position_ned: Vec3, q_frd_ned: Quat) -> tuple[Vec3, Quat]:
        p = (float(position_ned[0]), float(position_ned[1]), float(position_ned[2]))
        q = quat_normalize((float(q_frd_ned[0]), float(q_frd_ned[1]), float(q_frd_ned[2]), float(q_frd_ned[3])))
        if self.position_noise_m > 0:
            n = self._rng.normal(0.0, self.position_noise_m, 3)
            p = (p[0] + float(n[0]), p[1] + float(n[1]), p[2] + float(n[2]))
        if self.attitude_noise_rad > 0:
            rv = self._rng.normal(0.0, self.attitude_noise_rad, 3)
            q = quat_normalize(quat_multiply(q, quat_from_rotation_vector((float(rv[0]), float(rv[1]), float(rv[2])))))
        return p, q

    def step(
        self,
        t_sim_ns: int,
        position_ned: Vec3,
        q_frd_ned: Quat,
        stamp_ns: int,
        publish_stamp_ns: int | None = None,
    ) -> list[PoseSample]:
        """Advance to ``t_sim_ns`` with the true pose; returns the samples to publish now, oldest first."""
        t_sim_ns = int(t_sim_ns)
        if self._t_last_ns is not None and t_sim_ns < self._t_last_ns:
            raise ValueError(f"mocap t_sim_ns went backwards: {t_sim_ns} < {self._t_last_ns}")
        self._t_last_ns = t_sim_ns
        if self._t0_ns is None:
            self._t0_ns = t_sim_ns
        if t_sim_ns >= self._due_ns(self._k):
            self._capture(t_sim_ns, position_ned, q_frd_ned, int(stamp_ns))
            k = self._k + 1
            while self._due_ns(k) <= t_sim_ns:
                k += 1
            self.missed += k - self._k - 1
            self._k = k
        out: list[PoseSample] = []
        t_pub = int(stamp_ns if publish_stamp_ns is None else publish_stamp_ns)
        while self._queue and self._queue[0].t_release_sim_ns <= t_sim_ns:
            c = self._queue.popleft()
            seq = self._next_seq
            self._next_seq = (seq + 1) % SEQ_MODULUS
            if c.tracked:
                out.append(PoseSample(seq, c.t_capture_ns, t_pub, True, c.position_ned, c.q_frd_ned))
            else:
                out.append(PoseSample.untracked(seq, c.t_capture_ns, t_pub))
            self.last_seq = seq
            self.published += 1
        return out

    def _capture(self, t_sim_ns: int, position_ned: Vec3, q_frd_ned: Quat, stamp_ns: int) -> None:
        mode = self._dropout_mode(t_sim_ns)
        if mode == "silent":
            self.silent += 1
            return
        self.captured += 1
        release = t_sim_ns + self.latency_ns
        if mode == "untracked":
            self.untracked += 1
            self._queue.append(_Captured(release, stamp_ns, False, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
            return
        if mode == "frozen" and self._held is not None:
            # a stuck rigid body: the last tracked pose again, fresh stamp and seq, tracked
            self.frozen += 1
            self._queue.append(_Captured(release, stamp_ns, True, *self._held))
            return
        if self.jumps:
            position_ned, q_frd_ned = self._jumped(t_sim_ns, position_ned, q_frd_ned)
        p, q = self._noisy(position_ned, q_frd_ned)
        if mode == "frozen":  # nothing tracked before the episode: it freezes on its first capture
            self.frozen += 1
        self._held = (p, q)
        self._queue.append(_Captured(release, stamp_ns, True, p, q))


class MocapEmulator:
    """``MocapSampler`` publishing native v1 poses on ``mocap/<body>/pose`` through one declared publisher.

    The session belongs to the caller (it is not closed here). The publisher is ``express`` (no batching: each
    sample leaves at once). ``block_on_congestion=True`` makes a full transmission queue block instead of dropping
    the sample: use it in lockstep, where a lost pose would stall the handshake; keep the default (drop) in real
    time, where a fresh pose matters more than an old one.
    """

    def __init__(
        self,
        session: zenoh.Session,
        body: str,
        rate_hz: float = 120.0,
        latency_s: float = 0.0,
        position_noise_m: float = 0.0,
        attitude_noise_rad: float = 0.0,
        dropouts: Iterable[Dropout | Sequence] = (),
        seed: int = 0,
        *,
        block_on_congestion: bool = False,
        first_seq: int = 0,
        **faults,
    ) -> None:
        """``faults``: the sampler's keyword options (``occlusion_*``, ``jumps``, ``psi_line_rad``)."""
        self.key = pose_key(body)
        self.body = body
        self.sampler = MocapSampler(
            rate_hz, latency_s, position_noise_m, attitude_noise_rad, dropouts, seed, first_seq=first_seq, **faults
        )
        congestion = zenoh.CongestionControl.BLOCK if block_on_congestion else zenoh.CongestionControl.DROP
        self._publisher: zenoh.Publisher | None = session.declare_publisher(
            self.key, express=True, congestion_control=congestion
        )

    @property
    def last_seq(self) -> int:
        """Seq of the newest published sample (-1 before the first): the lockstep ``lk_pose_seq``."""
        return self.sampler.last_seq

    @property
    def publisher(self) -> zenoh.Publisher:
        if self._publisher is None:
            raise RuntimeError(f"mocap emulator for {self.key!r} is closed")
        return self._publisher

    def update(
        self,
        t_sim_ns: int,
        position_ned: Vec3,
        q_frd_ned: Quat,
        stamp_ns: int,
        publish_stamp_ns: int | None = None,
    ) -> list[PoseSample]:
        """Call every physics step with the true pose; publishes what is due and returns it (for logs)."""
        publisher = self.publisher
        samples = self.sampler.step(t_sim_ns, position_ned, q_frd_ned, stamp_ns, publish_stamp_ns)
        for sample in samples:
            publisher.put(encode_pose(sample))
        return samples

    def close(self) -> None:
        if self._publisher is not None:
            self._publisher.undeclare()
            self._publisher = None

    def __enter__(self) -> MocapEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
