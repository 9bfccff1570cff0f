"""A signed flight end to end (issue 6, item 4): `pvtol vehicle` as its own process and the offboard loop, both with
the same key file and both requiring signing, lockstep over real UDP and Zenoh.

While the loop flies its mission a third client attacks the vehicle's MAVLink port: unsigned SET_ATTITUDE_TARGETs
(full thrust, 0.5 rad pitch) and unsigned forced disarms, forced disarms signed with another key, and a forced
disarm signed with the right key but captured before the flight and replayed during it. The flight completes, and
the vehicle's own summary counts exactly those frames as refused, by reason. The key appears nowhere in the
vehicle's output or in the flight log.
"""

from __future__ import annotations

import base64
import re
import threading
import time
from dataclasses import replace

from interfaces.mavlink import mavlink as M
from interfaces.mavlink import mavutil
from offboard.config import OffboardConfig
from offboard.flight_log import read_flight_log
from offboard.fly import run as fly_run
from offboard.missions import SetpointMission
from tests.conftest import free_udp_port
from tools.demo import fly_config, merge, to_toml, vehicle_process, vehicle_settings

KEY = bytes.fromhex("c4" * 8 + "1d" * 8 + "7e" * 8 + "52" * 8)
OTHER_KEY = bytes(range(100, 132))
MISSION = SetpointMission([(0.0, -2.0, 1.0), (3.0, -1.5, 1.0)], 6.0, (-2.0, 1.0))
N_SETPOINTS, N_DISARMS, N_FORGED, N_REPLAYS = 10, 10, 5, 5
FORCE_DISARM = 21196.0


def _client(port: int, sysid: int, key: bytes | None = None):
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def _disarm(conn):
    return conn.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_DISARM, 0, 0, 0, 0, 0)


def _capture_signed_disarm(port: int) -> bytes:
    """A key holder (sys 44) sends a signed forced disarm while the vehicle is still on the ground (harmless then);
    its bytes are what an eavesdropper would record."""
    holder = _client(port, 44, KEY)
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:  # until the vehicle is up and answers
            holder.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0)
            if holder.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2) is not None:
                break
        else:
            raise AssertionError("the vehicle never answered the key holder")
        msg = _disarm(holder)
        holder.mav.send(msg)
        return bytes(msg.get_msgbuf())
    finally:
        holder.close()


def test_signed_flight_completes_and_the_vehicle_refuses_what_is_not_signed(tmp_path):
    key_file = tmp_path / "pvtol.key"
    key_file.write_text(KEY.hex() + "\n")
    udp, local = free_udp_port(), free_udp_port()
    endpoint = f"tcp/127.0.0.1:{free_udp_port()}"
    signing = {"signing_key_file": str(key_file), "require_signing": True}
    settings = merge(vehicle_settings("px4", udp_port=udp, local_port=local, zenoh_listen=endpoint, lockstep=True),
                     {"mavlink": signing})
    base = OffboardConfig()
    base = replace(base, mavlink=replace(base.mavlink, **signing))
    cfg = fly_config("hsc", params="sim", udp_port=udp, zenoh_endpoint=endpoint, lockstep=True, autopilot="px4",
                     base=base)
    in_mission = threading.Event()
    attack_done = threading.Event()

    def attack(captured: bytes) -> None:
        in_mission.wait(60.0)
        spy, forger = _client(local, 42), _client(local, 43, OTHER_KEY)
        try:
            for i in range(max(N_SETPOINTS, N_DISARMS, N_FORGED, N_REPLAYS)):
                if i < N_SETPOINTS:
                    spy.mav.set_attitude_target_send(0, 1, 1, 7, [0.9689, 0.0, 0.2474, 0.0], 0, 0, 0, 1.0)
                if i < N_DISARMS:
                    spy.mav.send(_disarm(spy))
                if i < N_FORGED:
                    forger.mav.send(_disarm(forger))
                if i < N_REPLAYS:
                    spy.write(captured)
                time.sleep(0.002)
        finally:
            spy.close()
            forger.close()
            attack_done.set()

    def on_status(status: dict) -> None:
        if status["state"] == "mission":
            in_mission.set()

    with vehicle_process(to_toml(settings), tmp_path) as proc:
        captured = _capture_signed_disarm(local)
        attacker = threading.Thread(target=attack, args=(captured,), daemon=True)
        attacker.start()
        result = fly_run(cfg, mission=MISSION, log_path=tmp_path / "signed.mcap", max_duration_s=60.0,
                         on_status=on_status)
        attacker.join(10.0)
        assert proc.poll() is None, "the vehicle died"
    vehicle_log = (tmp_path / "vehicle.log").read_text(errors="replace")

    assert attack_done.is_set(), "the attack never ran (no mission state seen)"
    assert result.outcome == "completed", (result.outcome, vehicle_log[-2000:])
    link = result.counters["link"]
    assert link["signed_accepted"] > 100 and link["signature_rejected"] == 0
    # the vehicle's summary on exit: exactly the attack's frames refused, by reason
    m = re.search(r"signing on, required: (\d+) signed frames accepted; refused: unsigned (\d+), "
                  r"bad_signature (\d+), old_timestamp (\d+)", vehicle_log)
    assert m is not None, vehicle_log[-2000:]
    assert int(m[1]) > 100
    assert (int(m[2]), int(m[3]), int(m[4])) == (N_SETPOINTS + N_DISARMS, N_FORGED, N_REPLAYS)
    assert "refused unsigned SET_ATTITUDE_TARGET from sys 42 comp 190" in vehicle_log
    assert "refused bad signature COMMAND_LONG from sys 43 comp 190" in vehicle_log
    assert "refused old timestamp COMMAND_LONG from sys 44 comp 190" in vehicle_log

    # the key is nowhere: not in the vehicle's stdout/stderr, not in the flight log (only the file's path is)
    log_bytes = (tmp_path / "signed.mcap").read_bytes()
    for form in (KEY.hex(), KEY.hex().upper(), base64.b64encode(KEY).decode(), repr(KEY), str(list(KEY))):
        assert form not in vehicle_log
        assert form.encode() not in log_bytes
    assert KEY not in log_bytes
    flight_log = read_flight_log(tmp_path / "signed.mcap")
    assert flight_log.config["mavlink"]["signing_key_file"] == str(key_file)
