"""The online hover-thrust estimate (offboard/hover_thrust.py) on a vertical point mass whose true hover thrust
the thrust map does not know, flown by a PD altitude loop without integral action (as Eq. 9)."""

from __future__ import annotations

import math

import pytest

from offboard.hover_thrust import HoverThrustEstimator

G = 9.81


def fly(true_hover: float, reported: float, *, estimate: bool, seconds: float = 20.0, dt: float = 0.004,
        z_ref: float = 1.0, start_z: float = 1.0) -> tuple[float, float, HoverThrustEstimator]:
    """Steady altitude error [m] and the final estimate."""
    est = HoverThrustEstimator(reported, G)
    z, zdot = start_z, 0.0
    for _ in range(int(seconds / dt)):
        u1 = G + (-4.0 * (z - z_ref) - 4.0 * zdot)  # Eq. 9 with m = 1, kz1 = kz2 = 4, level
        hover = est.value if estimate else reported
        thrust = u1 / G * hover
        zdot += (G * thrust / true_hover - G) * dt
        z += zdot * dt
        if estimate:
            est.update(dt, z, zdot, thrust, 0.0, 0.0, False)
    return z - z_ref, est.value, est


@pytest.mark.parametrize("true_hover", [0.4, 0.45, 0.55, 0.6])
def test_estimate_converges_to_the_true_hover_thrust_and_removes_the_offset(true_hover):
    err_without, _, _ = fly(true_hover, 0.5, estimate=False)
    # Without it the offset is d g / kz1 (0.49 m for 20 %): the campaign's lift-error finding.
    assert abs(err_without) == pytest.approx(abs(true_hover - 0.5) / 0.5 * G / 4.0, rel=0.01)
    err, hover, _ = fly(true_hover, 0.5, estimate=True)
    assert hover == pytest.approx(true_hover, rel=0.01)
    assert abs(err) < 0.01


def test_no_learning_on_the_ground_nor_while_clamped_nor_from_nan():
    est = HoverThrustEstimator(0.5, G)
    for _ in range(1000):  # sitting on the ground: the ground carries what the thrust does not
        est.update(0.004, 0.0, 0.0, 0.3, 0.0, 0.0, False)
    assert est.value == 0.5 and est.updates == 0
    for _ in range(1000):  # airborne but saturated: the measurement is not what the map asked for
        est.update(0.004, 1.0, 0.0, 0.3, 0.0, 0.0, True)
    assert est.value == 0.5
    for bad in (math.nan, math.inf):
        assert est.update(0.004, 1.0, bad, 0.5, 0.0, 0.0, False) == 0.5
    assert est.updates == 0


def test_estimate_stays_within_its_bounds():
    est = HoverThrustEstimator(0.5, G, bounds=(0.3, 0.7))
    for _ in range(20000):  # a hover that would need 0.95: the estimate stops at the bound
        est.update(0.004, 1.0, 0.0, 0.95, 0.0, 0.0, False)
    assert est.value == 0.7
    with pytest.raises(ValueError, match="hover_thrust"):
        HoverThrustEstimator(1.2, G)
