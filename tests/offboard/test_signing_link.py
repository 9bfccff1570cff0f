"""MAVLink 2 signing on the offboard side (issue 6, item 4): a signed ``MavlinkLink`` against a scripted pymavlink
peer that holds the same key (``setup_signing``), over real UDP on loopback.

What is checked: a signed exchange works both ways; with ``require_signing`` an unsigned frame from a third client
(a SET_ATTITUDE_TARGET, a spoofed HEARTBEAT) is dropped and counted and cannot teach the link a peer address; a
replayed signed frame is refused by the timestamp rule (older than the stream's last, or a new stream more than a
minute old); a forged frame cannot poison the timestamp state (pymavlink's own check can be poisoned, see
``test_pymavlink_stock_check_can_be_poisoned``); our outgoing timestamps follow the wall clock; the key never shows
in reprs, logs, exceptions or the flight-log config. The check itself is ``interfaces.mavlink_signing``, shared with
the simulated vehicle; the vehicle side and a signed flight end to end are ``tests/sim_bridge/test_vehicle_signing.py``
and ``tests/e2e/test_signed_flight.py``.
"""

from __future__ import annotations

import base64
import json
import logging
import socket
import struct
import threading
import time
from dataclasses import replace

import pytest

from interfaces.mavlink import mavlink as M
from interfaces.mavlink import mavutil
from interfaces.signing_key import load_signing_key
from offboard import autopilot_flavour as af
from offboard.config import OffboardConfig, config_to_dict
from offboard.mavlink_link import MavlinkLink, NotConnectedError
from offboard.setpoint import AttitudeSetpoint
from tests.conftest import free_udp_port

KEY = bytes.fromhex("5a" * 8 + "c3" * 8 + "0f" * 8 + "e1" * 8)
OTHER_KEY = bytes(range(32))
EPOCH = 1420070400


def now_stamp() -> int:
    return int((time.time() - EPOCH) * 100_000)


def stamp_of(frame: bytes) -> int:
    lo, hi = struct.unpack("<IH", frame[-12:-6])
    return lo | (hi << 32)


def key_forms() -> list[str]:
    return [KEY.hex(), KEY.hex().upper(), base64.b64encode(KEY).decode(), repr(KEY), str(list(KEY))]


class Peer:
    """The scripted vehicle: pymavlink ``udpout`` to the link's port, signing with ``key`` (if any); records what
    it receives (verified with its key) and the raw bytes of what it sends."""

    def __init__(self, port: int, key: bytes | None = KEY, sysid: int = 1, compid: int = 1, **signing) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                               source_component=compid)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, **signing)
        self.received: list = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def send(self, msg) -> bytes:
        with self._lock:
            self.conn.mav.send(msg)
        return bytes(msg.get_msgbuf())

    def raw(self, data: bytes) -> None:
        with self._lock:
            self.conn.write(data)

    def heartbeat(self, custom_mode: int = 0) -> bytes:
        return self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                     M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode, 4, 3))

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.02)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            with self._lock:
                self.received.append(m)
            if m.get_type() == "COMMAND_LONG":
                self.send(M.MAVLink_command_ack_message(m.command, M.MAV_RESULT_ACCEPTED, 0, 0, m.get_srcSystem(),
                                                       m.get_srcComponent()))

    def got(self, mtype: str) -> list:
        with self._lock:
            return [m for m in self.received if m.get_type() == mtype]

    def wait_for(self, mtype: str, timeout: float = 3.0) -> list:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if got := self.got(mtype):
                return got
            time.sleep(0.005)
        raise AssertionError(f"peer received no {mtype}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.conn.close()


@pytest.fixture
def port():
    return free_udp_port()


@pytest.fixture
def signed(port):
    """(link requiring signatures, signing peer)."""
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", signing_key=KEY, require_signing=True)
    peer = Peer(port)
    yield link, peer
    peer.close()
    link.close()


def connect(link, peer, mode: int = 0) -> None:
    peer.heartbeat(mode)
    assert link.wait_heartbeat(2.0), "no signed heartbeat accepted"


def raw_socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


# --------------------------------------------------------------------------------------------------- exchange


def test_signed_exchange_both_ways(signed):
    link, peer = signed
    connect(link, peer, af.px4_custom_mode(6))
    peer.send(M.MAVLink_attitude_message(1234, 0.1, -0.05, 0.2, 0.0, 0.0, 0.0))
    assert link.wait_attitude_after(-1, 2.0).time_boot_ms == 1234
    # ours: heartbeats, a setpoint and a command, each verified by the peer with the shared key
    link.send_setpoint(AttitudeSetpoint.attitude_thrust((1.0, 0.0, 0.0, 0.0), 0.4), time_boot_ms=1234)
    assert link.command_long(M.MAV_CMD_REQUEST_MESSAGE, (148.0,), timeout_s=1.0).ok  # the peer's ACK is signed too
    sp = peer.wait_for("SET_ATTITUDE_TARGET")[0]
    assert sp.get_signed() and abs(sp.thrust - 0.4) < 1e-6
    assert all(m.get_signed() for m in peer.wait_for("HEARTBEAT"))
    c = link.counters()
    assert c.signed_accepted >= 3 and c.signature_rejected == 0 and c.rx_messages == c.signed_accepted


def test_unsigned_frames_from_a_third_client_are_dropped_and_counted(signed, port):
    link, peer = signed
    connect(link, peer, af.px4_custom_mode(6))
    before = link.counters()
    third = Peer(port, key=None)  # spoofs the vehicle's ids, no key
    wrong = Peer(port, key=OTHER_KEY)
    try:
        third.send(M.MAVLink_set_attitude_target_message(1, 1, 1, 7, (1.0, 0.0, 0.0, 0.0), 0, 0, 0, 1.0))
        third.heartbeat(af.px4_custom_mode(4, 6))  # "you are landing now"
        third.send(M.MAVLink_attitude_message(99, 1.0, 1.0, 1.0, 0, 0, 0))
        wrong.heartbeat(af.px4_custom_mode(4, 6))
        wrong.send(M.MAVLink_command_ack_message(400, 0, 0, 0, 1, 191))
        deadline = time.monotonic() + 2.0
        while link.counters().signature_rejected - before.signature_rejected < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        c = link.counters()
        assert c.signature_rejected - before.signature_rejected == 5
        assert c.rx_messages == before.rx_messages
        s = link.snapshot()
        assert s.mode == "OFFBOARD" and s.attitude is None
    finally:
        third.close()
        wrong.close()


def test_an_unsigned_client_cannot_become_the_links_peer(port):
    """With ``udpin`` and ``require_signing`` the vehicle's address is learned from a correctly signed frame only:
    an unsigned sender that talks first receives nothing and does not redirect our setpoints."""
    with MavlinkLink(f"udpin:127.0.0.1:{port}", signing_key=KEY, require_signing=True) as link:
        intruder = raw_socket()
        try:
            enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
            intruder.sendto(bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(enc)), ("127.0.0.1", port))
            time.sleep(0.2)
            assert not link.wait_heartbeat(0.1)
            with pytest.raises(NotConnectedError):  # no vehicle address learned: nothing of ours leaves
                link.send_heartbeat()
            peer = Peer(port)
            try:
                connect(link, peer)
                link.send_setpoint(AttitudeSetpoint.idle(), time_boot_ms=1)
                peer.wait_for("SET_ATTITUDE_TARGET")
                intruder.settimeout(0.3)
                with pytest.raises(TimeoutError):
                    intruder.recvfrom(65535)
            finally:
                peer.close()
        finally:
            intruder.close()


