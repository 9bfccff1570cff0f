"""MavlinkLink against a small scripted vehicle (``tests/offboard/fake_vehicle.py``) over real UDP on loopback:
heartbeats and flavours, commands, parameters, setpoints, timesync, lockstep. Robustness, signing, STATUSTEXT, the
flavour rules and a flight against the simulated vehicle are ``test_mavlink_link_more.py``."""

from __future__ import annotations

import math
import struct
import threading
import time
from types import SimpleNamespace

import pytest

from interfaces.mavlink import mavlink
from offboard import autopilot_flavour as af
from offboard.mavlink_link import (
    AckResult,
    LinkError,
    NotConnectedError,
    ParamError,
    SetpointError,
    VehicleConfigError,
)
from offboard.setpoint import AttitudeSetpoint
from tests.offboard.fake_vehicle import APM, ARMED, CUSTOM, PX4, PX4_PARAMS, FakeVehicle, connect, f32

# --------------------------------------------------------------------------------------------------- heartbeat


def test_px4_heartbeat_decoding_and_our_heartbeat(make):
    link, fake = make()
    assert link.snapshot().flavour == "unknown"
    connect(link, fake, custom_mode=af.px4_custom_mode(6), base_mode=CUSTOM | ARMED)
    s = link.snapshot()
    assert (s.flavour, s.mode, s.in_offboard, s.armed, s.connected) == ("px4", "OFFBOARD", True, True, True)
    assert 0 <= s.heartbeat_age_s < 1.0

    fake.heartbeat(custom_mode=af.px4_custom_mode(4, 6), base_mode=CUSTOM)  # AUTO.LAND, disarmed
    s = link.wait_until(lambda s: s.mode == "LAND", 10.0)
    assert s is not None and not s.in_offboard and not s.armed

    # our own heartbeat: onboard controller, no autopilot, from 1/191
    hb = fake.wait_for("HEARTBEAT", timeout=2.5)[0]
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 191)


def test_ardupilot_heartbeat_modes_and_extended_state(make):
    link, fake = make(vehicle=dict(autopilot=APM))
    connect(link, fake, custom_mode=20, base_mode=CUSTOM | ARMED)
    s = link.snapshot()
    assert (s.flavour, s.mode, s.in_offboard, s.armed) == ("ardupilot", "GUIDED_NOGPS", True, True)
    fake.heartbeat(custom_mode=9)
    fake.send("extended_sys_state_send", 0, mavlink.MAV_LANDED_STATE_LANDING)
    s = link.wait_until(lambda s: s.mode == "LAND" and s.landed_state is not None, 10.0)
    assert s is not None and not s.in_offboard and s.landed_state_name == "LANDING"


def test_flavour_override_wins_over_heartbeat(make):
    link, fake = make(vehicle=dict(autopilot=APM), flavour="px4")
    connect(link, fake, custom_mode=af.px4_custom_mode(6))
    s = link.snapshot()
    assert s.flavour == "px4" and s.mode == "OFFBOARD"


def test_ignores_other_vehicles_and_gcs_heartbeats(make, port):
    link, fake = make(vehicle=dict(autopilot=APM))
    other = FakeVehicle(port, autopilot=PX4, sysid=2, compid=1)
    gcs = FakeVehicle(port, sysid=255, compid=190)
    same_sys_gcs = FakeVehicle(port, sysid=1, compid=190)
    try:
        other.heartbeat(custom_mode=af.px4_custom_mode(6), base_mode=CUSTOM | ARMED)
        other.attitude(1234, roll=1.0)
        gcs.heartbeat(vtype=mavlink.MAV_TYPE_GCS, autopilot=mavlink.MAV_AUTOPILOT_INVALID, base_mode=0)
        same_sys_gcs.heartbeat(vtype=mavlink.MAV_TYPE_GCS, autopilot=mavlink.MAV_AUTOPILOT_INVALID, base_mode=0)
        time.sleep(0.15)
        s = link.snapshot()
        assert s.heartbeat_age_s is None and s.attitude is None and s.flavour == "unknown"
        connect(link, fake, custom_mode=0)  # ArduCopter STABILIZE, disarmed
        other.heartbeat(custom_mode=af.px4_custom_mode(6), base_mode=CUSTOM | ARMED)
        time.sleep(0.1)
        s = link.snapshot()
        assert (s.flavour, s.mode, s.armed) == ("ardupilot", "STABILIZE", False)
        assert s.counters.ignored_heartbeats >= 4
        assert s.counters.other_system >= 4 and s.counters.other_component >= 1
        # we talk to the target only: the other vehicle never gets our heartbeat
        fake.wait_for("HEARTBEAT", timeout=2.5)
        assert other.messages("HEARTBEAT") == []
    finally:
        for f in (other, gcs, same_sys_gcs):
            f.close()


