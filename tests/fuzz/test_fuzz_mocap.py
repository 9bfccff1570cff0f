"""Fuzzing the offboard mocap input with hostile Zenoh payloads (issue 6, item 3c).

A real Zenoh publisher session and a real subscriber session (peer mode, loopback, explicit endpoints); a
``MocapInput`` on the subscriber. A scripted stream checks every reject reason with exact counts (wrong size and
version, NaN/inf in every field, non-unit quaternions, duplicates, time going backwards, the u32 seq wrap, a
publisher restart); a seeded bulk stream checks the accounting over the wire; hypothesis feeds arbitrary payloads
to the input's ingest entry, what its Zenoh callback calls (native and ROS 2 CDR formats). Whatever arrives, the
slot the loop reads only ever holds a finite, tracked pose with a unit quaternion, and each payload is accepted or
rejected with one reason.
"""

from __future__ import annotations

import math
import struct
import time

import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from interfaces import ros2_cdr
from interfaces.pose_wire import SEQ_MODULUS, PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import open_session, wait_for_subscribers
from offboard.mocap_input import MocapInput
from tests.conftest import free_tcp_port
from tools.fuzz_mocap import mocap_payloads

_STRUCT = struct.Struct("<BBHIqq3d4d")
Q = (math.cos(0.1), 0.0, math.sin(0.1), 0.0)


def raw(seq=1, t=1000, version=1, flags=1, pos=(1.0, 2.0, -3.0), q=Q) -> bytes:
    return _STRUCT.pack(version, flags, 0, seq % SEQ_MODULUS, t, t, *pos, *q)


def slot_is_sane(mocap: MocapInput) -> bool:
    latest = mocap.latest()
    if latest is None:
        return True
    pose, _ = latest
    values = (*pose.position_ned, *pose.q_frd_ned)
    return (pose.tracked and all(math.isfinite(v) for v in values)
            and abs(math.sqrt(sum(v * v for v in pose.q_frd_ned)) - 1.0) <= 1e-3)


