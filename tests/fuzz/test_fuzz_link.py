"""Fuzzing the offboard MAVLink link (issue 6, item 3a): junk, damaged frames and hostile values never crash it,
never hang it, every reject is counted, and the snapshot the loop reads stays sane.

The bulk run feeds the link's own datagram handler (``link.reader.ingest``, what its reader thread calls for each
datagram) in-process; the real-socket run sends the same kind of corpus over UDP to a listening link and checks it
counts exactly what the in-process run counts (the parser restarts at every datagram, so the outcome of a datagram
does not depend on timing).
"""

from __future__ import annotations

import math
import socket
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from interfaces.mavlink import mavlink as M
from offboard.mavlink_link import MavlinkLink
from tests.conftest import free_udp_port
from tools.fuzz import (
    KINDS,
    OUTCOME_COUNTERS,
    REPORT_COUNTERS,
    bitflip,
    f32,
    fuzz_link,
    link_corpus,
    send_udp,
    snapshot_problems,
)

SEED = 20261213
N_BULK = 100_000


@pytest.fixture
def idle_link():
    """A listening link nobody sends to: the test thread may feed its datagram handler."""
    with MavlinkLink(f"udpin:127.0.0.1:{free_udp_port()}") as link:
        yield link


def counters(link) -> dict[str, int]:
    c = link.counters()
    return {k: getattr(c, k) for k in REPORT_COUNTERS}


def pack(msg, system=1, component=1) -> bytes:
    return bytes(msg.pack(M.MAVLink(None, srcSystem=system, srcComponent=component)))


def attitude(t_ms, roll=0.1, pitch=-0.2, yaw=0.3, p=0.0, q=0.0, r=0.0) -> bytes:
    return pack(M.MAVLink_attitude_message(t_ms, roll, pitch, yaw, p, q, r))


# --------------------------------------------------------------------------------------------------- bulk


def test_fixed_seed_corpus_of_1e5_datagrams(idle_link):
    rep = fuzz_link(idle_link, link_corpus(SEED, N_BULK), check_every=2000)
    summary = rep.as_dict()
    assert rep.datagrams == N_BULK
    assert rep.crashes == 0 and rep.hangs == 0, summary
    assert rep.mismatch_count == 0, rep.mismatches
    assert rep.insane == [], rep.insane
    assert rep.crc_collisions <= 5  # MAVLink's 16-bit CRC: ~N/2**16 of the id-changing flips pass (module docstring)
    assert set(rep.by_kind) == set(KINDS)
    # every kind left its mark, and hostile values were refused by the value checks
    c = rep.counters
    assert c["invalid_values"] > 0.5 * rep.by_kind["hostile"]
    assert c["wrong_target"] == rep.by_kind["wrong_target"]
    assert c["other_component"] >= rep.by_kind["other_component"]
    assert c["bad_crc"] > 0 and c["parse_errors"] > rep.by_kind["truncated"] and c["unknown_messages"] > 0
    assert sum(c[k] for k in OUTCOME_COUNTERS) >= N_BULK
    assert idle_link.reader.alive and idle_link.last_reader_error is None
    assert rep.max_datagram_cpu_s < 1.0  # a full garbage collection on a loaded machine stays far below


def test_same_corpus_over_real_udp_counts_the_same(idle_link):
    """5000 datagrams over a real socket into a listening link: the reader thread counts exactly what the in-process
    handler counts for the same datagrams, keeps up (nothing lost, no hang) and still answers afterwards."""
    n, seed = 5000, SEED + 1
    expected = fuzz_link(idle_link, link_corpus(seed, n)).counters
    port = free_udp_port()
    with MavlinkLink(f"udpin:127.0.0.1:{port}") as link, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        base = link.counters().rx_bytes

        def settle(total: int) -> None:  # the reader keeps up; a hang would show here
            deadline = time.monotonic() + 5.0
            while link.counters().rx_bytes - base < total:
                assert time.monotonic() < deadline, "link reader fell behind by > 5 s (hang?)"
                time.sleep(0.001)

        sent, total = send_udp(sock, ("127.0.0.1", port), link_corpus(seed, n), settle=settle)
        assert sent == n
        got = counters(link)
        assert {k: got[k] for k in expected} == expected
        assert link.counters().rx_bytes - base == total
        # alive: a sentinel ATTITUDE is taken, and the link talks to the address it learned (heartbeats)
        sock.sendto(attitude(7, roll=0.123), ("127.0.0.1", port))
        assert link.wait_until(lambda s: s.attitude is not None and s.attitude.roll == f32(0.123), 2.0)
        sock.settimeout(2.5)
        parser = M.MAVLink(None)
        heartbeat = None
        while heartbeat is None:
            data, _ = sock.recvfrom(65535)
            heartbeat = next((m for m in parser.parse_buffer(data) or () if m.get_type() == "HEARTBEAT"), None)
        assert heartbeat.get_srcComponent() == 191
        assert link.reader.alive and link.counters().handler_errors == 0


# --------------------------------------------------------------------------------------------------- hostile values


@pytest.mark.parametrize(
    "bad",
    [
        dict(roll=math.nan),
        dict(pitch=math.inf),
        dict(yaw=-math.inf),
        dict(roll=1e30),
        dict(pitch=3.0e38),
        dict(q=math.nan),
        dict(r=1e6),
        dict(p=-math.inf),
    ],
    ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()),
)
def test_a_hostile_attitude_never_becomes_the_attitude_the_loop_reads(idle_link, bad):
    """Finding of this fuzzing: a CRC-valid ATTITUDE with NaN angles was stored as the snapshot's attitude (it also
    kept the loop's attitude-freshness timer alive). Now it is dropped and counted; the last valid one ages."""
    link = idle_link
    link.reader.ingest(attitude(10), None)
    good = link.snapshot().attitude
    link.reader.ingest(attitude(20, **bad), None)
    s = link.snapshot()
    assert s.attitude == good
    assert s.counters.invalid_values == 1 and s.counters.rx_messages == 1
    assert snapshot_problems(link) == []


