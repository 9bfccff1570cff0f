"""sim_bridge.plant: Eqs. 2-4, Eq. 8 mixing, motor limits and lag, RK4."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from controllers.types import PlanarState
from sim_bridge.plant import (
    Plant,
    PlantParams,
    derivatives,
    hover_state,
    mix,
    rk4_step,
    saturate_motors,
    unmix,
)
from sim_bridge.pvtol_dynamics import coefficients, lag_stages, rk4_body, rk4_motors, rk4_motors_held

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)


# -- Eqs. 2-4 ----------------------------------------------------------------------------------------------------------
def test_derivatives_hand_computed_with_eps():
    # theta = pi/6: sin = 1/2, cos = sqrt(3)/2. m = 1.5, J = 0.2, eps = 0.1, u1 = 12, u2 = 0.5.
    p = PlantParams(m=1.5, J=0.2, g=9.81, eps=0.1)
    state = (0.3, 0.5, 1.2, -0.4, math.pi / 6, 0.7)
    d = derivatives(state, 12.0, 0.5, p)
    # eps is the paper's (at J = 1): the coupling force is eps (1 kg m^2 / J) u2 = 0.1 * 5 * 0.5 = 0.25 N
    # m xdd = -u1 sin + 0.25 cos = -6 + 0.25 * 0.8660254 = -5.78349365
    # m zdd = u1 cos + 0.25 sin - m g = 10.39230485 + 0.125 - 14.715 = -4.19769515
    assert_allclose(d, (0.5, -5.78349365 / 1.5, -0.4, -4.19769515 / 1.5, 0.7, 2.5), rtol=1e-8)


def test_derivatives_eps_zero_is_eqs_5_to_7():
    p = PlantParams(m=2.0, J=0.5)
    d = derivatives((0.0, 0.0, 0.0, 0.0, 0.2, 0.0), 20.0, 1.0, p)
    assert_allclose(d[1], -20.0 * math.sin(0.2) / 2.0, rtol=1e-12)
    assert_allclose(d[3], 20.0 * math.cos(0.2) / 2.0 - p.g, rtol=1e-12)
    assert d[5] == 2.0


def test_sign_convention_nose_up_tilts_thrust_backwards():
    p = PlantParams()
    d = derivatives((0.0, 0.0, 1.0, 0.0, 0.1, 0.0), p.m * p.g, 0.0, p)
    assert d[1] < 0.0  # nose up (theta > 0) accelerates towards -x
    assert derivatives((0, 0, 1, 0, 0, 0), p.m * p.g, 0.3, p)[5] > 0.0  # u2 > 0 pitches nose up


# -- Eq. 8 -------------------------------------------------------------------------------------------------------------
def test_motor_1_is_front_positive_u2_means_front_pushes_harder():
    f1, f2 = mix(10.0, 0.5, 0.25)
    assert f1 > f2
    assert_allclose((f1, f2), (6.0, 4.0))
    assert_allclose(unmix(6.0, 4.0, 0.25), (10.0, 0.5))


@given(finite, finite, st.floats(min_value=0.01, max_value=5.0))
def test_mix_unmix_round_trip(u1, u2, l):
    assert_allclose(unmix(*mix(u1, u2, l), l), (u1, u2), rtol=1e-9, atol=1e-9)


@given(finite, finite, st.floats(min_value=0.01, max_value=5.0))
def test_unmix_mix_round_trip(f1, f2, l):
    assert_allclose(mix(*unmix(f1, f2, l), l), (f1, f2), rtol=1e-9, atol=1e-9)


# -- saturation --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("f1", "f2", "expected"),
    [
        (3.0, 4.0, (3.0, 4.0, False)),
        (-1.0, 4.0, (0.0, 4.0, True)),
        (3.0, 7.5, (3.0, 5.0, True)),
        (9.0, -2.0, (5.0, 0.0, True)),
        (0.0, 5.0, (0.0, 5.0, False)),
    ],
)
def test_saturate_motors_clips_and_reports(f1, f2, expected):
    assert saturate_motors(f1, f2, 5.0) == expected


def test_saturate_motors_unlimited_passes_everything():
    assert saturate_motors(-3.0, 1e6, None) == (-3.0, 1e6, False)


def test_plant_clips_motor_commands_and_counts():
    p = PlantParams(f_max=6.0)
    plant = Plant(p, hover_state())
    plant.step(10.0, 0.0, 1e-3)  # 5 N each: fine
    assert not plant.clipped and plant.clip_count == 0
    plant.step(10.0, 2.0, 1e-3)  # f1 = 5 + 4 = 9 > 6, f2 = 1
    assert plant.clipped and plant.clip_count == 1
    assert plant.motor_forces == (6.0, 1.0)
    assert_allclose(plant.thrust_torque(), (7.0, 0.25 * 5.0))
    plant.step(10.0, -3.0, 1e-3)  # f2 = 5 + 6 = 11 -> 6, f1 = -1 -> 0
    assert plant.motor_forces == (0.0, 6.0) and plant.clip_count == 2


# -- motor lag ---------------------------------------------------------------------------------------------------------
def test_motor_lag_step_response_time_constant():
    tau = 0.05
    p = PlantParams(g=0.0, motor_tau_s=tau)
    plant = Plant(p, hover_state(), motor_forces=(0.0, 0.0))
    dt = 1e-3
    crossing = None
    for k in range(1, 400):
        plant.step(2.0, 0.0, dt)  # 1 N per motor commanded
        f1, f2 = plant.motor_forces
        assert f1 == pytest.approx(f2)
        if crossing is None and f1 >= 1.0 - math.exp(-1.0):
            crossing = k * dt
    assert crossing == pytest.approx(tau, abs=1.5 * dt)
    assert plant.motor_forces[0] == pytest.approx(1.0 - math.exp(-plant.t / tau), rel=1e-6)


def test_motor_lag_long_step_is_substepped_and_stable():
    p = PlantParams(g=0.0, motor_tau_s=0.01)
    plant = Plant(p, hover_state(), motor_forces=(0.0, 0.0))
    for _ in range(10):
        plant.step(2.0, 0.0, 0.05)  # 5 tau per step
    assert plant.motor_forces[0] == pytest.approx(1.0, abs=1e-6)


def test_motor_lag_defaults_to_hover_forces():
    p = PlantParams(motor_tau_s=0.03)
    plant = Plant(p, hover_state(z=2.0))
    assert plant.motor_forces == (p.hover_force_n, p.hover_force_n)
    for _ in range(100):
        plant.step(p.m * p.g, 0.0, 1e-3)
    assert_allclose(plant.state.as_tuple(), (0.0, 0.0, 2.0, 0.0, 0.0, 0.0), atol=1e-12)


# -- RK4 ---------------------------------------------------------------------------------------------------------------
def test_rk4_convergence_order_is_four():
    # y' = -2 t y, y(0) = 1 -> y(1) = exp(-1)
    def fun(t, y):
        return (-2.0 * t * y[0],)

    errors = []
    for n in (8, 16, 32, 64):
        y, t, h = (1.0,), 0.0, 1.0 / n
        for _ in range(n):
            y = rk4_step(fun, t, y, h)
            t += h
        errors.append(abs(y[0] - math.exp(-1.0)))
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]
    assert all(3.7 < o < 4.3 for o in orders), orders


def test_rk4_calls_fun_at_the_four_stages():
    times = []

    def fun(t, y):
        times.append(t)
        return (0.0,)

    rk4_step(fun, 1.0, (0.0,), 0.1)
    assert_allclose(times, (1.0, 1.05, 1.05, 1.1))


# -- Plant -------------------------------------------------------------------------------------------------------------
@given(st.floats(-0.8, 0.8), st.floats(-3.0, 3.0), st.floats(0.0, 12.0), st.floats(0.0, 12.0),
       st.floats(0.0, 12.0), st.floats(0.0, 12.0), st.sampled_from((0.001, 0.004, 0.015)))
def test_rk4_motors_held_is_the_composed_step_float_for_float(th, thd, f1, f2, c1, c2, h):
    # the vehicle's written-out hot path against lag_stages + rk4_body + accelerations composed (rk4_motors used
    # to be exactly that): the same floats, not just close ones (flights must repeat bit for bit)
    k = coefficients(PlantParams(m=1.3, J=0.03, eps=0.05, drag_kdv=0.2, drag_kdw=0.01), drag=True)
    y = (0.4, -0.7, 1.2, 0.3, th, thd)
    (a1, a2, a3, a4), f1_new = lag_stages(f1, c1, 0.03, h)
    (b1, b2, b3, b4), f2_new = lag_stages(f2, c2, 0.03, h)
    stages = [(a + b, 0.2 * (a - b)) for a, b in ((a1, b1), (a2, b2), (a3, b3), (a4, b4))]
    composed = (*rk4_body(k, 0.0, y, h, stages), f1_new, f2_new)
    assert rk4_motors_held(k, 0.2, 0.03, *y, f1, f2, h, c1, c2) == composed
    assert rk4_motors(k, 0.2, 0.03, 0.0, (*y, f1, f2), h, (c1, c2)) == composed


def test_plant_free_fall_and_hover_exact():
    p = PlantParams()
    plant = Plant(p, hover_state(z=10.0))
    for _ in range(1000):
        plant.step(0.0, 0.0, 1e-3)
    assert plant.t == pytest.approx(1.0)
    assert plant.state.z == pytest.approx(10.0 - 0.5 * p.g, rel=1e-12)
    assert plant.state.zdot == pytest.approx(-p.g, rel=1e-12)
    hover = Plant(p, hover_state(x=1.0, z=1.0))
    for _ in range(1000):
        hover.step(p.m * p.g, 0.0, 1e-3)
    assert hover.state == PlanarState(1.0, 0.0, 1.0, 0.0, 0.0, 0.0)


def test_plant_tilted_constant_thrust_matches_closed_form():
    p = PlantParams(m=2.0)
    th = 0.2
    plant = Plant(p, (0.0, 0.0, 0.0, 0.0, th, 0.0))
    u1 = 25.0
    for _ in range(500):
        plant.step(u1, 0.0, 2e-3)
    t = plant.t
    assert plant.state.x == pytest.approx(-0.5 * u1 / p.m * math.sin(th) * t * t, rel=1e-10)
    assert plant.state.z == pytest.approx(0.5 * (u1 / p.m * math.cos(th) - p.g) * t * t, rel=1e-10)
    xdd, zdd, thdd = plant.accelerations()
    assert_allclose((xdd, zdd, thdd), (-u1 / p.m * math.sin(th), u1 / p.m * math.cos(th) - p.g, 0.0))


def test_plant_rejects_bad_step_arguments():
    plant = Plant()
    with pytest.raises(ValueError, match="dt"):
        plant.step(9.81, 0.0, 0.0)
    with pytest.raises(ValueError, match="command"):
        plant.step(float("nan"), 0.0, 1e-3)
    with pytest.raises(ValueError, match="state"):
        Plant(PlantParams(), (0.0, 1.0))


# -- PlantParams -------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("m", 0.0),
        ("m", -1.0),
        ("J", 0.0),
        ("l", -0.1),
        ("g", -9.81),
        ("eps", float("inf")),
        ("f_max", 0.0),
        ("motor_tau_s", -0.01),
        ("m", float("nan")),
        ("J", "1"),
    ],
)
def test_plant_params_range_checks_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf"PlantParams\.{field}\b"):
        PlantParams(**{field: value})


def test_plant_params_defaults_are_the_paper_scenario_and_flight_preset_limits():
    p = PlantParams()
    assert (p.m, p.J, p.eps, p.f_max, p.motor_tau_s) == (1.0, 1.0, 0.0, None, 0.0)
    f = PlantParams.flight()
    assert f.f_max == pytest.approx(f.m * f.g) and f.motor_tau_s > 0
    assert PlantParams.flight(m=2.0).f_max == pytest.approx(2.0 * f.g)
