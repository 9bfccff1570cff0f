"""``[sim] gps_location``: a vehicle with a GPS fix from boot, as PX4's SIH SITL (the setup MAVSDK-Python's examples
assume), seen by a plain pymavlink client.

- SYS_STATUS has MAV_SYS_STATUS_SENSOR_GPS present, enabled and healthy (PX4 ``streams/SYS_STATUS.hpp`` from the
  health report's gps component; ArduPilot ``GCS::update_sensor_status_flags``); indoors (the default) it is absent.
- The global origin and home are set at boot from the first fix, at the boot position (PX4 EKF2
  ``EKF/gps_control.cpp`` takes the origin from GPS, Commander ``HomePosition.cpp`` sets home while disarmed;
  ArduCopter ``Copter::update_home_from_EKF``), so HOME_POSITION is answered with no SET_GPS_GLOBAL_ORIGIN.
"""

from __future__ import annotations

import pytest

from interfaces.mavlink import mavlink as M
from sim_bridge.config import config_from_mapping
from tests.sim_bridge.helpers import Client, start_vehicle, vehicle_config

LOCATION = (47.397742, 8.545594, 488.0)
GPS_BIT = M.MAV_SYS_STATUS_SENSOR_GPS


def _sys_status(c: Client):
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_SYS_STATUS)).result == M.MAV_RESULT_ACCEPTED
    return c.wait_for("SYS_STATUS", 2.0)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_gps_bit_and_home_at_boot(autopilot):
    cfg, port = vehicle_config(autopilot, lockstep=False, sim={"gps_location": LOCATION})
    v = start_vehicle(cfg)
    c = Client(port, autopilot)
    try:
        c.wait_for("HEARTBEAT", 5.0)
        s = _sys_status(c)
        for bits in (s.onboard_control_sensors_present, s.onboard_control_sensors_enabled,
                     s.onboard_control_sensors_health):
            assert bits & GPS_BIT
        req = float(M.MAVLINK_MSG_ID_HOME_POSITION)
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, req).result == M.MAV_RESULT_ACCEPTED
        hp = c.wait_for("HOME_POSITION", 2.0)
        assert abs(hp.latitude - 473977420) < 10 and abs(hp.longitude - 85455940) < 10
        assert abs(hp.altitude - 488000) < 10
        # the origin is the GPS's: a later SET_GPS_GLOBAL_ORIGIN does not move it (both keep an origin once set)
        c.conn.mav.set_gps_global_origin_send(1, 0, 0, 0, 0)
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, req).result == M.MAV_RESULT_ACCEPTED  # handled after it, in order
        assert v.home.origin == pytest.approx(LOCATION)
        assert abs(c.wait_for("HOME_POSITION", 2.0).latitude - 473977420) < 10
    finally:
        c.close()
        v.stop()
        v.close()


def test_no_gps_indoors_by_default():
    cfg, port = vehicle_config("px4", lockstep=False)
    v = start_vehicle(cfg)
    c = Client(port, "px4")
    try:
        c.wait_for("HEARTBEAT", 5.0)
        s = _sys_status(c)
        assert not (s.onboard_control_sensors_present | s.onboard_control_sensors_health) & GPS_BIT
        assert v.home.origin is None and v.home.home is None
    finally:
        c.close()
        v.stop()
        v.close()


@pytest.mark.parametrize("bad", [[100.0, 0.0, 0.0], [47.0, 8.0], [47.0, 8.0, float("nan")]])
def test_gps_location_must_be_a_place_on_earth(bad):
    with pytest.raises(ValueError, match="gps_location"):
        config_from_mapping({"sim": {"gps_location": bad}})