# --------------------------------------------------------------------------------------------------- replay


def test_a_replayed_signed_frame_is_rejected_by_the_timestamp_rule(signed, port):
    link, peer = signed
    connect(link, peer)
    captured = peer.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0x81 | 0x40,
                                                     af.px4_custom_mode(6), 4, 3))  # armed, offboard
    assert link.wait_until(lambda s: s.armed, 2.0)
    for _ in range(3):  # the vehicle lives on: disarmed, newer timestamps
        peer.heartbeat(af.px4_custom_mode(4, 3))
    assert link.wait_until(lambda s: not s.armed, 2.0)
    before = link.counters()
    attacker = raw_socket()
    try:
        attacker.sendto(captured, ("127.0.0.1", port))  # the recorded "armed in OFFBOARD" heartbeat, verbatim
        peer.raw(captured)  # ...and once more from the vehicle's own address
        deadline = time.monotonic() + 2.0
        while link.counters().signature_rejected - before.signature_rejected < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        attacker.close()
    c = link.counters()
    assert c.signature_rejected - before.signature_rejected == 2
    assert c.signature_old_timestamp - before.signature_old_timestamp == 2
    assert not link.snapshot().armed
    peer.heartbeat(af.px4_custom_mode(4, 3))  # the genuine stream still passes
    time.sleep(0.1)
    assert link.counters().signed_accepted > before.signed_accepted


def test_a_new_stream_more_than_a_minute_old_is_rejected(port):
    with MavlinkLink(f"udpin:127.0.0.1:{port}", signing_key=KEY, require_signing=True) as link:
        stale = Peer(port, initial_timestamp=now_stamp() - 2 * 60 * 100_000, link_id=7)  # recorded 2 minutes ago
        recent = Peer(port, initial_timestamp=now_stamp() - 30 * 100_000, link_id=8)  # 30 s: inside the window
        try:
            stale.heartbeat()
            time.sleep(0.2)
            assert link.snapshot().heartbeat_age_s is None
            assert link.counters().signature_old_timestamp == 1
            recent.heartbeat()
            assert link.wait_heartbeat(2.0)
        finally:
            stale.close()
            recent.close()


