"""Fuzzing the simulated vehicle's MAVLink endpoint over real UDP (issue 6, item 3b).

The vehicle runs in this process (``VehicleServer``, real time, hovering in OFFBOARD so hostile setpoints reach its
autopilot), and a plain UDP socket it sends its telemetry to plays a hostile ground station: junk bytes, truncated
and bit-flipped frames, and well-formed SET_ATTITUDE_TARGET / COMMAND_LONG / COMMAND_INT / SET_MODE / PARAM_* /
TIMESYNC frames with NaN, inf, huge and random-bit values and wrong target ids. Afterwards the vehicle must still
run, keep a finite state, answer a command, and have counted what it refused. sim_bridge is only used, not changed.
"""

from __future__ import annotations

import math
import socket
import time

import pytest

from interfaces.mavlink import mavlink as M
from sim_bridge.config import VehicleConfig
from sim_bridge.setpoints import decode_attitude_target
from sim_bridge.vehicle_main import VehicleServer
from tests.conftest import free_tcp_port
from tools.fuzz import send_udp
from tools.fuzz_vehicle import KNOWN_VEHICLE_CRASHES, vehicle_corpus

SEED = 6
N = 4000


class Ground:
    """The UDP socket the vehicle sends to (its ``udpout`` destination); parses what arrives."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.enc = M.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(self, addr, msg) -> None:
        self.sock.sendto(bytes(msg.pack(self.enc)), addr)

    def wait_for(self, pred, timeout_s: float = 3.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.sock.settimeout(max(0.001, deadline - time.monotonic()))
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                break
            for m in self.parser.parse_buffer(data) or ():
                if m.get_type() != "BAD_DATA" and pred(m):
                    return m
        return None

    def drain(self) -> int:
        """Drop what is waiting (replies to the fuzz), so a probe's answer is not confused with them."""
        self.sock.setblocking(False)
        n = 0
        try:
            while True:
                self.sock.recvfrom(65535)
                n += 1
        except BlockingIOError:
            return n
        finally:
            self.sock.setblocking(True)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def ground():
    g = Ground()
    yield g
    g.close()


def vehicle_cfg(port: int, **extra) -> VehicleConfig:
    return VehicleConfig().with_overrides(
        mavlink={"connstr": f"udpout:127.0.0.1:{port}", "udp_local_port": 0},
        mocap={"enabled": False},
        zenoh={"listen": (f"tcp/127.0.0.1:{free_tcp_port()}",)},
        sim={"initial_state": [0.0, 0.0, 1.0, 0.0, 0.0, 0.0], "start_in_offboard": True},
        **extra,
    )


def answers_a_command(ground: Ground, addr) -> bool:
    ground.drain()
    ground.send(addr, M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
    ground.send(addr, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                     float(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION), 0, 0, 0, 0, 0, 0))
    ack = ground.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE
                          and m.target_system == 255)
    return ack is not None and ack.result == M.MAV_RESULT_ACCEPTED


def expected_rejects(inputs) -> tuple[int, int]:
    """(frames addressed to another system, SET_ATTITUDE_TARGETs for the vehicle that it must refuse)."""
    parser = M.MAVLink(None)
    wrong = refused = 0
    for inp in inputs:
        if inp.kind != "hostile":
            continue
        if inp.expect == "wrong_target":
            wrong += 1
            continue
        (m,) = parser.parse_buffer(bytearray(inp.data))
        if m.get_type() == "SET_ATTITUDE_TARGET":
            sp = decode_attitude_target(m.time_boot_ms, m.type_mask, m.q, m.body_roll_rate, m.body_pitch_rate,
                                        m.body_yaw_rate, m.thrust)
            refused += isinstance(sp, str)
    return wrong, refused


def _handled(before: dict, now: dict) -> int:
    """Datagrams the vehicle's UDP link has read since ``before``: each leaves a message or a bad-frame count."""
    a, b = before["mavlink"]["links"]["udp"], now["mavlink"]["links"]["udp"]
    return (b["rx"] - a["rx"]) + (b["bad"] - a["bad"])


def _rx_bytes(v) -> int:
    return v.stats()["mavlink"]["links"]["udp"]["rx_bytes"]


def _caught_up(v, base: int, timeout_s: float = 10.0):
    """``send_udp``'s settle: wait until the vehicle has read every byte sent so far, so a loaded machine's slow
    vehicle thread cannot let the kernel's socket buffer overflow (a datagram dropped there never reaches the vehicle
    to be counted)."""

    def settle(total: int) -> None:
        deadline = time.monotonic() + timeout_s
        while _rx_bytes(v) - base < total and time.monotonic() < deadline:
            time.sleep(0.001)

    return settle


def test_vehicle_survives_hostile_udp_and_counts_what_it_refuses(ground):
    inputs = list(vehicle_corpus(SEED, N, avoid=frozenset(KNOWN_VEHICLE_CRASHES)))
    wrong, refused = expected_rejects(inputs)
    assert wrong > 100 and refused > 100
    with VehicleServer(vehicle_cfg(ground.port)) as v:
        addr = v.udp_address
        assert ground.wait_for(lambda m: m.get_type() == "HEARTBEAT"), "the vehicle never spoke"
        assert answers_a_command(ground, addr)
        before = v.stats()
        base = _rx_bytes(v)
        sent, total = send_udp(ground.sock, addr, inputs, burst=32, settle=_caught_up(v, base))
        assert _rx_bytes(v) - base == total, "datagrams lost before the vehicle read them: the test's pacing failed"
        assert sent == N
        time.sleep(0.3)
        assert v.running, "the vehicle loop died"
        assert answers_a_command(ground, addr), "the vehicle no longer answers commands after the fuzz"
        t_sim, state = v.truth()
        after = v.stats()
    assert all(math.isfinite(x) for x in state), state
    assert t_sim > before["sim_time_s"]
    handled = _handled(before, after)
    assert handled >= N, (before["mavlink"], after["mavlink"])  # every datagram was read and left a counted trace
    assert after["vehicle_counters"]["wrong_target"] - before["vehicle_counters"]["wrong_target"] == wrong
    rejects = sum(after["setpoint_rejects"].values()) - sum(before["setpoint_rejects"].values())
    assert rejects == refused, after["setpoint_rejects"]


def test_vehicle_survives_a_huge_message_interval(ground):
    """Found by the fuzzing: SET_MESSAGE_INTERVAL(ATTITUDE_TARGET, 1e12 us) is accepted; the GET_MESSAGE_INTERVAL
    that follows answered MESSAGE_INTERVAL(interval_us=1e12), which does not fit the int32 field, and the exception
    from ``pack`` ended the vehicle loop. Fixed: intervals above 2**31 - 1 us are denied, and ``MessageHandlers.handle``
    counts any handler exception instead of dying."""
    with VehicleServer(vehicle_cfg(ground.port)) as v:
        addr = v.udp_address
        assert answers_a_command(ground, addr)
        mid = float(M.MAVLINK_MSG_ID_ATTITUDE_TARGET)
        ground.send(addr, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 1e12,
                                                         0, 0, 0, 0, 0))
        ground.send(addr, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, mid, 0, 0, 0, 0,
                                                         0, 0))
        time.sleep(0.2)
        assert v.running, "the vehicle loop died"
        assert answers_a_command(ground, addr)
