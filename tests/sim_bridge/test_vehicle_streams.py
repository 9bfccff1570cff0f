"""Which streams each flavour sends unasked, and how SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM change them
(``sim_bridge/streams.py``). Each test names the autopilot source it pins."""

from __future__ import annotations

import collections
import time

import pytest

from sim_bridge.config import VehicleConfig
from sim_bridge.params import ParamTable
from sim_bridge.streams import ALWAYS_ON_HZ, PX4_ONBOARD_HZ, boot_rates_hz
from tests.sim_bridge.helpers import Client, LockstepDriver, M, start_vehicle, vehicle_config

ID = {
    "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
    "ATTITUDE_QUATERNION": M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "EXTENDED_SYS_STATE": M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "SYS_STATUS": M.MAVLINK_MSG_ID_SYS_STATUS,
}


def _count(c: Client, seconds: float) -> collections.Counter:
    n: collections.Counter = collections.Counter()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = c.recv(0.05)
        if m is not None:
            n[m.get_type()] += 1
    return n


def _params(cfg: VehicleConfig) -> ParamTable:
    return cfg.param_table()


@pytest.fixture
def realtime():
    made = []

    def _make(autopilot, **sections):
        cfg, port = vehicle_config(autopilot, lockstep=False, **sections)
        c = Client(port, autopilot)
        v = start_vehicle(cfg)
        made.append((v, c))
        c.conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        c.wait_for("HEARTBEAT", 3.0)
        return v, c

    yield _make
    for v, c in made:
        v.stop()
        v.close()
        c.close()


def test_boot_rates_follow_each_autopilot():
    """PX4: mavlink_main.cpp ``configure_streams_to_default``, MAVLINK_MODE_ONBOARD (the 14580 -> 14540 link of
    px4-rc.mavlink). ArduPilot: GCS_MAVLink_Parameters.cpp ``AP_MAV_DEFAULT_STREAM_RATE_*`` = 0 for Copter, the
    HEARTBEAT at 1000 ms from GCS_Common.cpp ``initialise_message_intervals_from_streamrates``."""
    px4 = VehicleConfig(autopilot="px4")
    assert boot_rates_hz(px4, _params(px4), lockstep=False) == PX4_ONBOARD_HZ
    assert PX4_ONBOARD_HZ["attitude_quaternion_hz"] == 50.0 and PX4_ONBOARD_HZ["highres_imu_hz"] == 50.0
    assert PX4_ONBOARD_HZ["sys_status_hz"] == 5.0 and PX4_ONBOARD_HZ["local_position_ned_hz"] == 30.0
    ap = VehicleConfig(autopilot="ardupilot")
    rates = boot_rates_hz(ap, _params(ap), lockstep=False)
    assert rates["heartbeat_hz"] == 1.0 and all(v == 0.0 for k, v in rates.items() if k != "heartbeat_hz")
    # lockstep: the sync message is on by construction (our own invention), at attitude_hz (100 Hz by default)
    assert boot_rates_hz(ap, _params(ap), lockstep=True)["attitude_hz"] == 100.0
    assert boot_rates_hz(ap, _params(ap), lockstep=True)["local_position_ned_hz"] == 0.0
    # the group rate parameters at boot (MAV1_EXTRA1 = ATTITUDE's group EXTRA1, read once at boot)
    ap50 = VehicleConfig(autopilot="ardupilot", params=(("MAV1_EXTRA1", 50), ("MAV1_POSITION", 400)))
    r = boot_rates_hz(ap50, _params(ap50), lockstep=False)
    assert r["attitude_hz"] == 50.0
    assert r["local_position_ned_hz"] == pytest.approx(1000.0 / 3)  # 1000 // 400 = 2 ms, capped to 3 ms
    # the switch back to the old kind defaults, and an explicit rate on top of either
    old = VehicleConfig(autopilot="ardupilot").with_overrides(telemetry={"defaults": "always_on"})
    assert boot_rates_hz(old, _params(old), lockstep=False) == ALWAYS_ON_HZ
    mix = VehicleConfig(autopilot="ardupilot").with_overrides(telemetry={"extended_sys_state_hz": 2.0})
    assert boot_rates_hz(mix, _params(mix), lockstep=False)["extended_sys_state_hz"] == 2.0
    with pytest.raises(ValueError, match="defaults must be one of"):
        VehicleConfig().with_overrides(telemetry={"defaults": "kind"})


