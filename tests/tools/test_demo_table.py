"""`pvtol demo`'s table: one row per law and the wall time of the whole run against the flight time it covered."""

from __future__ import annotations

from tools.commands.demo import format_table


def _row(law: str, wall_s: float, flown_s: float) -> dict:
    return {"controller": law, "autopilot": "px4", "outcome": "completed", "metrics": None, "wall_s": wall_s,
            "flown_s": flown_s, "speed_x": flown_s / wall_s,
            "loop": {"ticks": int(flown_s * 250), "latency_ms": {"p50": 4.0, "p99": 8.0}}}


def test_the_table_reports_the_wall_time_of_all_laws():
    text = format_table([_row("lb", 4.0, 78.0), _row("hsc", 6.0, 80.0)])
    assert "wall time 10.0 s for 158.0 s of flight (15.8x real time), 5.0 s per law" in text
    one = format_table([_row("ns", 2.0, 78.0)])
    assert "wall time 2.0 s for 78.0 s of flight (39.0x real time)" in one and "per law" not in one
