"""The vehicle's fast integrator is the plant, float for float; ground contact on top of it; the attitude loop."""

from __future__ import annotations

import math

import pytest

from sim_bridge.airframe import Airframe
from sim_bridge.attitude_control import AttitudeControlParams, PitchRateController, pitch_rate_setpoint
from sim_bridge.plant import PlantParams
from tests.sim_bridge.helpers import assert_airframe_steps_as_the_plant

PARAMS = [
    PlantParams(),
    PlantParams(f_max=9.81, l=0.2, eps=0.05),
    PlantParams.flight(),
    PlantParams.flight(motor_tau_s=0.005, eps=-0.03, J=0.02, m=0.8),  # lag sub-stepping (dt > tau / 2)
]


@pytest.mark.parametrize("params", PARAMS, ids=["ideal", "limits+eps", "flight", "fast-lag"])
def test_airframe_step_equals_plant_step_in_the_air(params):
    af, plant = assert_airframe_steps_as_the_plant(params, seed=5, steps=3000)
    assert af.clip_count == plant.clip_count


def test_ground_contact_rest_liftoff_touchdown():
    p = PlantParams.flight()
    mg = p.m * p.g
    af = Airframe(p, 0.5)
    assert af.on_ground and af.z == 0.0
    for _ in range(500):  # below weight: it rests, whatever torque is asked
        af.step(0.9 * mg, 0.5, 0.001)
    assert af.on_ground and af.state6 == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert af.f1 + af.f2 == pytest.approx(0.9 * mg, rel=1e-6), "the motors spun up while resting"
    for _ in range(1000):  # above weight: lift-off
        af.step(1.2 * mg, 0.0, 0.001)
    assert not af.on_ground and af.z > 0.05 and af.zd > 0
    for _ in range(3000):  # motors off: it falls and stays on the ground, never below it
        af.step(0.0, 0.0, 0.001)
        assert af.z >= 0.0
    assert af.on_ground and af.zd == 0.0
    assert af.impacts == 1 and af.last_impact_speed_m_s > 1.0
    assert af.max_impact_speed_m_s == af.last_impact_speed_m_s


def test_thrust_to_force_uses_the_true_hover_thrust():
    p = PlantParams.flight()
    af = Airframe(p, 0.4)
    assert af.thrust_to_force(0.4) == pytest.approx(p.m * p.g)
    assert af.thrust_to_force(0.8) == pytest.approx(2 * p.m * p.g)


def _closed_loop(theta_sp: float, params: AttitudeControlParams, t_end: float = 1.5):
    p = PlantParams.flight()
    af = Airframe(p, 0.5, (0.0, 0.0, 100.0, 0.0, 0.0, 0.0), (0.5 * p.m * p.g,) * 2)
    ctrl = PitchRateController(params)
    hist = []
    dt = 0.001
    for k in range(int(t_end / dt)):
        rate_sp = ctrl.rate_setpoint(theta_sp, af.th)
        u2 = p.J * ctrl.angular_accel(rate_sp, af.thd, dt)
        af.step(p.m * p.g / math.cos(af.th), u2, dt)
        ctrl.saturated = af.clipped
        hist.append((k * dt, af.th, af.thd))
    return hist


@pytest.mark.parametrize("theta_sp", [0.05, 0.1, -0.1])
def test_attitude_step_response(theta_sp):
    hist = _closed_loop(theta_sp, AttitudeControlParams())
    final = hist[-1][1]
    assert final == pytest.approx(theta_sp, abs=0.003)
    peak = max(abs(th) for _, th, _ in hist)
    assert peak < abs(theta_sp) * 1.15, "overshoot below 15 %"
    t90 = next(t for t, th, _ in hist if abs(th) >= 0.9 * abs(theta_sp))
    assert t90 < 0.6


def test_tilt_and_rate_limits():
    params = AttitudeControlParams(tilt_max_deg=10.0, rate_max_deg_s=30.0)
    assert pitch_rate_setpoint(params, 1.0, 0.0) == pytest.approx(math.radians(30.0))
    hist = _closed_loop(1.0, params, t_end=3.0)
    assert hist[-1][1] == pytest.approx(math.radians(10.0), abs=0.005)
    assert max(abs(r) for _, _, r in hist) <= math.radians(30.0) * 1.1
    with pytest.raises(ValueError, match="tilt_max_deg"):
        AttitudeControlParams(tilt_max_deg=95.0)
    with pytest.raises(ValueError, match="rate_p_per_s"):
        AttitudeControlParams(rate_p_per_s=-1.0)
