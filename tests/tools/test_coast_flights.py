"""Coast mode in whole flights (in memory, lockstep): a 1 s mocap dropout in the mission is flown through by every
law, a dropout longer than the coast window still ends in ``mocap_stale``, and with the window off it is today's
failsafe (``offboard.coast``)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from offboard.config import OffboardConfig
from offboard.flight_log import read_flight_log
from offboard.missions import SetpointMission
from tools import faults as F


def _mission():
    # the mission starts ~10.9 s into the flight (take-off and hover settle); the dropouts start at 12 s
    return SetpointMission([(0.0, -1.0, 1.0), (2.0, -1.5, 1.0)], 6.0, (-2.0, 1.0))


def _coast_events(summary):
    return [e for e in read_flight_log(summary["log"]).events if e.get("type") == "coast"]


@pytest.mark.parametrize("law", F.LAWS)
def test_every_law_flies_through_a_one_second_dropout(tmp_path, law):
    s = F.fly_faulted(law, F.FAULTS["mocap-dropout-1s"], mission=_mission(), out_dir=tmp_path, transport="memory")
    assert s["outcome"] == "completed", s.get("end_reason")
    assert s["failsafes"] == []
    start, end = _coast_events(s)
    assert start["phase"] == "start" and end["phase"] == "end" and end["reason"] == "tracking back"
    assert 0.7 < end["duration_s"] < 0.9  # 1 s without a tracked pose, less the 0.2 s mocap timeout
    # the first pose after the coast moved the prediction by its error, which is mostly the simulated PX4's linear
    # drag (1 N/(m/s), not in the model, barely learned yet) at the law's speed then: measured LB 3 mm (at rest),
    # NS 2.4 cm (0.1 m/s), HSC 8.8 cm (0.3 m/s), NLB 17 cm (0.7 m/s, in its first step); altitude 1-7 mm
    bound = {"lb": 0.03, "ns": 0.05, "hsc": 0.15, "nlb": 0.25}[law]
    assert max(abs(v) for v in end["correction_m"]) < bound, end
    assert abs(end["correction_m"][2]) < 0.02, end
    assert s["metrics"]["max_abs_z_error_m"] < 0.1


def test_a_dropout_longer_than_the_window_still_ends_in_mocap_stale(tmp_path):
    s = F.fly_faulted("ns", F.FAULTS["mocap-dropout-2s"], mission=_mission(), out_dir=tmp_path, transport="memory")
    assert s["outcome"] == "failsafe" and "mocap_stale" in s["failsafes"]
    start, end = _coast_events(s)
    assert "mocap_coast_s = 1.5 s" in end["reason"]
    fs = [e for e in read_flight_log(s["log"]).events if e.get("type") == "failsafe"]
    assert fs[0]["kind"] == "mocap_stale" and fs[0]["t"] == pytest.approx(12.0 + 1.5, abs=0.05)


def test_with_the_window_off_a_one_second_dropout_is_the_mocap_failsafe(tmp_path):
    cfg = OffboardConfig()
    base = replace(cfg, failsafe=replace(cfg.failsafe, mocap_coast_s=0.0))
    s = F.fly_faulted("lb", F.FAULTS["mocap-dropout-1s"], mission=_mission(), out_dir=tmp_path, transport="memory",
                      base=base)
    assert s["outcome"] == "failsafe" and "mocap_stale" in s["failsafes"]
    assert _coast_events(s) == []
