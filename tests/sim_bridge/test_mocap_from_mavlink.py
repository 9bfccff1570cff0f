"""``pvtol mocap-from-mavlink``: pose assembly per source, then a scripted MAVLink vehicle -> bridge -> real Zenoh."""

from __future__ import annotations

import math
import threading
import time

import pytest
from numpy.testing import assert_allclose

from interfaces.frames import euler_from_quat, ned_from_geodetic, quat_from_euler
from interfaces.mavlink import mavlink, mavutil
from interfaces.zenoh_session import open_session
from offboard.mocap_input import MocapInput
from sim_bridge import mavlink_mocap_bridge as B
from tests.conftest import free_udp_port
from tools import cli
from tools.commands import mocap_from_mavlink as cmd

S = 1_000_000_000
Q = quat_from_euler(0.1, 0.2, -0.3)


def att_q(t_ms=0, q=Q):
    return mavlink.MAVLink_attitude_quaternion_message(t_ms, *q, 0.0, 0.0, 0.0, [0.0, 0.0, 0.0, 0.0])


def local(t_ms=0, p=(1.0, 2.0, -3.0)):
    return mavlink.MAVLink_local_position_ned_message(t_ms, *p, 0.0, 0.0, 0.0)


def hil(lat_deg, lon_deg, alt_m, q=Q, t_us=5_000_000):
    return mavlink.MAVLink_hil_state_quaternion_message(
        t_us, list(q), 0, 0, 0, round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1000), 0, 0, 0, 0, 0, 0, 0, 0
    )


def sim_state(lat_deg, lon_deg, alt_m, q=Q):
    return mavlink.MAVLink_sim_state_message(
        *q, 0, 0, 0, 0, 0, 0, 0, 0, 0, lat_deg, lon_deg, alt_m, 0, 0, 0, 0, 0,
        round(lat_deg * 1e7), round(lon_deg * 1e7),
    )  # fmt: skip


def simstate(lat_deg, lon_deg, rpy=(0.1, 0.2, -0.3)):
    return mavlink.MAVLink_simstate_message(*rpy, 0, 0, 0, 0, 0, 0, round(lat_deg * 1e7), round(lon_deg * 1e7))


def test_local_source_pairs_position_with_the_latest_attitude():
    a = B.PoseAssembler("local")
    assert a.feed(local(10), 0) is None  # no attitude yet
    assert a.feed(att_q(11), 0) is None
    pose = a.feed(local(20, (4.0, 5.0, -6.0)), 0)
    assert pose.source == "local" and pose.position_ned == (4.0, 5.0, -6.0) and pose.t_boot_ns == 20_000_000
    assert_allclose(pose.q_frd_ned, Q, atol=1e-6)  # float32 on the wire
    assert a.feed(att_q(30, (0.0, 0.0, 0.0, 0.0)), 0) is None and a.invalid == 1
    assert a.feed(local(40, (math.nan, 0.0, 0.0)), 0) is None and a.invalid == 2


def test_hil_state_is_local_ned_around_the_first_fix():
    a = B.PoseAssembler("hil_state")
    lat0, lon0 = 47.397742, 8.545594
    first = a.feed(hil(lat0, lon0, 488.0), 0)
    assert_allclose(first.position_ned, (0.0, 0.0, 0.0), atol=1e-9)
    pose = a.feed(hil(lat0 + 1e-4, lon0 - 1e-4, 490.0), 0)
    assert_allclose(pose.position_ned, ned_from_geodetic(lat0 + 1e-4, lon0 - 1e-4, 490.0, lat0, lon0, 488.0), atol=2e-2)
    assert pose.position_ned[2] == pytest.approx(-2.0, abs=1e-3) and pose.t_boot_ns == 5_000_000_000
    assert_allclose(pose.q_frd_ned, Q, atol=1e-6)
    a.feed(att_q(t_ms=1234), 0)
    assert a.feed(hil(lat0, lon0, 488.0, t_us=0), 0).t_boot_ns == 1_234_000_000  # PX4 sends time_usec = 0


