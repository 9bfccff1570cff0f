"""What the loop learns from the vehicle before it may arm (``OffboardLoop``'s "prepare" command job): the hover
thrust, ArduPilot's GUID_OPTIONS, whether the autopilot boosts thrust with the tilt, and the command pipeline built
from them. Runs on the command runner (parameter reads wait for their PARAM_VALUE)."""

from __future__ import annotations

from offboard import autopilot_flavour as af
from offboard.command_pipeline import CommandPipeline
from offboard.config import OffboardConfig


def angle_boost(link, cfg: OffboardConfig, flavour: str) -> bool:
    """Does the autopilot divide our thrust by cos(tilt)? ArduPilot: ``ATC_ANGLE_BOOST`` (default 1,
    ``libraries/AC_AttitudeControl/AC_AttitudeControl.cpp``), its default when unreadable; PX4 does not."""
    mode = cfg.thrust.angle_boost
    if mode != "auto":
        return mode == "on"
    if flavour != af.ARDUPILOT:
        return False
    try:
        return bool(link.read_param("ATC_ANGLE_BOOST"))
    except Exception:  # noqa: BLE001 - a vehicle without the parameter: the real autopilot's default
        return True


def prepare_vehicle(link, cfg: OffboardConfig, hover_thrust: float | None, *, law, params) -> tuple[CommandPipeline,
                                                                                                    dict]:
    """The pipeline for this vehicle and the ``prepared`` event's fields; ``ValueError`` / link errors when the
    vehicle cannot be flown (hover thrust outside (0, 1), GUID_OPTIONS without thrust-as-thrust)."""
    info: dict = {"flavour": link.flavour}
    if hover_thrust is None:
        hover_thrust = float(link.read_hover_thrust())
        info["hover_thrust_source"] = "vehicle"
    else:
        info["hover_thrust_source"] = "config"
    if not 0.0 < hover_thrust < 1.0:
        raise ValueError(f"hover thrust {hover_thrust} is outside (0, 1)")
    info["hover_thrust"] = hover_thrust
    flavour = link.flavour
    if flavour == af.ARDUPILOT:
        link.require_thrust_as_thrust()
    info["angle_boost"] = boost = angle_boost(link, cfg, flavour)
    pipeline = CommandPipeline(cfg, hover_thrust, law=law, params=params, flavour=flavour, angle_boost=boost)
    info["torque_setpoint"] = pipeline.torque_setpoint
    return pipeline, info
