"""MAVLink 2 signing on the simulated vehicle (issue 6, item 4), in process, real UDP on loopback.

What is checked: with a key and ``require_signing`` the vehicle signs every frame and refuses, counting each by
reason, an unsigned SET_ATTITUDE_TARGET and an unsigned forced disarm from a third client, a frame signed with
another key and a replayed signed frame (timestamp rule); the autopilot's own exceptions (RADIO_STATUS, ...) still
pass unsigned; SETUP_SIGNING (sent by ``MavlinkLink.send_setup_signing``) installs a key, saves it to the key file
(mode 0600) for the next start, and the all-zero key switches signing off; PX4 refuses to clear the key with an
unsigned SETUP_SIGNING, ArduPilot refuses any SETUP_SIGNING while armed; the TOML keys and CLI options; the key never
shows in a log line, a repr, the statistics or an error.
"""

from __future__ import annotations

import base64
import logging
import os
import time

import pytest

from interfaces import mavlink_signing
from interfaces.mavlink import mavutil
from offboard.mavlink_link import MavlinkLink
from sim_bridge.config import load_config
from tests.sim_bridge.helpers import Client, M, start_vehicle, vehicle_config
from tools.cli import build_parser
from tools.commands.vehicle import build_config

KEY = bytes.fromhex("3c" * 8 + "a5" * 8 + "17" * 8 + "e9" * 8)
OTHER_KEY = bytes(range(1, 33))
FORCE_DISARM = 21196.0


def key_forms(key: bytes = KEY) -> list[str]:
    return [key.hex(), key.hex().upper(), base64.b64encode(key).decode(), repr(key), str(list(key))]


def assert_no_key(text: str, key: bytes = KEY) -> None:
    for form in key_forms(key):
        assert form not in text


def wait_until(pred, timeout: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def intruder(vehicle, sysid: int = 42, compid: int = 190, key: bytes | None = None):
    """A third pymavlink client sending straight to the vehicle's UDP port (optionally signing with ``key``)."""
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{vehicle.udp_address[1]}", source_system=sysid,
                                      source_component=compid)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def signing_stats(vehicle) -> dict:
    return vehicle.stats()["mavlink"]["signing"]


def no_ack(c: Client, command: int, seconds: float = 0.3) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = c.recv(0.02)
        if m is not None and m.get_type() == "COMMAND_ACK" and m.command == command:
            return False
    return True


