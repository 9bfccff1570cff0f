"""``interfaces.mavlink_signing``: the one signature check and outgoing-timestamp rule of both sides, on frames packed
by pymavlink (no sockets)."""

from __future__ import annotations

from interfaces import mavlink_signing as ms
from interfaces.mavlink import mavlink as M

KEY = bytes(range(32))


def signer(key: bytes = KEY, sysid: int = 1, compid: int = 1, timestamp: int | None = None):
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = ms.timestamp_now() if timestamp is None else timestamp
    return mav


def frame(mav) -> bytearray:
    buf = bytearray(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mav))
    mav.seq = (mav.seq + 1) & 0xFF
    return buf


def receiver(accept=lambda msg_id, reason: False):
    rx = M.MAVLink(None)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = ms.timestamp_now()
    check = ms.SignatureCheck(accept)
    check.attach(rx)
    return rx, check


def decoded(rx, buf) -> bool:
    try:
        rx.decode(bytearray(buf))
    except Exception:  # noqa: BLE001 - pymavlink raises MAVError("Invalid signature")
        return False
    return True


def test_good_frames_pass_and_each_failure_is_counted_by_reason():
    rx, check = receiver()
    tx = signer()
    first = frame(tx)
    assert decoded(rx, first) and decoded(rx, frame(tx))
    assert not decoded(rx, first)  # replayed: not newer than the stream's last
    assert not decoded(rx, frame(signer(bytes(32))))  # another key
    unsigned = M.MAVLink(None, srcSystem=1, srcComponent=1)
    assert not decoded(rx, M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(unsigned))
    old_stream = signer(sysid=9, timestamp=ms.timestamp_now() - 2 * ms.NEW_STREAM_WINDOW)
    assert not decoded(rx, frame(old_stream))  # a new stream more than a minute old
    assert check.rejected == {"unsigned": 1, "bad_signature": 1, "old_timestamp": 2}
    assert check.rejected_total == 4 and check.last_reason == "old_timestamp"


def test_a_forged_future_timestamp_does_not_lock_the_stream_out():
    rx, check = receiver()
    forged = signer(bytes(32), timestamp=ms.timestamp_now() + 10**9)
    assert not decoded(rx, frame(forged))
    assert rx.signing.stream_timestamps == {}  # recorded only for a correct signature
    assert decoded(rx, frame(signer()))
    assert check.rejected["bad_signature"] == 1


def test_the_policy_sees_failed_frames_and_what_it_lets_through_is_counted():
    seen = []
    rx, check = receiver(lambda msg_id, reason: seen.append((msg_id, reason)) or msg_id == 0)
    assert decoded(rx, frame(signer(bytes(32))))  # a badly signed HEARTBEAT, let through by the policy
    assert seen == [(0, "bad_signature")] and check.let_through["bad_signature"] == 1
    assert sum(check.rejected.values()) == 0


def test_outgoing_timestamp_follows_the_wall_clock():
    tx = signer(timestamp=1000)
    ms.refresh_outgoing_timestamp(tx.signing, now=5000)
    assert tx.signing.timestamp == 5000
    ms.refresh_outgoing_timestamp(tx.signing, now=10)  # never backwards
    assert tx.signing.timestamp == 5000
    assert abs(ms.timestamp_now(ms.EPOCH_S + 1.0) - 100_000) <= 1
    assert ms.is_blank(bytes(32)) and not ms.is_blank(KEY)
