"""Crash detection: back on the ground without being asked to land (flight outcome ``crash``).

Once airborne (above ``AIRBORNE_M`` over the ground reference, ``offboard.landing.GroundReference``) in TAKEOFF or
MISSION, an altitude under ``GROUND_M`` or the autopilot's landed report is a crash. LAND is expected to reach the
ground and is never judged.
"""

from __future__ import annotations

from offboard.estimator import PlanarEstimate
from offboard.failsafe import Failsafe, FailsafeKind
from offboard.flight_state import FlightState
from offboard.landing import GroundReference

MAV_LANDED_STATE_ON_GROUND = 1
AIRBORNE_M = 0.3
GROUND_M = 0.05
_JUDGED = (FlightState.TAKEOFF, FlightState.MISSION)


class CrashCheck:
    """``check(state, snap, est)`` once per flying tick; ``airborne`` / ``crashed`` tell what it saw."""

    def __init__(self, ground: GroundReference) -> None:
        self.ground = ground
        self.airborne = False
        self.crashed = False

    def check(self, state: FlightState, snap, est: PlanarEstimate | None) -> Failsafe | None:
        """The crash failsafe, or None (``snap``: the link snapshot, for its ``landed_state``)."""
        if est is None:
            return None
        z = est.state.z - self.ground.z
        if z > AIRBORNE_M:
            self.airborne = True
        if not self.airborne or state not in _JUDGED:
            return None
        if z < GROUND_M or snap.landed_state == MAV_LANDED_STATE_ON_GROUND:
            self.crashed = True
            return Failsafe(FailsafeKind.CRASH, f"vehicle on the ground during {state.value} (z = {z:.3f} m)")
        return None
