"""The end of a flight (offboard/landing.py): the ground reference, touchdown from the mocap, the thrust ramp that the
autopilots' land detectors need (ArduCopter/land_detector.cpp needs the motors at their lower limit;
PX4 MulticopterLandDetector.cpp a thrust setpoint under MPC_MANTHR_MIN + 0.01)."""

from __future__ import annotations

import math

import pytest

from interfaces.frames import euler_from_quat
from offboard.config import config_from_dict
from offboard.landing import GroundReference, LandingConfig, TouchdownDetector, spool_down_setpoint


def test_ground_reference_is_where_the_vehicle_rests_and_restarts_when_it_is_carried():
    g = GroundReference()
    assert g.z == 0.0 and g.samples == 0
    for z in (0.081, 0.079, 0.080, float("nan")):
        g.observe(z)
    assert g.z == pytest.approx(0.080) and g.samples == 3
    g.observe(0.30)  # picked up and put down elsewhere: start over
    g.observe(0.30)
    assert g.z == pytest.approx(0.30) and g.samples == 2


def test_touchdown_needs_height_and_speed_under_their_limits_for_the_hold_time():
    d = TouchdownDetector(LandingConfig(touchdown_height_m=0.05, touchdown_speed_mps=0.15, touchdown_hold_s=0.3))
    assert not d.update(0.0, 0.04, -0.10)
    assert not d.update(0.29, 0.03, -0.05)
    assert d.update(0.30, 0.03, -0.02)
    assert not d.update(0.31, 0.03, -0.40)  # a bounce breaks it
    assert not d.update(0.50, 0.02, 0.0) and d.update(0.80, 0.02, 0.0)
    assert not d.resting(0.20, 0.0) and d.resting(0.01, 0.1)


def test_spool_down_ramps_the_thrust_to_zero_level():
    sp = [spool_down_setpoint(0.4, t, 1.0, yaw=0.5) for t in (0.0, 0.25, 0.5, 1.0, 3.0)]
    assert [s.thrust for s in sp] == pytest.approx([0.4, 0.3, 0.2, 0.0, 0.0])
    roll, pitch, yaw = euler_from_quat(sp[1].q_frd_ned)
    assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-12) and yaw == pytest.approx(0.5)
    assert sp[0].type_mask == 7


def test_landing_config_is_checked_by_key():
    cfg = config_from_dict({"landing": {"touchdown_height_m": 0.08, "force_disarm_on_ground": False}})
    assert cfg.landing.touchdown_height_m == 0.08 and not cfg.landing.force_disarm_on_ground
    with pytest.raises(ValueError, match="landing.touchdown_hold_s must be a finite number > 0"):
        config_from_dict({"landing": {"touchdown_hold_s": -1}})
    with pytest.raises(ValueError, match="landing.force_disarm_on_ground must be true or false"):
        config_from_dict({"landing": {"force_disarm_on_ground": 1}})
    assert math.isfinite(LandingConfig().force_disarm_after_s)


def test_disarm_steps_hand_over_to_the_autopilot_land_then_force_only_on_the_ground():
    from offboard.landing import disarm_step

    cfg = LandingConfig(force_disarm_after_s=6.0)
    kw = {"disarm_ok": False, "disarm_refused": False, "resting": True, "time_in_state_s": 0.5, "cfg": cfg}
    assert disarm_step(set(), armed=True, **kw) is None  # waiting for the answer
    refused = disarm_step(set(), armed=True, **(kw | {"disarm_refused": True}))
    assert refused.name == "autopilot_land" and "refused" in refused.reason  # ArduCopter before land_complete
    assert disarm_step({"autopilot_land"}, armed=True, **(kw | {"disarm_refused": True})) is None
    forced = disarm_step({"autopilot_land"}, armed=True, **(kw | {"time_in_state_s": 6.0}))
    assert forced.name == "forced_disarm"
    assert disarm_step(set(), armed=True, **(kw | {"time_in_state_s": 9.0, "resting": False})) is None  # airborne
    assert disarm_step(set(), armed=True, cfg=LandingConfig(force_disarm_on_ground=False),
                       **{k: v for k, v in kw.items() if k != "cfg"} | {"time_in_state_s": 9.0}) is None
    assert disarm_step(set(), armed=False, **(kw | {"disarm_ok": True})).name == "disarmed"
    assert disarm_step({"autopilot_land"}, armed=False, **(kw | {"disarm_ok": True})) is None  # LAND disarmed it
