"""The loop's bounded timing statistics (``offboard.loop_stats.Samples``) and the tickers' shared protocol.

Up to ``exact_max`` values a statistic is numpy's on every value (the figures ``pvtol demo`` and the benchmarks
reported before the bound); past it, memory stops growing and a percentile stays within the sketch's relative
accuracy of the exact one at its rank, while count, minimum and maximum stay exact.
"""

from __future__ import annotations

import numpy as np
import pytest

from offboard.loop_stats import RELATIVE_ACCURACY, LoopStats, Samples
from offboard.ticker import LockstepTicker, RealtimeTicker
from offboard.trigger import PoseTicker


def _fill(samples: Samples, values) -> Samples:
    for v in values:
        samples.append(float(v))
    return samples


def test_exact_figures_equal_numpy_bit_for_bit():
    rng = np.random.default_rng(3)
    values = rng.lognormal(0.0, 0.6, 5000) - 0.2  # a few negative (clock offsets), a long upper tail
    s = _fill(Samples(), values)
    assert s.exact and len(s) == 5000
    for q in (0, 1, 50, 90, 99, 99.9, 100):
        assert s.percentile(q) == float(np.percentile(values.tolist(), q))
    assert s.max() == max(values.tolist()) and s.min() == min(values.tolist())
    assert s.summary() == {"n": 5000, "p50": float(np.percentile(values, 50)),
                           "p99": float(np.percentile(values, 99)), "max": float(values.max())}
    scaled = s.summary(scale=1e-3)
    assert scaled["p99"] == float(np.percentile([v * 1e-3 for v in values.tolist()], 99))
    np.testing.assert_array_equal(s.values(), values)


def test_past_the_bound_memory_stops_growing_and_percentiles_stay_within_the_sketch_accuracy():
    rng = np.random.default_rng(7)
    values = np.concatenate([rng.gamma(4.0, 0.5, 20_000), [250.0]])  # ms-like latencies and one outlier
    s = _fill(Samples(exact_max=1000), values)
    assert not s.exact and len(s) == values.size
    with pytest.raises(ValueError, match="exactly"):
        s.values()
    assert s.max() == 250.0 and s.min() == values.min()  # exact for any length
    ordered = np.sort(values)
    for q in (50, 90, 99):
        rank = int(q / 100 * (values.size - 1))  # the sketch's lower-rank rule
        assert s.percentile(q) == pytest.approx(ordered[rank], rel=2 * RELATIVE_ACCURACY)
        assert s.percentile(q) == pytest.approx(np.percentile(values, q), rel=0.01)
    assert s.summary()["n"] == values.size and s.summary()["max"] == 250.0


def test_empty_statistics_report_nothing():
    s = Samples()
    assert len(s) == 0 and s.percentile(50) is None and s.max() is None and s.min() is None
    assert s.summary() == {"n": 0, "p50": None, "p99": None, "max": None}
    assert all(len(getattr(LoopStats(), f)) == 0 for f in ("latency_ms", "compute_us", "jitter_ms"))
    with pytest.raises(ValueError, match="exact_max"):
        Samples(exact_max=0)


class _NoLink:
    def wait_attitude_after(self, ms, timeout_s):
        return None

    def snapshot(self):
        raise AssertionError("not asked before a first tick")


class _NoMocap:
    last_seq = -1

    def wait_for_seq(self, seq, timeout_s):
        return False


def test_every_ticker_speaks_the_loop_protocol():
    """The loop sets the lockstep re-send and reads the counters the same way whatever the ticker."""
    tickers = [RealtimeTicker(250.0, 1e-4, 0.02), PoseTicker(_NoMocap(), 250.0, 1e-4, 0.02),
               LockstepTicker(_NoLink(), _NoMocap(), 1e-4, 0.02, timeout_s=0.0)]
    calls = []
    for t in tickers:
        t.set_resend(lambda: calls.append(1))
        assert t.overruns == 0 and t.timeouts == 0
    assert tickers[0].counters() == {}
    assert tickers[1].counters() == {"trigger_pose_ticks": 0, "trigger_timer_ticks": 0}
    lockstep = tickers[2]
    assert lockstep.next() is None  # no sync came: counted, and no answer to re-send yet
    assert lockstep.counters() == {"lockstep_timeouts": 1, "lockstep_pose_waits_failed": 0,
                                   "lockstep_resends": 0, "lockstep_reboots": 0}
    assert calls == []
