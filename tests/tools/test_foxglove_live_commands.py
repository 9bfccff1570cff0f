"""``pvtol fly|replay|vehicle --foxglove``: the CLI programs, read live by a Foxglove client.

Each command runs as its own process with its defaults plus the option (port 0: the server picks one and the
command prints it); a WebSocket client subscribes as Foxglove does (``foxglove_client``) and decodes what it gets.
``fly``: compared with the flight log it wrote; ``replay`` and ``vehicle``: a real Zenoh subscriber on loopback
receives what was published, so the two are compared sample for sample.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("websocket")
pytest.importorskip("foxglove")

from foxglove_client import FoxgloveClient  # noqa: E402
from mocap_fixtures import Collector  # noqa: E402

from interfaces.frames import quat_from_euler  # noqa: E402
from interfaces.pose_wire import body_from_key, decode_pose  # noqa: E402
from interfaces.zenoh_session import open_session  # noqa: E402
from offboard.flight_log import read_flight_log  # noqa: E402
from tests.conftest import free_tcp_port, free_udp_port  # noqa: E402
from tools.cli import main  # noqa: E402
from tools.foxglove_live import SCENE_TOPIC  # noqa: E402
from tools.mocap_log import MocapLogWriter, MocapRecord  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
BODIES = ("lead", "follower")


def _log(path: Path, n: int, rate_hz: float = 120.0) -> None:
    t0 = 1_700_000_000_000_000_000
    with MocapLogWriter(path) as w:
        for i in range(n):
            t = t0 + round(i * 1e9 / rate_hz)
            for k, body in enumerate(BODIES):
                tracked = not (body == "follower" and i == 5)
                w.write(MocapRecord(body, i, t, t, t, tracked, (1e-3 * (i + 1), 0.5 + k, -1.0 - 0.01 * i) if tracked
                                    else None, quat_from_euler(0.0, 0.1 * k, 0.01 * i) if tracked else None))


def _start(args: list[str]) -> tuple[subprocess.Popen, int]:
    """The CLI with ``--foxglove 0``; returns the process and the port it printed."""
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", *args, "--foxglove", "0"], cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        m = re.match(r"foxglove: ws://127\.0\.0\.1:(\d+)$", line.strip())
        if m:
            return proc, int(m.group(1))
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError(f"no foxglove address printed: {proc.communicate()}")


def _zenoh_samples(col: Collector) -> dict[str, list]:
    out: dict[str, list] = {}
    with col.lock:
        for _t, key, payload in col.items:
            out.setdefault(body_from_key(key), []).append(decode_pose(payload))
    return out


def _same_pose(js: dict, s) -> bool:
    """A live ``pvtol.MocapPose`` message is the published sample (JSON floats round-trip exactly)."""
    if (js["seq"], js["t_capture_ns"], js["t_publish_ns"], js["tracked"]) != (s.seq, s.t_capture_ns,
                                                                              s.t_publish_ns, s.tracked):
        return False
    if not s.tracked:
        return js["position_ned"] is None and js["q_frd_ned"] is None
    return js["position_ned"] == list(s.position_ned) and js["q_frd_ned"] == list(s.q_frd_ned)


def _in_order_within(got: list[dict], logged: list[dict]) -> bool:
    """Every message of ``got`` is one of ``logged`` (the same JSON), in the log's order."""
    it = iter(logged)
    return all(any(g == m for m in it) for g in got)


