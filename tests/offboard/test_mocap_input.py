"""Offboard mocap input over real Zenoh: latest-only slot, rejects by reason, wait_for_seq, ROS 2 CDR, latency."""

from __future__ import annotations

import gc
import math
import struct
import threading
import time
import tracemalloc

import numpy as np
import pytest
import zenoh

from interfaces import ros2_cdr
from interfaces.frames import quat_from_euler
from interfaces.pose_wire import PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import wait_for_subscribers
from offboard.mocap_input import MocapInput
from sim_bridge.mocap_emulator import MocapEmulator

Q = quat_from_euler(0.05, 0.1, -0.2)


def sample(seq: int, t: int | None = None, tracked: bool = True, x: float = 0.0) -> PoseSample:
    t = seq * 1000 if t is None else t
    if not tracked:
        return PoseSample.untracked(seq, t, t)
    return PoseSample(seq, t, t, True, (x, 1.0, -2.0), Q)




def _publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    # BLOCK so that a test burst loses nothing on the way (the emulator drops by default)
    return session.declare_publisher(key, express=True, congestion_control=zenoh.CongestionControl.BLOCK)


def wait_until(predicate, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.001)
    return True


def test_latest_only_under_a_burst(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "burst") as inp:
        pub = _publisher(pub_session, pose_key("burst"))
        assert wait_for_subscribers(pub, 2.0)
        assert inp.latest() is None and inp.last_seq == -1
        gc.collect()
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        for i in range(1000):
            pub.put(encode_pose(sample(i, x=float(i))))
        assert wait_until(lambda: inp.received == 1000)
        grown = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
        latest, t_receive = inp.latest()
        assert latest.seq == 999 and latest.position_ned[0] == 999.0
        assert inp.accepted == 1000 and sum(inp.rejects.values()) == 0
        assert abs(t_receive - time.time_ns()) < 5e9
        # one slot, no queue: 1000 retained samples would be > 200 kB of Python objects
        assert grown < 60_000, grown
        pub.undeclare()


def test_rejects_are_counted_by_reason(sessions):
    pub_session, sub_session = sessions
    events: list[tuple[str, str]] = []
    with MocapInput(sub_session, "rb", on_reject=lambda reason, detail: events.append((reason, detail))) as inp:
        pub = _publisher(pub_session, pose_key("rb"))
        assert wait_for_subscribers(pub, 2.0)
        good = encode_pose(sample(10, x=1.0))
        bad_q = bytearray(good)
        struct.pack_into("<d", bad_q, 48, 2.0)  # q.w = 2
        nan = bytearray(good)
        struct.pack_into("<d", nan, 24, math.nan)
        payloads = [
            good,  # accepted
            good[:40],  # size
            b"\x02" + good[1:],  # version
            bytes(nan),  # nonfinite
            bytes(bad_q),  # quaternion
            encode_pose(sample(10, x=2.0)),  # stale_seq (same seq)
            encode_pose(sample(9)),  # stale_seq (older)
            encode_pose(sample(11, t=5)),  # time_backwards
            encode_pose(sample(12, tracked=False)),  # untracked
            encode_pose(sample(13, x=3.0)),  # accepted
        ]
        for p in payloads:
            pub.put(p)
        assert wait_until(lambda: inp.received == len(payloads))
        assert inp.rejects == {
            "size": 1,
            "version": 1,
            "nonfinite": 1,
            "quaternion": 1,
            "stale_seq": 2,
            "time_backwards": 1,
            "untracked": 1,
        }
        assert [r for r, _ in events] == [
            "size", "version", "nonfinite", "quaternion", "stale_seq", "stale_seq", "time_backwards", "untracked",
        ]  # fmt: skip
        assert "seq 10" in events[4][1]
        assert inp.accepted == 2 and inp.latest()[0].position_ned[0] == 3.0
        assert inp.last_seq == 13 and inp.tracking
        pub.put(encode_pose(sample(14, tracked=False)))
        assert wait_until(lambda: inp.last_seq == 14)
        assert not inp.tracking and inp.latest()[0].seq == 13  # untracked keeps the last measurement
        pub.undeclare()


def test_seq_wrap_around_is_accepted(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "wrap") as inp:
        pub = _publisher(pub_session, pose_key("wrap"))
        assert wait_for_subscribers(pub, 2.0)
        top = (1 << 32) - 1
        for seq, t in [(top - 1, 1), (top, 2), (0, 3), (1, 4), (top, 5)]:
            pub.put(encode_pose(sample(seq, t=t)))
        assert wait_until(lambda: inp.received == 5)
        assert inp.accepted == 4 and inp.rejects["stale_seq"] == 1 and inp.latest()[0].seq == 1
        assert inp.wait_for_seq(top, 0.0)  # 1 is after 2**32 - 1 on the circle
        pub.undeclare()


def test_restarted_publisher_is_resynced(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "re", resync_after=3) as inp:
        pub = _publisher(pub_session, pose_key("re"))
        assert wait_for_subscribers(pub, 2.0)
        for seq in range(500, 505):
            pub.put(encode_pose(sample(seq)))
        for seq in range(6):  # the publisher restarts from 0, time from 0
            pub.put(encode_pose(sample(seq)))
        assert wait_until(lambda: inp.received == 11)
        assert inp.rejects["stale_seq"] == 3 and inp.resyncs == 1
        assert inp.latest()[0].seq == 5 and inp.accepted == 5 + 3
        pub.undeclare()


