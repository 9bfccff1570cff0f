"""Planar estimator: measured lag and noise of the velocity filter, and the sample-handling rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from interfaces.frames import quat_from_euler
from offboard.estimator import EstimatorConfig, PlanarEstimator, steady_state_bandwidth


def _run_x(fn, rate_hz=120.0, duration_s=6.0, noise_m=0.0, seed=0, config=None):
    """Feed x(t) (north, flight line north) and return the sample times and the estimated xdot."""
    est = PlanarEstimator(config)
    est.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(seed)
    ts = np.arange(0.0, duration_s, 1.0 / rate_hz)
    v = []
    for t in ts:
        n = rng.normal(0.0, noise_m) if noise_m else 0.0
        est.update_mocap(float(t), (fn(t) + n, 0.0, -1.0))
        v.append(est.estimate().state.xdot)
    return ts, np.asarray(v)


def test_ramp_has_zero_steady_state_velocity_error():
    ts, v = _run_x(lambda t: 0.7 * t)
    assert abs(v[-1] - 0.7) < 1e-6
    assert np.max(np.abs(v[ts > 1.0] - 0.7)) < 1e-3


def test_constant_acceleration_lag_is_about_25_ms():
    a = 2.0
    ts, v = _run_x(lambda t: 0.5 * a * t * t)
    lag_s = (a * ts[-1] - v[-1]) / a
    # measured: 24.8 ms at 120 Hz with the defaults (continuous theory 2 zeta / omega_n = 28.6 ms)
    assert 0.020 < lag_s < 0.030


@pytest.mark.parametrize("freq_hz", [0.5, 1.0, 2.0])
def test_sine_phase_delay(freq_hz):
    w = 2 * math.pi * freq_hz
    ts, v = _run_x(lambda t: 0.3 * math.sin(w * t), duration_s=8.0)
    m = ts > 3.0
    basis = np.column_stack([np.sin(w * ts[m]), np.cos(w * ts[m])])
    s, c = np.linalg.lstsq(basis, v[m], rcond=None)[0]
    gain = math.hypot(s, c) / (0.3 * w)
    delay_s = math.atan2(s, c) / w  # true velocity is 0.3 w cos(w t)
    assert gain == pytest.approx(1.0, abs=0.01)
    assert 0.020 < delay_s < 0.030  # measured ~25 ms: 4.5 deg at 0.5 Hz, 9 deg at 1 Hz, 18 deg at 2 Hz


def test_velocity_noise_far_below_finite_difference():
    ts, v = _run_x(lambda t: 0.0, duration_s=10.0, noise_m=1e-3)
    std = float(np.std(v[ts > 1.0]))
    finite_difference_std = math.sqrt(2) * 1e-3 * 120.0  # 0.17 m/s
    assert 0.008 < std < 0.03  # measured 0.018 m/s
    assert std < finite_difference_std / 5


def test_bandwidth_formula_and_rate_dependence():
    cfg = EstimatorConfig()
    assert steady_state_bandwidth(cfg, 120.0) == pytest.approx(49.5, abs=0.5)
    assert steady_state_bandwidth(cfg, 100.0) < steady_state_bandwidth(cfg, 240.0)


def test_irregular_intervals_track_a_ramp():
    rng = np.random.default_rng(1)
    est = PlanarEstimator()
    est.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    t = 0.0
    while t < 4.0:
        est.update_mocap(t, (1.5 * t, 0.0, 0.0))
        t += float(rng.uniform(0.002, 0.015))
    assert est.estimate().state.xdot == pytest.approx(1.5, abs=1e-3)


def test_duplicates_and_out_of_order_are_ignored():
    est = PlanarEstimator()
    est.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(50):
        est.update_mocap(k / 100, (k / 100, 0.0, 0.0))
    before = est.estimate()
    assert est.update_mocap(0.49, (99.0, 0.0, 0.0)) == "duplicate"
    assert est.update_mocap(0.20, (99.0, 0.0, 0.0)) == "duplicate"
    assert est.duplicates == 2
    assert est.estimate() == before


def test_untracked_predicts_forward_and_gap_resets():
    cfg = EstimatorConfig(reset_gap_s=0.5)
    est = PlanarEstimator(cfg)
    est.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert est.update_mocap(0.0, (0.0, 0.0, 0.0), tracked=False) == "ignored"
    assert est.estimate() is None
    for k in range(200):
        est.update_mocap(k / 100, (k / 100, 0.0, 0.0))  # 1 m/s
    assert est.resets == 1
    assert est.update_mocap(2.05, (0.0, 0.0, 0.0), tracked=False) == "untracked"
    e = est.estimate()
    assert e.state.x == pytest.approx(2.05, abs=1e-3)  # 1.99 + 1 m/s * 0.06 s: predicted, not measured
    assert e.t_sample_s == 2.05 and e.t_tracked_s == 1.99
    # a short gap (0.3 s) is bridged by prediction: the next sample is consistent, no reset
    assert est.update_mocap(2.30, (2.30, 0.0, 0.0)) == "accepted"
    assert est.estimate().state.xdot == pytest.approx(1.0, abs=0.02)
    # a long gap resets: position jumps to the measurement, velocity restarts from 0
    assert est.update_mocap(3.0, (5.0, 0.0, 0.0)) == "reset"
    assert est.resets == 2
    e = est.estimate()
    assert (e.state.x, e.state.xdot) == (5.0, 0.0)


def test_reset_converges_quickly_from_the_first_samples():
    est = PlanarEstimator()
    est.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(13):  # 0.1 s at 120 Hz, moving at 0.8 m/s from the first sample
        est.update_mocap(k / 120, (0.8 * k / 120, 0.0, 0.0))
    assert est.estimate().state.xdot == pytest.approx(0.8, abs=0.05)


def test_latency_compensation_predicts_and_clamps():
    cfg = EstimatorConfig(latency_compensation=True, max_latency_compensation_s=0.05)
    est = PlanarEstimator(cfg)
    est.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(240):
        est.update_mocap(k / 120, (k / 120, 0.0, 0.0))
    t_last = 239 / 120
    assert est.estimate(t_last + 0.03).state.x == pytest.approx(t_last + 0.03, abs=1e-4)
    assert est.estimate(t_last + 0.03).predicted_s == pytest.approx(0.03)
    assert est.estimate(t_last + 1.0).state.x == pytest.approx(t_last + 0.05, abs=1e-4)
    assert est.estimate(t_last - 1.0).predicted_s == 0.0
    off = PlanarEstimator()
    off.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    off.update_mocap(0.0, (1.0, 0.0, 0.0))
    assert off.estimate(10.0).predicted_s == 0.0


def test_flight_line_projection_lateral_offset_and_rate():
    est = PlanarEstimator(psi_line=math.pi / 2)  # line heading east
    est.update_attitude(0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0)
    for k in range(240):
        t = k / 120
        est.update_mocap(t, (1.0 - 0.2 * t, 3.0, -2.0))  # drifting north-to-south = to the right of east
    e = est.estimate()
    assert (e.state.x, e.state.z) == (pytest.approx(3.0), pytest.approx(2.0))
    assert e.y_lat == pytest.approx(-(1.0 - 0.2 * 239 / 120), abs=1e-4)
    assert e.y_lat_dot == pytest.approx(0.2, abs=1e-3)
    assert e.yaw == pytest.approx(math.pi / 2)


def test_mavlink_attitude_gives_euler_pitch_rate():
    est = PlanarEstimator(EstimatorConfig(thetadot_cutoff_hz=0.0))
    est.update_mocap(0.0, (0.0, 0.0, 0.0))
    assert not est.ready and est.estimate() is None  # no ATTITUDE yet
    est.update_attitude(1.0, 0.3, 0.1, 0.0, 9.0, 1.0, 0.5)
    e = est.estimate()
    assert e.state.theta == 0.1 and e.roll == 0.3
    assert e.state.thetadot == pytest.approx(math.cos(0.3) - 0.5 * math.sin(0.3))
    assert e.yaw_mocap is None
    est.update_mocap(0.01, (0.0, 0.0, 0.0), quat_from_euler(0.0, 0.0, 0.2))
    e = est.estimate()
    assert e.yaw == 0.0 and e.yaw_mocap == pytest.approx(0.2)  # autopilot heading offset = -0.2 rad
    assert e.state.theta == 0.1  # theta still from ATTITUDE
    with pytest.raises(ValueError):
        est.update_attitude(1.0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_pitch_rate_low_pass_cuts_gyro_noise_for_a_small_lag():
    """PX4 SIH's pitch rate at hover: 0.044 rad/s of noise (ArduCopter SITL 0.008). At 250 Hz the 10 Hz low-pass
    leaves about a third of it, and follows a 1 rad/s^2 ramp 16 ms (1 / (2 pi 10 Hz)) behind."""
    rng = np.random.default_rng(1)
    raw = PlanarEstimator(EstimatorConfig(thetadot_cutoff_hz=0.0))
    filt = PlanarEstimator()
    for est in (raw, filt):
        est.update_mocap(0.0, (0.0, 0.0, 0.0))
    out_raw, out_filt = [], []
    for k in range(2500):
        q = 0.044 * rng.standard_normal()
        for est, out in ((raw, out_raw), (filt, out_filt)):
            est.update_attitude(k * 0.004, 0.0, 0.0, 0.0, 0.0, q, 0.0)
            out.append(est.estimate().state.thetadot)
    assert np.std(out_raw) == pytest.approx(0.044, rel=0.1)
    assert np.std(out_filt[100:]) < 0.4 * np.std(out_raw)
    ramp = PlanarEstimator()
    ramp.update_mocap(0.0, (0.0, 0.0, 0.0))
    for k in range(500):
        ramp.update_attitude(k * 0.004, 0.0, 0.0, 0.0, 0.0, k * 0.004, 0.0)  # q = t [rad/s]
    lag = 499 * 0.004 - ramp.estimate().state.thetadot
    assert lag == pytest.approx(1.0 / (2 * math.pi * 10.0), rel=0.15)


def test_mocap_attitude_source_filters_pitch_rate():
    est = PlanarEstimator(EstimatorConfig(attitude_source="mocap"))
    w = 2 * math.pi * 1.0
    for k in range(600):
        t = k / 120
        theta = 0.2 * math.sin(w * t)
        est.update_mocap(t, (0.0, 0.0, -1.0), quat_from_euler(0.05, theta, 0.3))
    e = est.estimate()
    t = 599 / 120
    assert e.state.theta == pytest.approx(0.2 * math.sin(w * t), abs=0.01)
    assert e.state.thetadot == pytest.approx(0.2 * w * math.cos(w * t), abs=0.1)
    assert (e.roll, e.yaw) == (pytest.approx(0.05), pytest.approx(0.3))
    with pytest.raises(ValueError, match="q_frd_ned is required"):
        est.update_mocap(6.0, (0.0, 0.0, 0.0))


def test_config_validation_names_field():
    with pytest.raises(ValueError, match="attitude_source"):
        EstimatorConfig(attitude_source="imu")
    with pytest.raises(ValueError, match="position_noise_m"):
        EstimatorConfig(position_noise_m=0.0)
    with pytest.raises(ValueError, match="position_ned must be finite"):
        est = PlanarEstimator()
        est.update_mocap(0.0, (math.nan, 0.0, 0.0))
