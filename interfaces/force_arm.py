"""The force values of MAV_CMD_COMPONENT_ARM_DISARM ``param2`` ("magic numbers"), and what they skip.

- PX4 (``src/modules/commander/Commander.cpp``, ``VEHICLE_CMD_COMPONENT_ARM_DISARM``): 21196 for both directions.
  Commander calls ``arm(reason, cmd.from_external || !forced)``, so a force-arm sent over MAVLink still runs the
  arming checks; only the forced disarm (in flight) takes effect.
- ArduPilot (``libraries/GCS_MAVLink/GCS.h``): ``magic_force_arm_value`` 2989 skips the pre-arm checks (not the
  mandatory ones), ``magic_force_disarm_value`` 21196 allows disarming in flight.
"""

from __future__ import annotations

from interfaces.autopilot_modes import ARDUPILOT, FLAVOURS, PX4

__all__ = ["PX4_FORCE_MAGIC", "AP_FORCE_ARM_MAGIC", "AP_FORCE_DISARM_MAGIC", "force_magic",
           "force_arm_skips_checks"]

PX4_FORCE_MAGIC = 21196.0
AP_FORCE_ARM_MAGIC = 2989.0
AP_FORCE_DISARM_MAGIC = 21196.0


def force_magic(flavour: str, arm: bool) -> float:
    """COMPONENT_ARM_DISARM param2 that forces the arm (``arm``) or the disarm."""
    if flavour == PX4:
        return PX4_FORCE_MAGIC
    if flavour == ARDUPILOT:
        return AP_FORCE_ARM_MAGIC if arm else AP_FORCE_DISARM_MAGIC
    raise ValueError(f"flavour must be one of {FLAVOURS}, got {flavour!r}")


def force_arm_skips_checks(flavour: str) -> bool:
    """Whether a forced arm over MAVLink skips the arming checks (ArduPilot yes, PX4 no)."""
    if flavour in FLAVOURS:
        return flavour == ARDUPILOT
    raise ValueError(f"flavour must be one of {FLAVOURS}, got {flavour!r}")