def signed_config(tmp_path, autopilot: str = "px4", *, require: bool = True, key: bytes | None = KEY):
    key_file = tmp_path / "vehicle.key"
    if key is not None:
        key_file.write_bytes(key.hex().encode() + b"\n")  # the 64-hex-character form
    return vehicle_config(autopilot, lockstep=False, mavlink={"signing_key_file": str(key_file),
                                                              "require_signing": require})


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_required_signing_refuses_unsigned_bad_and_replayed_frames(tmp_path, caplog, autopilot):
    caplog.set_level(logging.INFO)
    cfg, port = signed_config(tmp_path, autopilot)
    c = Client(port, autopilot)
    c.conn.setup_signing(KEY, sign_outgoing=True)
    v = start_vehicle(cfg)
    spy = intruder(v)
    forger = intruder(v, 43, 190, key=OTHER_KEY)
    try:
        hb = c.wait_for("HEARTBEAT", 3.0)  # pymavlink verifies it with KEY (an unsigned one would be refused)
        assert hb.get_signed()
        stamp = mavlink_signing.timestamp_now()
        sent = int.from_bytes(bytes(hb.get_msgbuf()[-12:-6]), "little")
        assert abs(sent - stamp) < 200_000, "outgoing timestamps follow the wall clock (within 2 s)"

        # the signed client arms; keep the bytes of its ARM for the replay below
        arm = c.conn.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        c.conn.mav.send(arm)
        captured = bytes(arm.get_msgbuf())
        assert c.wait_for("COMMAND_ACK", 3.0, lambda m: m.command == 400).result == M.MAV_RESULT_ACCEPTED
        assert v.autopilot.armed
        before = signing_stats(v)["rejected"]
        accepted_setpoints = dict(v.autopilot.counters)

        # an unsigned SET_ATTITUDE_TARGET and an unsigned forced disarm from a third client: ignored, counted
        spy.mav.set_attitude_target_send(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 1.0)
        spy.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_DISARM, 0, 0, 0, 0, 0)
        # the same forced disarm signed with another key
        forger.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_DISARM, 0, 0, 0, 0, 0)
        assert wait_until(lambda: signing_stats(v)["rejected"]["bad_signature"] == before["bad_signature"] + 1)
        assert no_ack(c, M.MAV_CMD_COMPONENT_ARM_DISARM)
        assert v.autopilot.armed
        assert dict(v.autopilot.counters) == accepted_setpoints  # the setpoint reached nothing

        # the signed client disarms; then its old ARM frame, replayed, is refused by the timestamp rule
        assert c.arm(False) == M.MAV_RESULT_ACCEPTED and not v.autopilot.armed
        spy.write(captured)
        assert wait_until(lambda: signing_stats(v)["rejected"]["old_timestamp"] == before["old_timestamp"] + 1)
        assert no_ack(c, M.MAV_CMD_COMPONENT_ARM_DISARM)
        assert not v.autopilot.armed

        # the autopilot's exception: RADIO_STATUS passes unsigned (PX4 and ArduPilot both list it)
        unhandled = v.counters["unhandled_messages"]
        spy.mav.radio_status_send(200, 180, 90, 20, 10, 0, 0)
        assert wait_until(lambda: v.counters["unhandled_messages"] == unhandled + 1)
        s = signing_stats(v)
        assert s["rejected"] == {"unsigned": before["unsigned"] + 2, "bad_signature": before["bad_signature"] + 1,
                                 "old_timestamp": before["old_timestamp"] + 1}
        assert s["accepted_unverified"]["unsigned"] == 1
        assert s["enabled"] and s["required"] and s["signed_accepted"] == 2  # the two commands of the signed client
        assert v.endpoint.stats()["links"]["udp"]["bad"] == 0  # signature refusals are not "bad frames"
    finally:
        v.stop()
        v.close()
        for conn in (spy, forger):
            conn.close()
        c.close()
    text = caplog.text
    assert "refused unsigned SET_ATTITUDE_TARGET from sys 42 comp 190" in text
    assert "refused bad signature COMMAND_LONG from sys 43 comp 190" in text
    assert "refused old timestamp COMMAND_LONG from sys 1 comp 191" in text
    assert "MAVLink signing on (key from" in text
    assert_no_key(text + repr(cfg) + repr(v.stats()) + repr(v.endpoint.stats()))


def test_setup_signing_installs_saves_and_clears_the_key(tmp_path, caplog):
    caplog.set_level(logging.INFO)
    cfg, port = signed_config(tmp_path, key=None)  # a key file path that does not exist yet
    key_file = tmp_path / "vehicle.key"
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", flavour="px4", heartbeat_rate_hz=20.0)
    v = start_vehicle(cfg)
    spy = intruder(v)
    try:
        assert link.wait_heartbeat(3.0)
        assert not signing_stats(v)["enabled"]
        # no key yet: unsigned frames pass, required or not (there is nothing to check them with)
        assert link.command_long(M.MAV_CMD_REQUEST_MESSAGE, [0.0]).ok

        link.send_setup_signing(KEY)
        assert wait_until(lambda: v.counters["setup_signing"] == 1)
        assert signing_stats(v)["enabled"] and link.signing_enabled
        assert key_file.read_bytes() == KEY and (key_file.stat().st_mode & 0o777) == 0o600
        assert wait_until(lambda: link.counters().signed_accepted > 0)  # the vehicle signs with the new key
        assert link.command_long(M.MAV_CMD_REQUEST_MESSAGE, [0.0]).ok
        unsigned = signing_stats(v)["rejected"]["unsigned"]
        spy.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert wait_until(lambda: signing_stats(v)["rejected"]["unsigned"] == unsigned + 1)
        assert not v.autopilot.armed
        # an unsigned SETUP_SIGNING cannot take the vehicle over either
        spy.mav.setup_signing_send(1, 1, list(OTHER_KEY), mavlink_signing.timestamp_now())
        assert wait_until(lambda: signing_stats(v)["rejected"]["unsigned"] == unsigned + 2)
        assert v.counters["setup_signing"] == 1 and key_file.read_bytes() == KEY
        assert link.counters().signature_rejected == 0
    finally:
        v.stop()
        v.close()

    # the next start signs with the saved key
    v = start_vehicle(cfg)
    try:
        assert wait_until(lambda: signing_stats(v)["enabled"])
        t0 = link.counters().signed_accepted
        assert wait_until(lambda: link.counters().signed_accepted > t0 + 5)
        assert link.counters().signature_rejected == 0
        # the all-zero key (signed with the current one): signing off, and the file holds the all-zero key
        link.send_setup_signing(bytes(32))
        assert wait_until(lambda: v.counters["setup_signing"] == 1)
        assert not signing_stats(v)["enabled"] and not link.signing_enabled
        assert key_file.read_bytes() == bytes(32)
        assert link.command_long(M.MAV_CMD_REQUEST_MESSAGE, [0.0]).ok
    finally:
        v.stop()
        v.close()
        spy.close()
        link.close()
    text = caplog.text
    assert "MAVLink signing key installed by SETUP_SIGNING from sys 1 comp 191, saved to" in text
    assert "MAVLink signing off: SETUP_SIGNING with the all-zero key" in text
    assert_no_key(text + repr(link) + repr(v.stats()))
    assert_no_key(text, OTHER_KEY)