def test_simstate_prefers_sim_state_and_falls_back_to_simstate():
    a = B.PoseAssembler("simstate")
    lat0, lon0 = -35.363261, 149.165230  # ArduPilot SITL default home
    assert a.feed(local(1, (0.0, 0.0, -7.0)), 0) is None
    fallback = a.feed(simstate(lat0, lon0), 0)  # SIMSTATE: no altitude, Down from LOCAL_POSITION_NED
    assert_allclose(fallback.position_ned, (0.0, 0.0, -7.0), atol=1e-9)
    assert_allclose(euler_from_quat(fallback.q_frd_ned), (0.1, 0.2, -0.3), atol=1e-6)
    a2 = B.PoseAssembler("simstate")
    assert_allclose(a2.feed(sim_state(lat0, lon0, 584.0), 0).position_ned, (0, 0, 0), atol=1e-9)
    p = a2.feed(sim_state(lat0, lon0 + 1e-5, 585.5), 0)
    assert p.position_ned[1] == pytest.approx(0.909, abs=2e-3) and p.position_ned[2] == pytest.approx(-1.5, abs=1e-4)
    assert a2.feed(simstate(lat0, lon0), 0) is None  # SIM_STATE seen: SIMSTATE is ignored


def test_auto_takes_ground_truth_or_falls_back_to_local():
    a = B.PoseAssembler("auto", auto_wait_s=1.0)
    a.feed(att_q(), 0)
    assert a.feed(local(), int(0.5 * S)) is None and a.source is None
    assert a.feed(hil(1.0, 2.0, 3.0), int(0.6 * S)).source == "hil_state"
    assert a.feed(local(), 2 * S) is None and a.source == "hil_state"  # kept for the run
    b = B.PoseAssembler("auto", auto_wait_s=1.0)
    b.feed(att_q(), 0)
    assert b.feed(local(), int(0.9 * S)) is None
    assert b.feed(local(), int(1.1 * S)).source == "local"
    c = B.PoseAssembler("auto")
    assert c.feed(sim_state(1.0, 2.0, 3.0), 0).source == "simstate"


def test_config_validation_names_the_option():
    for kwargs, name in [
        ({"source": "gps"}, "source"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"body": "a b"}, "body name"),
        ({"stamp": "utc"}, "stamp"),
        ({"target_system": 0}, "target_system"),
    ]:
        with pytest.raises(ValueError, match=name):
            B.MocapFromMavlinkConfig(mavlink="udpin:127.0.0.1:1", **kwargs)
    assert cmd.SOURCES == B.SOURCES and cmd.STAMPS == B.STAMPS


class ScriptedVehicle(threading.Thread):
    """A MAVLink 'vehicle' that streams LOCAL_POSITION_NED + ATTITUDE_QUATERNION once asked with SET_MESSAGE_INTERVAL,
    and records everything it receives."""

    def __init__(self, port: int, duration_s: float) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
        self.duration_s = duration_s
        self.received: list = []
        self.intervals: dict[int, float] = {}
        self.sent: list[tuple[int, tuple[float, float, float], tuple]] = []
        self.stop = threading.Event()

    @staticmethod
    def pose(k: int):
        return (0.01 * k, -0.5, -1.0), quat_from_euler(0.05, -0.1, 0.002 * k)

    def run(self) -> None:
        t0 = time.monotonic()
        next_send = 0.0
        k = 0
        while not self.stop.is_set() and time.monotonic() - t0 < self.duration_s:
            msg = self.conn.recv_match(blocking=True, timeout=0.002)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self.received.append(msg)
                if msg.get_type() == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                    self.intervals[int(msg.param1)] = msg.param2
                    self.conn.mav.command_ack_send(msg.command, mavlink.MAV_RESULT_ACCEPTED)
            wanted = {mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION}
            now = time.monotonic() - t0
            if wanted <= set(self.intervals) and now >= next_send:
                p, q = self.pose(k)
                t_ms = int(now * 1000)
                self.conn.mav.attitude_quaternion_send(t_ms, *q, 0, 0, 0, [0, 0, 0, 0])
                self.conn.mav.local_position_ned_send(t_ms, *p, 0, 0, 0)
                self.sent.append((k, p, q))
                k += 1
                next_send = now + self.intervals[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] / 1e6
        self.conn.close()


def _check_only_interval_requests(vehicle: ScriptedVehicle, rate_hz: float) -> None:
    assert vehicle.received, "the bridge sent nothing"
    assert {m.get_type() for m in vehicle.received} == {"COMMAND_LONG"}
    assert {m.command for m in vehicle.received} == {mavlink.MAV_CMD_SET_MESSAGE_INTERVAL}
    assert {m.target_system for m in vehicle.received} == {1}
    for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
        assert vehicle.intervals[msg_id] == pytest.approx(1e6 / rate_hz)


