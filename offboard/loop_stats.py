"""The loop's statistics of one flight (``FlightResult.stats``): counters and bounded timing samples.

A timing statistic (``Samples``) gets one value per tick or per pose: 250 per second, for as long as the vehicle
flies. Its memory is bounded: every value is kept, and its figures are exact (``numpy.percentile``, the same numbers
as before the bound), up to ``EXACT_MAX`` values (17.5 min at 250 Hz, 2 MB per statistic); past that the values go
into a DDSketch (``ddsketch``: a quantile sketch with a relative-error guarantee, bounded by ``SKETCH_BINS``), and a
percentile is then within ``RELATIVE_ACCURACY`` of a value at the nearest rank (the sketch's lower-rank rule, not
numpy's interpolation between ranks). The count, the minimum and the maximum stay exact for any length.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

import numpy as np
from ddsketch import LogCollapsingLowestDenseDDSketch

EXACT_MAX = 1 << 18
"""Values kept exactly per statistic (262,144: 17.5 min at 250 Hz, 2 MB as float64)."""
RELATIVE_ACCURACY = 1e-3
"""Past ``EXACT_MAX``: a percentile is within 0.1 % of a value at its rank."""
SKETCH_BINS = 8192
"""Bins per sign of the sketch: 0.1 % bins cover 7 decades before the lowest collapse (then only the low tail
loses accuracy)."""


class Samples:
    """One bounded timing statistic (module docstring): ``append``; ``len``, ``percentile``, ``max``, ``min``,
    ``summary``."""

    __slots__ = ("_values", "_sketch", "_n", "_min", "_max", "_exact_max")

    def __init__(self, exact_max: int = EXACT_MAX) -> None:
        if exact_max < 1:
            raise ValueError(f"exact_max must be >= 1, got {exact_max!r}")
        self._values: array | None = array("d")
        self._sketch: LogCollapsingLowestDenseDDSketch | None = None
        self._n = 0
        self._min = math.inf
        self._max = -math.inf
        self._exact_max = exact_max

    def append(self, value: float) -> None:
        self._n += 1
        if value < self._min:
            self._min = value
        if value > self._max:
            self._max = value
        if self._values is not None:
            self._values.append(value)
            if len(self._values) > self._exact_max:
                self._to_sketch()
        else:
            self._sketch.add(value)

    def _to_sketch(self) -> None:
        sketch = LogCollapsingLowestDenseDDSketch(RELATIVE_ACCURACY, bin_limit=SKETCH_BINS)
        for v in self._values:
            sketch.add(v)
        self._sketch, self._values = sketch, None

    def __len__(self) -> int:
        return self._n

    def __repr__(self) -> str:
        return f"Samples(n={self._n}, exact={self.exact})"

    @property
    def exact(self) -> bool:
        """Whether every value is still kept (the percentiles are numpy's on all of them)."""
        return self._values is not None

    def values(self) -> np.ndarray:
        """Every value, in order (only while ``exact``: ``ValueError`` after)."""
        if self._values is None:
            raise ValueError(f"only the first {self._exact_max} values are kept exactly; the rest is a sketch")
        return np.asarray(self._values, dtype=float)

    def percentile(self, q: float, *, scale: float = 1.0) -> float | None:
        """The ``q``-th percentile (0..100) of the values times ``scale``, or None without values."""
        if self._n == 0:
            return None
        if self._values is not None:
            values = self.values()
            return float(np.percentile(values if scale == 1.0 else values * scale, q))
        return float(self._sketch.get_quantile_value(q / 100.0)) * scale

    def max(self) -> float | None:
        return self._max if self._n else None

    def min(self) -> float | None:
        return self._min if self._n else None

    def summary(self, *, scale: float = 1.0) -> dict:
        """``n``, ``p50``, ``p99``, ``max`` of the values times ``scale`` (the benchmarks' JSON shape)."""
        if self._n == 0:
            return {"n": 0, "p50": None, "p99": None, "max": None}
        if self._values is not None:
            a = self.values() if scale == 1.0 else self.values() * scale
            return {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
                    "max": float(a.max())}
        return {"n": self._n, "p50": self.percentile(50, scale=scale), "p99": self.percentile(99, scale=scale),
                "max": self._max * scale}


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0
    sent: int = 0
    send_errors: int = 0
    law_errors: int = 0
    nonfinite_commands: int = 0
    thrust_clamps: int = 0
    latency_ms: Samples = field(default_factory=Samples)
    """Capture of the pose used -> setpoint leaving the socket (wire clock; sim clock in lockstep)."""
    compute_us: Samples = field(default_factory=Samples)
    """Wall time from the start of the tick to the send."""
    jitter_ms: Samples = field(default_factory=Samples)
    """Real time only: tick start after its deadline."""
    transport_ms: Samples = field(default_factory=Samples)
    """Per new pose: capture -> arrival at our Zenoh input (wire clock)."""
    reaction_ms: Samples = field(default_factory=Samples)
    """Per new pose: arrival -> the first setpoint computed from it leaving the socket (waiting for the next tick
    plus the tick's own time)."""
    pose_wait_ms: Samples = field(default_factory=Samples)
    """Per new pose: arrival -> the start of the tick that uses it (``reaction_ms`` less that tick's
    ``compute_us``): what the trigger decides (``offboard.trigger``): up to a whole period with the fixed-rate
    ticker, the thread wake-up with the pose trigger."""
    pose_latency_ms: Samples = field(default_factory=Samples)
    """Real time, per new pose: capture -> the first setpoint computed from it leaving the socket (transport +
    reaction: what a new measurement waits before it reaches the autopilot)."""


def record_timing(stats: LoopStats, tick, runs_law: bool, sent_ns: int | None, compute_us: float, pose,
                  new_pose_rx_ns: int | None, *, lockstep: bool) -> float | None:
    """One tick's timing statistics (``OffboardLoop``); the latency of its setpoint [ms] (capture of the pose used
    -> send). ``pose``: the newest tracked pose; ``new_pose_rx_ns``: receive time of one that arrived since the last
    tick's send; ``runs_law``: the tick's state flies the law."""
    latency_ms = None
    if pose is not None and sent_ns is not None:
        stamp = int(round(tick.t * 1e9)) if lockstep else sent_ns
        latency_ms = (stamp - pose.t_capture_ns) * 1e-6
    stats.ticks += 1
    stats.compute_us.append(compute_us)
    if latency_ms is not None and runs_law:
        stats.latency_ms.append(latency_ms)
        if new_pose_rx_ns is not None and not lockstep:
            reaction_ms = (sent_ns - new_pose_rx_ns) * 1e-6
            stats.reaction_ms.append(reaction_ms)
            stats.pose_wait_ms.append(reaction_ms - compute_us * 1e-3)
            stats.pose_latency_ms.append(latency_ms)
    if not lockstep and tick.index > 0:
        stats.jitter_ms.append(tick.late_s * 1e3)
    return latency_ms
