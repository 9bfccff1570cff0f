"""A flight against the simulated vehicle against `pvtol sim --control-rate 250` on the same scenario (in memory:
the UDP + Zenoh flight bit for bit, tests/tools/test_memory_flight.py; the claim is the metrics, not the wires).

The vehicle is configured so its attitude loop is Eq. 64's PD (k_theta = P_att * P_rate = 2 * 8 = 16, k_thetadot =
P_rate = 8) with ideal actuators. The one thing an attitude+thrust setpoint cannot carry is Eq. 64's thetadot_d
feed-forward, so the sim side runs the HSC with ``thetadot_d_feedforward=False``: then the two agree within a few
percent. The default vehicle (PX4-like gains, motor limits and lag) and the printed Eq. 64 are compared in
docs/results/loopback-flights.md.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from controllers import registry
from tools.metrics import scenario_metrics
from tools.scenario import run_scenario

MATCHED_VEHICLE = {
    "attitude_control": {"attitude_p_per_s": 2.0, "rate_p_per_s": 8.0, "rate_i_per_s2": 0.0,
                         "rate_max_deg_s": 2000.0, "tilt_max_deg": 60.0},
    # the paper's plant: no SIH drag, and the true hover thrust equal to the MPC_THR_HOVER the loop reads (the PX4
    # flavour's default airframe is SIH's: drag 1 N/(m/s) and hover 0.4905 against MPC_THR_HOVER 0.5)
    "airframe": {"motor_limits": False, "motor_tau_s": 0.0, "drag_kdv": 0.0, "drag_kdw": 0.0, "hover_thrust": 0.5},
}


class _NoFeedForward:
    """The HSC with Eq. 64 as an autopilot attitude loop applies it (no thetadot_d term)."""

    name = "hsc"
    presets = ("sim",)

    def __init__(self) -> None:
        self._law = registry.get("hsc")

    def preset(self, name):
        return replace(self._law.preset(name), thetadot_d_feedforward=False)

    def compute(self, t, state, ref, params):
        return self._law.compute(t, state, ref, params)


def test_hsc_flight_matches_sim(fly):
    result, summary = fly("hsc", vehicle=MATCHED_VEHICLE, transport="memory")
    assert result.outcome == "completed"
    flown = summary["metrics"]
    sim = scenario_metrics(run_scenario(_NoFeedForward(), control_rate_hz=250).signals())
    for key in ("iae", "ise", "itae", "itse"):
        assert flown["x"][key] == pytest.approx(sim["x"][key], rel=0.05), (key, flown["x"], sim["x"])
    # Settling is a threshold crossing on the HSC's slow final approach into the 5 cm band: the 120 Hz mocap and
    # the estimator's velocity lag (25 ms) move it by up to 2.4 s (with 1 kHz mocap the last segment matches to
    # 0.01 s; docs/results/loopback-flights.md). The integrals above are the tight comparison.
    for a, b in zip(flown["settling_time_s"], sim["settling_time_s"], strict=True):
        assert a == pytest.approx(b, abs=2.5)
    assert flown["peak_abs_theta_rad"] == pytest.approx(sim["peak_abs_theta_rad"], rel=0.1)
