"""Autopilot parameters both ends name: the hover thrust, the offboard-loss timeout, ArduPilot's GUID_OPTIONS bit.

- Hover thrust: PX4 ``MPC_THR_HOVER``, ArduPilot ``MOT_THST_HOVER`` (DESIGN.md: ``thrust = u1 / (m g) * hover``).
- Offboard-loss timeout [s]: PX4 ``COM_OF_LOSS_T``, ArduPilot ``GUID_TIMEOUT``.
- ArduPilot ``GUID_OPTIONS`` bit 3 (``SetAttitudeTarget_ThrustAsThrust``, value 8, ``ArduCopter/mode.h``
  ``ModeGuided::Options``): without it GUIDED reads SET_ATTITUDE_TARGET's thrust as a climb rate (0.5 = hold).
"""

from __future__ import annotations

from interfaces.autopilot_modes import ARDUPILOT, PX4

__all__ = ["HOVER_THRUST_PARAM", "OFFBOARD_TIMEOUT_PARAM", "AP_GUID_OPTIONS", "AP_GUID_OPTIONS_THRUST_AS_THRUST"]

HOVER_THRUST_PARAM = {PX4: "MPC_THR_HOVER", ARDUPILOT: "MOT_THST_HOVER"}
OFFBOARD_TIMEOUT_PARAM = {PX4: "COM_OF_LOSS_T", ARDUPILOT: "GUID_TIMEOUT"}
AP_GUID_OPTIONS = "GUID_OPTIONS"
AP_GUID_OPTIONS_THRUST_AS_THRUST = 1 << 3
