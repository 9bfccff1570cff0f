"""Message by message: what real PX4 (v1.15/1.16) and ArduCopter (4.6/4.7) answer, and the vehicle against it.

Each test names the real autopilot's source file that says so. The recorded-transcript suite
(``test_vehicle_conformance.py``) covers heartbeats, streams, intervals, parameters and offboard entry from real
SITL runs; this one covers the requests ground stations and SDKs make besides flying. Departures on purpose are in
the table of docs/simulated-vehicle/clients.md.
"""

from __future__ import annotations

import struct
import time

import pytest

from interfaces.mavlink import mavlink
from sim_bridge.statustext import StatustextChunker
from tests.sim_bridge.helpers import Client, start_vehicle, vehicle_config

M = mavlink
FTP_HDR = struct.Struct("<HBBBBBBI")


@pytest.fixture(params=["px4", "ardupilot"])
def link(request):
    autopilot = request.param
    cfg, port = vehicle_config(autopilot, lockstep=False)
    v = start_vehicle(cfg)
    c = Client(port, autopilot)
    try:
        c.wait_for("HEARTBEAT", 5.0)
        yield autopilot, v, c
    finally:
        c.close()
        v.stop()
        v.close()


def _gather(c: Client, seconds: float, type_: str, cond=None) -> list:
    got = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = c.recv(0.05)
        if m is not None and m.get_type() == type_ and (cond is None or cond(m)):
            got.append(m)
    return got


def test_ping(link):
    """PX4 ``mavlink_receiver.cpp`` ``handle_message_ping``: a request (target 0/0) comes back unchanged, addressed to
    its sender; ArduPilot's ``GCS_Common.cpp`` ``handle_message`` has no PING case."""
    autopilot, v, c = link
    c.conn.mav.ping_send(123456789, 42, 0, 0)
    got = _gather(c, 0.6, "PING")
    if autopilot == "px4":
        assert [(p.time_usec, p.seq, p.target_system, p.target_component) for p in got] == [(123456789, 42, 1, 191)]
    else:
        assert got == []
    c.conn.mav.ping_send(1, 43, 5, 5)  # addressed to someone else: not a request
    assert _gather(c, 0.4, "PING") == []


def test_mission_lists_per_type(link):
    """PX4 ``mavlink_mission.cpp``: MISSION_COUNT 0 per type on a fresh vehicle. ArduPilot
    ``MissionItemProtocol.cpp`` / ``AP_Mission.cpp``: the mission holds home at seq 0 (count 1), fence and rally 0;
    an item past the count gets MISSION_ACK INVALID_SEQUENCE; MISSION_CLEAR_ALL is acknowledged."""
    autopilot, v, c = link
    for mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        c.conn.mav.mission_request_list_send(1, 1, mtype)
        mc = c.wait_for("MISSION_COUNT", 2.0, lambda m, t=mtype: m.mission_type == t)
        home = autopilot == "ardupilot" and mtype == M.MAV_MISSION_TYPE_MISSION
        assert mc.count == (1 if home else 0) and mc.target_system == 1 and mc.target_component == 191
    c.conn.mav.mission_request_int_send(1, 1, 0, M.MAV_MISSION_TYPE_MISSION)
    if autopilot == "ardupilot":
        item = c.wait_for("MISSION_ITEM_INT", 2.0)
        assert (item.seq, item.command, item.frame, item.x, item.y) == (0, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0)
    else:
        assert c.wait_for("MISSION_ACK", 2.0).type == M.MAV_MISSION_INVALID_SEQUENCE
    c.conn.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    assert c.wait_for("MISSION_ACK", 2.0).type == M.MAV_MISSION_ACCEPTED


def test_ftp_param_file(link):
    """ArduPilot ``AP_Filesystem_Param.cpp`` serves ``@PARAM/param.pck`` (OpenFileRO -> ACK with its size); PX4
    ``mavlink_ftp.cpp`` has no such file: NAK kErrFileNotFound (10). The reply's seq is the request's + 1."""
    autopilot, v, c = link
    path = b"@PARAM/param.pck\0"
    body = FTP_HDR.pack(5, 1, 4, len(path), 0, 0, 0, 0) + path
    c.conn.mav.file_transfer_protocol_send(0, 1, 1, list(body.ljust(251, b"\0")))
    r = bytes(c.wait_for("FILE_TRANSFER_PROTOCOL", 2.0).payload)
    seq, _session, op, size, req, *_rest = FTP_HDR.unpack_from(r)
    assert (seq, req) == (6, 4)
    if autopilot == "ardupilot":
        assert op == 128 and size == 4 and struct.unpack("<I", r[12:16])[0] > 6
    else:
        assert (op, size, r[12]) == (129, 1, 10)


