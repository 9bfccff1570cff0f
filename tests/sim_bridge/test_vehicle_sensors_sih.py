"""The simulated vehicle's attitude-estimate errors against PX4 SIH's, recorded from real SITL flights.

tests/sim_bridge/data/sih-estimate.json holds what tools.estimate_stats measured on seven real PX4 SIH flights (the
SITL built from source, tools/sitl.py; mocap = SIH's HIL_STATE_QUATERNION ground truth): EKF2's pitch wanders
0.3-0.9 deg (std) from the truth with 2-8 s correlation time around a -0.4..-1.6 deg mean, and the reported pitch
rate carries 0.024 rad/s of white noise (the filtered angular velocity PX4 publishes, vehicle_angular_velocity, as
src/modules/mavlink/streams/ATTITUDE.hpp sends it). The file's ``sensors`` are the simulated vehicle's ``[sensors]``
keys that reproduce it; these tests keep that claim true.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.sensors import AttitudeEstimator, SensorParams
from tools.estimate_stats import error_stats

DATA = json.loads((Path(__file__).parent / "data" / "sih-estimate.json").read_text())
FLIGHTS = DATA["flights"]
SIH = SensorParams(**DATA["sensors"], seed=11)
DT = 0.001  # the simulated vehicle's physics step
EVERY = 4  # ATTITUDE at 250 Hz, as the recorded flights


def _simulate(params: SensorParams, seconds: float) -> dict:
    """The estimator at rest (true pitch 0) for ``seconds``, sampled as ATTITUDE would be; its error_stats."""
    est = AttitudeEstimator(params, DT)
    n = round(seconds / DT)
    t, pitch, rate = [], [], []
    for k in range(n):
        _, p, _, q = est.estimate(0.0, 0.0)
        if k % EVERY == 0:
            t.append(k * DT)
            pitch.append(p)
            rate.append(q)
    return error_stats(t, pitch, np.zeros(len(t)), rate)


def _span(key: str) -> tuple[float, float]:
    values = [f[key] for f in FLIGHTS]
    return min(values), max(values)


def test_recorded_flights_are_what_the_file_says():
    assert len(FLIGHTS) >= 5 and all(f["n"] > 10_000 and f["rate_hz"] == 250.0 for f in FLIGHTS)
    lo, hi = _span("rate_white_rad_s")
    assert hi / lo < 1.15  # the rate noise is a property of SIH, the same in every flight
    assert _span("pitch_error_tau_s")[0] > 1.0  # the error wanders slowly: not white


def test_sih_sensors_reproduce_the_recorded_flights_figure_for_figure():
    # 60-s windows, like the recorded missions; the median window must fall inside the recorded span
    windows = [_simulate(SensorParams(**DATA["sensors"], seed=s), 60.0) for s in range(6)]
    for key, slack in (("pitch_error_std_rad", 1.0), ("pitch_error_tau_s", 1.0)):
        lo, hi = _span(key)
        med = statistics.median(w[key] for w in windows)
        assert lo * slack <= med <= hi * slack, (key, med, lo, hi)
    lo, hi = _span("pitch_error_mean_rad")
    assert lo <= DATA["sensors"]["attitude_bias_rad"] <= hi
    rate = statistics.median(w["rate_white_rad_s"] for w in windows)
    assert rate == pytest.approx(statistics.median(f["rate_white_rad_s"] for f in FLIGHTS), rel=0.1)
    # the walk's rough increments are the only sample-to-sample part: within 3x of the EKF's smooth output (the
    # file's note), and both far below what the rate noise integrates to in one sample (0.024 rad/s x 4 ms)
    white = statistics.median(w["pitch_white_rad"] for w in windows)
    recorded = statistics.median(f["pitch_white_rad"] for f in FLIGHTS)
    assert recorded / 3 <= white <= recorded * 3


def test_wandering_error_is_the_gauss_markov_process_it_is_declared_to_be():
    s = _simulate(SensorParams(attitude_walk_rad=0.01, attitude_walk_tau_s=2.0, seed=5), 1200.0)
    assert s["pitch_error_std_rad"] == pytest.approx(0.01, rel=0.15)
    assert s["pitch_error_tau_s"] == pytest.approx(2.0, rel=0.3)
    assert abs(s["pitch_error_mean_rad"]) < 0.003
    assert s["pitch_white_rad"] < 0.01 * math.sqrt(2 * DT * EVERY / 2.0)  # no white part: steps of a slow walk


def test_the_walk_leaves_the_white_noise_draws_as_they_were():
    base = dict(attitude_noise_rad=0.002, gyro_noise_rad_s=0.01, seed=3)
    plain, walking = AttitudeEstimator(SensorParams(**base)), AttitudeEstimator(
        SensorParams(**base, attitude_walk_rad=0.01))
    for _ in range(500):
        a, b = plain.estimate(0.1, 0.2), walking.estimate(0.1, 0.2)
        assert (a[0], a[2], a[3]) == (b[0], b[2], b[3])  # roll, yaw, rate: the same draws
        assert b[1] - a[1] == pytest.approx(walking.pitch_error, abs=1e-12)
    assert plain.pitch_error == 0.0 and walking.pitch_error != 0.0


@pytest.mark.parametrize(
    "bad, match",
    [({"attitude_walk_rad": -0.01}, "attitude_walk_rad"), ({"attitude_walk_rad": 0.5}, "attitude_walk_rad"),
     ({"attitude_walk_tau_s": 0.0}, "attitude_walk_tau_s"), ({"attitude_walk_tau_s": True}, "attitude_walk_tau_s")],
)
def test_bad_walk_settings_are_one_clear_error(bad, match):
    with pytest.raises(ValueError, match=match):
        SensorParams(**bad)


@pytest.mark.slow
def test_alignment_follows_the_wandering_error_through_a_whole_flight(tmp_path):
    """On a vehicle with SIH's estimate errors the loop's attitude alignment (offboard.assist.AttitudeAlignment)
    tracks the wandering error, and the flight completes."""
    from offboard.flight_log import read_flight_log
    from tools import faults as F

    sensors = {k: v for k, v in DATA["sensors"].items()}
    s = F.fly_faulted("hsc", F.Fault("sih_sensors", {"sensors": sensors}), out_dir=tmp_path, autopilot="px4",
                      transport="memory")
    assert s["outcome"] == "completed", s.get("end_reason")
    ticks = [t for t in read_flight_log(s["log"]).ticks if t.get("state") == "mission"]
    true_err = np.array([t["estimate"]["theta"] - t["estimate"]["pitch_mocap"] for t in ticks])
    offset = np.array([t["attitude_offset"][1] for t in ticks])
    assert true_err.std() > 0.004  # the vehicle's estimate did wander
    # what is left is the alignment's 0.2-s low-pass lag and its pauses in fast rotations: about a quarter
    assert (true_err - offset).std() < 0.35 * true_err.std()
