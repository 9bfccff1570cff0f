"""The emulated autopilot without I/O (``VehicleModel``): mode rules, failsafe actions, auto-disarm, thrust semantics,
sensor realism. Time is the simulated clock; setpoints are fed as the MAVLink side would after decoding."""

from __future__ import annotations

import math

import pytest

from interfaces.frames import quat_from_euler
from interfaces.mavlink import mavlink as M
from sim_bridge.config import SimConfig, VehicleConfig
from sim_bridge.sensors import SensorParams
from sim_bridge.setpoints import decode_attitude_target
from sim_bridge.vehicle_model import VehicleModel


def sp(theta: float = 0.0, thrust: float = 0.5):
    return decode_attitude_target(0, 7, quat_from_euler(0.0, theta, 0.0), 0.0, 0.0, 0.0, thrust)


def run(v: VehicleModel, seconds: float, setpoint=None, every: int = 4) -> None:
    ap = v.autopilot
    for k in range(round(seconds / v.dt)):
        if setpoint is not None and k % every == 0:
            ap.on_setpoint(v.t, setpoint)
        v.step()


def cfg(autopilot="px4", params=(), **kw) -> VehicleConfig:
    return VehicleConfig(autopilot=autopilot, params=params, **kw)


def in_air(autopilot="px4", params=(), z=5.0, **kw) -> VehicleModel:
    return VehicleModel(
        cfg(autopilot, params, sim=SimConfig(initial_state=(0, 0, z, 0, 0, 0), start_in_offboard=True), **kw)
    )


