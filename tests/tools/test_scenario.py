"""tools.scenario: the paper's Sec. 4 scenario with the real laws and with a stand-in law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from controllers.types import Command
from sim_bridge.plant import Plant, PlantParams
from tools.metrics import scenario_metrics
from tools.scenario import run_scenario

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def hsc_default():
    """The default scenario (dt = 1 ms, law at every RK4 stage) for the HSC, once for the module."""
    return run_scenario("hsc")


def _segment_end_errors(r):
    """|x - x_r| at the last sample of every segment."""
    ends = [round(s / r.dt) - 1 for s in r.switch_times[1:]] + [len(r.t) - 1]
    return [abs(r.state[k, 0] - r.reference[k, 0]) for k in ends]


# -- the default scenario, once ----------------------------------------------------------------------------------------
def test_default_scenario_layout_and_convergence(hsc_default):
    r = hsc_default
    n = 60001
    assert r.t.shape == (n,) and r.state.shape == (n, 6) and r.reference.shape == (n, 2)
    assert r.u1.shape == r.u2.shape == r.theta_d.shape == (n,)
    assert r.t[-1] == pytest.approx(60.0) and r.dt == 1e-3
    assert r.law_evaluations == 4 * 60000  # law at every RK4 stage
    assert_allclose(r.state[0], (-2.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    # set-points 2, 4, 5 switched at 0, 20, 40 s; z_d = 1
    assert r.reference[0, 0] == 2.0 and r.reference[19999, 0] == 2.0
    assert r.reference[20000, 0] == 4.0 and r.reference[40000, 0] == 5.0
    assert np.all(r.reference[:, 1] == 1.0)
    assert max(_segment_end_errors(r)) < 0.05
    m = scenario_metrics(r.signals(), r.switch_times)
    assert all(s is not None and s < 20.0 for s in m["settling_time_s"])
    assert np.all(np.isfinite(r.theta_d))  # the HSC imposes an attitude
    assert r.diverged_at_s is None


def test_zoh_250hz_stays_close_to_the_continuous_law(hsc_default):
    zoh = run_scenario("hsc", control_rate_hz=250)
    assert zoh.law_evaluations == 15000
    assert np.max(np.abs(zoh.state[:, 0] - hsc_default.state[:, 0])) < 0.01
    assert np.max(np.abs(zoh.state[:, 2] - hsc_default.state[:, 2])) < 0.002
    assert np.max(np.abs(zoh.state[:, 4] - hsc_default.state[:, 4])) < 0.1 * DEG
    a = scenario_metrics(hsc_default.signals(), hsc_default.switch_times)
    b = scenario_metrics(zoh.signals(), zoh.switch_times)
    for k in ("iae", "ise", "itae", "itse"):
        assert b["x"][k] == pytest.approx(a["x"][k], rel=0.01)
    assert_allclose(b["settling_time_s"], a["settling_time_s"], atol=0.05)
    # the command is held: piecewise constant over 4 steps
    assert np.all(zoh.u2[0:4] == zoh.u2[0]) and zoh.u2[4] != zoh.u2[3]


# -- every law reaches its set-points ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("law", "params", "segment_s"),
    [
        ("lb", "sim", 120.0),  # slowest pole -k4 = -0.1 1/s: needs long segments
        ("lb", "exp", 120.0),
        ("nlb", "sim", 20.0),
        ("nlb", "exp", 20.0),
        ("ns", "sim", 20.0),
        ("hsc", "sim", 20.0),
    ],
)
def test_each_law_drives_the_scenario_to_its_setpoints(law, params, segment_s):
    r = run_scenario(law, params, switch_times=(0.0, segment_s, 2 * segment_s), t_end=3 * segment_s, dt=5e-3)
    assert r.diverged_at_s is None
    assert max(_segment_end_errors(r)) < 0.05
    assert abs(r.state[-1, 2] - 1.0) < 0.01
    assert abs(r.state[-1, 4]) < 0.5 * DEG


def test_lb_does_not_settle_within_the_papers_20_s_segments():
    r = run_scenario("lb", dt=5e-3)
    m = scenario_metrics(r.signals(), r.switch_times)
    assert m["settling_time_s"] == [None, None, None]


# -- far set-point: bounded attitude -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def far_runs():
    return {
        law: run_scenario(law, setpoints=(50.0,), switch_times=(0.0,), t_end=40.0, dt=5e-3)
        for law in ("nlb", "ns", "hsc")
    }


@pytest.mark.parametrize("law", ["ns", "hsc"])
def test_saturated_laws_keep_attitude_bounded_far_from_the_setpoint(far_runs, law):
    r = far_runs[law]
    assert np.max(np.abs(r.state[:, 4])) < 5.0 * DEG
    assert r.state[-1, 0] > 20.0  # it does travel towards x_r = 50 m


def test_nlb_attitude_grows_with_the_distance(far_runs):
    near = run_scenario("nlb", dt=5e-3, t_end=20.0, setpoints=(2.0,), switch_times=(0.0,))
    far = np.max(np.abs(far_runs["nlb"].state[:, 4]))
    assert far > 45.0 * DEG
    assert far > 2.0 * np.max(np.abs(near.state[:, 4]))


# -- plant options -----------------------------------------------------------------------------------------------------
def test_ideal_model_classical_altitude_exact_and_eps_produces_a_drop():
    ideal = run_scenario("nlb", "exp", dt=5e-3)
    coupled = run_scenario("nlb", "exp", dt=5e-3, eps=0.1)
    assert np.max(np.abs(ideal.state[:, 2] - 1.0)) < 1e-6
    assert scenario_metrics(coupled.signals())["max_altitude_drop_m"] > 0.05
    assert coupled.plant.eps == 0.1


def test_mass_mismatch_gives_a_steady_altitude_offset():
    r = run_scenario("ns", dt=1e-2, mass_scale=1.02)
    # Eq. 9 with the law's mass: m_p g = m_l (g + kz1 (z_d - z))  ->  z_d - z = 0.02 g / kz1 / 1.02 * 1.02
    expected = 0.02 * 9.81 / 4.0
    assert 1.0 - r.state[-1, 2] == pytest.approx(expected, rel=1e-3)
    assert r.plant.m == pytest.approx(1.02)


def test_motor_limit_clips_and_degrades_nlb_altitude():
    r = run_scenario("nlb", dt=5e-3, plant=PlantParams(f_max=0.8 * 9.81))
    assert r.clipped_evaluations > 0
    assert np.all(r.u_applied[:, 0] <= 2 * 0.8 * 9.81 + 1e-9)
    assert scenario_metrics(r.signals())["max_altitude_drop_m"] > 0.05


def test_motor_lag_path_converges_to_the_direct_path(standin_law):
    kw = {"dt": 1e-3, "t_end": 10.0, "setpoints": (2.0,), "switch_times": (0.0,)}
    direct = run_scenario(standin_law, **kw)
    errors = []
    for tau in (4e-3, 2e-3):
        lagged = run_scenario(standin_law, plant=PlantParams(motor_tau_s=tau), **kw)
        assert lagged.law_evaluations == direct.law_evaluations
        errors.append(np.max(np.abs(lagged.state - direct.state)))
    assert errors[1] < 0.02
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.2)  # first order in tau


@pytest.mark.parametrize("plant", [PlantParams(), PlantParams(f_max=6.0, motor_tau_s=0.03)])
def test_zoh_scenario_matches_a_manual_loop_over_plant_step(standin_law, plant):
    """The scenario's integrators and the stateful Plant are one model (sim_bridge.pvtol_dynamics): under a ZOH law
    the same trajectory, float for float."""
    dt, hold, n = 1e-3, 4, 2000
    r = run_scenario(
        standin_law,
        dt=dt,
        t_end=n * dt,
        control_rate_hz=1 / (hold * dt),
        setpoints=(2.0,),
        switch_times=(0.0,),
        plant=plant,
    )
    from controllers.types import Reference

    p = standin_law.preset("sim")
    ref = Reference.setpoint(2.0, 1.0)
    pl = Plant(plant, r.state[0])
    states = [pl.state.as_tuple()]
    for k in range(n):
        if k % hold == 0:
            c = standin_law.compute(k * dt, pl.state, ref, p)
        pl.step(c.u1, c.u2, dt)
        states.append(pl.state.as_tuple())
    assert np.array_equal(r.state, np.array(states))


def test_law_objects_and_param_objects_are_accepted(standin_law):
    params = standin_law.preset("sim")
    r = run_scenario(standin_law, params, dt=1e-2, t_end=10.0, setpoints=(0.0,), switch_times=(0.0,))
    assert r.controller == "standin" and r.params_name == "custom"
    assert abs(r.state[-1, 0]) < 0.1


def test_torque_laws_have_no_theta_d():
    r = run_scenario("ns", dt=1e-2, t_end=1.0, setpoints=(2.0,), switch_times=(0.0,))
    assert np.all(np.isnan(r.theta_d))


# -- divergence and validation -----------------------------------------------------------------------------------------
class _Exploding:
    name = "exploding"

    def compute(self, t, state, ref, params):
        if t > 0.5:
            raise ZeroDivisionError("boom")
        return Command(9.81, 0.0)


class _Infinite(_Exploding):
    def compute(self, t, state, ref, params):
        return Command(9.81, float("inf") if t > 0.5 else 0.0)


@pytest.mark.parametrize("law", [_Exploding(), _Infinite()])
def test_divergence_truncates_the_run_and_reports_when(standin_law, law):
    r = run_scenario(law, standin_law.preset("sim"), dt=1e-2, t_end=2.0, setpoints=(0.0,), switch_times=(0.0,))
    assert r.diverged_at_s == pytest.approx(0.51, abs=0.011)
    assert len(r.t) == len(r.state) == len(r.u1) < 201
    assert np.all(np.isfinite(r.state))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"x0": (0.0, 1.0)}, "x0"),
        ({"setpoints": (1.0, 2.0)}, "setpoints"),
        ({"switch_times": (0.0, 40.0, 20.0)}, "switch_times"),
        ({"switch_times": (1.0, 20.0, 40.0)}, "switch_times"),
        ({"t_end": 0.0}, "t_end"),
        ({"dt": -1e-3}, "dt"),
        ({"t_end": 60.0005}, "t_end"),
        ({"control_rate_hz": 300.0}, "control_rate_hz"),
        ({"mass_scale": 0.0}, "mass_scale"),
        ({"plant": PlantParams(motor_tau_s=1e-3)}, "motor_tau_s"),
    ],
)
def test_bad_arguments_raise_naming_the_argument(standin_law, kwargs, name):
    with pytest.raises(ValueError, match=name):
        run_scenario(standin_law, **kwargs)


def test_unknown_preset_and_law_raise():
    with pytest.raises(ValueError, match="preset"):
        run_scenario("hsc", "nonsense")
    with pytest.raises(ValueError, match="law"):
        run_scenario("pid")