def test_px4_refuses_an_unsigned_blank_key_and_ardupilot_any_setup_signing_while_armed(tmp_path):
    # PX4: signing on but not required; an unsigned all-zero SETUP_SIGNING would switch it off: refused
    cfg, port = signed_config(tmp_path, "px4", require=False)
    c = Client(port, "px4")
    v = start_vehicle(cfg)
    spy = intruder(v)
    try:
        c.wait_for("HEARTBEAT", 3.0)
        spy.mav.setup_signing_send(1, 1, [0] * 32, 0)
        c.wait_for("STATUSTEXT", 3.0, lambda m: "blank key rejected" in m.text)
        assert v.counters["setup_signing_refused"] == 1 and signing_stats(v)["enabled"]
        # not required: the unsigned frame was let through (counted) and reached the handler
        assert signing_stats(v)["accepted_unverified"]["unsigned"] >= 1
    finally:
        v.stop()
        v.close()
        spy.close()
        c.close()

    cfg, port = vehicle_config("ardupilot", lockstep=False, mavlink={"signing_key_file": str(tmp_path / "ap.key")})
    c = Client(port, "ardupilot")
    v = start_vehicle(cfg)
    try:
        c.wait_for("HEARTBEAT", 3.0)
        assert c.arm(True) == M.MAV_RESULT_ACCEPTED
        c.conn.mav.setup_signing_send(1, 1, list(KEY), mavlink_signing.timestamp_now())
        c.wait_for("STATUSTEXT", 3.0, lambda m: "Won't setup signing when armed" in m.text)
        assert v.counters["setup_signing_refused"] == 1 and not signing_stats(v)["enabled"]
        assert c.arm(False) == M.MAV_RESULT_ACCEPTED
        c.conn.mav.setup_signing_send(1, 1, list(KEY), mavlink_signing.timestamp_now())
        assert wait_until(lambda: signing_stats(v)["enabled"])
        # the key is saved right after it is installed, on the vehicle's thread: wait for that too
        key_file = tmp_path / "ap.key"
        assert wait_until(lambda: key_file.exists() and key_file.read_bytes() == KEY)
    finally:
        v.stop()
        v.close()
        c.close()


def test_config_and_cli_options(tmp_path):
    key_file = tmp_path / "k.bin"
    key_file.write_bytes(KEY)
    args = build_parser().parse_args(["vehicle", "--signing-key-file", str(key_file), "--require-signing"])
    cfg = build_config(args)
    assert cfg.mavlink.signing_key_file == str(key_file) and cfg.mavlink.require_signing
    toml = tmp_path / "v.toml"
    toml.write_text(f'[mavlink]\nsigning_key_file = "{key_file}"\nrequire_signing = true\n')
    assert load_config(toml).mavlink == cfg.mavlink
    toml.write_text("[mavlink]\nrequire_signing = 1\n")
    with pytest.raises(ValueError, match="mavlink.require_signing must be true or false"):
        load_config(toml)
    # a file that is not a key: refused at start, naming the key and the file, never its content
    bad = tmp_path / "bad.key"
    bad.write_bytes(KEY[:31])
    cfg, _ = vehicle_config("px4", lockstep=False, mavlink={"signing_key_file": str(bad)})
    with pytest.raises(ValueError, match="mavlink.signing_key_file: signing key file") as err:
        start_vehicle(cfg)
    assert_no_key(str(err.value), KEY[:31])
    assert not os.path.exists(tmp_path / "missing.key")