def test_unknown_parameters(link):
    """Silence from both for an unknown name set and an unknown index read: no PARAM_VALUE, no STATUSTEXT. PX4
    ``mavlink_parameters.cpp`` prints "unknown param" on its console only (``PX4_ERR``); the real PX4 SIH SITL sent
    no STATUSTEXT (transcript step "param set PVTOL_NO_SUCH"). ArduPilot ``GCS_Param.cpp``: silence."""
    autopilot, v, c = link
    c.conn.mav.param_set_send(1, 1, b"PVTOL_NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32)
    c.conn.mav.param_request_read_send(1, 1, b"", 9999)
    texts = [t.text for t in _gather(c, 0.8, "STATUSTEXT")]
    assert "PVTOL_NO_SUCH" not in c.seen.params
    assert not [t for t in texts if "param" in t]


def test_parameter_set_semantics(link):
    """Out of range: stored and echoed by both (PX4 ``param_set`` checks no range; ArduPilot
    ``AP_Param::set_float`` neither). PX4 refuses a PARAM_SET whose type is not the parameter's, saying so on its
    console only (``PX4_ERR`` "param types mismatch param"), with no PARAM_VALUE (``mavlink_parameters.cpp``)."""
    autopilot, v, c = link
    name = "MPC_THR_HOVER" if autopilot == "px4" else "MOT_THST_HOVER"
    c.conn.mav.param_set_send(1, 1, name.encode(), 1.5, M.MAV_PARAM_TYPE_REAL32)
    assert c.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == name).param_value == 1.5
    assert v.params.stored(name) == 1.5 and v.params.get(name) == pytest.approx(0.95)  # flown clamped
    c.conn.mav.param_set_send(1, 1, name.encode(), 0.45, M.MAV_PARAM_TYPE_INT32)
    got = _gather(c, 0.6, "PARAM_VALUE", lambda m: m.param_id == name)
    if autopilot == "px4":
        assert got == [] and not [t for t in c.seen.texts if "mismatch" in t]
        assert v.params.stored(name) == 1.5
    else:
        assert [m.param_value for m in got] == [pytest.approx(0.45)]


def test_sys_status_prearm_and_fence_bits(link):
    """PX4 ``streams/SYS_STATUS.hpp``: PREARM_CHECK only in *health*, when the vehicle can arm in its mode.
    ArduPilot ``GCS.cpp`` ``update_sensor_status_flags``: PREARM_CHECK present, enabled with ARMING_CHECK != 0,
    healthy when the checks pass; GEOFENCE present (FENCE_TYPE), enabled only with FENCE_ENABLE, healthy."""
    autopilot, v, c = link
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_SYS_STATUS)).result == M.MAV_RESULT_ACCEPTED
    s = c.wait_for("SYS_STATUS", 2.0)
    pre, fence, mag = M.MAV_SYS_STATUS_PREARM_CHECK, M.MAV_SYS_STATUS_GEOFENCE, M.MAV_SYS_STATUS_SENSOR_3D_MAG
    assert s.onboard_control_sensors_health & pre
    assert s.onboard_control_sensors_present & mag and s.onboard_control_sensors_health & mag
    assert not s.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_GPS
    if autopilot == "px4":
        assert not s.onboard_control_sensors_present & pre and not s.onboard_control_sensors_present & fence
        assert s.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        return
    assert s.onboard_control_sensors_present & pre and s.onboard_control_sensors_enabled & pre
    assert s.onboard_control_sensors_present & fence and s.onboard_control_sensors_health & fence
    assert not s.onboard_control_sensors_enabled & fence
    c.conn.mav.param_set_send(1, 1, b"ARMING_CHECK", 0.0, M.MAV_PARAM_TYPE_INT32)
    c.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == "ARMING_CHECK")
    c.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_SYS_STATUS))
    s = c.wait_for("SYS_STATUS", 2.0)
    assert s.onboard_control_sensors_present & pre and not s.onboard_control_sensors_enabled & pre
    assert not s.onboard_control_sensors_health & pre


def test_flavour_only_streams(link):
    """ALTITUDE is a PX4 stream (``streams/ALTITUDE.hpp``); ArduPilot has no ap_message for it and DENIES the interval
    with "No ap_message for mavlink id (141)" (``GCS_Common.cpp`` ``set_message_interval``). EKF_STATUS_REPORT is
    ArduPilot's (``AP_NavEKF3_Outputs.cpp``). BATTERY_STATUS and VFR_HUD: both."""
    autopilot, v, c = link
    alt = c.set_interval(M.MAVLINK_MSG_ID_ALTITUDE, 10.0)
    ekf = c.set_interval(M.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 10.0)
    for mid in (M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_VFR_HUD):
        assert c.set_interval(mid, 5.0) == M.MAV_RESULT_ACCEPTED
    if autopilot == "px4":
        assert (alt, ekf) == (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED)
        c.wait_for("ALTITUDE", 2.0)
    else:
        assert (alt, ekf) == (M.MAV_RESULT_DENIED, M.MAV_RESULT_ACCEPTED)
        c.wait_for("EKF_STATUS_REPORT", 2.0, lambda m: m.flags & M.EKF_CONST_POS_MODE)
        assert any("No ap_message for mavlink id (141)" in t for t in c.seen.texts) or _gather(
            c, 0.5, "STATUSTEXT", lambda m: "No ap_message for mavlink id (141)" in m.text)
    b = c.wait_for("BATTERY_STATUS", 2.0)
    assert b.voltages[0] > 3000 and b.battery_remaining == 100
    c.wait_for("VFR_HUD", 2.0)


