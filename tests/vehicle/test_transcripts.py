"""The simulated vehicle against recordings of the real autopilots (issue 10): the same scripted MAVLink sequence
(tools/transcript.py) that was played against ArduCopter SITL (ArduPilot master, 2025-10) and PX4 SITL SIH (main,
2026-03), recorded with `pvtol transcript --sitl ardupilot|px4` into tests/vehicle/data/, is played against `pvtol
vehicle`, set up as scripts/sitl/ sets up the SITL (ArduPilot: GUID_OPTIONS = 8), and must be answered the same way.

What the real autopilot does, and where its source says so:
- ArduCopter streams nothing on the port until asked (`libraries/GCS_MAVLink/GCS_Common.cpp`: SRn_ rates 0);
  SET_MESSAGE_INTERVAL faster than the scheduler allows is DENIED (`GCS_Common.cpp`, `GCS_MAVLINK::set_message_interval`
  and `cap_message_interval`);
  GUIDED_NOGPS is entered without any setpoint (`mode_guided_nogps.cpp`); armed on the ground at thrust 0 it stays
  landed (`land_detector.cpp`, land_complete is only cleared by a take-off) and a MAVLink disarm is accepted then
  (`AP_Arming_Copter::disarm`); without setpoints for GUID_TIMEOUT it levels and stays in the mode
  (`ModeGuided::angle_control_run`).
- PX4 streams its onboard-link set unasked (`src/modules/mavlink/mavlink_main.cpp`, `configure_streams`); its
  hover parameter MPC_THR_HOVER is 0.5 while SIH hovers at 0.4905 (`sih.cpp`).

``DEPARTURES`` lists, per flavour, what the simulated vehicle does differently on purpose or not yet, each with its
reason; the second test checks that every listed departure still differs, so a fixed one has to leave the list.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import free_tcp_port, free_udp_port
from tools.demo import to_toml, vehicle_process, vehicle_settings
from tools.transcript import compare, record

DATA = Path(__file__).parent / "data"

DEPARTURES: dict[str, dict[str, str]] = {
    "px4": {},
    "ardupilot": {},
}


def _sim_transcript(flavour: str, tmp_path: Path) -> dict:
    udp, local = free_udp_port(), free_udp_port()
    settings = vehicle_settings(flavour, udp_port=udp, local_port=local,
                                zenoh_listen=f"tcp/127.0.0.1:{free_tcp_port()}", lockstep=False)
    with vehicle_process(to_toml(settings), tmp_path):
        return record(f"udpin:127.0.0.1:{udp}", prearm_timeout_s=10.0)


@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def transcripts(request, tmp_path_factory):
    flavour = request.param
    reference = json.loads((DATA / f"transcript-{flavour}.json").read_text())
    return flavour, reference, _sim_transcript(flavour, tmp_path_factory.mktemp(flavour))


def test_the_simulated_vehicle_answers_the_recorded_sequence_like_the_real_autopilot(transcripts):
    flavour, reference, got = transcripts
    assert reference["flavour"] == got["flavour"] == flavour
    assert compare(reference, got, ignore=tuple(DEPARTURES[flavour])) == []


def test_every_listed_departure_still_differs(transcripts):
    flavour, reference, got = transcripts
    for name in DEPARTURES[flavour]:
        assert compare(reference, got, ignore=()) != [] and any(
            line.startswith(name.split("/")[0]) for line in compare(reference, got)), f"{name} no longer differs"
