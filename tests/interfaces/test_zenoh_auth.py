"""Zenoh security pass-through (issue 6, item 5): the mocap stream with user/password authentication.

Both sides take a Zenoh json5 config file and hand it to Zenoh unchanged (``open_session(config_file=...)``,
the vehicle's ``[zenoh] config_file``), so TLS, authentication and access control work as Zenoh documents them.
Zenoh 1.x user/password authentication lives under ``transport/auth/usrpwd``: ``user`` and ``password`` are what a
node presents when it opens a link; ``dictionary_file`` (lines ``user:password``) is what a node checks when it
accepts one. Here the simulated vehicle listens and checks; the offboard input connects and presents credentials.

A peer without credentials, or with a wrong password, still "opens" its session (peer mode does not fail when a
link is refused) but the link is refused, so it never matches the publisher and receives nothing, and whatever it
publishes never reaches the authenticated fabric.
"""

from __future__ import annotations

import json
import threading
import time

import pytest

from interfaces.pose_wire import PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import open_session
from offboard.mocap_input import MocapInput
from sim_bridge.config import VehicleConfig
from sim_bridge.vehicle_main import VehicleServer
from tests.conftest import free_tcp_port, free_udp_port

BODY = "authbody"


def write_config(path, usrpwd: dict | None) -> str:
    """A json5 config file: multicast scouting off (we name our endpoints), optional ``transport/auth/usrpwd``."""
    cfg: dict = {"scouting": {"multicast": {"enabled": False}, "delay": 0}}
    if usrpwd is not None:
        cfg["transport"] = {"auth": {"usrpwd": usrpwd}}
    path.write_text("// written by tests/interfaces/test_zenoh_auth.py\n" + json.dumps(cfg, indent=2) + "\n")
    return str(path)


@pytest.fixture
def auth(tmp_path):
    """Config files: the vehicle (listens, checks a dictionary) and three offboard clients."""
    creds = tmp_path / "zenoh-users.txt"
    creds.write_text("offboard:s3cret-offboard\nvehicle:s3cret-vehicle\n")
    return {
        "vehicle": write_config(tmp_path / "vehicle.json5", {"user": "vehicle", "password": "s3cret-vehicle",
                                                            "dictionary_file": str(creds)}),
        "good": write_config(tmp_path / "offboard.json5", {"user": "offboard", "password": "s3cret-offboard"}),
        "wrong": write_config(tmp_path / "wrong.json5", {"user": "offboard", "password": "guess"}),
        "none": write_config(tmp_path / "none.json5", None),
    }


def wait_received(mocap: MocapInput, n: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while mocap.received < n:
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def vehicle_config(zenoh_listen: str, zenoh_config_file: str) -> VehicleConfig:
    return VehicleConfig().with_overrides(
        mavlink={"connstr": f"udpout:127.0.0.1:{free_udp_port()}", "udp_local_port": 0},
        zenoh={"listen": (zenoh_listen,), "config_file": zenoh_config_file},
        mocap={"body": BODY, "rate_hz": 120.0},
    )


def test_mocap_stream_with_user_password_reaches_only_authenticated_clients(auth):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with VehicleServer(vehicle_config(endpoint, auth["vehicle"])), \
            open_session(connect=[endpoint], config_file=auth["good"]) as good_s, \
            open_session(connect=[endpoint], config_file=auth["wrong"]) as wrong_s, \
            open_session(connect=[endpoint], config_file=auth["none"]) as none_s, \
            MocapInput(good_s, BODY) as good, MocapInput(wrong_s, BODY) as wrong, \
            MocapInput(none_s, BODY) as nobody:
        assert wait_received(good, 30, 5.0), f"the authenticated client got {good.received} poses"
        time.sleep(0.5)  # the other two had as long as the good one, and more
        assert good.accepted >= 30 and good.latest() is not None
        assert sum(good.rejects.values()) == 0
        assert wrong.received == 0, "a client with a wrong password received poses"
        assert nobody.received == 0, "a client without credentials received poses"


def test_an_unauthenticated_publisher_cannot_inject_poses(auth):
    """The other direction: a peer without credentials publishing on the body's key never reaches the offboard
    input of the authenticated fabric (the hostile-pose failsafe test, with the door closed)."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    key = pose_key(BODY)
    stop = threading.Event()

    def publish(session, seq0: int) -> threading.Thread:
        pub = session.declare_publisher(key)

        def run() -> None:
            seq = seq0
            while not stop.is_set():
                seq += 1
                pub.put(encode_pose(PoseSample(seq, seq * 1000, seq * 1000, True, (0.0, 0.0, -1.0),
                                               (1.0, 0.0, 0.0, 0.0))))
                time.sleep(0.005)
            pub.undeclare()

        th = threading.Thread(target=run, daemon=True)
        th.start()
        return th

    with open_session(listen=[endpoint], config_file=auth["vehicle"]) as fabric, \
            open_session(connect=[endpoint], config_file=auth["good"]) as offboard, \
            open_session(connect=[endpoint], config_file=auth["none"]) as intruder, \
            MocapInput(offboard, BODY) as mocap:
        threads = [publish(fabric, 0), publish(intruder, 10_000_000)]
        try:
            assert wait_received(mocap, 50, 5.0)
            time.sleep(0.3)
        finally:
            stop.set()
            for th in threads:
                th.join(2.0)
        pose, _ = mocap.latest()
        assert pose.seq < 10_000_000 and mocap.last_seq < 10_000_000, "an intruder's pose reached the input"
        assert sum(mocap.rejects.values()) == 0  # nothing interleaved: one genuine stream
