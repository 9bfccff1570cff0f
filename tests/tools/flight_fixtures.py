"""Real demo flights for the offline-replay and report tests, flown once per test session.

Three short lockstep flights on the simulated PX4 vehicle, ``tools.demo.fly_demo``'s flights in memory
(``tests.conftest.fly_demo_in_memory``: the UDP + Zenoh flight bit for bit; these tests replay and report logs, and
over sockets a loaded machine could make a flight leave lockstep and abort, erroring every test of the group): the
HSC (an attitude law) and LB (a torque law, which goes through the torque -> attitude integrator), both as ``pvtol
fly`` flies them (take-off controller, hover-thrust learning, disturbance observer and attitude alignment:
``offboard.assist``), and LB paper-exact (``"lb-paper"``: the law alone, what a mocap-only replay can reproduce).
The test modules share them through ``demo_flights`` (a session cache, so the flights are flown once however many
modules ask).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from offboard.flight_result import FlightResult
from offboard.missions import SetpointMission

LAWS = ("hsc", "lb", "lb-paper")


def short_mission() -> SetpointMission:
    """One set-point, 8 s: takeoff to (-2, 1) m, then fly to x = 2 m."""
    return SetpointMission([(0.0, 2.0, 1.0)], 8.0, (-2.0, 1.0))


@dataclass(frozen=True)
class Flight:
    law: str
    log: Path
    result: FlightResult
    summary: dict


_CACHE: dict[str, dict[str, Flight]] = {}


def _fly(name: str, out: Path) -> Flight:
    from dataclasses import replace

    from offboard.config import OffboardConfig
    from tests.conftest import POSE_TIMEOUT_S, fly_demo_in_memory

    law, _, variant = name.partition("-")
    base = replace(OffboardConfig(), lockstep_pose_timeout_s=POSE_TIMEOUT_S)
    if variant == "paper":
        base = replace(base, assist=replace(base.assist, enabled=False))
    result, summary = fly_demo_in_memory(law, out_dir=out / name, mission=short_mission(), max_duration_s=120.0,
                                         base=base)
    assert result.outcome == "completed", summary
    return Flight(law, Path(result.log_path), result, summary)


def demo_flights(tmp_path_factory) -> dict[str, Flight]:
    """``{"hsc": Flight, "lb": Flight, "lb-paper": Flight}``; flown on first use."""
    if "flights" not in _CACHE:
        out = tmp_path_factory.mktemp("demo_flights")
        # One after the other, in this process. Flown side by side (one process each) they were hardly faster on a
        # loaded 2-vCPU machine, and the simultaneous start-up sometimes stalled a loop for over 1 s at its second
        # tick, so that its vehicle left lockstep and the flight aborted ("Offboard not possible: no setpoint
        # stream"): 2 of 6 pairs, against 0 of 5 pairs flown in turn.
        _CACHE["flights"] = {law: _fly(law, out) for law in LAWS}
    return _CACHE["flights"]
