"""SYS_STATUS sensor bits as each autopilot reports them indoors under mocap (no GPS, a calibrated compass).

MAVSDK's ``telemetry.health()`` and ground stations read these (MAVSDK ``telemetry_impl.cpp``
``process_sys_status``: ``is_armable`` = health & MAV_SYS_STATUS_PREARM_CHECK; the magnetometer, gyro and accel
calibration flags from present + health; global position from GPS, local position from GPS / optical flow /
VISION_POSITION or any LOCAL_POSITION_NED).

- PX4 (``src/modules/mavlink/streams/SYS_STATUS.hpp``): a component's bit is *present* when the health report has
  it, *healthy* when it has no arming-check or health error or warning, *enabled* when present (or unhealthy).
  Components here: gyro, accel, magnetometer (the SIH has one; indoors it stays present and calibrated, fused or
  not), barometer, battery, motors, attitude estimate (ATTITUDE_STABILIZATION and AHRS) and local position estimate
  (XY_POSITION_CONTROL); no GPS. MAV_SYS_STATUS_PREARM_CHECK is only ever set in *health*, when the health report
  says the vehicle can arm in the current mode (``can_arm_mode_flags & (1 << nav_state)``).
- ArduPilot (``libraries/GCS_MAVLink/GCS.cpp`` ``GCS::update_sensor_status_flags``, ``ArduCopter/GCS_Mavlink.cpp``
  ``update_vehicle_sensor_status_flags``): PREARM_CHECK always present, enabled while any arming check is enabled
  (``ARMING_CHECK`` != 0), healthy when armed or the pre-arm checks pass; the compass present/enabled/healthy;
  GEOFENCE present (FENCE_TYPE has circle / altitude fences), enabled with FENCE_ENABLE, healthy unless breached
  (this vehicle has no fence breach); the battery unhealthy after a battery failsafe. No GPS, no
  VISION_POSITION: the ArduPilot flavour flies GUIDED_NOGPS, the mocap goes to the offboard computer.
"""

from __future__ import annotations

from interfaces.mavlink import mavlink

__all__ = ["sys_status_bits"]

M = mavlink
_CORE = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
_PX4 = _CORE | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
_BATTERY = M.MAV_SYS_STATUS_SENSOR_BATTERY
_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
_GPS = M.MAV_SYS_STATUS_SENSOR_GPS
_FENCE = M.MAV_SYS_STATUS_GEOFENCE
_AP_FENCE_TYPES = 0b011  # FENCE_TYPE bits: max altitude (1), circle (2); a polygon (4) needs uploaded points


def can_arm(autopilot, t: float) -> bool:
    """The arming checks the emulated autopilot runs would pass now (in the current mode)."""
    return autopilot.mode.armable and autopilot.arming_problem(t) is None


def sys_status_bits(flavour: str, autopilot, params, t: float, gps: bool = False) -> tuple[int, int, int]:
    """(present, enabled, health) of SYS_STATUS for the flavour at sim time ``t`` [s]; ``gps``: the vehicle has a GPS
    with a 3D fix (``[sim] gps_location``), present, enabled and healthy on both (PX4 ``SYS_STATUS.hpp`` from the
    health report's gps component; ArduPilot ``GCS::update_sensor_status_flags``: present with a GPS configured,
    healthy with a 3D fix). MAVSDK's ``is_global_position_ok`` is this bit."""
    battery_ok = not autopilot.battery_critical
    core = _CORE | _GPS if gps else _CORE
    if flavour == "px4":
        px4 = _PX4 | _GPS if gps else _PX4
        present = enabled = px4
        health = px4 if battery_ok else px4 & ~_BATTERY
        if can_arm(autopilot, t):
            health |= _PREARM
        return present, enabled, health
    present = core | _PREARM
    enabled = core
    health = core if battery_ok else core & ~_BATTERY
    if int(params.get("ARMING_CHECK")) != 0:
        enabled |= _PREARM
        if autopilot.armed or can_arm(autopilot, t):
            health |= _PREARM
    if int(params.get("FENCE_TYPE")) & _AP_FENCE_TYPES:
        present |= _FENCE
        health |= _FENCE
        if int(params.get("FENCE_ENABLE")):
            enabled |= _FENCE
    return present, enabled, health