def test_bridge_republishes_a_scripted_vehicle_over_zenoh(zenoh_endpoint):
    port = free_udp_port()
    vehicle = ScriptedVehicle(port, duration_s=5.0)
    vehicle.start()
    cfg = B.MocapFromMavlinkConfig(
        mavlink=f"udpout:127.0.0.1:{port}", source="local", body="sitl", rate_hz=50.0, zenoh_listen=(zenoh_endpoint,)
    )
    stop = threading.Event()
    result: dict = {}
    pub_session = open_session(listen=[zenoh_endpoint])
    with open_session(connect=[zenoh_endpoint]) as sub_session, MocapInput(sub_session, "sitl") as inp:
        bridge = threading.Thread(target=lambda: result.update(B.run(cfg, session=pub_session, stop=stop)))
        bridge.start()
        deadline = time.monotonic() + 5.0
        while inp.accepted < 25 and time.monotonic() < deadline:
            time.sleep(0.01)
        stop.set()
        bridge.join(2.0)
        vehicle.stop.set()
        vehicle.join(2.0)
        latest, t_receive = inp.latest()
        rejects = inp.rejects
        accepted = inp.accepted
    pub_session.close()
    assert accepted >= 25 and sum(rejects.values()) == 0
    assert result["source"] == "local" and result["published"] >= accepted and result["acks"] == {0: 2}
    _check_only_interval_requests(vehicle, 50.0)
    k = round(latest.position_ned[0] / 0.01)
    p, q = ScriptedVehicle.pose(k)
    assert_allclose(latest.position_ned, p, atol=1e-6)
    assert_allclose(latest.q_frd_ned, q, atol=1e-6)
    assert 0 <= t_receive - latest.t_capture_ns < 1e9 and latest.t_publish_ns >= latest.t_capture_ns
    assert latest.seq <= result["last_seq"]


def test_cli_command(zenoh_endpoint, capsys):
    port = free_udp_port()
    vehicle = ScriptedVehicle(port, duration_s=3.0)
    vehicle.start()
    # the subscriber listens and the command connects, so the link is up as soon as the command has opened
    with open_session(listen=[zenoh_endpoint]) as sub_session, MocapInput(sub_session, "cli_body") as inp:
        code = cli.main(
            [
                "mocap-from-mavlink",
                "--mavlink", f"udpout:127.0.0.1:{port}",
                "--source", "local",
                "--body", "cli_body",
                "--rate", "40",
                "--zenoh-connect", zenoh_endpoint,
                "--duration", "0.8",
            ]
        )  # fmt: skip
        accepted = inp.accepted
    vehicle.stop.set()
    vehicle.join(2.0)
    out = capsys.readouterr().out
    assert code == 0 and "poses published on mocap/cli_body/pose" in out and "source local" in out
    assert accepted >= 10
    _check_only_interval_requests(vehicle, 40.0)


def test_cli_rejects_bad_options(capsys):
    assert cli.main(["mocap-from-mavlink", "--mavlink", "udpin:127.0.0.1:1", "--rate", "-1"]) == 2
    assert "rate_hz" in capsys.readouterr().err


def test_quantized_ground_truth_is_smoothed_with_the_true_velocity():
    """SITL truth comes in 1.1 cm steps (lat/lon int32 1e-7 deg), held until the next update: raw, its finite
    difference jumps between 0 and ~1 m/s at a 0.2 m/s drift; with the true velocity the position is within a few mm
    of the truth and its difference stays near the true speed."""
    sm = B.PositionSmoother(0.5)
    q = 0.011
    v = 0.2
    errors, diffs, prev = [], [], None
    for k in range(1000):  # 100 Hz, 10 s
        t_ns = k * 10_000_000
        true_n = v * k * 0.01
        measured = (round(true_n / q) * q, 0.0, 0.0)
        p = sm.update(measured, (v, 0.0, 0.0), t_ns)
        if k > 200:
            errors.append(abs(p[0] - true_n))
            diffs.append((p[0] - prev) / 0.01)
        prev = p[0]
    assert max(errors) < 0.004
    assert min(diffs) > 0.15 and max(diffs) < 0.25
    assert B.PositionSmoother(0.0).update((1.0, 2.0, 3.0), (9.0, 9.0, 9.0), 10) == (1.0, 2.0, 3.0)  # off
