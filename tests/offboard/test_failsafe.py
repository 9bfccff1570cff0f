"""Failsafe checks: each one triggers on its condition (and only then), with its documented action."""

from __future__ import annotations

import dataclasses
import math

import pytest

from interfaces.frames import euler_from_quat
from offboard.failsafe import (
    FailsafeAction,
    FailsafeConfig,
    FailsafeKind,
    FailsafeMonitor,
    FailsafeSnapshot,
    Geofence,
    fallback_descent_setpoint,
    land_failsafe_names,
    measured_tilt,
)

T = 100.0
OK = FailsafeSnapshot(t_mocap_s=T - 0.01, estimate_ok=True, t_attitude_s=T - 0.01, t_heartbeat_s=T - 0.5,
                      in_offboard=True, offboard_expected=True, command_finite=True, position=(0.0, 0.0, 1.0),
                      roll=0.05, pitch=0.2, thrust_clamped=False)


def _kinds(snapshot, t=T, monitor=None):
    return {f.kind for f in (monitor or FailsafeMonitor()).check(snapshot, t)}


def test_all_clear():
    assert _kinds(OK) == set()


@pytest.mark.parametrize(
    ("changes", "kind"),
    [
        ({"t_mocap_s": T - 0.25}, FailsafeKind.MOCAP_STALE),
        ({"t_mocap_s": None}, FailsafeKind.MOCAP_STALE),
        ({"estimate_ok": False}, FailsafeKind.MOCAP_INVALID),
        ({"t_attitude_s": T - 0.3}, FailsafeKind.ATTITUDE_STALE),
        ({"t_attitude_s": None}, FailsafeKind.ATTITUDE_STALE),
        ({"t_heartbeat_s": T - 3.1}, FailsafeKind.HEARTBEAT_LOST),
        ({"in_offboard": False}, FailsafeKind.OFFBOARD_LOST),
        ({"command_finite": False}, FailsafeKind.COMMAND_NONFINITE),
        ({"position": (7.0, 0.0, 1.0)}, FailsafeKind.GEOFENCE),
        ({"position": (0.0, -1.6, 1.0)}, FailsafeKind.GEOFENCE),
        ({"position": (0.0, 0.0, 3.5)}, FailsafeKind.GEOFENCE),
        ({"position": (math.nan, 0.0, 1.0)}, FailsafeKind.GEOFENCE),
        ({"pitch": math.radians(61)}, FailsafeKind.TILT),
        ({"roll": math.radians(46), "pitch": math.radians(45)}, FailsafeKind.TILT),  # combined: 60.7 deg
        ({"pitch": math.nan}, FailsafeKind.TILT),
    ],
)
def test_each_check_triggers_alone(changes, kind):
    kinds = _kinds(dataclasses.replace(OK, **changes))
    assert kinds == {kind}


def test_thresholds():
    assert _kinds(dataclasses.replace(OK, t_mocap_s=T - 0.1999)) == set()
    assert _kinds(dataclasses.replace(OK, t_mocap_s=T - 0.2001)) == {FailsafeKind.MOCAP_STALE}
    assert _kinds(dataclasses.replace(OK, roll=math.radians(44), pitch=math.radians(45))) == set()
    # one or two late 1 Hz heartbeats are not a lost link; the third is (3 s)
    assert _kinds(dataclasses.replace(OK, t_heartbeat_s=T - 2.9)) == set()
    assert _kinds(dataclasses.replace(OK, t_heartbeat_s=T - 3.01)) == {FailsafeKind.HEARTBEAT_LOST}
    cfg = FailsafeConfig(mocap_timeout_s=0.05)
    assert _kinds(dataclasses.replace(OK, t_mocap_s=T - 0.06), monitor=FailsafeMonitor(cfg)) == {
        FailsafeKind.MOCAP_STALE}


def test_offboard_lost_only_when_expected():
    assert _kinds(dataclasses.replace(OK, in_offboard=False, offboard_expected=False)) == set()


def test_geofence_disabled_and_validation():
    mon = FailsafeMonitor(FailsafeConfig(geofence=Geofence(enabled=False)))
    assert _kinds(dataclasses.replace(OK, position=(100.0, 0.0, 1.0)), monitor=mon) == set()
    with pytest.raises(ValueError, match="x_min_m must be < x_max_m"):
        Geofence(x_min_m=1.0, x_max_m=0.0)
    assert "x = 7.000 m > x_max_m" in Geofence().violation(7.0, 0.0, 1.0)


def test_thrust_saturation_needs_to_persist():
    mon = FailsafeMonitor(FailsafeConfig(thrust_saturation_timeout_s=1.0))
    sat = dataclasses.replace(OK, thrust_clamped=True)
    t = 0.0
    while t < 1.0:
        assert mon.check(dataclasses.replace(sat, t_mocap_s=t, t_attitude_s=t, t_heartbeat_s=t), t) == []
        t += 0.004
    t = 1.02
    out = mon.check(dataclasses.replace(sat, t_mocap_s=t, t_attitude_s=t, t_heartbeat_s=t), t)
    assert [f.kind for f in out] == [FailsafeKind.THRUST_SATURATED] and "1.02 s" in out[0].detail
    # one unsaturated tick restarts the clock
    mon.check(dataclasses.replace(OK, t_mocap_s=t, t_attitude_s=t, t_heartbeat_s=t), 1.03)
    assert mon.check(dataclasses.replace(sat, t_mocap_s=1.5, t_attitude_s=1.5, t_heartbeat_s=1.5), 1.5) == []


def test_actions_and_names():
    for kind in FailsafeKind:
        expected = FailsafeAction.STOP_COMMANDING if kind is FailsafeKind.OFFBOARD_LOST else FailsafeAction.LAND
        assert kind.action is expected
    fs = FailsafeMonitor().check(dataclasses.replace(OK, in_offboard=False, t_mocap_s=None), T)
    assert land_failsafe_names(fs) == ("mocap_stale",)
    ev = fs[0].as_event(T)
    assert ev == {"type": "failsafe", "t": T, "kind": "mocap_stale", "action": "land", "detail": "no mocap pose "
                  "received"}


def test_measured_tilt():
    assert measured_tilt(0.0, 0.3) == pytest.approx(0.3)
    assert measured_tilt(-0.3, 0.0) == pytest.approx(0.3)


def test_fallback_descent_setpoint():
    sp = fallback_descent_setpoint(0.5, yaw=1.0)
    roll, pitch, yaw = euler_from_quat(sp.q_frd_ned)
    assert (roll, pitch, yaw) == (pytest.approx(0.0), pytest.approx(0.0), pytest.approx(1.0))
    assert sp.thrust == pytest.approx(0.45) and sp.type_mask == 7
    # closed loop on the climb rate when it is still known
    assert fallback_descent_setpoint(0.5, 0.0, zdot=-0.3).thrust == pytest.approx(0.5)
    assert fallback_descent_setpoint(0.5, 0.0, zdot=-1.0).thrust > 0.5  # falling too fast: brake
    assert fallback_descent_setpoint(0.5, 0.0, zdot=0.5).thrust < 0.5
    assert fallback_descent_setpoint(0.5, 0.0, zdot=-50.0).thrust == pytest.approx(0.6)  # limited
    with pytest.raises(ValueError):
        fallback_descent_setpoint(0.0, 0.0)


def test_config_validation():
    with pytest.raises(ValueError, match="mocap_timeout_s"):
        FailsafeConfig(mocap_timeout_s=0)
    with pytest.raises(ValueError, match="tilt_limit_deg"):
        FailsafeConfig(tilt_limit_deg=95)
