"""MAVSDK 4 (in-process binding) runs MAVSDK-Python's stock offboard flows against both vehicle flavours.

(These are the flows ported call for call to the 4.x API; the example files themselves run literally on
``mavsdk-grpc`` in ``test_mavsdk_grpc_examples.py``.)

What the real autopilots do with them (and so the vehicle):

- PX4: ``action.arm()`` in Hold, one setpoint, ``offboard.start()`` at once -> OFFBOARD accepted (Commander's
  ``UserModeIntention::change`` with ``OffboardChecks``: a setpoint younger than COM_OF_LOSS_T, no minimum
  streaming time; ``src/modules/commander/HealthAndArmingChecks/checks/offboardCheck.cpp``), MAVSDK streams the
  setpoint at 20 Hz, ``offboard.stop()`` switches to Hold (MAVSDK ``offboard_impl.cpp``).
- ArduPilot: MAVSDK maps "Offboard" to Copter GUIDED (4) (``system_impl.cpp``
  ``flight_mode_to_ardupilot_copter_mode``); without a position estimate ArduCopter refuses it with
  "Mode change to GUIDED failed: requires position" (``ArduCopter/mode.cpp`` ``Copter::set_mode``) and
  MAV_RESULT_FAILED, so the example takes its failure path and disarms. (This project flies ArduPilot in
  GUIDED_NOGPS, which MAVSDK has no name for.)
- Health (MAVSDK ``telemetry_impl.cpp`` from SYS_STATUS, ``sim_bridge.health``): armable, gyro / accel / compass
  calibrated, local position ok; no global position and no home indoors (PX4's HOME_POSITION stream needs a global
  home, ``src/modules/mavlink/streams/HOME_POSITION.hpp``; ArduPilot's home needs an EKF origin).
"""

from __future__ import annotations

import asyncio

import pytest

pytest.importorskip("mavsdk")

from tests.clients.mavsdk_examples import health, offboard_attitude, offboard_attitude_rate  # noqa: E402
from tests.clients.vehicle_observer import Altitudes  # noqa: E402
from tests.sim_bridge.helpers import start_vehicle, vehicle_config  # noqa: E402


def _fly(autopilot: str, flow):
    cfg, port = vehicle_config(autopilot, lockstep=False)
    v = start_vehicle(cfg)
    obs = Altitudes(v)
    out: list[str] = []
    try:
        asyncio.run(asyncio.wait_for(flow(f"udpin://127.0.0.1:{port}", out), 60.0))
    finally:
        obs.close()
        stats = v.stats()
        v.stop()
        v.close()
    return out, obs, stats


@pytest.mark.parametrize("flow", [offboard_attitude, offboard_attitude_rate], ids=["attitude", "attitude_rate"])
def test_px4_flavour_flies_the_stock_offboard_example(flow):
    out, obs, stats = _fly("px4", flow)
    assert not [line for line in out if "failed" in line], out
    assert out[-1] == "-- Stopping offboard"
    assert obs.modes[:3] == ["HOLD", "OFFBOARD", "HOLD"], obs.modes
    assert max(obs.z) > 1.0  # 60 % thrust against a 0.49 hover: it climbed
    assert stats["autopilot_counters"]["setpoints_accepted"] > 50  # MAVSDK's 20 Hz stream
    assert stats["autopilot_counters"]["mode_rejected"] == 0
    if flow is offboard_attitude:
        assert stats["autopilot_counters"]["roll_yaw_ignored"] > 0  # the example rolls; the PVTOL flies pitch only


@pytest.mark.parametrize("flow", [offboard_attitude, offboard_attitude_rate], ids=["attitude", "attitude_rate"])
def test_ardupilot_flavour_refuses_guided_and_the_example_disarms(flow):
    out, obs, stats = _fly("ardupilot", flow)
    assert out[-2:] == ["Starting offboard mode failed with error code: FAILED", "-- Disarming"], out
    assert obs.modes == ["STABILIZE"]
    assert max(obs.z) < 0.05
    assert stats["autopilot_counters"]["mode_rejected"] == 1
    assert not stats["armed"]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_health_is_as_the_real_autopilot_reports_it_indoors(autopilot):
    cfg, port = vehicle_config(autopilot, lockstep=False)
    v = start_vehicle(cfg)
    try:
        h, _home = asyncio.run(asyncio.wait_for(health(f"udpin://127.0.0.1:{port}"), 30.0))
    finally:
        v.stop()
        v.close()
    assert h.is_armable
    assert h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok and h.is_magnetometer_calibration_ok
    assert not h.is_global_position_ok and not h.is_home_position_ok
    if autopilot == "px4":  # LOCAL_POSITION_NED streams unasked at 30 Hz; ArduPilot's POSITION group is off
        assert h.is_local_position_ok


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_home_is_set_once_the_global_origin_is(autopilot):
    """SET_GPS_GLOBAL_ORIGIN (sent with MAVSDK's mavlink_direct) gives both autopilots a global position and a home
    at the current position (``sim_bridge.home``); MAVSDK's home-position retry (REQUEST_MESSAGE every 2 s) gets it."""
    cfg, port = vehicle_config(autopilot, lockstep=False)
    v = start_vehicle(cfg)
    try:
        h, home = asyncio.run(asyncio.wait_for(
            health(f"udpin://127.0.0.1:{port}", settle_s=4.5, origin=(473977420, 85455940, 488000)), 30.0))
    finally:
        v.stop()
        v.close()
    assert h.is_home_position_ok and home is not None
    assert home.latitude_deg == pytest.approx(47.397742, abs=1e-5)
    assert home.absolute_altitude_m == pytest.approx(488.0, abs=0.1)