def test_px4_mode_changes_follow_user_mode_intention():
    """Commander.cpp DO_SET_MODE -> UserModeIntention::change: any mode while disarmed (also OFFBOARD without a
    setpoint: the real SIH SITL's transcript says ACCEPTED); armed, OFFBOARD must be able to run, i.e. an
    offboard_control_mode younger than COM_OF_LOSS_T (OffboardChecks::checkAndReport): no minimum streaming time.
    Arming in OFFBOARD needs the signal too (a mode requirement). (This vehicle used to require 1 s of stream.)"""
    v = VehicleModel(cfg())
    ap = v.autopilot
    assert ap.command_mode(v.t, "OFFBOARD", 1) == M.MAV_RESULT_ACCEPTED  # disarmed, no setpoint ever
    assert ap.command_arm(v.t, True, 0.0, True) == M.MAV_RESULT_TEMPORARILY_REJECTED
    run(v, 0.02, sp())
    assert ap.command_arm(v.t, True, 0.0, True) == M.MAV_RESULT_ACCEPTED
    assert ap.command_mode(v.t, "HOLD", 1) == M.MAV_RESULT_ACCEPTED
    run(v, 1.2)  # armed in HOLD, no setpoint for longer than COM_OF_LOSS_T (1 s)
    assert ap.command_mode(v.t, "OFFBOARD", 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    run(v, 0.02, sp())
    assert ap.command_mode(v.t, "OFFBOARD", 1) == M.MAV_RESULT_ACCEPTED
    assert ap.mode.key == "OFFBOARD"


@pytest.mark.parametrize(
    ("action", "mode", "armed"), [(4, "LAND", True), (5, "HOLD", True), (7, None, False), (0, "LAND", True)]
)
def test_px4_offboard_loss_actions(action, mode, armed):
    v = in_air(params=(("COM_OBL_RC_ACT", action), ("COM_OF_LOSS_T", 0.3)))
    ap = v.autopilot
    run(v, 0.5, sp(0.0, 0.5))
    assert ap.mode.key == "OFFBOARD" and ap.failsafe is None
    run(v, 0.5)  # silence
    assert ap.failsafe == "offboard signal lost"
    assert ap.armed is armed
    if mode:
        assert ap.mode.key == mode
    assert any("Failsafe" in text for _, text in ap.events)
    if mode == "HOLD":
        run(v, 3.0)
        assert abs(v.airframe.zd) < 0.1 and v.airframe.z > 4.0
    # a new stream does not return to OFFBOARD by itself (disarm actions leave the mode as it was)
    run(v, 1.5, sp(0.0, 0.5))
    assert ap.mode.key == (mode or "OFFBOARD")


def test_px4_land_descends_levels_and_disarms():
    v = in_air(params=(("MPC_LAND_SPEED", 1.0), ("COM_DISARM_LAND", 1.0)), z=3.0)
    ap = v.autopilot
    run(v, 0.3, sp(0.1, 0.52))
    assert ap.command_mode(v.t, "LAND", 1) == M.MAV_RESULT_ACCEPTED
    run(v, 2.0)
    # SIH's drag (1 N/(m/s)) costs the climb-rate loop ~0.1 m/s until its integral catches up
    assert v.airframe.zd == pytest.approx(-1.0, abs=0.15)
    assert abs(v.airframe.th) < 0.01
    assert ap.landed_state() == M.MAV_LANDED_STATE_LANDING
    run(v, 5.0)  # touchdown ~4.3 s, PX4's land detector (3 x 1/3 s) then COM_DISARM_LAND 1 s
    assert v.airframe.on_ground and ap.landed and not ap.armed
    assert ap.landed_state() == M.MAV_LANDED_STATE_ON_GROUND
    texts = [t for _, t in ap.events]
    assert "Landing detected" in texts and "Disarmed by auto disarm on land" in texts
    assert v.airframe.max_impact_speed_m_s < 1.2


def test_px4_preflight_auto_disarm():
    """Commander::handleAutoDisarm: not taken off since arming -> disarm after COM_SPOOLUP_TIME (1 s) +
    COM_DISARM_PRFLT."""
    v = VehicleModel(cfg(params=(("COM_DISARM_PRFLT", 2.0),)))
    ap = v.autopilot
    assert ap.command_arm(v.t, True, 0.0, True) == M.MAV_RESULT_ACCEPTED
    run(v, 2.9)
    assert ap.armed
    run(v, 0.2)
    assert not ap.armed and ap.counters["auto_disarms"] == 1


def test_ardupilot_setpoints_outside_guided_are_ignored_and_timeout_levels():
    v = VehicleModel(cfg("ardupilot", params=(("GUID_OPTIONS", 8), ("GUID_TIMEOUT", 0.5))))
    ap = v.autopilot
    run(v, 0.2, sp(0.0, 0.9))
    assert ap.setpoint is None, "not in a guided mode"
    assert ap.command_mode(v.t, "GUIDED_NOGPS", 1) == M.MAV_RESULT_ACCEPTED
    assert ap.command_arm(v.t, True, 0.0, True) == M.MAV_RESULT_ACCEPTED
    run(v, 1.0, sp(0.05, 0.44))  # the SITL quad hovers at 0.367: 0.44 is 1.2 g
    assert v.airframe.z > 0.1 and v.airframe.th > 0.03
    run(v, 3.0)
    assert ap.mode.key == "GUIDED_NOGPS" and ap.armed
    assert abs(v.airframe.zd) < 0.1 and abs(v.airframe.th) < 0.01
    assert any("setpoint timeout" in t for _, t in ap.events)
    run(v, 0.3, sp(0.0, 0.44))  # the next setpoint resumes control
    assert v.airframe.zd > 0.2


def test_ardupilot_invalid_setpoint_keeps_the_previous_one_until_the_timeout():
    """GCS_MAVLink_Copter.cpp handle_message_set_attitude_target answers an ill-defined setpoint with
    copter.mode_guided.init(true), which only switches ModeGuided's submode (mode_guided.cpp velaccel_control_start);
    GUIDED_NOGPS's run() (mode_guided_nogps.cpp) keeps flying guided_angle_state: the previous setpoint, not
    refreshed, until GUID_TIMEOUT after it. (This vehicle used to level at once.)"""
    v = in_air("ardupilot", params=(("GUID_OPTIONS", 8), ("GUID_TIMEOUT", 1.0)))
    ap = v.autopilot
    run(v, 1.0, sp(0.1, 0.37))
    assert v.airframe.th == pytest.approx(0.1, abs=0.01)
    for _ in range(10):
        ap.on_setpoint_rejected(v.t, "quaternion")
        run(v, 0.05)
    assert v.airframe.th == pytest.approx(0.1, abs=0.01), "still the previous setpoint"
    run(v, 1.0)
    assert abs(v.airframe.th) < 0.01, "levelled after GUID_TIMEOUT"
    assert any("setpoint timeout" in t for _, t in ap.events)


def test_ardupilot_disarm_delay_on_the_ground():
    v = VehicleModel(cfg("ardupilot", params=(("DISARM_DELAY", 2),)))
    ap = v.autopilot
    ap.command_mode(v.t, "ALT_HOLD", 1)
    assert ap.command_arm(v.t, True, 0.0, True) == M.MAV_RESULT_ACCEPTED
    run(v, 2.1)
    assert not ap.armed


def test_hover_thrust_mismatch():
    """True hover 0.6 vs the autopilot's belief 0.5: its own climb-rate loop absorbs it, thrust 0.5 sinks."""
    c = cfg(
        "ardupilot",
        params=(("MOT_THST_HOVER", 0.5), ("GUID_OPTIONS", 8)),
        airframe=VehicleConfig().airframe.__class__(hover_thrust=0.6),
        sim=SimConfig(initial_state=(0, 0, 20, 0, 0, 0), start_in_offboard=True),
    )
    v = VehicleModel(c)
    run(v, 1.0, sp(0.0, 0.5))
    assert v.airframe.zd < -1.0, "0.5 is below the true hover thrust"
    v.autopilot.command_mode(v.t, "ALT_HOLD", 1)
    run(v, 6.0)
    assert abs(v.airframe.zd) < 0.1


def test_rates_setpoint_and_pitch_bias():
    v = in_air(sensors=SensorParams(attitude_bias_rad=0.02))
    ap = v.autopilot
    run(v, 1.5, sp(0.0, 0.5))
    # the autopilot levels its *estimate*: the true pitch is -bias
    assert v.airframe.th == pytest.approx(-0.02, abs=0.002)
    assert v.est[1] == pytest.approx(0.0, abs=0.002)
    rates = decode_attitude_target(0, 128, (1, 0, 0, 0), 0.0, 0.2, 0.0, 0.5)
    th0 = v.airframe.th
    run(v, 0.5, rates)
    assert v.airframe.th - th0 == pytest.approx(0.1, abs=0.02)
    assert ap.counters["roll_yaw_ignored"] == 0
    rolled = decode_attitude_target(0, 7, quat_from_euler(0.2, 0.0, 0.3), 0.0, 0.0, 0.0, 0.5)
    run(v, 0.1, rolled)
    assert ap.counters["roll_yaw_ignored"] > 0, "roll and yaw are recorded, not flown"


def test_telemetry_latency_and_noise_are_seeded():
    params = SensorParams(telemetry_latency_s=0.05, attitude_noise_rad=0.01, seed=3)
    a = in_air(sensors=params)
    b = in_air(sensors=params)
    run(a, 0.3, sp(0.1, 0.52))
    run(b, 0.3, sp(0.1, 0.52))
    assert a.telemetry_view().pitch == b.telemetry_view().pitch
    # the view lags: compare with the estimate 50 steps ago by re-running to that time
    c = in_air(sensors=params)
    run(c, 0.25, sp(0.1, 0.52))
    assert a.telemetry_view().pitch == c.est[1]


def test_battery_drains_with_thrust():
    v = in_air()
    b = v.battery
    r0 = b.remaining
    run(v, 2.0, sp(0.0, 0.5))
    assert b.current_a == pytest.approx(10.5, rel=0.05)
    assert r0 - b.remaining == pytest.approx(2.0 * 10.5 / (5000 * 3.6), rel=0.1)
    assert 16.0 < b.voltage_v < 16.8
    assert math.isfinite(b.consumed_mah) and b.consumed_mah > 0
