"""The simulated vehicle answers the MAVLink conformance script (``tools/transcript.py``) the way the real SITLs did:
``tests/sim_bridge/data/transcript-*.json`` were recorded from ArduCopter SITL and PX4 SIH SITL (``pvtol transcript
--sitl``). Differences on purpose are listed with their reason."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.sim_bridge.helpers import start_vehicle, vehicle_config
from tools.transcript import compare, record

DATA = Path(__file__).parent / "data"
ON_PURPOSE = {
    "ardupilot": (
        # the SITL has a simulated GPS, so it has a home (sent at once); indoors under mocap there is none until a
        # client sets the global origin (sim_bridge/home.py; GCS_Common.cpp send_home_position needs home_is_set)
        "request HOME_POSITION, no origin/sent",
    ),
    "px4": (
        # a subset, checked below: the vehicle has no data for ALTITUDE, ODOMETRY, GLOBAL_POSITION_INT, ...
        "unrequested_streams",
        # the real one stops ATTITUDE (not understood; nobody asks for 1 us); the vehicle serves its physics rate
        "interval ATTITUDE 1 us/rate",
        # 4 (Land) on purpose: PX4's 0 (Position) needs RC and a position estimate (sim_bridge/params.py) ...
        "param COM_OBL_RC_ACT/value",
        # ... so offboard loss lands here, where the real SIH (with GPS) returns to launch
        "setpoints stop for 3.5 s, armed on the ground/mode",
        # SIH has a simulated GPS and so a home: ACCEPTED; indoors, no home, and mavlink_receiver.cpp
        # handle_request_message_command DENIES a request whose stream sent nothing (sim_bridge/home.py)
        "request HOME_POSITION, no origin/ack",
    ),
}


@pytest.mark.realtime  # a real-time vehicle: the script's stream rates are measured on the wall clock
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_vehicle_answers_the_conformance_script_as_the_real_sitl(autopilot):
    reference = json.loads((DATA / f"transcript-{autopilot}.json").read_text())
    params = (("GUID_OPTIONS", 8),) if autopilot == "ardupilot" else ()  # as the SITL run was configured
    cfg, port = vehicle_config(autopilot, lockstep=False, params=params)
    v = start_vehicle(cfg)
    try:
        got = record(f"udpin:127.0.0.1:{port}", prearm_timeout_s=5.0)
    finally:
        v.stop()
        v.close()
    assert compare(reference, got, ignore=ON_PURPOSE[autopilot]) == []
    unasked = got["steps"]["unrequested_streams"]
    assert set(unasked) <= set(reference["steps"]["unrequested_streams"])
    for name, rate in unasked.items():
        assert rate == reference["steps"]["unrequested_streams"][name], name
