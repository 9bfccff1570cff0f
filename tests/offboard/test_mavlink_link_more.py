"""MavlinkLink against the scripted vehicle (``tests/offboard/fake_vehicle.py``): garbage, lifecycle and argument
checks, signing, STATUSTEXT, the flavour rules, the stream transport, and a flight against the simulated vehicle."""

from __future__ import annotations

import random
import struct
import time

import pytest

from interfaces.mavlink import mavlink
from offboard import autopilot_flavour as af
from offboard.mavlink_link import (
    LinkError,
    MavlinkLink,
    NotConnectedError,
)
from offboard.setpoint import AttitudeSetpoint
from tests.conftest import free_tcp_port, free_udp_port
from tests.offboard.fake_vehicle import CUSTOM, KEY, OTHER_KEY, PX4_PARAMS, FakeVehicle, connect

# --------------------------------------------------------------------------------------------------- robustness


def test_garbage_is_counted_and_never_raises(make):
    link, fake = make()
    connect(link, fake)
    rng = random.Random(1234)
    for _ in range(200):
        fake.raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120))))
    enc = mavlink.MAVLink(None, 1, 1)
    frame = bytearray(mavlink.MAVLink_attitude_message(99, 0.1, 0.2, 0.3, 0, 0, 0).pack(enc))
    fake.raw(bytes(frame[:15]))  # truncated
    bad_crc = bytearray(frame)
    bad_crc[-1] ^= 0xFF
    fake.raw(bytes(bad_crc))
    unknown = bytearray(mavlink.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3).pack(enc))
    unknown[7:10] = b"\x77\x77\x00"  # an id no dialect knows
    fake.raw(bytes(unknown))
    fake.raw(b"\xfd\xff" + bytes(20))  # claims 255 bytes of payload
    fake.raw(bytes(frame) + b"trailing junk")  # good frame + junk in one datagram
    att = link.wait_attitude_after(-1, 2.0)
    assert att is not None and att.time_boot_ms == 99
    fake.heartbeat(custom_mode=af.px4_custom_mode(6))
    assert link.wait_until(lambda s: s.in_offboard, 10.0) is not None
    c = link.counters()
    assert c.parse_errors >= 100 and c.bad_crc >= 1 and c.unknown_messages >= 1
    assert c.handler_errors == 0 and link.last_reader_error is None
    assert link.reader.alive


def test_context_manager_closes_and_is_idempotent(port):
    with MavlinkLink(f"udpin:127.0.0.1:{port}") as link:
        assert link.reader.alive
    assert link.closed and not link.reader.alive
    link.close()
    with pytest.raises(NotConnectedError):
        link.send_heartbeat()
    # the port is free again
    MavlinkLink(f"udpin:127.0.0.1:{port}").close()


def test_bad_arguments_are_rejected_with_their_name():
    with pytest.raises(ValueError, match="flavour"):
        MavlinkLink("udpin:127.0.0.1:1", flavour="inav")
    with pytest.raises(ValueError, match="target_system"):
        MavlinkLink("udpin:127.0.0.1:1", target_system=0)
    with pytest.raises(ValueError, match="signing_key"):
        MavlinkLink("udpin:127.0.0.1:1", signing_key=b"short")
    with pytest.raises(ValueError, match="require_signing"):
        MavlinkLink("udpin:127.0.0.1:1", require_signing=True)
    with pytest.raises(LinkError, match="udpin:nonsense"):
        MavlinkLink("udpin:nonsense")


# --------------------------------------------------------------------------------------------------- signing


def test_signing_required_accepts_signed_rejects_unsigned_and_bad(make, port):
    link, fake = make(vehicle=dict(signing_key=KEY), signing_key=KEY, require_signing=True)
    assert "signing=required" in repr(link) and KEY.hex() not in repr(link) and str(KEY) not in repr(link)
    connect(link, fake, custom_mode=af.px4_custom_mode(6))
    assert link.snapshot().counters.signed_accepted >= 1
    ours = fake.wait_for("HEARTBEAT", timeout=2.5)[0]
    assert ours.get_signed()  # the fake verified our signature with the shared key

    unsigned = FakeVehicle(port)
    wrong = FakeVehicle(port, signing_key=OTHER_KEY)
    try:
        unsigned.heartbeat(custom_mode=af.px4_custom_mode(4, 6))
        wrong.heartbeat(custom_mode=af.px4_custom_mode(4, 6))
        unsigned.attitude(5)
        time.sleep(0.15)
        s = link.snapshot()
        assert s.mode == "OFFBOARD" and s.attitude is None
        assert s.counters.signature_rejected >= 3
    finally:
        unsigned.close()
        wrong.close()


