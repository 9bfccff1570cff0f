"""ArduPilot GUIDED_NOGPS attitude handling (``sim_bridge/ap_attitude.py``, ``sim_bridge/setpoints.py``,
``Autopilot._ardupilot_attitude``), each pinned to the ArduPilot function that does it."""

from __future__ import annotations

import math

import pytest

from interfaces.frames import quat_from_euler
from sim_bridge.ap_attitude import AttitudeTargetShaper, angle_boost, sqrt_controller
from sim_bridge.config import SimConfig, VehicleConfig
from sim_bridge.setpoints import decode_attitude_target
from sim_bridge.vehicle_model import VehicleModel

ACCEL_P_MAX = math.radians(1100.0)  # ATC_ACCEL_P_MAX default 110000 cdeg/s^2 (AC_ATTITUDE_CONTROL_ACCEL_RP_MAX_DEFAULT)


def _att(theta, thrust, rate=None):
    """Attitude + thrust (type_mask 7), or attitude + all body rates (type_mask 0) with ``rate`` as pitch rate."""
    if rate is None:
        return decode_attitude_target(0, 7, quat_from_euler(0.0, theta, 0.0), 0, 0, 0, thrust, "ardupilot")
    return decode_attitude_target(0, 0, quat_from_euler(0.0, theta, 0.0), 0, rate, 0, thrust, "ardupilot")


def _rates(rate, thrust):
    return decode_attitude_target(0, 128, (1, 0, 0, 0), 0.0, rate, 0.0, thrust, "ardupilot")


def _sim(params=(), z=10.0) -> VehicleModel:
    return VehicleModel(VehicleConfig(autopilot="ardupilot", params=(("GUID_OPTIONS", 8), *params),
                                    sim=SimConfig(initial_state=(0, 0, z, 0, 0, 0), start_in_offboard=True)))


def _run(v: VehicleModel, seconds: float, sp=None, every: int = 4) -> None:
    for k in range(round(seconds / v.dt)):
        if sp is not None and k % every == 0:
            v.autopilot.on_setpoint(v.t, sp)
        v.step()


def test_sqrt_controller_is_ap_maths():
    """AP_Math/control.cpp sqrt_controller: linear inside second_ord_lim / p^2, square root outside, clipped so it
    does not overshoot the error in one step."""
    p, lim = 4.5, 0.5 * ACCEL_P_MAX
    assert sqrt_controller(0.1, p, lim, 0.001) == pytest.approx(0.45)
    big = 1.0
    assert sqrt_controller(big, p, lim, 0.001) == pytest.approx(math.sqrt(2 * lim * (big - lim / p**2 / 2)))
    assert sqrt_controller(-big, p, lim, 0.001) == pytest.approx(-math.sqrt(2 * lim * (big - lim / p**2 / 2)))
    assert sqrt_controller(0.001, p, lim, 0.1) == pytest.approx(0.0045)
    assert sqrt_controller(0.001, 100.0, 0.0, 0.1) == pytest.approx(0.01)  # |error| / dt


def test_body_rates_are_integrated_into_an_acceleration_limited_target():
    """AC_AttitudeControl.cpp input_rate_bf_roll_pitch_yaw_rads: the target rate slews at ATC_ACCEL_P_MAX
    (input_shaping_ang_vel, ACRO_RP_RATE_TC 0) and update_attitude_target integrates it into the attitude target."""
    s = AttitudeTargetShaper()
    dt = 0.001
    for _ in range(20):
        s.rates(1.0, dt)
    assert s.omega_t == pytest.approx(20 * dt * ACCEL_P_MAX)  # still slewing (1 rad/s takes 52 ms)
    for _ in range(1000):
        s.rates(1.0, dt)
    assert s.omega_t == pytest.approx(1.0)
    assert s.theta_t == pytest.approx(1.02 - 1.0 / (2 * ACCEL_P_MAX), abs=2e-3)
    slow = AttitudeTargetShaper()
    slow.configure(30000.0, 0.15, 4.5, 0.0, True)  # ATC_ACCEL_P_MAX 30000 "VerySlow"
    for _ in range(20):
        slow.rates(1.0, dt)
    assert slow.omega_t == pytest.approx(20 * dt * math.radians(300.0))


def test_guided_rates_only_hold_the_integrated_attitude():
    """ModeGuided::angle_control_run: attitude ignored -> input_rate_bf_roll_pitch_yaw_rads; when the rate goes
    back to 0 the vehicle holds the attitude the rates reached (it is a target, not a rate demand)."""
    v = _sim()
    _run(v, 0.4, _rates(0.5, 0.367 / math.cos(0.1)))
    _run(v, 1.5, _rates(0.0, 0.367 / math.cos(0.2)))
    assert v.autopilot.att.theta_t == pytest.approx(0.2, abs=0.01)
    assert v.airframe.th == pytest.approx(0.2, abs=0.01), "the attitude is held at the integral"
    assert abs(v.airframe.thd) < 0.01


def test_attitude_with_rates_dead_reckons_the_stored_setpoint():
    """input_quaternion(attitude_desired_quat&, ang_vel_body): the rates are feed-forward, and the caller's stored
    quaternion (guided_angle_state.attitude_quat, passed by reference) advances by rate x dt every loop until the
    next SET_ATTITUDE_TARGET replaces it."""
    v = _sim()
    _run(v, 1.0, _att(0.1, 0.367 / math.cos(0.1)))
    v.autopilot.on_setpoint(v.t, _att(0.1, 0.367, rate=0.2))
    _run(v, 0.5)  # no new setpoint (GUID_TIMEOUT is 3 s)
    assert v.airframe.th == pytest.approx(0.2, abs=0.02)
    _run(v, 0.5)  # still none: the stored setpoint keeps advancing at 0.2 rad/s and the attitude follows it
    assert v.airframe.th == pytest.approx(0.3, abs=0.01)
    # type_mask 7 (rates ignored): no feed-forward, the attitude stays
    w = _sim()
    _run(w, 1.0, _att(0.1, 0.367 / math.cos(0.1)))
    w.autopilot.on_setpoint(w.t, _att(0.1, 0.367))
    _run(w, 0.5)
    assert w.airframe.th == pytest.approx(0.1, abs=0.005)


