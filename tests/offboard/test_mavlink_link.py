"""MavlinkLink against a small scripted vehicle over real UDP on loopback (no fixed ports).

The fake vehicle is a pymavlink ``udpout`` connection to the link's ``udpin`` port (as PX4 SITL talks to 14540),
sending heartbeats/telemetry and answering commands and parameters from a thread. It is an in-process fake for
these unit tests only (STYLE.md point 4); the end-to-end tests fly against ``sim_bridge``.
"""

from __future__ import annotations

import math
import random
import struct
import threading
import time
from types import SimpleNamespace

import pytest

from interfaces.mavlink import mavlink, mavutil
from offboard import autopilot_flavour as af
from offboard.mavlink_link import (
    AckResult,
    LinkError,
    MavlinkLink,
    NotConnectedError,
    ParamError,
    SetpointError,
    VehicleConfigError,
)
from offboard.setpoint import AttitudeSetpoint
from tests.conftest import free_tcp_port, free_udp_port

PX4 = mavlink.MAV_AUTOPILOT_PX4
APM = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def bytewise(i: int) -> float:
    """A PX4 INT32 parameter as it travels in the float field."""
    return struct.unpack("<f", struct.pack("<i", i))[0]


class FakeVehicle:
    """Scripted autopilot: answers COMMAND_LONG (per-command policy), PARAM_REQUEST_READ/PARAM_SET, TIMESYNC, and
    records everything it receives."""

    def __init__(self, port, *, autopilot=PX4, sysid=1, compid=1, signing_key=None, params=None, connstr=None):
        self.conn = mavutil.mavlink_connection(
            connstr or f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid
        )
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.autopilot = autopilot
        self.params = dict(params or {})  # name -> (wire float, MAV_PARAM_TYPE)
        self.policy = {}  # command id -> callable(msg) -> list of (delay_s, result) | None (ignore)
        self.received = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    # sending ---------------------------------------------------------
    def send(self, fn_name, *args, **kw):
        with self._lock:
            getattr(self.conn.mav, fn_name)(*args, **kw)

    def raw(self, data: bytes):
        with self._lock:
            self.conn.write(data)

    def heartbeat(self, custom_mode=0, base_mode=CUSTOM, vtype=mavlink.MAV_TYPE_QUADROTOR, autopilot=None):
        self.send(
            "heartbeat_send", vtype, self.autopilot if autopilot is None else autopilot, base_mode, custom_mode,
            mavlink.MAV_STATE_ACTIVE,
        )

    def attitude(self, t_ms, roll=0.01, pitch=-0.02, yaw=0.5):
        self.send("attitude_send", t_ms, roll, pitch, yaw, 0.1, 0.2, 0.3)

    def lk(self, t_ms, seq):
        self.send("named_value_int_send", t_ms, b"lk_pose_seq", seq)

    # receiving -------------------------------------------------------
    def messages(self, mtype):
        with self._lock:
            return [m for m in self.received if m.get_type() == mtype]

    def wait_for(self, mtype, n=1, timeout=2.0, pred=lambda m: True):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            got = [m for m in self.messages(mtype) if pred(m)]
            if len(got) >= n:
                return got
            time.sleep(0.005)
        raise AssertionError(f"fake vehicle got {len(self.messages(mtype))} {mtype}, wanted {n}")

    def _run(self):
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.02)
            except Exception:
                continue
            if m is None or m.get_type() == "BAD_DATA":
                continue
            with self._lock:
                self.received.append(m)
            self._answer(m)

    def _answer(self, m):
        t = m.get_type()
        if t == "COMMAND_LONG":
            policy = self.policy.get(m.command, lambda msg: [(0.0, mavlink.MAV_RESULT_ACCEPTED)])
            plan = policy(m)
            if plan is None:
                return
            for delay, result in plan:
                if delay:
                    time.sleep(delay)
                self.send(
                    "command_ack_send", m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()
                )
        elif t == "PARAM_REQUEST_READ":
            if m.param_id in self.params:
                value, ptype = self.params[m.param_id]
                self.send("param_value_send", m.param_id.encode(), value, ptype, len(self.params), 0)
        elif t == "PARAM_SET":
            self.params[m.param_id] = (m.param_value, m.param_type)
            self.send("param_value_send", m.param_id.encode(), m.param_value, m.param_type, len(self.params), 0)
        elif t == "TIMESYNC" and m.tc1 == 0:
            self.send("timesync_send", 777_000_000, m.ts1)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=1)
        self.conn.close()


@pytest.fixture
def port():
    return free_udp_port()


@pytest.fixture
def make(port):
    """make(link kwargs..., vehicle=dict(...)) -> (link, vehicle); both closed after the test."""
    opened = []

    def _make(vehicle=None, **link_kw):
        link = MavlinkLink(f"udpin:127.0.0.1:{port}", **link_kw)
        opened.append(link)
        fake = FakeVehicle(port, **(vehicle or {}))
        opened.append(fake)
        return link, fake

    yield _make
    for obj in reversed(opened):
        obj.close()


def connect(link, fake, **hb):
    fake.heartbeat(**hb)
    assert link.wait_heartbeat(2.0), "link never saw the fake vehicle's heartbeat"


# --------------------------------------------------------------------------------------------------- heartbeat


def test_px4_heartbeat_decoding_and_our_heartbeat(make):
    link, fake = make()
    assert link.snapshot().flavour == "unknown"
    connect(link, fake, custom_mode=af.px4_custom_mode(6), base_mode=CUSTOM | ARMED)
    s = link.snapshot()
    assert (s.flavour, s.mode, s.in_offboard, s.armed, s.connected) == ("px4", "OFFBOARD", True, True, True)
    assert 0 <= s.heartbeat_age_s < 1.0

    fake.heartbeat(custom_mode=af.px4_custom_mode(4, 6), base_mode=CUSTOM)  # AUTO.LAND, disarmed
    s = link.wait_until(lambda s: s.mode == "LAND", 2.0)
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
    s = link.wait_until(lambda s: s.mode == "LAND" and s.landed_state is not None, 2.0)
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


PX4_PARAMS = {
    "MPC_THR_HOVER": (0.42, mavlink.MAV_PARAM_TYPE_REAL32),
    "MAV_SYS_ID": (bytewise(1), mavlink.MAV_PARAM_TYPE_INT32),
    "COM_RC_IN_MODE": (bytewise(-1), mavlink.MAV_PARAM_TYPE_INT32),  # bit pattern of a quiet NaN
    "SYS_AUTOSTART": (bytewise(4001), mavlink.MAV_PARAM_TYPE_INT32),
}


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
    s = link.wait_until(lambda s: s.timesync_rtt_s is not None, 2.0)
    assert s is not None and 0 <= s.timesync_rtt_s < 1.0
    assert s.timesync_offset_ns == pytest.approx(777_000_000 - time.time_ns(), abs=2e9)
    assert len(fake.messages("TIMESYNC")) >= 2 and s.counters.timesync_answered == 1


def test_periodic_timesync_requests(make):
    link, fake = make(timesync_period_s=0.05)
    connect(link, fake)
    s = link.wait_until(lambda s: s.counters.timesync_responses >= 3, 2.0)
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
    assert link.wait_until(lambda s: s.in_offboard, 2.0) is not None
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
    s = link.wait_until(lambda s: s.statustexts and s.statustexts[-1].text == long_text, 2.0)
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