def test_ardupilot_group_interval_arithmetic():
    """GCS_Common.cpp ``get_interval_for_stream`` (1000 / rate ms; 0 off) and ``cap_message_interval``: the
    ATTITUDE rate at boot for a MAV1_EXTRA1 (its group) rate parameter."""

    def attitude_hz(rate: int) -> float:
        cfg = VehicleConfig(autopilot="ardupilot", params=(("MAV1_EXTRA1", rate),))
        return boot_rates_hz(cfg, _params(cfg), lockstep=False)["attitude_hz"]

    assert attitude_hz(0) == 0.0
    assert attitude_hz(10) == 10.0
    assert attitude_hz(3) == pytest.approx(1000.0 / 333)
    assert attitude_hz(400) == pytest.approx(1000.0 / 3)
    assert attitude_hz(1001) == 0.0  # 1000 // 1001 = 0 ms: the message is removed


@pytest.mark.realtime  # counts messages per wall-clock second: a loaded machine starves the vehicle
def test_ardupilot_sends_only_heartbeat_until_asked(realtime):
    """ArduCopter with MAV1_* = 0 (GCS_MAVLink_Parameters.cpp): nothing but HEARTBEAT unasked.
    SET_MESSAGE_INTERVAL (GCS_Common.cpp ``GCS_MAVLINK::set_message_interval``) starts any stream, including
    EXTENDED_SYS_STATE and ATTITUDE_QUATERNION, which are in no group; REQUEST_DATA_STREAM (GCS_Param.cpp
    ``handle_request_data_stream``) starts the groups: EXTRA1 (ATTITUDE), POSITION (LOCAL_POSITION_NED),
    EXTENDED_STATUS (SYS_STATUS)."""
    v, c = realtime("ardupilot")
    n = _count(c, 1.2)
    assert set(n) <= {"HEARTBEAT", "STATUSTEXT", "COMMAND_ACK"}, n
    assert n["HEARTBEAT"] >= 1

    # REQUEST_DATA_STREAM ALL at 20 Hz: the three groups stream, the group-less messages do not
    c.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 20, 1)
    n = _count(c, 1.0)
    for name in ("ATTITUDE", "LOCAL_POSITION_NED", "SYS_STATUS"):
        assert 12 <= n[name] <= 24, (name, n)
    assert n["EXTENDED_SYS_STATE"] == 0 and n["ATTITUDE_QUATERNION"] == 0, n
    assert v.params.get("MAV1_EXTRA1") == 20  # the handler sets the group's rate parameter

    # SET_MESSAGE_INTERVAL starts a message of no group
    assert c.set_interval(ID["EXTENDED_SYS_STATE"], 10) == M.MAV_RESULT_ACCEPTED
    # interval 0 = "default": for a grouped message its group's rate, for a group-less one off
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(ID["LOCAL_POSITION_NED"]), 0.0).result == 0
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(ID["ATTITUDE_QUATERNION"]), 0.0).result == 0
    # REQUEST_DATA_STREAM EXTRA1 stop: ATTITUDE off (start_stop 0)
    c.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0)
    _count(c, 0.2)
    n = _count(c, 1.0)
    assert 6 <= n["EXTENDED_SYS_STATE"] <= 12, n
    assert 12 <= n["LOCAL_POSITION_NED"] <= 24, n
    assert n["ATTITUDE"] == 0 and n["ATTITUDE_QUATERNION"] == 0, n
    ack = c.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, float(ID["LOCAL_POSITION_NED"]))
    assert ack.result == M.MAV_RESULT_ACCEPTED
    iv = c.wait_for("MESSAGE_INTERVAL", 2.0, lambda m: m.message_id == ID["LOCAL_POSITION_NED"])
    assert iv.interval_us == 50_000  # 1000 // 20 = 50 ms