def test_wait_for_seq(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "lk") as inp:
        pub = _publisher(pub_session, pose_key("lk"))
        assert wait_for_subscribers(pub, 2.0)
        assert inp.wait_for_seq(-1, 0.0)  # the vehicle published nothing yet: nothing to wait for
        t0 = time.monotonic()
        assert not inp.wait_for_seq(0, 0.05)
        assert time.monotonic() - t0 > 0.04  # it waited its timeout (an upper bound is the machine's load)

        def later():
            time.sleep(0.05)
            for seq in range(4):
                pub.put(encode_pose(sample(seq, tracked=seq != 3)))

        thread = threading.Thread(target=later)
        thread.start()
        assert inp.wait_for_seq(3, 2.0)  # an untracked sample counts: lk_pose_seq may name one
        thread.join()
        assert inp.latest()[0].seq == 2
        assert inp.wait_for_seq(1, 0.0) and not inp.wait_for_seq(4, 0.01)
        pub.undeclare()


def test_receive_time_comes_from_the_injected_clock(sessions):
    pub_session, sub_session = sessions
    with MocapInput(sub_session, "clk", clock_ns=lambda: 123_456) as inp:
        pub = _publisher(pub_session, pose_key("clk"))
        assert wait_for_subscribers(pub, 2.0)
        pub.put(encode_pose(sample(0)))
        assert inp.wait_for_seq(0, 2.0)
        assert inp.latest()[1] == 123_456
        pub.undeclare()


def test_close_undeclares(sessions):
    pub_session, sub_session = sessions
    inp = MocapInput(sub_session, "cl")
    pub = _publisher(pub_session, pose_key("cl"))
    assert wait_for_subscribers(pub, 2.0)
    inp.close()
    inp.close()
    assert wait_until(lambda: not pub.matching_status.matching)
    pub.put(encode_pose(sample(0)))
    time.sleep(0.05)
    assert inp.received == 0 and not inp.wait_for_seq(0, 0.01)
    pub.undeclare()


def test_ros2_cdr_input(sessions):
    pub_session, sub_session = sessions
    key = ros2_cdr.ros2_topic_key("/vrpn_mocap/rb1/pose")
    with MocapInput(sub_session, "rb1", fmt="ros2", ros2_key=key) as inp:
        pub = _publisher(pub_session, key)
        assert wait_for_subscribers(pub, 2.0)
        msg = ros2_cdr.RosPoseStamped(5, 0, "world", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))  # 1 E, 2 N, 3 U
        pub.put(ros2_cdr.encode_pose_stamped(msg))
        pub.put(b"\x00\x07\x00\x00" + ros2_cdr.encode_pose_stamped(msg)[4:])  # XCDR2: rejected
        later = ros2_cdr.RosPoseStamped(6, 0, "world", (1.5, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
        pub.put(ros2_cdr.encode_pose_stamped(later))
        pub.put(ros2_cdr.encode_pose_stamped(msg))  # older stamp
        assert wait_until(lambda: inp.received == 4)
        s, _ = inp.latest()
        assert s.seq == 1 and s.t_capture_ns == 6_000_000_000
        assert s.position_ned == pytest.approx((2.0, 1.5, -3.0))
        assert inp.rejects["encapsulation"] == 1 and inp.rejects["time_backwards"] == 1
        pub.undeclare()


def test_bad_arguments():
    with pytest.raises(ValueError, match="ros2_key"):
        MocapInput(None, "a", fmt="ros2")
    with pytest.raises(ValueError, match="fmt"):
        MocapInput(None, "a", fmt="json")
    with pytest.raises(ValueError, match="body name"):
        MocapInput(None, "a/b")


@pytest.mark.realtime
def test_native_stream_latency_on_loopback(sessions, record_property):
    """Publish -> receive latency of the emulator's stream, >= 1000 samples at 1 kHz (real time)."""
    pub_session, sub_session = sessions
    latencies: list[int] = []
    with MocapInput(sub_session, "lat") as inp, MocapEmulator(pub_session, "lat", rate_hz=1000.0) as emu:
        assert wait_for_subscribers(emu.publisher, 2.0)
        t0 = time.monotonic_ns()
        n = 0
        while n < 1200:
            before = inp.accepted
            now = time.time_ns()
            if emu.update(time.monotonic_ns() - t0, (0.0, 0.0, -1.0), Q, stamp_ns=now, publish_stamp_ns=now):
                n += 1
                if wait_until(lambda before=before: inp.accepted > before, 0.5):
                    s, t_rx = inp.latest()
                    latencies.append(t_rx - s.t_publish_ns)
            time.sleep(0.0002)
    lat_us = np.array(latencies) / 1e3
    p50, p99 = np.percentile(lat_us, 50), np.percentile(lat_us, 99)
    record_property("latency_p50_us", round(float(p50), 1))
    record_property("latency_p99_us", round(float(p99), 1))
    print(f"\nnative mocap publish->receive on loopback: n={len(lat_us)} p50={p50:.0f} us p99={p99:.0f} us")
    assert len(lat_us) >= 1000
    assert p50 < 5_000 and p99 < 50_000  # loose: shared CI machines