def test_non_unit_quaternions_and_nonfinite_positions_are_refused(idle_link):
    link = idle_link
    q_ok = (math.cos(0.2), 0.0, math.sin(0.2), 0.0)
    link.reader.ingest(pack(M.MAVLink_attitude_quaternion_message(1, *q_ok, 0, 0, 0, [0.0] * 4)), None)
    link.reader.ingest(pack(M.MAVLink_local_position_ned_message(1, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3)), None)
    good_q, good_lp = link.snapshot().attitude_q, link.snapshot().local_position
    bad_quaternions = [(0.0, 0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0), (1.01, 0.0, 0.0, 0.0), (math.nan, 0, 0, 0),
                       (1e20, 1e20, 0.0, 0.0), (0.998, 0.0, 0.0, 0.0)]
    for q in bad_quaternions:
        link.reader.ingest(pack(M.MAVLink_attitude_quaternion_message(2, *q, 0, 0, 0, [0.0] * 4)), None)
    link.reader.ingest(pack(M.MAVLink_attitude_quaternion_message(2, *q_ok, math.nan, 0, 0, [0.0] * 4)), None)
    for bad in [(math.nan, 0, 0, 0, 0, 0), (0, 0, 0, math.inf, 0, 0), (1e30, 0, 0, 0, 0, 0), (0, 0, 0, 0, 0, 2e4)]:
        link.reader.ingest(pack(M.MAVLink_local_position_ned_message(2, *bad)), None)
    s = link.snapshot()
    assert s.attitude_q == good_q and s.local_position == good_lp
    assert s.counters.invalid_values == len(bad_quaternions) + 1 + 4


def test_acks_for_another_system_are_counted_and_the_param_mailbox_is_bounded(idle_link):
    link = idle_link
    link.reader.ingest(pack(M.MAVLink_command_ack_message(400, 0, 0, 0, 42, 191)), None)
    link.reader.ingest(pack(M.MAVLink_command_ack_message(400, 0, 0, 0, 1, 7)), None)
    link.reader.ingest(pack(M.MAVLink_command_ack_message(176, 0, 0, 0, 1, 191)), None)
    assert link.counters().wrong_target == 2 and set(link.commands.acks) == {176}
    enc = M.MAVLink(None, 1, 1)
    for i in range(6000):  # a flood of distinct parameter names (a hostile or broken vehicle)
        link.reader.ingest(bytes(M.MAVLink_param_value_message(f"P{i:06d}".encode(), 1.0, 9, 6000, i).pack(enc)), None)
    box = link.params.mailbox
    assert len(box) == 4096 and "P005999" in box and "P000000" not in box


# --------------------------------------------------------------------------------------------------- hypothesis

FUZZ_SETTINGS = settings(max_examples=300, deadline=None, derandomize=True,
                         suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

floats32 = st.floats(width=32, allow_nan=True, allow_infinity=True)


@FUZZ_SETTINGS
@given(data=st.binary(min_size=1, max_size=600))
def test_any_bytes_are_counted_and_never_raise(idle_link, data):
    before = counters(idle_link)
    idle_link.reader.ingest(data, None)
    after = counters(idle_link)
    assert sum(after[k] - before[k] for k in OUTCOME_COUNTERS) >= 1
    assert after["handler_errors"] == 0
    assert snapshot_problems(idle_link) == []


MESSAGES = {
    "ATTITUDE": lambda v: M.MAVLink_attitude_message(1, *v[:6]),
    "ATTITUDE_QUATERNION": lambda v: M.MAVLink_attitude_quaternion_message(1, *v[:7], [0.0] * 4),
    "LOCAL_POSITION_NED": lambda v: M.MAVLink_local_position_ned_message(1, *v[:6]),
    "SET_ATTITUDE_TARGET": lambda v: M.MAVLink_set_attitude_target_message(1, 1, 191, 7, v[:4], *v[4:8]),
    "PARAM_VALUE": lambda v: M.MAVLink_param_value_message(b"MPC_THR_HOVER", v[0], 9, 1, 0),
    "COMMAND_ACK": lambda v: M.MAVLink_command_ack_message(400, 0, 0, 0, 1, 191),
}


@FUZZ_SETTINGS
@given(
    name=st.sampled_from(sorted(MESSAGES)),
    values=st.lists(floats32, min_size=8, max_size=8),
    system=st.sampled_from((1, 1, 1, 2, 255)),
    component=st.sampled_from((1, 1, 1, 0, 190)),
    damage=st.sampled_from(("none", "truncate", "flip")),
    where=st.integers(min_value=0, max_value=10_000),
)
def test_frames_with_any_float_values_and_damage(idle_link, name, values, system, component, damage, where):
    frame = pack(MESSAGES[name](values), system, component)
    if damage == "truncate":
        frame = frame[: 1 + where % (len(frame) - 1)]
    elif damage == "flip":
        frame = bitflip(frame, __import__("random").Random(where), max_bits=1)
    before = counters(idle_link)
    idle_link.reader.ingest(frame, None)
    after = counters(idle_link)
    delta = {k: after[k] - before[k] for k in after}
    assert sum(delta[k] for k in OUTCOME_COUNTERS) >= 1, delta
    assert delta["handler_errors"] == 0
    if damage != "none":
        assert delta["rx_messages"] == 0, f"a damaged {name} frame was accepted"
    elif (system, component) != (1, 1):
        assert delta["other_system"] + delta["other_component"] == 1
    assert snapshot_problems(idle_link) == []
