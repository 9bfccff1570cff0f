"""Each law flies the paper mission against the simulated vehicle (both autopilot flavours among them), and reaches
its set-points.

The missions fly in memory (tests/e2e/conftest.py: the UDP + Zenoh flight bit for bit, at a fraction of the CPU):
their claims are the laws' tracking, not the wires. The lockstep determinism and the mocap forwarding fly over real
UDP and Zenoh."""

from __future__ import annotations

import math

import pytest

from offboard.missions import SetpointMission
from tests.e2e.conftest import segment_end_errors


# Every law and both flavours, not every pair (suite time): the fault campaign flies every law's paper mission on PX4,
# and test_sim_agreement the HSC's once more.
@pytest.mark.parametrize(("controller", "autopilot"),
                         [("nlb", "px4"), ("ns", "ardupilot"), ("hsc", "px4"), ("hsc", "ardupilot")])
def test_law_flies_paper_mission(fly, controller, autopilot):
    result, summary = fly(controller, autopilot=autopilot, transport="memory")
    assert result.outcome == "completed", summary
    assert summary["failsafes"] == []
    m = summary["metrics"]
    # Every set-point reached: settled within 0.05 m before the segment ended, and still there at its end.
    assert all(s is not None for s in m["settling_time_s"]), m["settling_time_s"]
    assert max(segment_end_errors(result)) < 0.05
    # NLB's pitch transients (22 deg) reach real motor limits through the rate loop, and its altitude dips by
    # ~0.12 m: the classical laws' altitude drop the paper reports from experiments (0 in the ideal `pvtol sim`).
    # The HSC's vertical authority is a few percent of hover (ERRATA.md): on the simulated vehicles, now with the
    # real autopilots' hover-thrust errors, thrust curve and SIH drag, its altitude wanders by 7-9 cm (real SITLs:
    # 9 cm on PX4, 1 cm on ArduCopter); the bar is issue 10's 0.15 m.
    assert m["max_abs_z_error_m"] < {"nlb": 0.2, "ns": 0.03, "hsc": 0.15}[controller], m["max_abs_z_error_m"]
    assert summary["mission_time_s"] == pytest.approx(60.0, abs=0.01)
    assert result.stats.nonfinite_commands == 0
    if controller == "hsc":
        # The virtual approach imposes bounded attitudes and never needs more thrust than the vehicle has.
        assert m["peak_abs_theta_rad"] < math.radians(10)
        assert result.stats.thrust_clamps == 0
    # The flight went through the whole sequence, in order.
    order = [e["to"] for e in result.events if e["type"] == "state"]
    assert order == ["stream_idle", "arming", "enter_offboard", "takeoff", "mission", "land", "spool_down", "disarm",
                     "done"]
    # How the real SITLs end every flight (docs/results/real-autopilots.md): PX4 detects the landing at thrust 0 and
    # takes our disarm (MulticopterLandDetector.cpp); ArduCopter in GUIDED_NOGPS never does and refuses it, so its LAND
    # finishes (land_detector.cpp update_throttle_mix, AP_Arming_Copter::disarm).
    assert summary["landing"] == {"px4": "disarmed", "ardupilot": "autopilot_land"}[autopilot], summary["landing"]


@pytest.mark.parametrize("autopilot", ["ardupilot"])
def test_lb_paper_mission_converges(fly, autopilot):
    """LB's slowest pole is -k4 = -0.1 1/s: in 20 s segments it converges but cannot settle (as in `pvtol sim`).
    Not on PX4: against SIH's drag the slow law creeps (end errors 1.9, 0.9, 0.01 m; real PX4 SITL: x IAE 105-113
    against 89), which the real-SITL table of docs/results/real-autopilots.md reports."""
    result, summary = fly("lb", autopilot=autopilot, transport="memory")
    assert result.outcome == "completed", summary
    errors = segment_end_errors(result)
    steps = [4.0, 2.0, 1.0]  # distance to each new set-point
    assert all(e < 0.3 * s for e, s in zip(errors, steps, strict=True)), errors


def test_lb_reaches_every_setpoint_with_time(fly):
    """Given segments of 50 s (five time constants of its slowest pole, -0.1 1/s: 4 m x e^-5 = 0.027 m), LB reaches
    every set-point of the paper's mission (on the ArduPilot vehicle: PX4 SIH's drag, compensated through the
    attitude loop's lag, leaves the slow law 6-13 cm short after 50 s)."""
    mission = SetpointMission([(0.0, 2.0, 1.0), (50.0, 4.0, 1.0), (100.0, 5.0, 1.0)], 150.0, (-2.0, 1.0))
    result, summary = fly("lb", autopilot="ardupilot", mission=mission, max_duration_s=230.0, transport="memory")
    assert result.outcome == "completed", summary
    assert max(segment_end_errors(result, (0.0, 50.0, 100.0))) < 0.05
    assert all(s is not None for s in summary["metrics"]["settling_time_s"])


def test_lockstep_flights_are_deterministic(fly):
    a, _ = fly("nlb", mission=SetpointMission([(0.0, 0.0, 1.0)], 6.0, (-2.0, 1.0)))
    b, _ = fly("nlb", mission=SetpointMission([(0.0, 0.0, 1.0)], 6.0, (-2.0, 1.0)))
    assert a.outcome == b.outcome == "completed"
    assert len(a.trace.t) == len(b.trace.t) > 1000
    assert a.trace.state == b.trace.state
    assert a.trace.u2 == b.trace.u2
    assert [e for e in a.events if e["type"] == "state"] == [e for e in b.events if e["type"] == "state"]


def test_mocap_forwarded_to_the_autopilot(fly):
    """With forward_mocap the vehicle receives the pose as VISION_POSITION_ESTIMATE at the configured rate."""
    from dataclasses import replace

    from offboard.config import OffboardConfig

    base = OffboardConfig()
    base = replace(base, mavlink=replace(base.mavlink, forward_mocap=True, forward_mocap_rate_hz=30.0))
    result, summary = fly("hsc", mission=SetpointMission([(0.0, -2.0, 1.0)], 4.0, (-2.0, 1.0)), base=base)
    assert result.outcome == "completed", summary
    assert result.stats.send_errors == 0
    vision = result.counters["vision_forward"]
    assert vision["message"] == "vision_position_estimate"  # PX4's external-vision input
    assert vision["send_errors"] == 0
    # ~13 s of tracked poses at 120 Hz forwarded at 30 Hz: the rate limit held.
    flown_s = result.stats.ticks / 250.0
    assert 0.8 * 30 * (flown_s - 1.5) < vision["sent"] <= 30 * flown_s + 1
    assert vision["skipped_rate"] > 2 * vision["sent"]
