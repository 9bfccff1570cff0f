"""tools.metrics on synthetic signals with known integrals."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tools.metrics import (
    error_indices,
    scenario_metrics,
    segment_starts_from_reference,
    setpoint_error_indices,
    settling_times,
)

INDEX_KEYS = {"iae", "ise", "itae", "itse"}
METRIC_KEYS = {
    "x",
    "z",
    "peak_abs_theta_rad",
    "max_abs_z_error_m",
    "max_altitude_drop_m",
    "peak_abs_u2",
    "settling_time_s",
}


def _signals(t, x, x_r, z=None, z_r=None, theta=None, u2=None):
    n = len(t)
    return {
        "t": np.asarray(t, float),
        "x": np.asarray(x, float),
        "x_r": np.asarray(x_r, float),
        "z": np.ones(n) if z is None else np.asarray(z, float),
        "z_r": np.ones(n) if z_r is None else np.asarray(z_r, float),
        "theta": np.zeros(n) if theta is None else np.asarray(theta, float),
        "u2": np.zeros(n) if u2 is None else np.asarray(u2, float),
    }


def test_constant_error_indices_exact():
    t = np.linspace(0.0, 4.0, 41)
    idx = error_indices(t, np.full_like(t, -2.0))
    assert_allclose([idx["iae"], idx["ise"], idx["itae"], idx["itse"]], [8.0, 16.0, 16.0, 32.0], rtol=1e-12)


def test_ramp_error_indices():
    T = 3.0
    t = np.linspace(0.0, T, 30001)
    idx = error_indices(t, t.copy())
    assert idx["iae"] == pytest.approx(T**2 / 2, rel=1e-12)  # trapezoid exact for a linear integrand
    assert idx["ise"] == pytest.approx(T**3 / 3, rel=1e-7)
    assert idx["itae"] == pytest.approx(T**3 / 3, rel=1e-7)
    assert idx["itse"] == pytest.approx(T**4 / 4, rel=1e-7)


def test_time_weight_counts_from_the_first_sample():
    t = np.linspace(5.0, 7.0, 201)
    idx = error_indices(t, np.ones_like(t))
    assert idx["itae"] == pytest.approx(2.0, rel=1e-12)  # int_0^2 tau dtau


def test_setpoint_step_is_not_smeared_over_the_switch_interval():
    # x stays at 0; the set-point jumps 0 -> 1 at t = 1 s: IAE = 1 (1 s of |e| = 1) whatever the step.
    for n in (11, 101, 1001):
        t = np.linspace(0.0, 2.0, 2 * (n - 1) + 1)
        x_r = np.where(t >= 1.0, 1.0, 0.0)
        idx = setpoint_error_indices(t, np.zeros_like(t), x_r)
        assert idx["iae"] == pytest.approx(1.0, rel=1e-12)
        assert idx["ise"] == pytest.approx(1.0, rel=1e-12)
        assert idx["itae"] == pytest.approx(1.5, rel=1e-12)  # int_1^2 t dt
    assert setpoint_error_indices(t, t, np.zeros_like(t))["iae"] == pytest.approx(2.0)


def test_settling_time_cases():
    t = np.arange(0.0, 10.0, 0.5)  # 0 .. 9.5
    x_r = np.where(t >= 5.0, 1.0, 0.0)
    # segment 0: in band from the start; segment 1: enters at 6.5, leaves at 7.0, re-enters at 7.5 and stays
    x = np.zeros_like(t)
    x[t >= 5.0] = [0.0, 0.5, 1.2, 0.97, 1.1, 1.02, 0.99, 1.0, 1.0, 1.0]
    assert settling_times(t, x, x_r, [0.0, 5.0]) == [0.0, 2.5]
    assert segment_starts_from_reference(t, x_r) == [0.0, 5.0]


def test_settling_time_never_settles_and_last_sample_out_is_none():
    t = np.linspace(0.0, 10.0, 101)
    x_r = np.full_like(t, 5.0)
    assert settling_times(t, np.zeros_like(t), x_r, [0.0]) == [None]
    x = np.full_like(t, 5.0)
    x[-1] = 5.2
    assert settling_times(t, x, x_r, [0.0]) == [None]
    x[-1] = 5.05  # the band is inclusive
    assert settling_times(t, x, x_r, [0.0]) == [0.0]


def test_settling_empty_segment_is_none_and_starts_must_increase():
    t = np.linspace(0.0, 1.0, 11)
    assert settling_times(t, np.zeros_like(t), np.zeros_like(t), [0.0, 5.0]) == [0.0, None]
    with pytest.raises(ValueError, match="segment_starts"):
        settling_times(t, t, t, [0.0, 0.0])


def test_scenario_metrics_layout_and_peaks():
    t = np.linspace(0.0, 2.0, 201)
    z = 1.0 - 0.1 * np.sin(np.pi * t)  # dips 0.1 below z_r, rises 0.1 above
    theta = 0.2 * np.sin(3 * t)
    u2 = -3.0 * np.exp(-t)
    m = scenario_metrics(_signals(t, np.full_like(t, 2.0), np.full_like(t, 2.0), z=z, theta=theta, u2=u2))
    assert set(m) == METRIC_KEYS
    assert set(m["x"]) == set(m["z"]) == {"iae", "ise", "itae", "itse"}
    assert m["x"]["iae"] == 0.0 and m["settling_time_s"] == [0.0]
    assert m["max_altitude_drop_m"] == pytest.approx(0.1, rel=1e-6)
    assert m["max_abs_z_error_m"] == pytest.approx(0.1, rel=1e-6)
    assert m["peak_abs_theta_rad"] == pytest.approx(0.2, rel=1e-3)
    assert m["peak_abs_u2"] == pytest.approx(3.0)
    assert m["z"]["iae"] == pytest.approx(0.4 / np.pi, rel=1e-4)


def test_altitude_above_setpoint_is_no_drop():
    t = np.linspace(0.0, 1.0, 11)
    m = scenario_metrics(_signals(t, t, t, z=np.full_like(t, 1.3)))
    assert m["max_altitude_drop_m"] == 0.0
    assert m["max_abs_z_error_m"] == pytest.approx(0.3)


def test_scenario_metrics_rejects_bad_inputs():
    t = np.linspace(0.0, 1.0, 11)
    bad = _signals(t, t, t)
    bad["theta"] = bad["theta"][:-1]
    with pytest.raises(ValueError, match="theta"):
        scenario_metrics(bad)
    with pytest.raises(ValueError, match="increasing"):
        scenario_metrics(_signals(t[::-1], t, t))