def test_udpin_send_before_vehicle_known_raises(make):
    link, _fake = make()
    with pytest.raises(NotConnectedError):
        link.send_setpoint(AttitudeSetpoint.idle())
    assert link.counters().tx_no_peer == 1


# --------------------------------------------------------------------------------------------------- commands


def test_command_ack_accepted_and_denied_px4(make):
    link, fake = make()
    connect(link, fake)
    fake.policy[mavlink.MAV_CMD_DO_SET_MODE] = lambda m: [(0.0, mavlink.MAV_RESULT_DENIED)]
    r = link.arm(force=True)
    assert r.ok and r.result is AckResult.ACCEPTED and r.attempts == 1
    r = link.set_offboard_mode()
    assert r.result is AckResult.DENIED and not r.ok and r.attempts == 1
    with pytest.raises(LinkError, match="MAV_CMD_DO_SET_MODE.*DENIED"):
        r.raise_for_result()
    r = link.land()  # AUTO.LAND refused as well: falls back to NAV_LAND
    assert r.ok and r.command == mavlink.MAV_CMD_NAV_LAND
    cmds = fake.wait_for("COMMAND_LONG", n=4)
    assert (cmds[2].param2, cmds[2].param3) == (4.0, 6.0) and cmds[3].command == mavlink.MAV_CMD_NAV_LAND
    arm, mode = cmds[0], cmds[1]
    assert (arm.command, arm.param1, arm.param2) == (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0)
    assert (mode.command, mode.param1, mode.param2, mode.param3) == (mavlink.MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0)
    assert (arm.target_system, arm.target_component, arm.confirmation) == (1, 1, 0)


def test_ardupilot_force_values_and_mode_numbers(make):
    link, fake = make(vehicle=dict(autopilot=APM))
    connect(link, fake)
    assert link.arm(force=True).ok
    assert link.disarm(force=True).ok
    assert link.set_offboard_mode().ok
    assert link.land().ok
    c = fake.wait_for("COMMAND_LONG", n=4)
    assert c[0].param2 == 2989.0 and c[0].param1 == 1.0
    assert c[1].param2 == 21196.0 and c[1].param1 == 0.0
    assert (c[2].param1, c[2].param2) == (1.0, 20.0)
    assert (c[3].param1, c[3].param2) == (1.0, 9.0)


def test_command_timeout_retries_with_confirmation(make):
    link, fake = make()
    connect(link, fake)
    fake.policy[mavlink.MAV_CMD_REQUEST_MESSAGE] = lambda m: None  # never answers
    t0 = time.monotonic()
    r = link.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, timeout_s=0.1, retries=3)
    assert r.result is AckResult.TIMEOUT and r.attempts == 4
    assert time.monotonic() - t0 > 0.35  # each of the 4 attempts waited its 0.1 s (an upper bound is load's)
    sent = fake.wait_for("COMMAND_LONG", n=4)
    assert [m.confirmation for m in sent] == [0, 1, 2, 3]
    assert link.counters().command_retries == 3


def test_command_answered_on_second_attempt_and_in_progress(make):
    link, fake = make()
    connect(link, fake)
    fake.policy[mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] = lambda m: (
        None if m.confirmation == 0 else [(0.0, mavlink.MAV_RESULT_ACCEPTED)]
    )
    r = link.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 250.0, timeout_s=0.15)
    assert r.ok and r.attempts == 2
    m = fake.wait_for("COMMAND_LONG", n=2)[-1]
    assert (m.param1, m.param2) == (float(mavlink.MAVLINK_MSG_ID_ATTITUDE), 4000.0)

    # IN_PROGRESS: no re-send while the final ACK is pending (it comes after 3 ack timeouts)
    fake.policy[mavlink.MAV_CMD_COMPONENT_ARM_DISARM] = lambda m: [
        (0.0, mavlink.MAV_RESULT_IN_PROGRESS),
        (0.3, mavlink.MAV_RESULT_ACCEPTED),
    ]
    n_before = len(fake.messages("COMMAND_LONG"))
    r = link.arm(timeout_s=0.1, retries=3)
    assert r.ok and r.attempts == 1
    assert len(fake.messages("COMMAND_LONG")) == n_before + 1


