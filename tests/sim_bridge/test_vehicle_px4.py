"""The PX4 flavour over real UDP: heartbeat, arming, OFFBOARD entry rules, thrust and pitch, offboard loss -> LAND.

The flight runs in lockstep (fast, deterministic); going silent makes the vehicle drop to real time after
``lockstep.timeout_s`` (0.3 s here), so its own offboard-loss failsafe acts as it would when the loop dies.
"""

from __future__ import annotations

import math
import time

import pytest

from tests.sim_bridge.helpers import (
    NO_SETPOINT,
    LockstepDriver,
    M,
    altitude_up,
    climb_rate_up,
    listed_param_names,
    running_vehicle,
)

PX4_PARAMS = (("COM_OF_LOSS_T", 0.5), ("MPC_LAND_SPEED", 1.5), ("COM_DISARM_LAND", 0.5))


@pytest.fixture
def px4():
    yield from running_vehicle("px4", PX4_PARAMS)


def test_px4_flight_offboard_entry_thrust_pitch_failsafe_land(px4):
    vehicle, c = px4
    drv = LockstepDriver(c, rate_hz=250)
    drv.step(lambda t: None)  # sync point T = 0: heartbeat, then NAMED_VALUE_INT + ATTITUDE
    hb = c.seen.heartbeat
    assert hb is not None, "the first sync point carries a heartbeat"
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    assert c.mode_name(hb) == "LOITER"  # mavutil.interpret_px4_mode of AUTO.LOITER ("Hold")
    assert hb.custom_mode == (4 << 16 | 3 << 24)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert drv.lk_seq == -1  # no mocap in this test

    assert c.arm() == M.MAV_RESULT_ACCEPTED  # armed in Hold
    # armed, OFFBOARD needs a setpoint younger than COM_OF_LOSS_T (0.5 s here): after 0.6 s of refused ones,
    # TEMPORARILY_REJECTED, and a STATUSTEXT says why (UserModeIntention::change, OffboardChecks)
    drv.run_until(0.6, lambda t: NO_SETPOINT)
    assert c.set_mode(6) == M.MAV_RESULT_TEMPORARILY_REJECTED
    drv.step(lambda t: (0.0, 0.0))  # a recent setpoint is all it takes: no minimum streaming time
    assert c.set_mode(6) == M.MAV_RESULT_ACCEPTED
    assert any("Offboard not possible" in t for t in c.seen.texts)  # sent at the sync point after the refusal
    drv.step(lambda t: (0.0, 0.0))
    assert altitude_up(c) == pytest.approx(0.0, abs=1e-6), "idle thrust: the vehicle rests on the ground"

    # thrust above hover (0.5): it climbs
    t0 = drv.T_ms / 1000
    drv.run_until(t0 + 3.0, lambda t: (0.0, 0.6), stop=lambda: altitude_up(c) > 1.5)
    assert altitude_up(c) > 1.4 and climb_rate_up(c) > 0.5
    assert c.seen.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert c.mode_name(c.seen.heartbeat) == "OFFBOARD"
    assert c.seen.ext.landed_state == M.MAV_LANDED_STATE_IN_AIR
    # thrust below hover: it descends
    top = altitude_up(c)
    t0 = drv.T_ms / 1000
    drv.run_until(t0 + 3.0, lambda t: (0.0, 0.35), stop=lambda: climb_rate_up(c) < -0.5)
    assert climb_rate_up(c) < -0.5

    # pitch as commanded (ATTITUDE), altitude held by a small PD on LOCAL_POSITION_NED
    def hold(theta):
        def tick(t):
            a = 2.0 * (1.2 - altitude_up(c)) - 2.5 * climb_rate_up(c)
            return theta, 0.5 * (1.0 + a / 9.81) / math.cos(theta)

        return tick

    t0 = drv.T_ms / 1000
    drv.run_until(t0 + 1.5, hold(0.1))
    pitches = [p for (_, _, _, p) in drv.trace[-50:]]
    assert max(abs(p - 0.1) for p in pitches) < 0.01
    assert top > 1.4

    # offboard loss: the loop goes silent; the vehicle drops to real time, then COM_OF_LOSS_T (0.5 s) -> LAND
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and "LAND" not in c.seen.modes:
        c.recv(0.05)
    assert "LAND" in c.seen.modes, c.seen.modes
    assert any("Failsafe: offboard signal lost" in t for t in c.seen.texts), c.seen.texts
    assert c.seen.heartbeat.system_status == M.MAV_STATE_CRITICAL
    # LAND: level, descend at MPC_LAND_SPEED (1.5 m/s here), land, disarm after COM_DISARM_LAND
    deadline = time.monotonic() + 8.0
    descending = []
    while time.monotonic() < deadline:
        m = c.recv(0.05)
        if m is not None and m.get_type() == "LOCAL_POSITION_NED" and -m.z > 0.3:
            descending.append(m.vz)
        hb = c.seen.heartbeat
        if not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    assert not c.seen.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "disarmed after landing"
    assert max(descending) == pytest.approx(1.5, abs=0.3), "descends at MPC_LAND_SPEED"
    c.wait_for("EXTENDED_SYS_STATE", 2.0, lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
    assert abs(c.seen.attitude.pitch) < 0.02, "landed level"
    assert any("Disarmed by auto disarm on land" in t for t in c.seen.texts)
    stats = vehicle.stats()
    assert stats["lockstep"]["dropouts"] == 1
    assert stats["autopilot_counters"]["failsafes"] == 1


def test_px4_arming_rules_and_force_values(px4):
    vehicle, c = px4
    drv = LockstepDriver(c)
    drv.step(lambda t: None)
    drv.run_until(1.1, lambda t: (0.0, 0.0))
    assert c.set_mode(6) == M.MAV_RESULT_ACCEPTED
    # the stream stops (answers that are not setpoints) for longer than COM_OF_LOSS_T: disarmed, so no failsafe,
    # but arming in OFFBOARD is refused
    drv.run_until(1.8, lambda t: NO_SETPOINT)
    assert c.arm() == M.MAV_RESULT_TEMPORARILY_REJECTED
    # PX4's 21196 does not skip arming checks over MAVLink (Commander: arm(reason, from_external || !forced))
    assert c.arm(force=21196) == M.MAV_RESULT_TEMPORARILY_REJECTED
    drv.step(lambda t: (0.0, 0.0))
    assert c.arm() == M.MAV_RESULT_ACCEPTED, "a valid signal is enough to arm in OFFBOARD"
    assert c.seen.heartbeat is not None
    drv.step(lambda t: (0.0, 0.0))
    assert any("Arming denied: no offboard signal" in t for t in c.seen.texts), c.seen.texts
    # fly up, then disarming in the air needs the force value
    t0 = drv.T_ms / 1000
    drv.run_until(t0 + 3.0, lambda t: (0.0, 0.65), stop=lambda: altitude_up(c) > 0.5)
    assert c.arm(False) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert c.arm(False, force=21196) == M.MAV_RESULT_ACCEPTED
    drv.step(lambda t: (0.0, 0.65))
    assert not vehicle.autopilot.armed
    # LAND is not armable
    assert c.set_mode(4, 6) == M.MAV_RESULT_ACCEPTED
    assert c.arm() == M.MAV_RESULT_TEMPORARILY_REJECTED
    # modes this vehicle cannot fly are refused
    assert c.set_mode(3) == M.MAV_RESULT_TEMPORARILY_REJECTED  # POSCTL
    assert c.set_mode(4, 4) == M.MAV_RESULT_TEMPORARILY_REJECTED  # AUTO.MISSION
    # a vehicle dropped from 0.5 m lands hard but stays on the ground
    drv.run_until(drv.T_ms / 1000 + 1.0, lambda t: None)
    assert altitude_up(c) == pytest.approx(0.0, abs=1e-6)


def test_px4_setpoint_rejects_unknown_command_timesync_params(px4):
    vehicle, c = px4
    drv = LockstepDriver(c)
    drv.step(lambda t: None)

    def bad_setpoints(t):
        T = drv.T_ms
        c.setpoint(T, 0.0, 0.5, q=(1.0, 1.0, 0.0, 0.0))  # non-unit quaternion (it answers the sync point)
        c.setpoint(T, 0.0, 0.5, type_mask=7 | 64)  # THROTTLE_IGNORE is not a setpoint here
        c.setpoint(T, 0.0, math.nan)  # neither is a NaN thrust
        return None

    drv.step(bad_setpoints)
    # the vehicle handles messages in arrival order and reports events at the next sync point
    drv.step(lambda t: None)
    drv.step(lambda t: None)
    assert vehicle.autopilot.reject_counts == {"quaternion": 1, "throttle_ignore": 1, "nonfinite": 1}
    assert any("rejected: quaternion" in t for t in c.seen.texts), c.seen.texts
    # unknown / unsupported commands: COMMAND_ACK UNSUPPORTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_TEMPORARILY_REJECTED  # no position indoors
    assert c.command(31337).result == M.MAV_RESULT_UNSUPPORTED
    # TIMESYNC: tc1 = the vehicle's clock [ns] (waiting at the next sync point, T + 4 ms), ts1 echoed
    c.conn.mav.timesync_send(0, 123456789)
    ts = c.wait_for("TIMESYNC", 2.0, lambda m: m.ts1 == 123456789)
    assert ts.tc1 == (drv.T_ms + 4) * 1_000_000
    # parameters: the PX4 names, integer COM_OBL_RC_ACT bytewise-encoded
    names = listed_param_names(c, vehicle)
    assert {"MPC_THR_HOVER", "COM_OF_LOSS_T", "COM_OBL_RC_ACT"} <= names
    assert not names & {"MOT_THST_HOVER", "GUID_TIMEOUT", "GUID_OPTIONS"}
    obl = c.seen.params["COM_OBL_RC_ACT"]
    assert obl.param_type == M.MAV_PARAM_TYPE_INT32
    import struct

    assert struct.unpack("<i", struct.pack("<f", obl.param_value))[0] == 4
    assert c.seen.params["COM_OF_LOSS_T"].param_value == pytest.approx(0.5)
    assert obl.param_count == len(names)
    c.conn.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 0.42, M.MAV_PARAM_TYPE_REAL32)
    pv = c.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == "MPC_THR_HOVER")
    assert pv.param_value == pytest.approx(0.42)
    assert vehicle.params.get("MPC_THR_HOVER") == pytest.approx(0.42)
    # out of range: PX4 stores it (mavlink_parameters.cpp param_set checks no range) and echoes it; the emulation
    # flies the value clamped into its range
    c.conn.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 7.0, M.MAV_PARAM_TYPE_REAL32)
    pv = c.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == "MPC_THR_HOVER")
    assert pv.param_value == 7.0
    assert vehicle.params.get("MPC_THR_HOVER") == pytest.approx(0.95)
    c.conn.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 0.42, M.MAV_PARAM_TYPE_REAL32)
    c.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == "MPC_THR_HOVER")
    c.conn.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
    pv = c.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == "COM_OF_LOSS_T")
    assert pv.param_index == vehicle.params.index("COM_OF_LOSS_T")
    # REQUEST_MESSAGE / capabilities
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = c.wait_for("AUTOPILOT_VERSION", 2.0)
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