def test_fly_serves_its_flight_log_and_a_scene(tmp_path, udp_port, tcp_port):
    """A whole lockstep flight against ``pvtol vehicle``; the client subscribes to each topic as it is advertised
    (with its first message) and gets the file's messages, the same JSON, in the file's order."""
    (tmp_path / "hover.csv").write_text("t,x,z\n0,-2,1\n3,-1.5,1\n")
    log = tmp_path / "flight.mcap"
    ep = f"tcp/127.0.0.1:{tcp_port}"
    topics = ["/pvtol/config", "/pvtol/tick", "/pvtol/event", "/mocap/pvtol/pose", SCENE_TOPIC]
    fly, port = _start(["fly", "--controller", "hsc", "--mavlink", f"udpin:127.0.0.1:{udp_port}", "--zenoh-listen",
                        ep, "--mission", str(tmp_path / "hover.csv"), "--log", str(log), "--lockstep"])
    vehicle = fox = None
    try:
        fox = FoxgloveClient(port)
        fox.follow = set(topics)
        # the vehicle only now: the client is connected before the first message
        vehicle = subprocess.Popen([sys.executable, "-m", "tools.cli", "vehicle", "--mavlink",
                                    f"udpout:127.0.0.1:{udp_port}", "--udp-local-port", "0", "--zenoh-connect", ep,
                                    "--lockstep", "--log-level", "warning"], cwd=REPO, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
        fox.receive(lambda got: fly.poll() is not None, 120)
        fox.receive(lambda got: fox.closed, 10)  # what the server sent before it stopped
        out, err = fly.communicate(timeout=30)
    finally:
        for p in (fly, vehicle):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        if fox is not None:
            fox.close()
    assert fly.returncode == 0, err
    assert "outcome: completed" in out
    flight = read_flight_log(log)
    assert fox.channels["/pvtol/tick"]["schemaName"] == "pvtol.Tick"
    assert fox.channels["/mocap/pvtol/pose"]["schemaName"] == "pvtol.MocapPose"
    ticks, poses = fox.json("/pvtol/tick"), fox.json("/mocap/pvtol/pose")
    assert len(ticks) >= 100 and len(poses) >= 50, (len(ticks), len(poses), len(flight.ticks), len(flight.poses))
    assert _in_order_within(ticks, flight.ticks) and _in_order_within(poses, flight.poses)
    assert _in_order_within(fox.json("/pvtol/event"), flight.events)
    scenes = fox.got[SCENE_TOPIC]
    assert scenes and b"vehicle" in scenes[-1] and b"setpoint" in scenes[-1]
    # the set-point sphere stands at a tick's reference: north = x_d (flight line along north), a float64
    x_refs = {t["reference"]["x_d"] for t in flight.ticks if t.get("reference")}
    assert any(struct.pack("<d", x) in scenes[-1] for x in x_refs)


def test_replay_serves_every_published_pose_and_still_waits_for_the_zenoh_subscriber(tmp_path):
    n = 150
    log = tmp_path / "two.mcap"
    _log(log, n)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    proc, port = _start(["replay", str(log), "--speed", "max", "-q", "--zenoh-listen", ep,
                         "--wait-subscriber", "30"])
    fox = None
    try:
        fox = FoxgloveClient(port)
        topics = [f"/mocap/{b}/pose" for b in BODIES]
        fox.subscribe([*topics, SCENE_TOPIC])  # advertised before the first sample
        # a Foxglove client is no Zenoh subscriber: the replay goes on waiting
        fox.receive(lambda got: any(got.values()), 1.5)
        assert not any(fox.got.values()) and proc.poll() is None
        col = Collector()
        with open_session(connect=(ep,)) as session:
            session.declare_subscriber("mocap/**", col)
            fox.receive(lambda got: all(len(got[t]) >= n for t in topics), 30)
            out, err = proc.communicate(timeout=30)
            assert col.wait_for(2 * n, 10)
        fox.receive(lambda got: False, 0.3)  # the last scene
    finally:
        if fox is not None:
            fox.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert f"replayed {2 * n} samples" in out and "subscriber matched after" in err
    zen = _zenoh_samples(col)
    for body, topic in zip(BODIES, topics, strict=True):
        # nothing lost on Zenoh: every seq, in order
        assert [s.seq for s in zen[body]] == list(range(n))
        live = fox.json(topic)
        assert len(live) == n and all(js["body"] == body for js in live)
        assert all(_same_pose(js, s) for js, s in zip(live, zen[body], strict=True))
    assert sum(not js["tracked"] for js in fox.json("/mocap/follower/pose")) == 1
    scenes = fox.got[SCENE_TOPIC]
    assert scenes and all(b"lead" in m and b"follower" in m for m in scenes)
    # the boxes stand at replayed poses: the follower's east coordinate 1.5 m (a float64 in the protobuf scene)
    assert all(struct.pack("<d", 1.5) in m for m in scenes)
    assert any(struct.pack("<d", 1e-3 * (i + 1)) in scenes[-1] for i in range(n))


def test_vehicle_serves_its_published_mocap_and_true_pose(tcp_port):
    ep = f"tcp/127.0.0.1:{tcp_port}"
    col = Collector()
    proc, port = _start(["vehicle", "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}", "--udp-local-port", "0",
                         "--zenoh-listen", ep, "--log-level", "warning"])
    fox = None
    try:
        fox = FoxgloveClient(port)
        topics = ["/mocap/pvtol/pose", "/sim/pvtol/truth", SCENE_TOPIC]
        with open_session(connect=(ep,)) as session:
            session.declare_subscriber("mocap/pvtol/pose", col)
            fox.subscribe(topics)
            fox.receive(lambda got: all(len(got[t]) >= 60 for t in topics[:2]) and got[SCENE_TOPIC]
                        and len(col.items) >= 60, 30)
            zen = {s.seq: s for s in _zenoh_samples(col)["pvtol"]}
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if fox is not None:
            fox.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert out.startswith("vehicle px4:")
    live = fox.json("/mocap/pvtol/pose")
    assert len(live) >= 60
    seqs = [js["seq"] for js in live]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    # the live poses are the published ones (those the Zenoh subscriber also got)
    common = [js for js in live if js["seq"] in zen]
    assert len(common) >= 30 and all(_same_pose(js, zen[js["seq"]]) for js in common)
    truth = fox.json("/sim/pvtol/truth")
    assert len(truth) >= 60 and all(js["tracked"] and js["body"] == "pvtol" for js in truth)
    # t_capture_ns of the truth is the simulation's world clock: it starts near 0 and advances
    t = [js["t_capture_ns"] for js in truth]
    assert t == sorted(t) and t[0] < 60e9 and t[-1] > t[0]
    # the vehicle sits on its pad: the measured pose is the true one (the default mocap has no noise)
    assert live[-1]["position_ned"] == pytest.approx(truth[-1]["position_ned"], abs=1e-6)
    scene = fox.got[SCENE_TOPIC][-1]
    assert b"vehicle" in scene and b"mocap" in scene


def test_bad_uses_are_one_line(tmp_path, capsys):
    log = tmp_path / "one.mcap"
    _log(log, 3)
    assert main(["replay", str(log), "--offline", "--foxglove", "0"]) == 2
    assert "--foxglove serves the published poses: not with --offline" in capsys.readouterr().err
    assert main(["vehicle", "--no-mocap", "--foxglove", "0"]) == 2
    assert "drop --no-mocap" in capsys.readouterr().err
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        assert main(["replay", str(log), "--foxglove", str(taken), "--no-wait-subscriber", "-q"]) == 2
    err = capsys.readouterr().err
    assert f"pvtol replay: error: --foxglove {taken}:" in err and "Traceback" not in err