def test_command_ack_for_someone_else_is_ignored(make):
    link, fake = make()
    connect(link, fake)

    def ack_to_other_gcs(m):
        fake.send("command_ack_send", m.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)
        return None

    fake.policy[mavlink.MAV_CMD_COMPONENT_ARM_DISARM] = ack_to_other_gcs
    r = link.arm(timeout_s=0.1, retries=0)
    assert r.result is AckResult.TIMEOUT


# --------------------------------------------------------------------------------------------------- params


def test_param_read_px4_bytewise_int32_and_float(make):
    link, fake = make(vehicle=dict(params=PX4_PARAMS))
    connect(link, fake)
    assert link.read_hover_thrust() == pytest.approx(f32(0.42))
    pv = link.read_param_value("MAV_SYS_ID")
    assert pv.value == 1 and isinstance(pv.value, int) and pv.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert link.read_param("SYS_AUTOSTART") == 4001.0  # read as a float it would be 5.6e-42
    assert link.read_param_value("COM_RC_IN_MODE").value == -1
    with pytest.raises(ParamError, match="NOPE"):
        link.read_param("NOPE", timeout_s=0.05, retries=1)


def test_param_set_px4_int32_is_sent_bytewise(make):
    link, fake = make(vehicle=dict(params=PX4_PARAMS))
    connect(link, fake)
    pv = link.set_param("SYS_AUTOSTART", 4010)  # type learned by reading first
    assert pv.value == 4010
    wire, ptype = fake.params["SYS_AUTOSTART"]
    assert ptype == mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", wire))[0] == 4010
    assert link.set_param("MPC_THR_HOVER", 0.5, mavlink.MAV_PARAM_TYPE_REAL32).value == 0.5


def test_param_ardupilot_c_cast_hover_and_guid_options(make):
    params = {
        "MOT_THST_HOVER": (0.35, mavlink.MAV_PARAM_TYPE_REAL32),
        "GUID_OPTIONS": (8.0, mavlink.MAV_PARAM_TYPE_INT32),
    }
    link, fake = make(vehicle=dict(autopilot=APM, params=params))
    connect(link, fake)
    assert link.read_hover_thrust() == pytest.approx(f32(0.35))
    check = link.check_guided_options()
    assert check.ok and check.value == 8
    link.require_thrust_as_thrust()
    assert link.set_param("GUID_OPTIONS", 1).value == 1
    assert fake.params["GUID_OPTIONS"][0] == 1.0  # C-cast on the wire
    check = link.check_guided_options()
    assert not check.ok and check.value == 1 and "GUID_OPTIONS = 9" in check.message
    with pytest.raises(VehicleConfigError, match="bit 3"):
        link.require_thrust_as_thrust()


def test_hover_thrust_out_of_range_is_a_config_error(make):
    link, fake = make(vehicle=dict(params={"MPC_THR_HOVER": (0.0, mavlink.MAV_PARAM_TYPE_REAL32)}))
    connect(link, fake)
    with pytest.raises(VehicleConfigError, match="MPC_THR_HOVER"):
        link.read_hover_thrust()


# --------------------------------------------------------------------------------------------------- setpoints


def test_setpoint_bytes_decode_on_the_vehicle_side(make):
    link, fake = make()
    connect(link, fake)
    sp = AttitudeSetpoint.from_euler(0.1, -0.2, 0.3, 0.55)
    t_before = time.time_ns()
    t_sent = link.send_setpoint(sp, time_boot_ms=123_456)
    assert t_before <= t_sent <= time.time_ns()
    rates = SimpleNamespace(q_frd_ned=(1.0, 0.0, 0.0, 0.0), thrust=0.3, body_rates_frd=(0.5, -0.25, 0.125),
                            type_mask=128)  # duck-typed
    link.send_setpoint(rates)
    got = fake.wait_for("SET_ATTITUDE_TARGET", n=2)
    a, b = got
    assert a.time_boot_ms == 123_456 and (a.target_system, a.target_component) == (1, 1)
    assert a.type_mask == 7
    assert a.q == pytest.approx([f32(c) for c in sp.q_frd_ned], abs=0)
    assert a.thrust == f32(0.55)
    assert (a.body_roll_rate, a.body_pitch_rate, a.body_yaw_rate) == (0.0, 0.0, 0.0)
    assert b.type_mask == 128 and b.thrust == f32(0.3)
    assert (b.body_roll_rate, b.body_pitch_rate, b.body_yaw_rate) == (0.5, -0.25, 0.125)
    assert 0 <= b.time_boot_ms < 10_000  # default: ms since the link opened
    assert link.counters().setpoints_sent == 2


