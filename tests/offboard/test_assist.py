"""The augmentation that makes the paper's laws fly a real quad (offboard/assist.py): the take-off controller on the
planar model, the hover settle, the along-line disturbance observer, and how the command pipeline applies them
per autopilot (ArduCopter's angle boost and attitude + rate feed-forward, issue 10)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from controllers.types import PlanarState, Reference
from offboard.assist import (
    AlongLineDisturbance,
    AssistConfig,
    AttitudeAlignment,
    CommandedRateObserver,
    HoverSettle,
    TakeoffLaw,
    TakeoffParams,
)
from offboard.command_pipeline import CommandPipeline, torque_setpoint_mode
from offboard.config import OffboardConfig, config_from_dict
from offboard.estimator import PlanarEstimate
from offboard.setpoint import TYPE_MASK_ATTITUDE_RATES_THRUST, TYPE_MASK_RATES_THRUST

G = 9.81


def _state(x=0.0, xdot=0.0, z=1.0, zdot=0.0, theta=0.0, thetadot=0.0) -> PlanarState:
    return PlanarState(x, xdot, z, zdot, theta, thetadot)


def test_takeoff_law_flies_the_planar_model_to_its_reference():
    """Closed loop on the paper's model (m xdd = -u1 sin th, m zdd = u1 cos th - m g) with an ideal attitude loop:
    from the ground at the origin to (-2, 1), no overshoot beyond 5 cm, at rest within 8 s."""
    law, p = TakeoffLaw(), TakeoffParams(AssistConfig(), m=1.0, g=G)
    x = xd = z = zd = 0.0
    dt, peak_tilt, min_x = 0.004, 0.0, 0.0
    ref = Reference.setpoint(-2.0, 1.0)
    for _ in range(int(8.0 / dt)):
        cmd = law.compute(0.0, _state(x, xd, z, zd), ref, p)
        peak_tilt = max(peak_tilt, abs(cmd.theta_d))
        xdd = -cmd.u1 * math.sin(cmd.theta_d)
        zdd = cmd.u1 * math.cos(cmd.theta_d) - G
        xd, zd = xd + xdd * dt, zd + zdd * dt
        x, z = x + xd * dt, z + zd * dt
        min_x = min(min_x, x)
    assert abs(x + 2.0) < 0.01 and abs(z - 1.0) < 0.01 and abs(xd) < 0.01 and abs(zd) < 0.01
    assert min_x > -2.05 and peak_tilt <= math.radians(15.0) + 1e-12


def test_takeoff_law_holds_the_vertical_force_when_the_pitch_is_limited():
    law, p = TakeoffLaw(), TakeoffParams(AssistConfig(tilt_max_deg=10.0), m=1.5, g=G)
    cmd = law.compute(0.0, _state(x=-5.0), Reference.setpoint(5.0, 1.0), p)  # far: the pitch limit acts
    assert cmd.theta_d == pytest.approx(-math.radians(10.0))
    assert cmd.u1 * math.cos(cmd.theta_d) == pytest.approx(1.5 * G)  # the hover force is kept
    # never a command for free fall, however far above the reference
    assert law.compute(0.0, _state(z=50.0), Reference.setpoint(0.0, 1.0), p).u1 >= 0.3 * 1.5 * G - 1e-9


def test_hover_settle_waits_for_the_estimates_to_stop_drifting():
    s = HoverSettle(AssistConfig(settle_min_s=3.0, settle_window_s=2.0, settle_hover_tolerance=0.005,
                                 settle_max_s=20.0))
    t, dt = 0.0, 0.02
    hover = 0.39
    done = False
    while not done and t < 30:
        hover += (0.367 - hover) * dt / 2.0  # the estimate converging with tau = 2 s
        done, converged = s.update(t, True, hover)
        t += dt
    # 0.5 % of 0.367 over 2 s: reached when the remaining error decays slower than that
    assert done and converged and 5.0 < t < 9.0 and abs(hover - 0.367) < 0.002
    s2 = HoverSettle(AssistConfig(settle_max_s=10.0))
    drift = [s2.update(k * 0.1, True, 0.5 + 0.003 * k * 0.1) for k in range(101)]  # 0.6 % per 2 s
    assert drift[-1] == (True, False) and not any(done for done, _ in drift[:-1])  # on at settle_max_s
    s3 = HoverSettle(AssistConfig())
    assert all(not s3.update(k * 0.1, k % 20 != 0, 0.5)[0] for k in range(400))  # leaving the start restarts it


def test_disturbance_observer_finds_a_pitch_bias_and_its_offset_cancels_it():
    """Real ArduCopter SITL: a ~0.2 deg attitude-estimate bias left NS 0.1 m short of every set-point. A vehicle
    whose true pitch is the measured one plus a bias accelerates at -g tan(theta + bias); the observer estimates
    that as d and its offset is -bias."""
    bias = math.radians(0.2)
    dob = AlongLineDisturbance(0.7, G, 1.0)
    xdot, dt = 0.0, 0.004
    for _ in range(int(15.0 / dt)):
        theta_meas = -math.atan(1.0 * (0.0 - xdot) / G)  # a speed loop holding the vehicle near rest
        xdot += -G * math.tan(theta_meas + bias) * dt
        dob.update(dt, xdot, 0.0, theta_meas, airborne=True)
    assert abs(xdot) < 0.1  # near rest: the regime in which the constant is learned
    assert dob.d == pytest.approx(-G * math.tan(bias), rel=0.02)
    assert dob.pitch_offset == pytest.approx(-bias, rel=0.02)


def test_disturbance_observer_separates_a_bias_from_a_linear_drag():
    """PX4 SIH: SIH_KDV = 1 N/(m/s) on a 1 kg quad, plus an EKF pitch bias. Flying back and forth at +-0.5 m/s the
    observer finds both (d0 ~ -g tan(bias), k ~ 1/s), so at rest it compensates only the bias and in motion the drag
    at the current speed (no lag to carry past a set-point)."""
    bias, kdv = math.radians(0.5), 1.0
    dob = AlongLineDisturbance(0.7, G, 1.0)
    x, xdot, dt = 0.0, 0.0, 0.004
    profile = (0.5, 0.0, -0.5, 0.0)  # 8 s each: the drag is learned in motion, the constant at rest
    for k in range(int(128.0 / dt)):
        target = profile[int(k * dt / 8.0) % 4]
        theta = -math.atan(1.0 * (target - xdot) / G)  # a speed loop on the measured pitch
        xdot += (-G * math.tan(theta + bias) - kdv * xdot) * dt
        x += xdot * dt
        dob.update(dt, xdot, 0.0, theta, airborne=True)
    assert dob.k == pytest.approx(kdv, rel=0.15)
    assert dob.d0 == pytest.approx(-G * math.tan(bias), abs=0.02)


def test_disturbance_offset_rate_is_the_derivative_of_the_offset_along_a_flight():
    """With the drag learned, the offset atan(d/g) changes as the speed does; its rate, computed from the current
    pitch (no difference, no lag), matches the finite difference of the offset along an accelerating flight."""
    kdv = 1.0
    dob = AlongLineDisturbance(1.2, G, 1.0)
    dob.k = kdv
    xdot, dt, offsets, rates = 0.2, 0.004, [], []
    for k in range(500):
        theta = math.radians(-3.0 + 2.0 * math.sin(k * dt))  # accelerating, then braking
        xdot += (-G * math.tan(theta) - kdv * xdot) * dt
        dob.update(dt, xdot, 0.0, theta, airborne=True)
        offsets.append(dob.pitch_offset)
        rates.append(dob.pitch_offset_rate)
    diffs = [(b - a) / dt for a, b in zip(offsets, offsets[1:], strict=False)]
    assert max(abs(r) for r in rates) > 0.02  # a rate the law would otherwise have to fly with its own torque
    for r, fd in zip(rates[1:], diffs, strict=True):
        assert r == pytest.approx(fd, abs=2e-3)


def test_disturbance_observer_learns_nothing_on_the_ground_or_in_hard_manoeuvres():
    dob = AlongLineDisturbance(0.7, G, 1.0)
    for k in range(2000):
        dob.update(0.004, 0.3 * k * 0.004, 0.0, 0.0, airborne=False)  # pushed along the ground
    assert dob.d0 == 0.0 and dob.k == 0.0 and dob.d == 0.0
    for k in range(2000):  # 20 deg of pitch: |xdd_model| 3.6 m/s^2, above learn_max_accel
        dob.update(0.004, -3.6 * k * 0.004 + 0.5, 0.0, math.radians(20), airborne=True)
    assert dob.d0 == 0.0 and dob.k == 0.0
    big = AlongLineDisturbance(0.7, G, 0.2)
    for _ in range(5000):  # held at rest while tilted 5 deg: 0.86 m/s^2 of "disturbance"
        big.update(0.004, 0.0, 0.0, math.radians(-5.0), airborne=True)
    assert big.d0 == pytest.approx(-0.2)  # bounded by max_m_s2


def _estimate(theta=0.0, z=1.0) -> PlanarEstimate:
    return PlanarEstimate(state=_state(z=z, theta=theta), y_lat=0.0, y_lat_dot=0.0, roll=0.0, yaw=0.0,
                          t_sample_s=0.0, t_tracked_s=0.0, predicted_s=0.0)


def _pipeline(flavour="ardupilot", angle_boost=False, **cfg):
    base = OffboardConfig(controller=cfg.pop("controller", "ns"))
    return CommandPipeline(dataclasses.replace(base, **cfg), 0.4, flavour=flavour, angle_boost=angle_boost)


def test_torque_laws_reach_each_autopilot_through_its_own_interface():
    assert torque_setpoint_mode("auto", "px4") == "rates"
    assert torque_setpoint_mode("auto", "ardupilot") == "attitude_rates"
    assert torque_setpoint_mode("attitude", "ardupilot") == "attitude"
    est = _estimate()
    ref = Reference.setpoint(1.0, 1.0)
    ap = _pipeline("ardupilot").step(0.0, 0.004, est, ref)
    assert ap.setpoint.type_mask == TYPE_MASK_ATTITUDE_RATES_THRUST  # attitude with the pitch rate fed forward
    assert ap.setpoint.body_rates_frd[1] != 0.0 and ap.setpoint.body_rates_frd[2] == 0.0
    px4 = _pipeline("px4").step(0.0, 0.004, est, ref)
    assert px4.setpoint.type_mask == TYPE_MASK_RATES_THRUST


def test_angle_boost_is_undone_so_the_vehicle_gets_the_laws_force():
    """ArduCopter divides the thrust by cos(target tilt) (AC_AttitudeControl_Multi::get_throttle_boosted): the
    thrust sent is the force's thrust times cos(roll) cos(pitch) of the setpoint."""
    est = _estimate(theta=math.radians(20))
    ref = Reference.setpoint(0.0, 1.0)
    plain = _pipeline("ardupilot", controller="hsc", params="sim").step(0.0, 0.004, est, ref)
    boosted = _pipeline("ardupilot", angle_boost=True, controller="hsc", params="sim").step(0.0, 0.004, est, ref)
    w, x, y, z = boosted.setpoint.q_frd_ned
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)  # the body z axis against the vertical
    assert boosted.setpoint.thrust == pytest.approx(plain.setpoint.thrust * cos_tilt, rel=1e-9)