def test_signing_optional_accepts_unsigned_but_not_badly_signed(make, port):
    link, fake = make(signing_key=KEY)
    connect(link, fake, custom_mode=af.px4_custom_mode(6))  # unsigned: accepted
    wrong = FakeVehicle(port, signing_key=OTHER_KEY)
    try:
        wrong.heartbeat(custom_mode=af.px4_custom_mode(4, 6))
        time.sleep(0.15)
        assert link.snapshot().mode == "OFFBOARD"
        assert link.counters().signature_rejected >= 1
    finally:
        wrong.close()
    assert fake.wait_for("HEARTBEAT", timeout=2.5)[0].get_signed() is False  # fake has no key: not verified


# --------------------------------------------------------------------------------------------------- statustext


def test_statustext_deque_and_callback(make):
    seen = []
    link, fake = make(on_statustext=seen.append, statustext_depth=3)
    connect(link, fake)
    for i in range(5):
        fake.send("statustext_send", mavlink.MAV_SEVERITY_WARNING, f"text {i}".encode())
    long_text = "x" * 50 + "tail"
    fake.send("statustext_send", mavlink.MAV_SEVERITY_INFO, long_text[:50].encode(), 7, 0)
    fake.send("statustext_send", mavlink.MAV_SEVERITY_INFO, long_text[50:].encode(), 7, 1)
    s = link.wait_until(lambda s: s.statustexts and s.statustexts[-1].text == long_text, 10.0)
    assert s is not None
    assert [t.text for t in s.statustexts] == ["text 3", "text 4", long_text]
    assert [t.text for t in seen] == [f"text {i}" for i in range(5)] + [long_text]
    assert seen[0].severity == mavlink.MAV_SEVERITY_WARNING


# --------------------------------------------------------------------------------------------------- flavour rules


@pytest.mark.parametrize("value", [0, 1, -1, 4001, 2**31 - 1, -(2**31), 123456789])
def test_param_codec_bytewise_int32_round_trip(value):
    wire = af.encode_param_value(value, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True)
    raw = struct.pack("<f", wire)
    assert af.decode_param_value(raw, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True) == value


def test_param_codec_refuses_what_it_cannot_carry():
    with pytest.raises(ValueError, match="signalling NaN"):
        af.encode_param_value(0x7F800001, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True)
    with pytest.raises(ValueError, match="out of range"):
        af.encode_param_value(300, mavlink.MAV_PARAM_TYPE_UINT8, bytewise=True)
    with pytest.raises(ValueError, match="integer"):
        af.encode_param_value(1.5, mavlink.MAV_PARAM_TYPE_INT32, bytewise=False)
    # a signalling-NaN pattern still *decodes* exactly, from the raw bytes
    raw = struct.pack("<I", 0xFF800001)
    assert af.decode_param_value(raw, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True) == struct.unpack("<i", raw)[0]
    assert af.decode_param_value(struct.pack("<f", 8.0), mavlink.MAV_PARAM_TYPE_INT8, bytewise=False) == 8
    assert af.decode_param_value(struct.pack("<h", -3) + b"\0\0", mavlink.MAV_PARAM_TYPE_INT16, bytewise=True) == -3


def test_mode_decoding_rules():
    assert af.decode_mode("px4", CUSTOM, af.px4_custom_mode(6)) == ("OFFBOARD", True)
    assert af.decode_mode("px4", CUSTOM, af.px4_custom_mode(4, 6)) == ("LAND", False)
    assert af.decode_mode("px4", CUSTOM, af.px4_custom_mode(2)) == ("ALTCTL", False)
    assert af.decode_mode("ardupilot", CUSTOM, 20, mavlink.MAV_TYPE_QUADROTOR) == ("GUIDED_NOGPS", True)
    assert af.decode_mode("ardupilot", CUSTOM, 4, mavlink.MAV_TYPE_QUADROTOR) == ("GUIDED", False)
    assert af.decode_mode("ardupilot", 0, 20)[1] is False  # no custom-mode flag: not a mode number
    assert af.offboard_mode_params("px4") == (1.0, 6.0, 0.0)
    assert af.land_mode_params("px4") == (1.0, 4.0, 6.0)
    assert af.force_magic("ardupilot", arm=True) == 2989.0 and af.force_magic("px4", arm=True) == 21196.0


