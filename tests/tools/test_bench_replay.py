"""``pvtol bench replay`` end to end on a tiny take (the real numbers come from the full run)."""

from __future__ import annotations

import argparse

import pytest

from tools.bench import replay as bench


@pytest.mark.realtime  # a benchmark's wall-clock figures (publish lateness) are asserted
def test_bench_replay_smoke():
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--minutes", "0.02", "--timing-seconds", "0.5", "--no-baseline"])
    result = bench.run(args)
    assert result["import"]["frames"] == result["import"]["samples"] == 288
    mx = result["speed_max"]
    assert mx["samples"] == mx["received"] == 288 and mx["lost"] == 0 and mx["ordered"]
    s1 = result["speed_1"]
    assert s1["samples"] == s1["received"] == 121
    assert s1["publish_late_p99_ms"] < 20.0
    lk = result["lockstep"]  # the whole 1.2 s take: one sync point per 250 Hz tick
    assert lk["published"] == lk["received"] > 280 and lk["rejected"] == 0 and lk["sync_points"] > 290
    table = bench.format_table(result)
    assert "replay --speed max: lost / out of order | 0 of 288 / none" in table
    assert "sync points/s" in table
