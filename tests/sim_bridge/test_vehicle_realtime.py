"""Real-time mode: message rates set by SET_MESSAGE_INTERVAL and measured; a second client gets answers too;
an independent MAVLink program (MAVProxy) reads mode and attitude over the TCP server."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from interfaces.mavlink import mavutil
from tests.conftest import free_tcp_port
from tests.sim_bridge.helpers import Client, M, start_vehicle, vehicle_config

pytestmark = pytest.mark.realtime

REPO = Path(__file__).resolve().parents[2]
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


def _count(c: Client, type_: str, seconds: float) -> int:
    n = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = c.recv(0.02)
        if m is not None and m.get_type() == type_:
            n += 1
    return n


def test_message_rates_follow_set_message_interval():
    cfg, port = vehicle_config("px4", lockstep=False)
    c = Client(port)
    v = start_vehicle(cfg)
    try:
        c.wait_for("HEARTBEAT", 3.0)
        _count(c, "ATTITUDE", 0.2)  # settle
        assert 85 <= _count(c, "ATTITUDE", 1.0) <= 112  # default 100 Hz
        assert c.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, 25.0) == M.MAV_RESULT_ACCEPTED
        _count(c, "ATTITUDE", 0.1)
        assert 20 <= _count(c, "ATTITUDE", 1.0) <= 29
        ack = c.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, float(M.MAVLINK_MSG_ID_ATTITUDE))
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert c.wait_for("MESSAGE_INTERVAL", 2.0).interval_us == 40000
        assert c.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, 0) == M.MAV_RESULT_ACCEPTED  # -1 disables
        _count(c, "ATTITUDE", 0.05)
        assert _count(c, "ATTITUDE", 0.4) == 0
        # HIGHRES_IMU is off by default and can be switched on
        assert c.set_interval(M.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0) == M.MAV_RESULT_ACCEPTED
        imu = c.wait_for("HIGHRES_IMU", 1.0)
        assert imu.zacc == pytest.approx(-9.81, abs=1e-3), "at rest the accelerometer reads -g on body z"
        # interval 0 restores the default
        c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(M.MAVLINK_MSG_ID_ATTITUDE), 0.0)
        _count(c, "ATTITUDE", 0.1)
        assert 85 <= _count(c, "ATTITUDE", 1.0) <= 112
        # not a stream of this vehicle: DENIED
        assert c.set_interval(M.MAVLINK_MSG_ID_GPS_RAW_INT, 5.0) == M.MAV_RESULT_DENIED
        # SYS_STATUS carries the simple battery
        st = c.wait_for("SYS_STATUS", 2.0)
        assert 16000 < st.voltage_battery < 17000 and 0 < st.battery_remaining <= 100
    finally:
        v.stop()
        v.close()
        c.close()


def test_vehicle_answers_whoever_talks_to_it():
    cfg, port = vehicle_config("ardupilot", lockstep=False)
    a = Client(port, "ardupilot")
    v = start_vehicle(cfg)
    host, vport = v.udp_address
    b = mavutil.mavlink_connection(f"udpout:{host}:{vport}", source_system=255, source_component=190)
    try:
        a.wait_for("HEARTBEAT", 3.0)
        b.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        b.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
        m = b.recv_match(type="PARAM_VALUE", blocking=True, timeout=3.0)
        assert m is not None and m.param_id == "GUID_TIMEOUT"
        assert b.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0) is not None
        b.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 2, 0, 0, 0, 0, 0)  # ALT_HOLD from the GCS
        ack = b.recv_match(type="COMMAND_ACK", blocking=True, timeout=3.0)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == 255
        # the offboard program keeps its telemetry and sees the mode change
        hb = a.wait_for("HEARTBEAT", 3.0, lambda h: h.custom_mode == 2)
        assert a.mode_name(hb) == "ALT_HOLD"
    finally:
        b.close()
        v.stop()
        v.close()
        a.close()


@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy is not installed in this environment")
def test_mavproxy_reads_mode_and_attitude_over_tcp():
    tcp = free_tcp_port()
    cfg, _ = vehicle_config("px4", lockstep=False, mavlink={"tcp_port": tcp}, sensors={"attitude_bias_rad": 0.05})
    v = start_vehicle(cfg)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(
        [sys.executable, str(MAVPROXY), f"--master=tcp:127.0.0.1:{tcp}", "--no-state", "--default-modules="],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        cwd=REPO,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(p.stdout.readline, "")), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not any("ATTITUDE {" in ln for ln in lines):
            if any("Detected vehicle" in ln for ln in lines):
                p.stdin.write("status ATTITUDE\nstatus HEARTBEAT\n")  # MAVProxy's console commands
                p.stdin.flush()
            time.sleep(0.5)
        time.sleep(0.3)
        p.terminate()  # MAVProxy's threads may ignore it: kill after a moment
        try:
            p.wait(timeout=1)
        except subprocess.TimeoutExpired:
            p.kill()
        reader.join(5)
    finally:
        if p.poll() is None:
            p.kill()
        v.stop()
        v.close()
    out = "".join(lines)
    assert "Detected vehicle 1:1" in out, out
    assert "Mode LOITER" in out, out  # MAVProxy's own PX4 mode decoding
    line = next(ln for ln in out.splitlines() if "ATTITUDE {" in ln)
    pitch = float(line.split("pitch :")[1].split(",")[0])
    assert pitch == pytest.approx(0.05, abs=1e-6), "the biased pitch estimate the vehicle reports"
    assert "autopilot : 12" in out


def test_garbage_and_broken_frames_are_counted_not_fatal():
    import random
    import socket

    cfg, port = vehicle_config("px4", lockstep=False)
    c = Client(port)
    v = start_vehicle(cfg)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        c.wait_for("HEARTBEAT", 3.0)
        host, vport = v.udp_address
        good = c.conn.mav.param_request_read_encode(1, 1, b"COM_OF_LOSS_T", -1).pack(c.conn.mav)
        rng = random.Random(1)
        bad = [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))) for _ in range(200)]  # random datagrams
        bad += [good[:-3], good[:5], b"\xfd", good[:-1] + bytes([good[-1] ^ 0xFF])]  # truncated, bad CRC
        bad += [good + good[:7]]  # a whole frame followed by a cut one
        for b in bad:
            s.sendto(b, (host, vport))
        s.sendto(good, (host, vport))
        pv = c.wait_for("PARAM_VALUE", 3.0, lambda m: m.param_id == "COM_OF_LOSS_T")
        assert pv.param_value == pytest.approx(1.0)
        assert v.running
        assert v.endpoint.links[0].bad > 0
    finally:
        s.close()
        v.stop()
        v.close()
        c.close()