def test_the_law_sees_the_pitch_less_the_disturbance_offset_and_its_output_goes_out_with_it():
    p = _pipeline("px4", controller="hsc", params="sim")
    p.disturbance.d0 = -G * math.tan(math.radians(1.0))  # offset -1 deg (at rest: no drag part)
    est = _estimate(theta=math.radians(-1.0))
    out = p.step(0.0, 0.004, est, Reference.setpoint(0.0, 1.0))
    off = _pipeline("px4", controller="hsc", params="sim", assist=AssistConfig(disturbance_observer=False))
    out0 = off.step(0.0, 0.004, _estimate(theta=0.0), Reference.setpoint(0.0, 1.0))
    assert out.theta_sp == pytest.approx(out0.theta_sp + math.radians(-1.0), abs=1e-9)


def test_alignment_finds_the_autopilots_pitch_rate_bias_against_the_mocap():
    """The autopilot's rate reads 2 mrad/s high (PX4 SIH after its EKF's correction); the mocap pitch is the truth,
    with its own noise. Within 20 s of NS-like motion the observer has the bias to 0.3 mrad/s; it holds it through
    a fast manoeuvre (1 rad/s, timing not bias) instead of learning the two attitudes' latency."""
    import random
    rng = random.Random(1)
    bias, dt = 0.002, 0.004
    a = AttitudeAlignment(bias_bandwidth_rad_s=0.5)  # the slow observer: a constant bias to 0.3 mrad/s
    for k in range(int(20.0 / dt)):
        t = k * dt
        true_rate = 0.02 * math.cos(0.5 * t)
        true_pitch = 0.04 * math.sin(0.5 * t)
        a.update(dt, 0.0, true_pitch, 0.0, true_pitch + rng.gauss(0.0, 0.0005), true_rate + bias + rng.gauss(0, 0.01))
    assert a.pitch_rate_bias == pytest.approx(bias, abs=3e-4)
    learned = a.pitch_rate_bias
    for k in range(50):  # 0.2 s at 1 rad/s, the mocap 25 ms late
        pitch = 1.0 * k * dt
        a.update(dt, 0.0, pitch, 0.0, pitch - 0.025, 1.0 + bias)
    assert a.pitch_rate_bias == learned


