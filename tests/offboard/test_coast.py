"""Coast mode: the model-driven dead reckoning of the estimator against the PVTOL model's truth, the failsafe's
coast window, and the loop-side gating and events (``offboard.coast``)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from offboard.coast import Coast, thrust_acceleration
from offboard.estimator import MAX_INPUT_AGE_S, PlanarEstimator
from offboard.failsafe import FailsafeConfig, FailsafeKind, FailsafeMonitor, FailsafeSnapshot
from offboard.flight_state import FlightState

G = 9.81
HOVER = 0.5
POSE_HZ, TICK_HZ = 120.0, 250.0


# ------------------------------------------------------------------------------------------------ the model
def test_thrust_acceleration_is_the_paper_model():
    f, th = 11.0, 0.3
    ax, ay, az = thrust_acceleration(f, 0.0, th, 0.0, G)
    assert (ax, ay, az) == pytest.approx((-f * math.sin(th), 0.0, f * math.cos(th) - G))  # m xdd = -u1 sin(theta)
    ax, ay, az = thrust_acceleration(G, 0.1, 0.0, 0.0, G, d_x=0.2)  # right wing down: accelerates to the right
    assert ay == pytest.approx(G * math.sin(0.1)) and ax == pytest.approx(0.2) and az < 0
    # the heading turns the pitch's acceleration off the line: 90 deg right, nose up pushes to the left
    ax, ay, _ = thrust_acceleration(f, 0.0, th, math.pi / 2, G)
    assert ax == pytest.approx(0.0, abs=1e-12) and ay == pytest.approx(-f * math.sin(th))


# ------------------------------------------------------------------------------------------------ the estimator
def _truth(t):
    """A PVTOL manoeuvre: pitch and thrust vary (a 1 Hz pitch oscillation of 10 deg, thrust 5 % around hover)."""
    theta = 0.17 * math.sin(2 * math.pi * 1.0 * t)
    thrust = HOVER * (1.0 + 0.05 * math.sin(2 * math.pi * 0.7 * t)) / math.cos(theta)
    return theta, thrust


def _simulate(t_end, dt=1e-4):
    """The model integrated finely (the truth): x, xdot, z, zdot at every ``dt``."""
    x, xd, z, zd, t = 0.0, 0.5, 1.0, 0.0, 0.0
    out = [(t, x, xd, z, zd)]
    while t < t_end - 1e-12:
        theta, thrust = _truth(t)
        f = G * thrust / HOVER
        xdd, zdd = -f * math.sin(theta), f * math.cos(theta) - G
        x, xd, z, zd, t = x + xd * dt + 0.5 * xdd * dt * dt, xd + xdd * dt, z + zd * dt + 0.5 * zdd * dt * dt, \
            zd + zdd * dt, t + dt
        out.append((t, x, xd, z, zd))
    return out


def _at(traj, t, dt=1e-4):
    return traj[min(len(traj) - 1, int(round(t / dt)))][1:]


def _fly_estimator(traj, t_lost, t_back, *, hover_model=HOVER, drive=True, t_end=None):
    """Poses (NED, north flight line) at 120 Hz except in [t_lost, t_back); ATTITUDE and, with ``drive``, the
    model's acceleration at 250 Hz from the thrust 'commanded' (``hover_model``: the hover thrust the loop believes).
    Returns the estimator and the coast estimate just before ``t_back``."""
    est = PlanarEstimator()
    t_end = t_back if t_end is None else t_end
    pose_dt, tick_dt = 1.0 / POSE_HZ, 1.0 / TICK_HZ
    next_pose, t, coast_est = 0.0, 0.0, None
    while t < t_end - 1e-9:
        theta, thrust = _truth(t)
        est.update_attitude(t, 0.0, theta, 0.0, 0.0, 0.0, 0.0)
        while next_pose <= t + 1e-12:
            if not (t_lost <= next_pose < t_back):
                x, _, z, _ = _at(traj, next_pose)
                est.update_mocap(next_pose, (x, 0.0, -z))
            next_pose += pose_dt
        coasting = t_lost + 0.2 < t < t_back
        e = est.estimate(t, coast=coasting)
        if coasting:
            coast_est = e
        if drive:
            est.drive(t, thrust_acceleration(G * thrust / hover_model, 0.0, theta, 0.0, G))
        t += tick_dt
    return est, coast_est


TRAJ = _simulate(3.2)


def test_coast_prediction_follows_the_pvtol_model_over_one_second():
    est, e = _fly_estimator(TRAJ, 1.0, 2.2)
    x, xd, z, zd = _at(TRAJ, e.t_sample_s + e.predicted_s)
    assert e.predicted_s > 1.1  # predicted from the last pose (t = 1.0 s) to the tick's time
    # measured: x 3 mm, z 13 mm after 1.2 s of dead reckoning: the velocity filter's 25 ms lag at the loss
    # (0.5 m/s^2 of vertical acceleration there: 12 mm/s, carried for 1.2 s), then the model adds next to nothing
    assert abs(e.state.x - x) < 0.02 and abs(e.state.z - z) < 0.02
    assert abs(e.state.xdot - xd) < 0.03 and abs(e.state.zdot - zd) < 0.03
    # the same second at constant velocity (today's untracked prediction) is far off: this test can fail
    cv = PlanarEstimator()
    for k in range(int(1.0 * POSE_HZ)):
        t = k / POSE_HZ
        px, _, pz, _ = _at(TRAJ, t)
        cv.update_attitude(t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        cv.update_mocap(t, (px, 0.0, -pz))
    cv.update_mocap(e.t_sample_s + e.predicted_s, (0.0, 0.0, 0.0), tracked=False)
    c = cv.estimate()
    assert abs(c.state.x - x) + abs(c.state.z - z) > 0.1


def test_a_lift_error_drifts_as_the_model_says():
    # the loop believes a hover thrust 1 % too high: the commanded force is 1 % weaker than it thinks, so the
    # prediction climbs away from the truth at ~0.01 g: 0.01 * 9.81 * 1.2^2 / 2 = 7 cm after 1.2 s
    _, e = _fly_estimator(TRAJ, 1.0, 2.2, hover_model=HOVER / 1.01)
    _, _, z, _ = _at(TRAJ, e.t_sample_s + e.predicted_s)
    assert 0.04 < e.state.z - z < 0.09


def test_tracking_back_corrects_the_prediction_without_a_reset():
    est, e = _fly_estimator(TRAJ, 1.0, 2.2, hover_model=HOVER / 1.01, t_end=3.2)
    assert est.resets == 1  # the first pose only: the 1.2 s gap was dead-reckoned, not reset (reset_gap_s 0.5)
    c = est.dead_reckoning_correction
    assert c is not None and -0.09 < c[2] < -0.04  # the first pose moved the prediction down by its error
    end = est.estimate()
    x, xd, z, zd = _at(TRAJ, end.t_sample_s)
    # a second later the filter tracks again, velocity included (a reset would have restarted it at 0 m/s)
    assert abs(end.state.x - x) < 0.005 and abs(end.state.z - z) < 0.005 and abs(end.state.xdot - xd) < 0.05


def test_the_first_pose_after_a_coast_is_no_jolt():
    # the correction is the error, no more: one pose after the coast the estimate moves by about the prediction
    # error, and the velocity step is bounded by it (gain ~1.5/T of the grown covariance, T = 1.2 s)
    est, e = _fly_estimator(TRAJ, 1.0, 2.2, hover_model=HOVER / 1.01, t_end=2.2 + 1.5 / POSE_HZ)
    after = est.estimate()
    _, xd, _, zd = _at(TRAJ, after.t_sample_s)
    err = abs(est.dead_reckoning_correction[2])
    assert abs(after.state.zdot - zd) < 2.0 * err / 1.2 + 0.02


def test_without_inputs_a_gap_still_resets_and_untracked_samples_predict_at_constant_velocity():
    est, _ = _fly_estimator(TRAJ, 1.0, 2.2, drive=False, t_end=2.3)
    assert est.resets == 2 and est.dead_reckoning_correction is None  # today's behaviour, bit for bit
    a, b = PlanarEstimator(), PlanarEstimator()
    for e in (a, b):
        e.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        e.update_mocap(0.0, (0.0, 0.0, -1.0))
        e.update_mocap(0.01, (0.01, 0.0, -1.0))
    b.drive(0.0, (5.0, 0.0, 0.0))
    b.drive(0.01, None)  # not airborne: forgotten
    for e in (a, b):
        e.update_mocap(0.05, (0.0, 0.0, 0.0), tracked=False)
    assert a.estimate() == b.estimate()


def test_an_old_input_is_not_extrapolated():
    est = PlanarEstimator()
    est.update_attitude(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    est.update_mocap(0.0, (0.0, 0.0, -1.0))
    est.drive(0.0, (1.0, 0.0, 0.0))
    assert est.estimate(0.05, coast=True).state.x == pytest.approx(0.5 * 1.0 * 0.05**2)
    e = est.estimate(MAX_INPUT_AGE_S + 0.2, coast=True)  # the loop stopped driving: nothing to dead-reckon with
    assert e.state.x == 0.0 and e.predicted_s == 0.0


# ------------------------------------------------------------------------------------------------ the failsafe
T = 100.0
OK = FailsafeSnapshot(t_mocap_s=T - 0.01, estimate_ok=True, t_attitude_s=T - 0.01, t_heartbeat_s=T - 0.5,
                      in_offboard=True, offboard_expected=True, position=(0.0, 0.0, 1.0), roll=0.0, pitch=0.0)


def _stale(age, coast_ok, cfg=None):
    snap = dataclasses.replace(OK, t_mocap_s=T - age, coast_ok=coast_ok)
    return FailsafeKind.MOCAP_STALE in {f.kind for f in FailsafeMonitor(cfg).check(snap, T)}


def test_mocap_stale_waits_for_the_coast_window_only_where_coasting_is_allowed():
    assert FailsafeConfig().mocap_coast_s == 1.5
    assert not _stale(1.0, True) and not _stale(1.5, True)
    assert _stale(1.51, True)  # longer than the window: the failsafe, unchanged
    assert _stale(0.21, False)  # on the ground, in TAKEOFF: 0.2 s as before
    assert _stale(0.21, True, FailsafeConfig(mocap_coast_s=0.0))  # coasting off
    snap = dataclasses.replace(OK, t_mocap_s=None, coast_ok=True)  # no pose yet: no coast
    assert FailsafeKind.MOCAP_STALE in {f.kind for f in FailsafeMonitor().check(snap, T)}


def test_coast_window_validation():
    with pytest.raises(ValueError, match="mocap_coast_s must be 0 .off. or > mocap_timeout_s"):
        FailsafeConfig(mocap_coast_s=0.1)
    with pytest.raises(ValueError, match="mocap_coast_s"):
        FailsafeConfig(mocap_coast_s=-1.0)
    assert FailsafeConfig(mocap_coast_s=0.0).mocap_coast_s == 0.0


# ------------------------------------------------------------------------------------------------ the loop's side
class _Est:
    def __init__(self, z):
        self.state = type("S", (), {"x": 0.0, "z": z})()


class _Estimator:
    dead_reckoning_correction = (0.01, 0.0, -0.02)


def _coast(**cfg):
    return Coast(FailsafeConfig(**cfg))


def test_coast_only_airborne_after_take_off_and_within_the_window():
    c, events = _coast(), []
    ev = lambda t, e: events.append(e)  # noqa: E731
    assert not c.begin(10.0, FlightState.MISSION, 9.5, 10.0)  # not seen airborne yet
    c.end(10.0, _Est(1.0), 0.0, _Estimator(), ev)
    assert not c.begin(10.0, FlightState.TAKEOFF, 9.5, 10.0)  # before the take-off is complete
    assert not c.begin(10.0, FlightState.MISSION, None, 10.0)  # no tracked pose yet
    assert not c.begin(10.0, FlightState.MISSION, 9.99, 10.0) and c.allowed and not c.predicting  # fresh
    assert not c.begin(10.0, FlightState.MISSION, 9.9, 10.0) and c.predicting  # overdue: dead-reckoned, no coast yet
    assert c.begin(10.0, FlightState.MISSION, 9.7, 10.0) and c.begin(10.0, FlightState.LAND, 8.5, 10.0)
    assert not c.begin(10.0, FlightState.MISSION, 8.4, 10.0)  # past the window
    c.end(10.0, _Est(0.2), 0.0, _Estimator(), ev)  # 0.2 m over the ground: about to touch, no coast
    assert not c.begin(10.1, FlightState.LAND, 9.7, 10.1) and not c.allowed
    off = _coast(mocap_coast_s=0.0)
    off.end(0.0, _Est(1.0), 0.0, _Estimator(), ev)
    assert not off.begin(10.0, FlightState.MISSION, 9.7, 10.0) and not off.allowed
    assert events == []


def test_coast_events():
    c, events = _coast(), []
    ev = lambda t, e: events.append(e)  # noqa: E731
    c.end(0.0, _Est(1.0), 0.0, _Estimator(), ev)
    for t, t_mocap in ((10.0, 9.75), (10.5, 9.75), (11.0, 11.0), (12.0, 11.75), (13.3, 11.75)):
        c.begin(t, FlightState.MISSION, t_mocap, t)
        c.end(t, _Est(1.0), 0.0, _Estimator(), ev)
    assert [(e["phase"], e.get("reason")) for e in events] == [
        ("start", None), ("end", "tracking back"), ("start", None),
        ("end", "no tracked pose for 1.550 s (> mocap_coast_s = 1.5 s)")]
    assert events[1]["duration_s"] == pytest.approx(1.0) and events[1]["correction_m"] == [0.01, 0.0, -0.02]
    assert c.count == 2
