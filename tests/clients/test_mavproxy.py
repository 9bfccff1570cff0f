"""MAVProxy 1.8 driven as a process against both vehicle flavours: what its console shows is what it shows against
the real autopilot.

- Parameters: MAVProxy asks for ``@PARAM/param.pck?withdefaults=1`` over MAVFTP first. ArduPilot serves it
  (``AP_Filesystem_Param.cpp``; ``sim_bridge.param_pack``): "Received N parameters (ftp)", defaults included. PX4
  NAKs it (``mavlink_ftp.cpp``: kErrFileNotFound), so MAVProxy falls back to PARAM_REQUEST_LIST at its next 1 s
  check instead of after its ~11 s FTP timeout.
- ``wp list`` / ``fence list`` / ``rally list``: MISSION_COUNT per mission type (``sim_bridge.mission_protocol``):
  PX4 0 everywhere; ArduPilot's mission holds home at seq 0 (count 1), fence and rally 0.
- ArduPilot: ARMING_CHECK 1 and the SYS_STATUS fence bits (present, healthy) keep MAVProxy quiet about "Arming
  checks disabled" and "fence breach". Against real PX4 MAVProxy says both (PX4 has neither ARMING_CHECK nor
  SYS_STATUS geofence bits, ``streams/SYS_STATUS.hpp``), and so it does here.
- ``arm throttle`` accepted; ``takeoff`` refused (no position indoors: ArduCopter FAILED, PX4 TEMPORARILY_REJECTED);
  LAND accepted; ``param set`` stores and echoes the value.
"""

from __future__ import annotations

import time

import pytest

from tests.clients.mavproxy_process import MavproxyProcess
from tests.sim_bridge.helpers import start_vehicle, vehicle_config

HOVER = {"px4": "MPC_THR_HOVER", "ardupilot": "MOT_THST_HOVER"}
REFUSED = {"px4": "TEMPORARILY_REJECTED", "ardupilot": "FAILED"}


@pytest.fixture(params=["px4", "ardupilot"])
def session(request):
    autopilot = request.param
    cfg, port = vehicle_config(autopilot, lockstep=False)
    v = start_vehicle(cfg)
    mp = MavproxyProcess(f"udpin:127.0.0.1:{port}")
    try:
        yield autopilot, v, mp
    finally:
        mp.close()
        v.stop()
        v.close()


def test_mavproxy_downloads_parameters_lists_missions_and_commands(session):
    autopilot, v, mp = session
    t_detect, _ = mp.expect(r"Detected vehicle 1:1", 20.0)
    t_params, m = mp.expect(r"Received (\d+) parameters( \(ftp\))?", 8.0)  # inside MAVProxy's ~11 s FTP timeout
    assert int(m.group(1)) == len(v.params)
    assert (m.group(2) is not None) is (autopilot == "ardupilot")
    assert t_params - t_detect < 5.0
    assert v.services.counters["ftp"] >= 1  # it did try MAVFTP first

    mp.send("wp list")
    n_wp = 1 if autopilot == "ardupilot" else 0
    mp.expect(rf"Requesting {n_wp} waypoints")
    if autopilot == "ardupilot":
        mp.expect(r"^16 0 0\.0+ 0\.0+ ")  # home, MAV_CMD_NAV_WAYPOINT, not set
    mp.send("fence list")
    mp.expect(r"Requesting 0 fence items")
    mp.send("rally list")
    mp.expect(r"Requesting 0 rally items")

    mp.send(f"param set {HOVER[autopilot]} 0.45")
    mp.send("arm throttle")
    mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
    mp.send("takeoff 2")
    mp.expect(rf"Got COMMAND_ACK: NAV_TAKEOFF: {REFUSED[autopilot]}")
    # MAVProxy 1.8.75's ``mode`` command fails before sending for PX4 ("required argument is not a float", the same
    # against a real PX4); its ``long`` command sends the DO_SET_MODE QGC and MAVSDK send (AUTO.LAND: 1, 4, 6)
    mp.send("mode LAND" if autopilot == "ardupilot" else "long DO_SET_MODE 1 4 6")
    mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
    mp.expect(r"LAND", 3.0)
    assert v.autopilot.mode.key == "LAND"
    assert v.params.stored(HOVER[autopilot]) == pytest.approx(0.45)

    # MAVProxy says "Arming checks disabled" on the HEARTBEAT that shows it armed (1 Hz), right after its "ARMED";
    # that HEARTBEAT may come after the LAND above on a loaded machine
    deadline = time.monotonic() + 5.0
    while not any(text.split("> ")[-1] == "ARMED" for _t, text in mp.lines) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    said = "\n".join(text for _t, text in mp.lines)
    quiet = autopilot == "ardupilot"
    assert ("Arming checks disabled" in said) is not quiet
    assert ("fence breach" in said) is not quiet