def test_the_rate_bias_is_taken_out_of_what_the_law_sees_and_put_back_on_what_is_sent():
    p = _pipeline("px4", controller="ns", assist=AssistConfig(disturbance_observer=False))
    p.alignment.pitch_rate_bias = 0.003
    p.alignment.update = lambda *a, **k: None  # hold the injected bias for this tick
    est = dataclasses.replace(_estimate(), state=_state(thetadot=0.01), pitch_mocap=0.0, roll_mocap=0.0)
    out = p.step(0.0, 0.004, est, Reference.setpoint(0.0, 1.0))
    q = _pipeline("px4", controller="ns", assist=AssistConfig(disturbance_observer=False, attitude_alignment=False))
    out0 = q.step(0.0, 0.004, dataclasses.replace(_estimate(), state=_state(thetadot=0.007)),
                  Reference.setpoint(0.0, 1.0))
    assert out.command.u2 == pytest.approx(out0.command.u2, abs=1e-12)  # the law saw the true rate
    assert out.setpoint.body_rates_frd[1] == pytest.approx(out0.setpoint.body_rates_frd[1] + 0.003, abs=1e-6)


def test_rate_observer_follows_the_commanded_rate_without_lag_and_cuts_the_gyro_noise():
    """A rate loop that tracks its command with a 50 ms lag, the gyro with 0.027 rad/s of noise: the observer's
    rate follows a 1 rad/s^2 ramp of the command with the rate loop's own lag only (no filter lag added) and has
    half the noise of the measurement."""
    import random
    import statistics
    rng = random.Random(2)
    obs, dt, tau = CommandedRateObserver(2.0), 0.004, 0.05
    actual, errs_obs, errs_meas = 0.0, [], []
    for k in range(2500):
        commanded = 1.0 * k * dt if k < 500 else 2.0  # a ramp, then a hold
        actual += dt / tau * (commanded - actual)
        measured = actual + rng.gauss(0.0, 0.027)
        rate = obs.update(dt, measured, commanded)
        if k > 1000:
            errs_obs.append(rate - actual)
            errs_meas.append(measured - actual)
        if k == 499:
            assert abs(rate - actual) < 0.06  # within the rate loop's own lag (0.05 rad/s) plus noise
    assert statistics.pstdev(errs_obs) < 0.5 * statistics.pstdev(errs_meas)
    assert abs(statistics.fmean(errs_obs)) < 0.005