def forged(frame: bytes, timestamp: int) -> bytes:
    """``frame`` with its signing timestamp replaced (the signature no longer matches)."""
    return frame[:-12] + struct.pack("<IH", timestamp & 0xFFFFFFFF, timestamp >> 32) + frame[-6:]


def test_a_forged_future_timestamp_cannot_lock_out_the_genuine_stream(signed, port):
    link, peer = signed
    connect(link, peer)
    genuine = peer.heartbeat()
    far_future = now_stamp() + 365 * 24 * 3600 * 100_000
    attacker = raw_socket()
    try:
        for link_id in (0, genuine[-13]):  # on the vehicle's own stream key, and on a fresh one
            frame = bytearray(forged(genuine, far_future))
            frame[-13] = link_id
            attacker.sendto(bytes(frame), ("127.0.0.1", port))
        time.sleep(0.1)
        before = link.counters()
        for _ in range(5):
            peer.heartbeat()
        deadline = time.monotonic() + 2.0
        while link.counters().signed_accepted - before.signed_accepted < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert link.counters().signed_accepted - before.signed_accepted == 5
        assert len(link.reader.mav.signing.stream_timestamps) == 1  # forged stream keys leave no entry
    finally:
        attacker.close()


def test_pymavlink_stock_check_can_be_poisoned():
    """Why the link replaces pymavlink's check: pymavlink 2.4 records a frame's timestamp before it verifies the
    signature, so one forged frame with a future timestamp makes it refuse the genuine stream from then on. If this
    test starts failing after a pymavlink upgrade, the stock check was fixed and the link's override may go."""
    enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
    enc.signing.secret_key, enc.signing.sign_outgoing, enc.signing.timestamp = KEY, True, now_stamp()
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    rx.signing.secret_key, rx.signing.timestamp = KEY, now_stamp()
    genuine = bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(enc))
    assert rx.parse_buffer(bytearray(genuine))[0].get_type() == "HEARTBEAT"
    rx.parse_buffer(bytearray(forged(genuine, now_stamp() + 10**9)))
    later = bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(enc))
    assert rx.parse_buffer(bytearray(later))[0].get_type() == "BAD_DATA"  # locked out by a forgery


def test_outgoing_timestamps_follow_the_wall_clock(port):
    """pymavlink adds 1 (10 us) per signed frame; after a long run that falls minutes behind real time and a
    freshly started peer (one-minute window for new streams) would refuse us. The link re-reads the clock."""
    vehicle = raw_socket()
    try:
        with MavlinkLink(f"udpin:127.0.0.1:{port}", signing_key=KEY) as link:
            enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
            vehicle.sendto(bytes(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(enc)), ("127.0.0.1", port))
            assert link.wait_heartbeat(2.0)
            vehicle.settimeout(2.0)
            vehicle.recvfrom(65535)  # our first heartbeat
            link.send_heartbeat()
            t1 = stamp_of(vehicle.recvfrom(65535)[0])
            time.sleep(0.3)
            link.send_heartbeat()
            t2 = stamp_of(vehicle.recvfrom(65535)[0])
            assert t2 - t1 >= 25_000  # >= 0.25 s in 10 us units
            assert abs(t2 - now_stamp()) < 100_000  # within 1 s of the wall clock
    finally:
        vehicle.close()


# ------------------------------------------------------------------------------------------------ the key stays secret


def test_the_key_never_appears_in_reprs_logs_or_errors(port, tmp_path, caplog):
    caplog.set_level(logging.DEBUG)
    forms = key_forms()
    with MavlinkLink(f"udpin:127.0.0.1:{port}", signing_key=KEY, require_signing=True) as link:
        peer, wrong = Peer(port), Peer(port, key=OTHER_KEY)
        try:
            connect(link, peer)
            wrong.heartbeat()
            peer.raw(peer.heartbeat())  # a replay, rejected
            time.sleep(0.2)
            texts = [repr(link), str(link), repr(link.snapshot()), repr(link.counters()),
                     str(link.last_reader_error)]
        finally:
            peer.close()
            wrong.close()
    errors = []
    for bad in (KEY[:31], KEY + b"\x00"):
        with pytest.raises(ValueError) as exc:
            MavlinkLink(f"udpin:127.0.0.1:{free_udp_port()}", signing_key=bad)
        errors.append(str(exc.value))
    key_file = tmp_path / "vehicle.key"
    key_file.write_bytes(KEY[:31])  # a damaged key file
    with pytest.raises(ValueError) as exc:
        load_signing_key(key_file)
    errors.append(str(exc.value))
    key_file.write_text(KEY.hex() + "\n")
    assert load_signing_key(key_file) == KEY
    cfg = replace(OffboardConfig(), mavlink=replace(OffboardConfig().mavlink, signing_key_file=str(key_file),
                                                    require_signing=True))
    logged_config = json.dumps(config_to_dict(cfg))  # what the flight log's /pvtol/config records
    assert str(key_file) in logged_config
    haystack = "\n".join([*texts, *errors, logged_config, caplog.text])
    for form in forms:
        assert form not in haystack