@pytest.mark.parametrize(
    "bad",
    [
        dict(thrust=math.nan),
        dict(thrust=1.2),
        dict(q_frd_ned=(math.inf, 0.0, 0.0, 0.0)),
        dict(type_mask=7 | 64),  # THROTTLE_IGNORE
        dict(body_rates_frd=(0.0, math.nan, 0.0), type_mask=128),
    ],
)
def test_bad_setpoints_never_reach_the_wire(make, bad):
    link, fake = make()
    connect(link, fake)
    fields = dict(q_frd_ned=(1.0, 0.0, 0.0, 0.0), thrust=0.5, body_rates_frd=None, type_mask=7)
    fields.update(bad)
    with pytest.raises(SetpointError):
        link.send_setpoint(SimpleNamespace(**fields))
    link.send_setpoint(AttitudeSetpoint.idle())
    got = fake.wait_for("SET_ATTITUDE_TARGET")
    time.sleep(0.05)
    assert len(fake.messages("SET_ATTITUDE_TARGET")) == 1 and got[0].thrust == 0.0
    assert link.counters().setpoints_rejected == 1


# --------------------------------------------------------------------------------------------------- timesync


def test_timesync_request_answered_and_own_estimate(make):
    link, fake = make()
    connect(link, fake)
    fake.send("timesync_send", 0, 42_000_000)
    reply = fake.wait_for("TIMESYNC", pred=lambda m: m.ts1 == 42_000_000)[0]
    assert reply.tc1 != 0 and abs(reply.tc1 - time.time_ns()) < 5e9
    assert (reply.get_srcSystem(), reply.get_srcComponent()) == (1, 191)
    fake.send("timesync_send", 999, 5)  # a response to someone else's request: not answered, not used
    link.timesync_request()
    s = link.wait_until(lambda s: s.timesync_rtt_s is not None, 10.0)
    assert s is not None and 0 <= s.timesync_rtt_s < 1.0
    assert s.timesync_offset_ns == pytest.approx(777_000_000 - time.time_ns(), abs=2e9)
    assert len(fake.messages("TIMESYNC")) >= 2 and s.counters.timesync_answered == 1


def test_periodic_timesync_requests(make):
    link, fake = make(timesync_period_s=0.05)
    connect(link, fake)
    s = link.wait_until(lambda s: s.counters.timesync_responses >= 3, 10.0)
    assert s is not None and s.timesync_rtt_s is not None


# --------------------------------------------------------------------------------------------------- lockstep


def test_lockstep_wait_and_pose_seq_ordering(make):
    link, fake = make()
    connect(link, fake)
    assert link.wait_attitude_after(-1, 0.05) is None
    fake.lk(10, 5)
    fake.attitude(10)
    att = link.wait_attitude_after(-1, 2.0)
    assert att.time_boot_ms == 10 and att.lk_pose_seq == 5 and link.lockstep_pose_seq() == 5
    assert att.pitch == pytest.approx(-0.02) and att.yawspeed == pytest.approx(0.3)
    assert link.wait_attitude_after(10, 0.05) is None  # nothing newer yet

    # blocks until the next sync point arrives (sent 50 ms later from another thread)
    def later():
        time.sleep(0.05)
        fake.lk(20, -1)
        fake.attitude(20)

    threading.Thread(target=later).start()
    att = link.wait_attitude_after(10, 2.0)  # sync point 20 did not exist when the wait began: it waited for it
    assert att.time_boot_ms == 20 and att.lk_pose_seq == -1

    # ordering: a NAMED_VALUE_INT that arrives *after* an ATTITUDE belongs to the next one
    fake.lk(30, 7)
    fake.attitude(30)
    assert link.wait_attitude_after(20, 2.0).lk_pose_seq == 7
    fake.attitude(40)
    fake.lk(50, 9)
    att = link.wait_attitude_after(30, 2.0)
    time.sleep(0.05)
    assert att.time_boot_ms == 40 and att.lk_pose_seq == 7 and att.lk_pose_seq_time_boot_ms == 30
    assert link.lockstep_pose_seq() == 7  # the later lk 9 does not leak into the ATTITUDE at 40
    fake.attitude(50)
    assert link.wait_attitude_after(40, 2.0).lk_pose_seq == 9
    assert link.snapshot().lk_pose_seq == 9
