"""A few real-time flights: the loop keeps its rate and latency against the wall clock (tolerant bounds for a loaded
CI machine; the tight numbers are `pvtol bench loop`)."""

from __future__ import annotations

import pytest

from offboard.missions import SetpointMission

pytestmark = pytest.mark.realtime

HOVER = SetpointMission([(0.0, -2.0, 1.0), (3.0, -1.5, 1.0)], 6.0, (-2.0, 1.0))


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_realtime_flight_keeps_rate_and_latency(fly, autopilot):
    result, summary = fly("hsc", autopilot=autopilot, mission=HOVER, lockstep=False, max_duration_s=60.0)
    assert result.outcome == "completed", summary
    st = result.stats
    # Tick times are monotonic-clock readings: the mean period is the configured one.
    assert st.ticks > 2000
    assert st.overruns < 0.02 * st.ticks
    lat = st.latency_ms
    assert len(lat) > 1000
    # Capture -> socket: bounded by the 120 Hz mocap period (8.3 ms) plus the loop's own time.
    assert lat.percentile(50) < 10.0
    assert lat.percentile(99) < 25.0
    assert st.jitter_ms.percentile(50) < 1.0


@pytest.mark.parametrize("trigger", ["pose", "timer"])
def test_pose_trigger_sends_each_new_pose_at_once(fly, trigger):
    """``[loop] trigger = "pose"``: each new pose starts a tick, so capture -> setpoint is transport plus one tick's
    work instead of transport plus the wait for a fixed-rate tick (up to one period, 4 ms); the fixed-rate feed keeps
    the stream at >= rate_hz between poses."""
    from dataclasses import replace

    from offboard.config import OffboardConfig
    from offboard.trigger import LoopConfig

    base = replace(OffboardConfig(), loop=LoopConfig(trigger=trigger))
    result, summary = fly("hsc", mission=HOVER, lockstep=False, max_duration_s=60.0, base=base)
    assert result.outcome == "completed", summary
    st = result.stats
    flown_s = result.events[-1]["t"] - result.events[0]["t"]  # monotonic loop time, first to last event
    reaction = st.reaction_ms
    assert len(reaction) > 60 * flown_s  # most of the 120 Hz poses were used
    if trigger == "pose":
        assert result.counters["trigger_pose_ticks"] > 60 * flown_s
        assert st.ticks >= 0.9 * 250 * flown_s  # fed at >= rate_hz between poses
        # no wait for a tick: the thread wake-up only (the timer's median wait is ~2 ms, half its 4 ms period);
        # the tick's own work (compute_us) is what the reaction adds, and is issue 13's CPU, not the trigger's
        assert st.pose_wait_ms.percentile(50) < 0.5
    else:
        assert "trigger_pose_ticks" not in result.counters
        assert st.pose_wait_ms.percentile(50) > 1.0
    assert len(st.pose_wait_ms) == len(reaction)
    assert summary["loop"]["pose_wait_ms"]["p50"] == st.pose_wait_ms.percentile(50)  # `pvtol fly --json` has it
    assert summary["loop"]["pose_latency_ms"]["p99"] == st.pose_latency_ms.percentile(99)
