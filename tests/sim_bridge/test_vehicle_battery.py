"""The simulated battery: sag with load, discharge, what BATTERY_STATUS / SYS_STATUS carry, and (opt-in) thrust per
motor command falling with the pack voltage."""

from __future__ import annotations

import pytest

from sim_bridge.sensors import Battery, BatteryParams
from tests.sim_bridge.test_vehicle_thrust import _hover_sim


def test_voltage_sags_with_load_and_falls_with_discharge():
    b = Battery(BatteryParams())
    idle = b.voltage_v
    b.update(0.01, 1.0, armed=True)  # hover current
    assert b.voltage_v == pytest.approx(idle - 10.0 * 0.02, abs=1e-3)  # I R sag
    before = b.remaining
    for _ in range(6000):
        b.update(0.01, 1.0, armed=True)  # one minute at hover: 10.5 A of 5 Ah
    assert b.remaining == pytest.approx(before - 10.5 * 60 / (5000 * 3.6), rel=1e-3)
    assert b.voltage_v < idle - 0.2


def test_thrust_scale_is_off_by_default_and_calibrated_to_a_full_pack_at_hover():
    assert Battery(BatteryParams(initial_pct=5.0)).thrust_scale() == 1.0
    full = Battery(BatteryParams(thrust_follows_voltage=True))
    full.update(0.01, 1.0, armed=True)
    assert full.thrust_scale() == pytest.approx(1.0, abs=1e-5)  # 0.01 s of discharge
    empty = Battery(BatteryParams(thrust_follows_voltage=True, initial_pct=0.0))
    empty.update(0.01, 1.0, armed=True)
    assert empty.thrust_scale() == pytest.approx(((4 * 3.5 - 0.21) / (4 * 4.2 - 0.21)) ** 2, rel=1e-6)
    with pytest.raises(ValueError, match="thrust_follows_voltage"):
        BatteryParams(thrust_follows_voltage=1)


def test_a_low_pack_sinks_at_the_full_pack_hover_thrust_only_when_enabled():
    """PX4 SIH hovers at 0.4905 with a full pack; at 30 % (cells at 3.71 V) the same command lifts ~(3.71/4.2)^2."""
    same = _hover_sim("px4", 0.4905, battery=BatteryParams(initial_pct=30.0))
    weak = _hover_sim("px4", 0.4905, battery=BatteryParams(initial_pct=30.0, thrust_follows_voltage=True))
    assert abs(same.airframe.zd) < 0.05
    assert weak.airframe.zd < -1.0  # sinking after 2 s
