"""Collective force ``u1`` [N] -> normalized thrust setpoint in [0, 1] (DESIGN.md "MAVLink").

    thrust = u1 / (m g) * hover_thrust,   clamped to [thrust_min, thrust_max]

``hover_thrust`` is the normalized thrust that holds the vehicle in hover: PX4 ``MPC_THR_HOVER``, ArduPilot
``MOT_THST_HOVER`` (read from the vehicle by the link, or overridden in the config). The map is linear in force:
it is exact at hover and as good as the autopilot's own thrust linearisation elsewhere (PX4 ``THR_MDL_FAC``,
ArduPilot ``MOT_THST_EXPO``); a wrong ``hover_thrust`` shows up as a steady altitude error that the laws' altitude
loop must absorb.

Every clamp is counted (``ThrustMap.clamped_low`` / ``clamped_high``) and reported per call (``ThrustResult``), so the
loop can log it and the "thrust saturated for too long" failsafe can time it. A non-finite ``u1`` raises
``ValueError`` (the NaN-command failsafe catches it before: a NaN must never be sent as thrust).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from interfaces.records import one_call_init


@one_call_init  # built every tick (interfaces.records)
@dataclass(frozen=True)
class ThrustResult:
    """``thrust`` (sent), ``unclamped`` (before the clamp), ``clamp``: -1 low, 0 none, +1 high."""

    thrust: float
    unclamped: float
    clamp: int

    @property
    def clamped(self) -> bool:
        return self.clamp != 0


def thrust_from_force(u1: float, m: float, g: float, hover_thrust: float, thrust_min: float = 0.0,
                      thrust_max: float = 1.0) -> ThrustResult:
    """The map of the module docstring, without counting."""
    if not math.isfinite(u1):
        raise ValueError(f"u1 must be finite, got {u1!r}")
    raw = u1 / (m * g) * hover_thrust
    if raw < thrust_min:
        return ThrustResult(thrust_min, raw, -1)
    if raw > thrust_max:
        return ThrustResult(thrust_max, raw, 1)
    return ThrustResult(raw, raw, 0)


class ThrustMap:
    """``u1`` -> thrust for one vehicle, counting clamps. Construct once the hover thrust is known.

    ``m`` [kg], ``g`` [m/s^2]: the model the law uses (its params). ``hover_thrust`` in (0, 1).
    ``thrust_min`` / ``thrust_max``: limits, 0 <= min < hover < max <= 1.
    """

    def __init__(self, m: float, g: float, hover_thrust: float, thrust_min: float = 0.0,
                 thrust_max: float = 1.0) -> None:
        for name, v in (("m", m), ("g", g)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(hover_thrust) and 0.0 < hover_thrust < 1.0):
            raise ValueError(f"hover_thrust must be in (0, 1), got {hover_thrust!r}")
        if not (0.0 <= thrust_min < hover_thrust < thrust_max <= 1.0):
            raise ValueError(
                f"thrust limits must satisfy 0 <= thrust_min < hover_thrust < thrust_max <= 1, got "
                f"thrust_min={thrust_min!r}, hover_thrust={hover_thrust!r}, thrust_max={thrust_max!r}"
            )
        self.m, self.g = float(m), float(g)
        self.hover_thrust = float(hover_thrust)
        self.thrust_min, self.thrust_max = float(thrust_min), float(thrust_max)
        self.clamped_low = 0
        self.clamped_high = 0
        self.calls = 0

    @property
    def clamp_count(self) -> int:
        return self.clamped_low + self.clamped_high

    def __call__(self, u1: float) -> ThrustResult:
        result = thrust_from_force(u1, self.m, self.g, self.hover_thrust, self.thrust_min, self.thrust_max)
        self.calls += 1
        if result.clamp < 0:
            self.clamped_low += 1
        elif result.clamp > 0:
            self.clamped_high += 1
        return result

    def force_from_thrust(self, thrust: float) -> float:
        """Inverse map [N] (for logs and tests)."""
        return thrust / self.hover_thrust * self.m * self.g