def test_the_offset_rate_is_fed_forward_and_hidden_from_the_law():
    """The law sees the measured pitch rate less the offset's rate, and the rate setpoint carries it: the same
    law output reaches the vehicle turned by exactly the compensation's rate (PX4 body rates)."""
    p = _pipeline("px4", controller="ns")
    p.disturbance.pitch_offset_rate = 0.05
    seen = []
    law = p.law

    class Spy:
        def compute(self, t, state, ref, params):
            seen.append(state.thetadot)
            return law.compute(t, state, ref, params)

    p.law = Spy()
    p.disturbance.update = lambda *a, **k: p.disturbance.d  # hold the injected rate for this tick
    est = dataclasses.replace(_estimate(), state=_state(thetadot=0.02))
    out = p.step(0.0, 0.004, est, Reference.setpoint(0.0, 1.0))
    q = _pipeline("px4", controller="ns", assist=AssistConfig(disturbance_observer=False))
    out0 = q.step(0.0, 0.004, dataclasses.replace(_estimate(), state=_state(thetadot=0.02 - 0.05)),
                  Reference.setpoint(0.0, 1.0))
    assert seen == [pytest.approx(0.02 - 0.05)]
    assert out.setpoint.body_rates_frd[1] == pytest.approx(out0.setpoint.body_rates_frd[1] + 0.05, abs=1e-6)


def test_paper_exact_runs_have_none_of_it():
    cfg = config_from_dict({"assist": {"enabled": False}})
    p = CommandPipeline(cfg, 0.4)
    assert p.disturbance is None and p.hover_estimator is None
    assert not cfg.assist.assists_takeoff and not cfg.assist.assists_landing
    with pytest.raises(ValueError, match="assist.takeoff must be one of"):
        config_from_dict({"assist": {"takeoff": "pilot"}})


def test_rate_bias_bandwidth_reaches_the_alignment():
    """``[assist] rate_bias_bandwidth_rad_s`` is the alignment's bias-observer bandwidth (default 5 rad/s)."""
    from dataclasses import replace

    from offboard.command_pipeline import CommandPipeline
    from offboard.config import OffboardConfig

    cfg = OffboardConfig(controller="ns")
    assert CommandPipeline(cfg, 0.5).alignment.bias_w == 5.0
    cfg = replace(cfg, assist=replace(cfg.assist, rate_bias_bandwidth_rad_s=0.5))
    assert CommandPipeline(cfg, 0.5).alignment.bias_w == 0.5
