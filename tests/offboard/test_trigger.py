"""The pose trigger (``offboard.trigger``) over a real Zenoh mocap input: a tick per new pose, the fixed-rate feed
between poses and after the stream stops, the measured dt, and the ``[loop]`` config."""

from __future__ import annotations

import threading
from dataclasses import replace

import pytest

from interfaces.pose_wire import encode_pose, pose_key
from interfaces.zenoh_session import wait_for_subscribers
from offboard.config import OffboardConfig, config_from_dict
from offboard.mocap_input import MocapInput
from offboard.ticker import LockstepTicker, RealtimeTicker
from offboard.trigger import PoseTicker, make_ticker
from tests.offboard.test_mocap_input import _publisher, sample


def test_a_new_pose_starts_a_tick_before_the_timer(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "trig") as inp:
        pub = _publisher(pub_session, pose_key("trig"))
        assert wait_for_subscribers(pub, 2.0)
        ticker = PoseTicker(inp, 2.0, 1e-4, 1.0)  # a 0.5 s feed period: far from the pose's 50 ms
        first = ticker.next()
        threading.Timer(0.05, lambda: pub.put(encode_pose(sample(0)))).start()
        tick = ticker.next()
        assert ticker.pose_ticks == 1 and ticker.timer_ticks == 1  # the first tick, then the pose's
        assert tick.t - first.t > 0.03  # the pose came 50 ms later (the counters say it, not the timer, started it)
        assert tick.dt == pytest.approx(tick.t - first.t) and tick.late_s == 0.0  # the measured dt
        # A pose that came while the loop was busy starts the next tick at once.
        pub.put(encode_pose(sample(1)))
        assert inp.wait_for_seq(1, 2.0)
        ticker.next()
        assert ticker.pose_ticks == 2 and ticker.timer_ticks == 1  # the pose's, not the 0.5 s timer's
        pub.undeclare()


def test_without_poses_the_ticks_come_at_the_fixed_rate(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "quiet") as inp:
        ticker = PoseTicker(inp, 50.0, 1e-4, 1.0)
        ticks = [ticker.next() for _ in range(6)]
        assert ticker.pose_ticks == 0 and ticker.timer_ticks == 6
        periods = [b.t - a.t for a, b in zip(ticks, ticks[1:], strict=False)]
        assert all(p >= 0.02 - 1e-4 for p in periods)  # never faster than the feed period: nothing to react to
        assert [t.index for t in ticks] == list(range(6))


def test_an_old_pose_does_not_trigger_twice(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "once") as inp:
        pub = _publisher(pub_session, pose_key("once"))
        assert wait_for_subscribers(pub, 2.0)
        pub.put(encode_pose(sample(0)))
        assert inp.wait_for_seq(0, 2.0)
        ticker = PoseTicker(inp, 20.0, 1e-4, 1.0)
        ticker.next()  # the first tick takes the pose that is already there
        tick = ticker.next()  # no newer pose: the feed, one period later
        assert ticker.timer_ticks == 2 and ticker.pose_ticks == 0
        assert tick.dt >= 0.05 - 1e-4
        pub.undeclare()


def test_loop_trigger_config_and_ticker_choice():
    assert OffboardConfig().loop.trigger in ("pose", "timer")
    cfg = config_from_dict({"loop": {"trigger": "timer"}})
    assert cfg.loop.trigger == "timer"
    with pytest.raises(ValueError, match=r"loop\.trigger must be one of pose, timer"):
        config_from_dict({"loop": {"trigger": "sometimes"}})
    with pytest.raises(ValueError, match=r"unknown key 'loop\.rate'"):
        config_from_dict({"loop": {"rate": 3}})
    pose = config_from_dict({"loop": {"trigger": "pose"}})
    assert isinstance(make_ticker(pose, None, object()), PoseTicker)
    assert isinstance(make_ticker(cfg, None, object()), RealtimeTicker)
    # Lockstep ticks on the vehicle's sync whatever the trigger.
    assert isinstance(make_ticker(replace(pose, lockstep=True), object(), object()), LockstepTicker)
