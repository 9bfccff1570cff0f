"""PX4 SIH's linear drag (``src/modules/simulation/simulator_sih/sih.cpp`` ``Sih::generate_force_and_torques``:
``_Fa_E = -_KDV * _v_E``, ``_Ma_B = -_KDW * _w_B``; sih_params.c SIH_KDV 1.0 N/(m/s), SIH_KDW 0.025 N m/(rad/s)) in
the plant and the vehicle's fast integrator; the paper's plant unchanged without it."""

from __future__ import annotations

import math

import pytest

from sim_bridge.airframe import Airframe
from sim_bridge.config import VehicleConfig
from sim_bridge.plant import PlantParams, derivatives
from tests.sim_bridge.helpers import assert_airframe_steps_as_the_plant

DRAG = [
    PlantParams(drag_kdv=1.0, drag_kdw=0.025),
    PlantParams.flight(drag_kdv=1.0, drag_kdw=0.025),
    PlantParams.flight(drag_kdv=0.7, motor_tau_s=0.005, eps=-0.03, J=0.02, m=0.8),
    PlantParams(f_max=9.81, l=0.2, eps=0.05, drag_kdw=0.3),
]


def test_derivatives_with_and_without_drag():
    """With SIH_KDV / SIH_KDW the accelerations lose kdv v / m and kdw w / J; with both 0 they are the paper's
    Eqs. 2-4 operation for operation (the bit-for-bit tests in tests/sim_bridge/test_plant.py keep holding)."""
    y = (0.1, 0.8, 2.0, -0.5, 0.2, 0.3)
    p0 = PlantParams(eps=0.05)
    d0 = derivatives(y, 12.0, 0.4, p0)
    s, c = math.sin(0.2), math.cos(0.2)
    assert d0 == (0.8, (-12.0 * s + 0.05 * 0.4 * c) / 1.0, -0.5, (12.0 * c + 0.05 * 0.4 * s) / 1.0 - p0.g, 0.3,
                  0.4 / 1.0)
    p = PlantParams(eps=0.05, drag_kdv=1.0, drag_kdw=0.025)
    d = derivatives(y, 12.0, 0.4, p)
    assert d[1] == pytest.approx(d0[1] - 1.0 * 0.8)
    assert d[3] == pytest.approx(d0[3] - 1.0 * -0.5)
    assert d[5] == pytest.approx(d0[5] - 0.025 * 0.3)
    assert not p0.drag and p.drag
    with pytest.raises(ValueError, match="drag_kdv"):
        PlantParams(drag_kdv=-1.0)


@pytest.mark.parametrize("params", DRAG, ids=["ideal", "flight", "fast-lag", "limits+eps"])
def test_airframe_with_drag_equals_plant_step(params):
    assert_airframe_steps_as_the_plant(params, seed=7, steps=2000)


def test_terminal_velocity_and_angular_damping():
    """A tilt held with the weight carried: the horizontal speed tends to u1 sin(theta) / SIH_KDV (= g tan(theta)
    for 1 kg and 1 N/(m/s)) with time constant m / SIH_KDV; a spin decays with SIH_KDW / J."""
    p = PlantParams(drag_kdv=1.0, drag_kdw=0.025)
    theta = 0.2
    af = Airframe(p, 0.5, (0.0, 0.0, 100.0, 0.0, theta, 0.0), (0.0, 0.0))
    u1 = p.m * p.g / math.cos(theta)
    for _ in range(8000):
        af.step(u1, 0.0, 0.001)
    assert af.xd == pytest.approx(-p.g * math.tan(theta), rel=1e-3)  # nose-up tilts the thrust backwards
    assert abs(af.zd) < 1e-9
    assert af.accelerations()[0] == pytest.approx(0.0, abs=1e-3)
    spin = Airframe(p, 0.5, (0.0, 0.0, 100.0, 0.0, 0.0, 1.0), (0.0, 0.0))
    for _ in range(2000):
        spin.step(p.m * p.g, 0.0, 0.001)
    assert spin.thd == pytest.approx(math.exp(-0.025 * 2.0), rel=1e-6)


def test_px4_flavour_has_sih_drag_by_default_and_it_can_be_switched_off():
    """Defaults: PX4 flavour = SIH (SIH_KDV 1, SIH_KDW 0.025), ArduPilot none (SIM_Frame.cpp's quadratic and
    momentum drag are not emulated); ``[airframe] drag_kdv = 0, drag_kdw = 0`` gives the paper's plant."""
    px4 = VehicleConfig().true_airframe.plant_params()
    assert (px4.drag_kdv, px4.drag_kdw) == (1.0, 0.025)
    ap = VehicleConfig(autopilot="ardupilot").true_airframe.plant_params()
    assert not ap.drag
    off = VehicleConfig().with_overrides(airframe={"drag_kdv": 0.0, "drag_kdw": 0.0}).true_airframe.plant_params()
    assert not off.drag