def test_home_only_with_a_global_origin(link):
    """Indoors there is no home until a client sets the global origin: PX4 ``streams/HOME_POSITION.hpp`` sends only a
    home with ``valid_hpos`` and a REQUEST_MESSAGE the stream did not answer is DENIED (``mavlink_receiver.cpp``);
    ArduPilot ACCEPTS and sends nothing (``GCS_Common.cpp`` ``send_home_position``). After SET_GPS_GLOBAL_ORIGIN
    home is set at the current position while disarmed (PX4 ``HomePosition.cpp``, ArduCopter
    ``update_home_from_EKF``); ArduPilot sends GPS_GLOBAL_ORIGIN and HOME_POSITION at once."""
    autopilot, v, c = link
    req = float(M.MAVLINK_MSG_ID_HOME_POSITION)
    first = c.command(M.MAV_CMD_REQUEST_MESSAGE, req).result
    assert first == (M.MAV_RESULT_DENIED if autopilot == "px4" else M.MAV_RESULT_ACCEPTED)
    assert _gather(c, 0.4, "HOME_POSITION") == []
    c.conn.mav.set_gps_global_origin_send(1, 473977420, 85455940, 488000, 0)
    if autopilot == "ardupilot":
        assert c.wait_for("GPS_GLOBAL_ORIGIN", 2.0).latitude == 473977420
        hp = c.wait_for("HOME_POSITION", 2.0)
    else:
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, req).result == M.MAV_RESULT_ACCEPTED
        hp = c.wait_for("HOME_POSITION", 2.0)
        gp = c.wait_for("GLOBAL_POSITION_INT", 2.0)  # PX4 streams it (50 Hz) once a global position exists
        assert abs(gp.lat - 473977420) < 100
    assert abs(hp.latitude - 473977420) < 100 and abs(hp.longitude - 85455940) < 100
    assert abs(hp.altitude - 488000) < 100  # on the ground at the origin: AMSL = the origin's altitude


def test_refused_position_modes_and_takeoff(link):
    """Without a position estimate: ArduCopter refuses GUIDED (what MAVSDK's offboard.start() asks for) with
    "Mode change to GUIDED failed: requires position" and FAILED (``ArduCopter/mode.cpp`` ``Copter::set_mode``), and
    NAV_TAKEOFF with FAILED (``GCS_Mavlink.cpp`` ``do_user_takeoff``); PX4 rejects the takeoff (no AUTO.TAKEOFF
    without a position estimate, Commander)."""
    autopilot, v, c = link
    if autopilot == "ardupilot":
        assert c.set_mode(4) == M.MAV_RESULT_FAILED
        assert "Mode change to GUIDED failed: requires position" in [
            m.text for m in _gather(c, 0.5, "STATUSTEXT")] + c.seen.texts
        assert c.command(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_FAILED
    else:
        assert c.command(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_TEMPORARILY_REJECTED


@pytest.mark.parametrize("n", [30, 50, 100, 120])
def test_statustext_chunks(n):
    """PX4 (``mavlink_main.cpp`` send_statustext / MAVLink common.xml STATUSTEXT): a text over 50 chars in chunks with
    one non-zero id and chunk_seq 0.., the last shorter than 50 (an empty one after an exact multiple); ArduPilot
    (``GCS_Common.cpp`` ``GCS::send_textv``) cuts at 50."""
    enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
    text = "".join(chr(65 + i % 26) for i in range(n))
    px4 = StatustextChunker("px4").messages(enc, M.MAV_SEVERITY_INFO, text)
    ap = StatustextChunker("ardupilot").messages(enc, M.MAV_SEVERITY_INFO, text)
    assert len(ap) == 1 and ap[0].text == text[:50] and ap[0].id == 0
    if n <= 50:
        assert len(px4) == 1 and px4[0].id == 0 and px4[0].text == text
        return
    assert len({m.id for m in px4}) == 1 and px4[0].id != 0
    assert [m.chunk_seq for m in px4] == list(range(len(px4)))
    assert "".join(m.text for m in px4) == text and len(px4[-1].text) < 50