def test_reader_idles_before_and_after_the_vehicle_is_known(make):
    link, fake = make()
    t0 = time.process_time()
    time.sleep(0.3)
    before = time.process_time() - t0
    connect(link, fake)
    t0 = time.process_time()
    time.sleep(0.3)
    after = time.process_time() - t0
    assert before < 0.1 and after < 0.1, (before, after)


def test_tcp_stream_transport():
    port = free_tcp_port()
    fake = FakeVehicle(port, connstr=f"tcpin:127.0.0.1:{port}", params=PX4_PARAMS)
    try:
        with MavlinkLink(f"tcp:127.0.0.1:{port}") as link:
            deadline = time.monotonic() + 3.0
            while not link.snapshot().connected and time.monotonic() < deadline:
                fake.heartbeat(custom_mode=af.px4_custom_mode(6))
                time.sleep(0.05)
            assert link.snapshot().in_offboard
            assert link.arm().ok
            assert link.read_param_value("SYS_AUTOSTART").value == 4001
            link.send_setpoint(AttitudeSetpoint.idle(), time_boot_ms=5)
            assert fake.wait_for("SET_ATTITUDE_TARGET")[0].time_boot_ms == 5
    finally:
        fake.close()


# --------------------------------------------------------------------------------------------------- integration


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_against_the_simulated_vehicle_in_lockstep(autopilot):
    """The link drives sim_bridge's SimVehicle through the lockstep handshake: idle stream, arm, offboard, climb,
    land (real UDP, the vehicle in its own thread)."""
    vehicle_main = pytest.importorskip("sim_bridge.vehicle_main")
    sim_config = pytest.importorskip("sim_bridge.config")
    if not hasattr(vehicle_main, "SimVehicle"):
        pytest.skip("sim_bridge.vehicle_main.SimVehicle not there yet")
    port = free_udp_port()
    cfg = sim_config.VehicleConfig().with_overrides(
        autopilot=autopilot,
        mavlink={"connstr": f"udpout:127.0.0.1:{port}", "udp_local_port": 0},
        lockstep={"enabled": True, "timeout_s": 0.3},
        mocap={"enabled": False},
        zenoh={"listen": (f"tcp/127.0.0.1:{free_tcp_port()}",)},
    )
    with MavlinkLink(f"udpin:127.0.0.1:{port}") as link, vehicle_main.SimVehicle(cfg):
        assert link.wait_heartbeat(5.0)
        assert link.flavour == autopilot
        hover = link.read_hover_thrust()
        if autopilot == "ardupilot":
            check = link.check_guided_options()
            if not check.ok:
                link.set_param("GUID_OPTIONS", check.value | af.AP_GUID_OPTIONS_THRUST_AS_THRUST)
            link.require_thrust_as_thrust()
        assert link.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 100.0).ok
        # what this client reads below: ArduPilot streams nothing it was not asked for (GCS_Common.cpp)
        assert link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 30.0).ok
        assert link.set_message_interval(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0).ok
        t_ms = -1

        def tick(sp, n, until=lambda s: False):
            nonlocal t_ms
            for _ in range(n):
                att = link.wait_attitude_after(t_ms, 2.0)
                assert att is not None, "no ATTITUDE from the vehicle within 2 s"
                assert att.lk_pose_seq == -1 and att.lk_pose_seq_time_boot_ms == att.time_boot_ms
                t_ms = att.time_boot_ms
                link.send_setpoint(sp, time_boot_ms=t_ms)
                s = link.snapshot()
                if until(s):
                    return s
            return link.snapshot()

        idle = AttitudeSetpoint.idle()
        t_start = tick(idle, 1).attitude.time_boot_ms
        tick(idle, 110)  # >= 1 s of setpoints before the mode switch
        assert link.snapshot().attitude.time_boot_ms - t_start >= 1000
        assert link.arm().ok
        assert link.set_offboard_mode().ok
        s = tick(idle, 300, until=lambda s: s.in_offboard and s.armed)
        assert s.in_offboard and s.armed
        z0 = tick(idle, 1, until=lambda s: s.local_position is not None).local_position.position_ned[2]
        climb = AttitudeSetpoint.attitude_thrust((1.0, 0.0, 0.0, 0.0), min(0.95, 1.3 * hover))
        s = tick(climb, 300, until=lambda s: s.local_position.position_ned[2] < z0 - 0.3)
        assert s.local_position.position_ned[2] < z0 - 0.3, "the vehicle did not climb"
        assert link.land().ok
        s = tick(idle, 300, until=lambda s: s.mode == "LAND")
        assert s.mode == "LAND" and not s.in_offboard
        assert link.counters().parse_errors == 0 and link.counters().bad_crc == 0