@pytest.mark.realtime  # message rates on the wall clock
def test_ardupilot_message_interval_limits(realtime):
    """GCS_Common.cpp ``GCS_MAVLINK::set_message_interval``: below -1 DENIED; whole milliseconds; faster than the
    400 Hz loop serves (``cap_message_interval``) DENIED with "Requested rate ... too fast"."""
    v, c = realtime("ardupilot")
    mid = float(ID["ATTITUDE"])
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -2.0).result == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 2000.0).result == M.MAV_RESULT_DENIED
    c.wait_for("STATUSTEXT", 2.0, lambda m: "too fast" in m.text)
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 4_999.0).result == M.MAV_RESULT_ACCEPTED
    c.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, mid)
    assert c.wait_for("MESSAGE_INTERVAL", 2.0, lambda m: m.message_id == int(mid)).interval_us == 4000


@pytest.mark.realtime  # stream rates counted on the wall clock
@pytest.mark.realtime  # message rates on the wall clock
def test_px4_onboard_link_streams_and_ignores_request_data_stream(realtime):
    """PX4 mavlink_main.cpp ``configure_streams_to_default`` for MAVLINK_MODE_ONBOARD: ATTITUDE 100,
    ATTITUDE_QUATERNION 50, HIGHRES_IMU 50, LOCAL_POSITION_NED 30, ATTITUDE_TARGET 10, EXTENDED_SYS_STATE 5,
    SYS_STATUS 5, ALTITUDE 10, VFR_HUD 10, BATTERY_STATUS 0.5 Hz (HOME_POSITION and GLOBAL_POSITION_INT need a global
    position: none indoors); mavlink_receiver.cpp does not handle REQUEST_DATA_STREAM."""
    v, c = realtime("px4")
    c.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0)  # ignored
    secs = 2.5  # not a whole number of heartbeat periods: a 1 Hz message never sits on the window's edge
    n = _count(c, secs)
    expect = {"ATTITUDE": 100, "ATTITUDE_QUATERNION": 50, "HIGHRES_IMU": 50, "LOCAL_POSITION_NED": 30,
              "ATTITUDE_TARGET": 10, "EXTENDED_SYS_STATE": 5, "SYS_STATUS": 5, "HEARTBEAT": 1, "ALTITUDE": 10,
              "VFR_HUD": 10, "BATTERY_STATUS": 0.5}
    for name, hz in expect.items():
        assert secs * hz * 0.7 <= n[name] <= secs * hz * 1.2 + 1, (name, n[name], n)
    assert "HIL_STATE_QUATERNION" not in n and "HOME_POSITION" not in n and "GLOBAL_POSITION_INT" not in n


def test_ardupilot_lockstep_sync_runs_without_a_request_and_cannot_be_stopped():
    """Lockstep is ours (docs/contracts.md): ATTITUDE is the sync point, so it is on from boot in lockstep; the
    ArduPilot rules apply to everything else (LOCAL_POSITION_NED stays off until asked)."""
    cfg, port = vehicle_config("ardupilot")
    c = Client(port, "ardupilot")
    v = start_vehicle(cfg)
    try:
        drv = LockstepDriver(c, rate_hz=100, request_rate=False)  # do not ask for ATTITUDE: it must come anyway
        drv.run_until(0.5, lambda t: None)
        assert c.seen.lpn is None and c.seen.ext is None
        assert c.set_interval(ID["ATTITUDE"], 0) == M.MAV_RESULT_DENIED  # -1: off is refused in lockstep
        c.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0)
        t_before = drv.T_ms
        drv.run_until(1.0, lambda t: None)
        assert drv.T_ms > t_before
        assert c.set_interval(ID["LOCAL_POSITION_NED"], 50) == M.MAV_RESULT_ACCEPTED
        drv.run_until(1.2, lambda t: None)
        assert c.seen.lpn is not None
    finally:
        v.stop()
        v.close()
        c.close()
