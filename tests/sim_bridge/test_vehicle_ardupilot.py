"""The ArduPilot (Copter) flavour over real UDP: mode numbers, GUID_OPTIONS thrust semantics, GUID_TIMEOUT, LAND."""

from __future__ import annotations

import struct
import time

import pytest

from tests.sim_bridge.helpers import (
    Client,
    LockstepDriver,
    M,
    altitude_up,
    climb_rate_up,
    listed_param_names,
    running_vehicle,
)

AP_PARAMS = (("GUID_TIMEOUT", 0.5), ("LAND_SPEED", 150))


@pytest.fixture
def ardupilot():
    yield from running_vehicle("ardupilot", AP_PARAMS)


def _set_param(c: Client, name: str, value: float, ptype=M.MAV_PARAM_TYPE_INT32):
    c.conn.mav.param_set_send(1, 1, name.encode(), value, ptype)
    return c.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == name)


def test_ardupilot_modes_climb_rate_and_thrust_semantics_timeout_land(ardupilot):
    vehicle, c = ardupilot
    drv = LockstepDriver(c)
    drv.step(lambda t: None)
    # ArduPilot streams only HEARTBEAT until asked (every MAV1_* rate is 0): a client asks for what it reads
    assert c.set_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50) == M.MAV_RESULT_ACCEPTED
    hb = c.seen.heartbeat
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == 0 and c.mode_name(hb) == "STABILIZE"
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    # GUIDED_NOGPS = 20 needs no prior stream on ArduPilot; refused modes answer FAILED
    assert c.set_mode(20) == M.MAV_RESULT_ACCEPTED
    assert c.set_mode(4) == M.MAV_RESULT_FAILED  # GUIDED needs a position estimate: not emulated
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    hb = c.heartbeat_now()
    assert hb.custom_mode == 20 and c.mode_name(hb) == "GUIDED_NOGPS"
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED

    # GUID_OPTIONS = 0 (ArduPilot's default): thrust is a climb-rate demand, 0.5 = hold
    opts = _set_param(c, "GUID_OPTIONS", 0.0)
    assert opts.param_type == M.MAV_PARAM_TYPE_INT32 and opts.param_value == 0.0  # C-cast encoding
    drv.run_until(1.0, lambda t: (0.0, 0.5))
    assert altitude_up(c) == pytest.approx(0.0, abs=1e-6), "0.5 on the ground: stays landed"
    # 0.8 -> (0.8 - 0.5) * 2 * WPNAV_SPEED_UP (2.5 m/s) = 1.5 m/s up
    drv.run_until(3.5, lambda t: (0.0, 0.8))
    assert climb_rate_up(c) == pytest.approx(1.5, abs=0.15)
    drv.run_until(5.0, lambda t: (0.0, 0.5))
    assert abs(climb_rate_up(c)) < 0.1, "0.5 holds the altitude"
    # 0.3 -> (0.5 - 0.3) * 2 * -WPNAV_SPEED_DN (1.5 m/s) = -0.6 m/s
    drv.run_until(6.5, lambda t: (0.0, 0.3))
    assert climb_rate_up(c) == pytest.approx(-0.6, abs=0.1)

    # GUID_OPTIONS bit 3: thrust is thrust, through the airframe's TRUE hover thrust (0.367 on the SITL quad, while
    # MOT_THST_HOVER says 0.39): 0.44 accelerates up at ~2 m/s^2
    opts = _set_param(c, "GUID_OPTIONS", 8.0)
    assert opts.param_value == 8.0
    t0 = drv.T_ms / 1000
    v0 = climb_rate_up(c)
    drv.run_until(t0 + 1.0, lambda t: (0.0, 0.44))
    assert climb_rate_up(c) - v0 > 1.5, "thrust-as-thrust: no climb-rate limit"
    alt_before_silence = altitude_up(c)
    assert alt_before_silence > 1.0

    # silence: drop to real time, GUID_TIMEOUT (0.5 s) -> level, climb rate 0; the mode stays GUIDED_NOGPS
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not any("setpoint timeout" in t for t in c.seen.texts):
        c.recv(0.05)
    assert any("Guided: setpoint timeout" in t for t in c.seen.texts), c.seen.texts
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        c.recv(0.05)
    assert abs(climb_rate_up(c)) < 0.15
    assert abs(c.seen.attitude.pitch) < 0.02
    assert c.seen.heartbeat.custom_mode == 20
    assert c.seen.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED

    # LAND = 9: descend at LAND_SPEED (1.5 m/s here), disarm on landing
    assert c.set_mode(9) == M.MAV_RESULT_ACCEPTED
    deadline = time.monotonic() + 8.0
    while time.monotonic() < deadline and c.seen.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
        c.recv(0.05)
    assert not c.seen.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert c.seen.heartbeat.custom_mode == 9
    assert altitude_up(c) == pytest.approx(0.0, abs=0.01)
    assert any("Disarmed by landing" in t for t in c.seen.texts)


def test_ardupilot_force_values_params_and_arming_rules(ardupilot):
    vehicle, c = ardupilot
    drv = LockstepDriver(c)
    drv.step(lambda t: None)
    # each flavour exposes its own parameter names
    names = listed_param_names(c, vehicle)
    assert {"MOT_THST_HOVER", "GUID_TIMEOUT", "GUID_OPTIONS"} <= names
    assert not names & {"MPC_THR_HOVER", "COM_OF_LOSS_T", "COM_OBL_RC_ACT"}
    assert c.seen.params["LAND_SPEED"].param_type == M.MAV_PARAM_TYPE_INT16
    assert c.seen.params["LAND_SPEED"].param_value == 150.0  # C-cast
    assert c.seen.params["MOT_THST_HOVER"].param_value == pytest.approx(0.39)  # copter.parm, not the true 0.367

    # LAND is not armable, not even forced (a mandatory check)
    assert c.set_mode(9) == M.MAV_RESULT_ACCEPTED
    assert c.arm() == M.MAV_RESULT_FAILED
    assert c.arm(force=2989) == M.MAV_RESULT_FAILED
    assert c.set_mode(2) == M.MAV_RESULT_ACCEPTED  # ALT_HOLD
    # battery critical: pre-arm check refused, 2989 skips it
    vehicle.autopilot.battery_critical = True  # (the battery model would take minutes to get there)
    vehicle.sim.battery.charge_c = 0.0
    drv.step(lambda t: None)
    assert c.arm() == M.MAV_RESULT_FAILED
    assert c.arm(force=2989) == M.MAV_RESULT_ACCEPTED
    assert c.heartbeat_now().system_status == M.MAV_STATE_CRITICAL
    # ALT_HOLD with climb rate 0: it does not take off; disarm on the ground is fine
    assert c.arm(False) == M.MAV_RESULT_ACCEPTED
    # PARAM_SET of a non-integer value into an integer parameter: AP_Param::set_float (libraries/AP_Param/
    # AP_Param.cpp) adds 0.01 and truncates, so 2.5 is stored as 2 and echoed C-cast
    pv = _set_param(c, "GUID_OPTIONS", 2.5)
    assert pv.param_value == 2.0
    assert struct.pack("<f", pv.param_value) == struct.pack("<f", 2.0)
    _set_param(c, "GUID_OPTIONS", 0)
