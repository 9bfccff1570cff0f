"""`pvtol bench loop`'s report: the issue-13 targets judged on the pose-triggered flight against the same-run bare
sender, and one block per trigger in the table (the numbers themselves come from a real run: `pvtol bench loop`)."""

from __future__ import annotations

from tools.bench.loop import TARGETS, check_targets, format_table


def _s(p50, p99, n=100):
    return {"n": n, "p50": p50, "p99": p99, "max": None if p99 is None else p99 * 1.5}


def _flight(trigger, p50, p99, overruns, pose_ticks):
    return {"trigger": trigger, "outcome": "completed", "ticks": 7000, "pose_ticks": pose_ticks,
            "overruns": overruns, "pose_latency_ms": _s(p50, p99), "latency_ms": _s(4.0, 9.0),
            "transport_ms": _s(0.2, 1.0), "reaction_ms": _s(None if p50 is None else p50 - 0.2, p99),
            "pose_wait_ms": _s(None if p50 is None else 0.05, p99), "jitter_ms": _s(0.0, 0.1),
            "compute_us": _s(150.0, 400.0), "cpu_us_per_tick": 500.0, "cpu_load_pct": 12.0, "log_dropped": 0}


def test_targets_are_judged_against_the_same_run_sender():
    sender = {"latency_ms": _s(0.2, 0.4)}
    met = check_targets(_flight("pose", 0.35, 1.5, 0, 3600), sender)
    assert all(t["met"] for t in met.values()) and met["p50_over_sender"]["value"] == 0.35 / 0.2
    missed = check_targets(_flight("pose", 0.5, 3.0, 2, 3600), sender)
    assert {k for k, t in missed.items() if not t["met"]} == set(TARGETS)  # 0.5 ms is also 2.5x the sender
    assert check_targets(_flight("pose", None, None, 0, 0), sender)["p50_ms"]["met"] is False  # no sample: not met


def test_the_table_has_a_block_per_trigger_and_the_targets_line():
    r = {"rate_hz": 250.0, "mocap_rate_hz": 120.0, "duration_s": 30.0, "busy_processes": 2,
         "load_average_1min": 1.5, "load_average_1min_after": 2.5,
         "sender_baseline": {"latency_ms": _s(0.2, 0.4)}, "ticker_baseline": {"jitter_ms": _s(0.0, 0.0), "overruns": 0},
         "flights": {"pose": _flight("pose", 0.35, 1.5, 0, 3600), "timer": _flight("timer", 3.5, 9.0, 0, None)}}
    r["targets"] = check_targets(r["flights"]["pose"], r["sender_baseline"])
    text = format_table(r)
    assert "2 busy processes, load average 1.50 -> 2.50" in text
    assert "[loop] trigger = 'pose'" in text and "[loop] trigger = 'timer'" in text
    assert "(3600 on a pose)" in text
    assert "wait input -> start of the tick using it" in text
    assert "targets (pose trigger, capture -> setpoint): p50_ms 0.35 (<= 0.4: met)" in text
