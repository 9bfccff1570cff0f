"""MAVSDK-Python's stock offboard examples, step for step, on the MAVSDK 4 in-process binding (pip ``mavsdk``).

``examples/offboard_attitude.py`` of MAVSDK-Python (the gRPC wrapper, now ``mavsdk-grpc``) and its body-rate twin
(the ``offboard_velocity_body.py`` flow with ``set_attitude_rate``, as ``offboard_from_stream/
attitude_rate_sender_example.py`` sends it) are written for ``from mavsdk import System``; MAVSDK 4 renamed the
API (``mavsdk.asyncio``: ``Mavsdk`` + ``first_autopilot``, one object per plugin). The calls, their order, values
and sleeps are the examples'; only the connection address (and the discovery call the new API needs) differs.
Each returns the lines it printed, so a test can check the path it took.
"""

from __future__ import annotations

import asyncio
import json

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkMessage
from mavsdk.asyncio.plugins.offboard import Attitude, AttitudeRate, OffboardAsync, OffboardError
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

__all__ = ["offboard_attitude", "offboard_attitude_rate", "connect"]


async def connect(address: str, timeout_s: float = 10.0):
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(address)
    drone = await sdk.first_autopilot(timeout_s)
    if drone is None:
        raise TimeoutError(f"no autopilot at {address} within {timeout_s} s")
    return sdk, drone


async def _arm_and_start(action, offboard, initial_setpoint, out: list[str]) -> bool:
    """The examples' common opening: arm, the initial setpoint (an awaitable), start offboard; on failure disarm."""
    out.append("-- Arming")
    await action.arm()
    out.append("-- Setting initial setpoint")
    await initial_setpoint
    out.append("-- Starting offboard")
    try:
        await offboard.start()
    except OffboardError as error:
        out.append(f"Starting offboard mode failed with error code: {error.result.name}")
        out.append("-- Disarming")
        await action.disarm()
        return False
    return True


async def _stop(offboard, out: list[str]) -> None:
    """The examples' common ending: stop offboard (MAVSDK switches to Hold), report a failure."""
    out.append("-- Stopping offboard")
    try:
        await offboard.stop()
    except OffboardError as error:
        out.append(f"Stopping offboard mode failed with error code: {error.result.name}")


async def offboard_attitude(address: str, out: list[str]) -> None:
    """examples/offboard_attitude.py: arm, one attitude setpoint, start offboard at once, roll +-30 at 60 %."""
    sdk, drone = await connect(address)
    offboard = OffboardAsync(drone)
    if not await _arm_and_start(ActionAsync(drone), offboard, offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0)), out):
        sdk.destroy()
        return
    out.append("-- Roll 30 at 60% thrust")
    await offboard.set_attitude(Attitude(30.0, 0.0, 0.0, 0.6))
    await asyncio.sleep(2)
    out.append("-- Roll -30 at 60% thrust")
    await offboard.set_attitude(Attitude(-30.0, 0.0, 0.0, 0.6))
    await asyncio.sleep(2)
    out.append("-- Roll 0 at 60% thrust")
    await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.6))
    await asyncio.sleep(2)
    await _stop(offboard, out)
    sdk.destroy()


async def offboard_attitude_rate(address: str, out: list[str]) -> None:
    """The offboard_velocity_body.py flow with body rates: arm, zero rates, start, climb, pitch, level, stop."""
    sdk, drone = await connect(address)
    offboard = OffboardAsync(drone)
    initial = offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.0))
    if not await _arm_and_start(ActionAsync(drone), offboard, initial, out):
        sdk.destroy()
        return
    out.append("-- Climb at 60% thrust")
    await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.6))
    await asyncio.sleep(2)
    out.append("-- Pitch up at 5 deg/s")
    await offboard.set_attitude_rate(AttitudeRate(0.0, 5.0, 0.0, 0.55))
    await asyncio.sleep(1)
    out.append("-- Pitch down at 5 deg/s")
    await offboard.set_attitude_rate(AttitudeRate(0.0, -5.0, 0.0, 0.55))
    await asyncio.sleep(1)
    await _stop(offboard, out)
    sdk.destroy()


async def health(address: str, settle_s: float = 2.5, origin: tuple[int, int, int] | None = None):
    """``telemetry.health()`` after ``settle_s`` of telemetry (SYS_STATUS at 5 Hz on PX4; ArduPilot is asked).

    ``origin`` (lat, lon [1e-7 deg], alt [mm]): first set the global origin with SET_GPS_GLOBAL_ORIGIN through
    MAVSDK's ``mavlink_direct`` plugin, as an indoor setup does; returns ``(health, home or None)``."""
    sdk, drone = await connect(address)
    tel = TelemetryAsync(drone)
    if origin is not None:
        fields = {"target_system": 1, "latitude": origin[0], "longitude": origin[1], "altitude": origin[2],
                  "time_usec": 0}
        await MavlinkDirectAsync(drone).send_message(
            MavlinkMessage("SET_GPS_GLOBAL_ORIGIN", 0, 0, 1, 1, json.dumps(fields)))
    await tel.set_rate_health(5.0)  # ArduPilot sends SYS_STATUS only when asked (MAV1_EXT_STAT = 0)
    await asyncio.sleep(settle_s)
    h = await tel.health()
    home = await tel.home() if h.is_home_position_ok else None
    sdk.destroy()
    return h, home