@pytest.fixture
def fabric():
    """(publisher session, subscriber session) on one loopback endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with open_session(listen=[endpoint]) as pub, open_session(connect=[endpoint]) as sub:
        yield pub, sub


def publish_and_wait(pub_session, mocap: MocapInput, payloads, timeout_s: float = 10.0) -> None:
    # BLOCK: Zenoh's default congestion control may drop samples of a burst on a loaded machine
    publisher = pub_session.declare_publisher(mocap.key, congestion_control=zenoh.CongestionControl.BLOCK)
    try:
        assert wait_for_subscribers(publisher, 2.0)
        start = mocap.received
        for p in payloads:
            publisher.put(p)
        deadline = time.monotonic() + timeout_s
        while mocap.received - start < len(payloads):
            assert time.monotonic() < deadline, f"{mocap.received - start} of {len(payloads)} payloads arrived"
            time.sleep(0.002)
    finally:
        publisher.undeclare()


def test_scripted_hostile_stream_over_zenoh(fabric):
    pub, sub = fabric
    nan, inf = math.nan, math.inf
    script: list[tuple[bytes, str]] = [(raw(10, 1000), "accepted")]
    script += [(b, "size") for b in (b"", b"\x01", raw()[:79], raw() + b"\x00", raw() * 2)]
    script += [(raw(11, 1001, version=v), "version") for v in (0, 2, 255)]
    for i in range(7):  # NaN / inf / -inf in each of the 7 floats
        for bad in (nan, inf, -inf):
            pos, q = [1.0, 2.0, -3.0], list(Q)
            (pos if i < 3 else q)[i % 3 if i < 3 else i - 3] = bad
            script.append((raw(11, 1001, pos=tuple(pos), q=tuple(q)), "nonfinite"))
    script += [(raw(11, 1001, q=q), "quaternion") for q in ((0, 0, 0, 0), (2, 0, 0, 0), (0.99, 0, 0, 0),
                                                            (1e300, 1e300, 0, 0))]
    script += [(raw(10, 1000), "stale_seq"), (raw(9, 1001), "stale_seq"), (raw(11, 999), "time_backwards")]
    script += [(raw(12, 1100, flags=0, pos=(0, 0, 0), q=(1, 0, 0, 0)), "untracked"), (raw(13, 1200), "accepted")]
    # the u32 seq wrap is one step forward, not a restart
    script += [(raw(SEQ_MODULUS - 2, 1300), "stale_seq")]  # 2**32 - 2 is *behind* 13 on the circle
    with MocapInput(sub, "fuzz") as mocap:
        publish_and_wait(pub, mocap, [p for p, _ in script])
        expected: dict[str, int] = {}
        for _, why in script:
            expected[why] = expected.get(why, 0) + 1
        accepted = expected.pop("accepted")
        got = {k: v for k, v in mocap.rejects.items() if v}
        assert got == expected
        assert mocap.accepted == accepted and mocap.received == len(script)
        pose, _ = mocap.latest()
        assert pose.seq == 13 and slot_is_sane(mocap)

    with MocapInput(sub, "wrap") as mocap:
        seqs = [SEQ_MODULUS - 2, SEQ_MODULUS - 1, 0, 1]
        publish_and_wait(pub, mocap, [raw(s, 1000 + i) for i, s in enumerate(seqs)])
        assert mocap.accepted == 4 and sum(mocap.rejects.values()) == 0 and mocap.latest()[0].seq == 1


def test_a_publisher_restart_or_a_far_future_stamp_costs_at_most_resync_after_samples(fabric):
    """seq and time back to zero (restart), or one pose stamped far in the future: the input rejects at most
    ``resync_after`` following samples, then takes the stream again (counted in ``resyncs``).

    Note (finding, not changed here): a single pose with a far-future ``t_capture_ns`` *is accepted* (it is newer
    and well-formed), and the genuine stream after it is refused as ``time_backwards`` until the resync: with the
    default 20 at 120 Hz that is ~170 ms without mocap, close to the 0.2 s mocap timeout. Zenoh authentication /
    access control (tests/interfaces/test_zenoh_auth.py) is what keeps such a publisher out; a plausibility bound on
    capture-time jumps would limit the damage further."""
    pub, sub = fabric
    with MocapInput(sub, "restart", resync_after=5) as mocap:
        stream = [raw(100 + i, 10_000 + i) for i in range(3)]
        stream += [raw(i, 10 + i) for i in range(8)]  # the publisher restarted
        publish_and_wait(pub, mocap, stream)
        assert mocap.rejects["stale_seq"] == 5 and mocap.resyncs == 1 and mocap.latest()[0].seq == 7
    with MocapInput(sub, "future", resync_after=5) as mocap:
        stream = [raw(1, 1000), raw(2, 2**63 - 1)] + [raw(3 + i, 1100 + i) for i in range(8)]
        publish_and_wait(pub, mocap, stream)
        assert mocap.rejects["time_backwards"] == 5 and mocap.resyncs == 1 and mocap.latest()[0].seq == 10


def test_seeded_bulk_stream_is_fully_accounted(fabric):
    pub, sub = fabric
    payloads = mocap_payloads(7, 3000)
    with MocapInput(sub, "bulk") as mocap:
        publish_and_wait(pub, mocap, payloads)
        assert mocap.received == len(payloads)
        assert mocap.accepted + sum(mocap.rejects.values()) == len(payloads)
        for reason in ("size", "version", "nonfinite", "quaternion", "stale_seq", "time_backwards", "untracked"):
            assert mocap.rejects[reason] > 0, mocap.rejects
        assert mocap.accepted > 0 and slot_is_sane(mocap)


# --------------------------------------------------------------------------------------------------- hypothesis

HYP = settings(max_examples=400, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.fixture(scope="module")
def session():
    with open_session(listen=[f"tcp/127.0.0.1:{free_tcp_port()}"]) as s:
        yield s


def step(mocap: MocapInput, payload: bytes) -> None:
    before = (mocap.received, mocap.accepted, sum(mocap.rejects.values()))
    mocap.ingest(payload)
    received, accepted, rejected = mocap.received, mocap.accepted, sum(mocap.rejects.values())
    assert received == before[0] + 1
    assert (accepted - before[1]) + (rejected - before[2]) == 1  # exactly one outcome per payload
    assert slot_is_sane(mocap)


floats = st.floats(allow_nan=True, allow_infinity=True)
native_payloads = st.one_of(
    st.binary(max_size=200),
    st.builds(lambda v, f, s, t, vals: _STRUCT.pack(v, f, 0, s, t, t, *vals),
              st.integers(0, 255), st.integers(0, 255), st.integers(0, SEQ_MODULUS - 1),
              st.integers(-(2**63), 2**63 - 1), st.lists(floats, min_size=7, max_size=7)),
)


@HYP
@given(payloads=st.lists(native_payloads, min_size=1, max_size=8))
def test_any_native_payload_sequence(session, payloads):
    with MocapInput(session, "hyp") as mocap:
        for p in payloads:
            step(mocap, p)


def cdr_payload(stamp_sec, nanosec, frame_id, values, little):
    msg = ros2_cdr.RosPoseStamped(stamp_sec, nanosec, frame_id, tuple(values[:3]), tuple(values[3:]))
    return ros2_cdr.encode_pose_stamped(msg, little_endian=little)


ros_payloads = st.one_of(
    st.binary(max_size=200),
    st.builds(cdr_payload, st.integers(-(2**31), 2**31 - 1), st.integers(0, 10**9 - 1),
              st.text(alphabet=st.characters(codec="utf-8", exclude_characters="\x00"), max_size=20),
              st.lists(floats, min_size=7, max_size=7), st.booleans()),
)


@HYP
@given(payloads=st.lists(ros_payloads, min_size=1, max_size=6), cut=st.integers(0, 300))
def test_any_ros2_payload_sequence(session, payloads, cut):
    with MocapInput(session, "hyp", fmt="ros2", ros2_key="rt/hyp/pose") as mocap:
        for p in payloads:
            step(mocap, p)
            step(mocap, p[:cut])  # and a truncation of it


def test_untracked_samples_never_replace_the_tracked_pose(session):
    with MocapInput(session, "hyp2") as mocap:
        step(mocap, encode_pose(PoseSample(1, 10, 10, True, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))))
        step(mocap, encode_pose(PoseSample.untracked(2, 20, 20)))
        assert mocap.latest()[0].seq == 1 and mocap.rejects["untracked"] == 1 and mocap.last_seq == 2
        assert not mocap.tracking and pose_key("hyp2") == mocap.key