def test_attitude_steps_are_shaped_by_input_tc():
    """input_shaping_angle: a step of the desired attitude is approached with ATC_INPUT_TC (0.15 s) and
    ATC_ACCEL_P_MAX, not at once."""
    s = AttitudeTargetShaper()
    for _ in range(100):
        s.quaternion(0.2, 0.0, 0.001)
    assert 0.05 < s.theta_t < 0.17  # after 0.1 s
    for _ in range(900):
        s.quaternion(0.2, 0.0, 0.001)
    assert s.theta_t == pytest.approx(0.2, abs=1e-3)
    off = AttitudeTargetShaper()
    off.configure(110000.0, 0.15, 4.5, 0.0, False)  # ATC_RATE_FF_ENAB 0: the target is the input
    off.quaternion(0.2, 0.0, 0.001)
    assert off.theta_t == 0.2


def test_type_mask_rules_of_handle_message_set_attitude_target():
    """GCS_MAVLink_Copter.cpp handle_message_set_attitude_target: partial body rates are ill-defined
    (mode_guided.init), with or without an attitude; attitude and all rates ignored is the zero quaternion, i.e.
    zero body rates; THRUST_BODY_SET is not looked at. PX4's reading is unchanged."""
    q = quat_from_euler(0.0, 0.1, 0.0)
    assert decode_attitude_target(0, 1, q, 0, 0, 0, 0.5, "ardupilot") == "type_mask"
    assert decode_attitude_target(0, 6, q, 0, 0, 0, 0.5, "ardupilot") == "type_mask"
    assert decode_attitude_target(0, 1, q, 0, 0, 0, 0.5).kind == "attitude"  # PX4
    zero = decode_attitude_target(0, 128 | 7, q, 9.0, 9.0, 9.0, 0.5, "ardupilot")
    assert zero.kind == "rates" and zero.pitch_rate_sp == 0.0
    assert decode_attitude_target(0, 128 | 7, q, 0, 0, 0, 0.5) == "type_mask"  # PX4
    with_rates = decode_attitude_target(0, 0, q, 0.0, 0.3, 0.0, 0.5, "ardupilot")
    assert with_rates.kind == "attitude" and with_rates.rate_ff == 0.3
    assert decode_attitude_target(0, 7 | 32, q, 0, 0, 0, 0.5, "ardupilot").kind == "attitude"
    assert decode_attitude_target(0, 7 | 32, q, 0, 0, 0, 0.5) == "thrust_body"  # PX4


def test_angle_boost_on_set_attitude_target_thrust():
    """AC_AttitudeControl_Multi::get_throttle_boosted via set_throttle_out(thrust, true, ...) in
    ModeGuided::angle_control_run: thrust / cos(target tilt) with ATC_ANGLE_BOOST = 1 (the default)."""
    assert angle_boost(0.4, 0.3, 0.3) == pytest.approx(0.4 / math.cos(0.3))
    assert angle_boost(0.4, 1.6, 1.6) == 0.0  # inverted_factor: past ~84 deg of tilt the boost goes to zero
    theta = 0.3
    v = _sim()
    _run(v, 1.0, _att(theta, 0.367))  # the true hover thrust, tilted (the boost leads the tilt: a small climb)
    zd1 = v.airframe.zd
    _run(v, 2.0, _att(theta, 0.367))
    assert abs(v.airframe.zd - zd1) < 0.02, "once tilted, the boosted thrust carries the weight exactly"
    assert v.thrust_cmd == pytest.approx(0.367 / math.cos(theta), rel=1e-3)
    off = _sim((("ATC_ANGLE_BOOST", 0),))
    _run(off, 1.0, _att(theta, 0.367))
    zd1 = off.airframe.zd
    _run(off, 2.0, _att(theta, 0.367))
    accel = (off.airframe.zd - zd1) / 2.0
    assert accel == pytest.approx(9.81 * (math.cos(theta) - 1.0), rel=0.05), "without it the vehicle sinks"


def test_saturating_pitch_demand_keeps_the_collective():
    """AP_MotorsMatrix::output_armed_stabilizing: a roll/pitch demand that does not fit between the motor limits is
    scaled down (rpy_scale) around the throttle, which is kept; one motor clipping on its own would raise the
    collective with the torque (the SITL quad's thrust-to-weight 2.7 leaves 36 % of headroom on one motor pair)."""
    v = _sim()
    _run(v, 0.5, _att(0.0, 0.367))
    sp = _att(0.3, 0.367 * math.cos(0.3))  # the boost gives back 0.367 at the target tilt
    peak = 0.0
    for k in range(1000):
        if k % 4 == 0:
            v.autopilot.on_setpoint(v.t, sp)
        v.step()
        peak = max(peak, abs(v.airframe.zd))
    assert v.airframe.clip_count == 0, "the torque was scaled before any motor pair hit its limit"
    assert v.airframe.th == pytest.approx(0.3, abs=0.01)
    # what is left is the boost leading the tilt (1/cos of the target, 0.37 m/s); one motor pair clipping on its own
    # adds 1.7 m/s
    assert peak < 0.5, "the collective did not jump with the torque"
