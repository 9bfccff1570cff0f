"""Every law flown by `pvtol fly` against real autopilots: ArduCopter SITL (GUIDED_NOGPS) and PX4 SITL (SIH quad,
OFFBOARD), each started by scripts/sitl/ from a binary built from the autopilot's own source (issue 10).

Opt-in (marker ``sitl``): the binaries are the user's, named by PVTOL_ARDUCOPTER + PVTOL_ARDUCOPTER_DEFAULTS and
PVTOL_PX4 + PVTOL_PX4_ETC; without them every test skips and says which variable is missing. Each flight is real
time (~2-3 min with the SITL's start-up), so the whole set takes ~25 min:

    PVTOL_ARDUCOPTER=... PVTOL_ARDUCOPTER_DEFAULTS=... PVTOL_PX4=... PVTOL_PX4_ETC=... \\
        .venv/bin/python -m pytest -m sitl tests/sitl -v

The bar is the issue's: the paper mission completed with every law on both autopilots; NLB, NS and HSC settle
every set-point within 19 s with |z error| <= 0.15 m (LB's slowest pole, -0.1 1/s, cannot settle in a 20 s
segment: ERRATA.md); the flight ends disarmed on the ground.
"""

from __future__ import annotations

import pytest

from tools.sitl import SitlBinaries, fly_sitl

pytestmark = pytest.mark.sitl

LAWS = ("lb", "nlb", "ns", "hsc")
AUTOPILOTS = ("ardupilot", "px4")
SETTLING_LIMIT_S = 19.0
Z_ERROR_LIMIT_M = 0.15


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
def test_law_completes_the_paper_mission_on_the_real_autopilot(tmp_path, autopilot, law):
    binaries = SitlBinaries.from_env()
    if (why := binaries.missing(autopilot)) is not None:
        pytest.skip(f"no {autopilot} SITL: {why}")
    summary = fly_sitl(autopilot, law, work_dir=tmp_path, binaries=binaries)
    assert summary["outcome"] == "completed", (summary["outcome"], summary["failsafes"], summary["sitl"])
    assert summary["landing"] in ("disarmed", "auto_disarm", "autopilot_land"), summary["landing"]
    assert summary["autopilot"] == autopilot
    m = summary["metrics"]
    assert m is not None and summary["mission_time_s"] >= 59.9
    if law != "lb":
        settling = m["settling_time_s"]
        assert all(s is not None and s <= SETTLING_LIMIT_S for s in settling), settling
        assert m["max_abs_z_error_m"] <= Z_ERROR_LIMIT_M, m["max_abs_z_error_m"]
