"""log -> NatNet emulator -> real UDP -> pvtol mocap-bridge -> Zenoh -> MocapInput, and the faults on the way."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from interfaces.frames import MocapFrame
from interfaces.natnet.frame import FrameOfData, RigidBodyData
from interfaces.natnet.messages import RigidBodyDescription
from offboard.mocap_input import MocapInput
from sim_bridge.natnet_server import NatNetServer
from tests.conftest import free_tcp_port, free_udp_port
from tests.tools.natnet_fixtures import BridgeThread, Collector, expected_pose, session_to, wait_ready, write_log
from tools.mocap_bridge.config import BodySpec, MocapBridgeConfig
from tools.natnet_play import play, serve_log

NS = 1_000_000_000
MOTIVE_NAMES = {"body2": "Rigid Body 2"}


def _cfg(server: NatNetServer, endpoint: str, **kw) -> MocapBridgeConfig:
    # block: these tests count every sample (a loaded machine would otherwise drop some in Zenoh's queue)
    options = dict(server="127.0.0.1", port=server.command_port, interface="127.0.0.1",
                   zenoh_listen=(endpoint,), timeout_s=5.0, status_s=0.2, wait_subscriber_s=5.0,
                   block_on_congestion=True)
    options.update(kw)
    return MocapBridgeConfig(**options)


@pytest.mark.parametrize(("version", "multicast"), [("4.1", False), ("4.1", True), ("4.0", False), ("3.1", True),
                                                    ("3.0", False)])
def test_log_through_emulator_and_bridge_bit_for_bit(tmp_path, zenoh_endpoint, version, multicast):
    records = write_log(tmp_path / "log.mcap")
    v = tuple(int(x) for x in version.split(".")) + (0, 0)
    server, recs = serve_log(tmp_path / "log.mcap", MOTIVE_NAMES, version=v, multicast=multicast, clock_frequency_hz=NS)
    specs = (BodySpec.parse("quad"), BodySpec.parse("Rigid Body 2=load"))  # "ghost" is not selected
    cfg = _cfg(server, zenoh_endpoint, bodies=specs, stamp="server")
    with server, BridgeThread(cfg) as bridge, session_to(zenoh_endpoint) as session:
        collector = Collector(session, ["quad", "load", "ghost"])
        mocap = MocapInput(session, "quad")
        wait_ready(server)
        play(recs, server, speed=4.0, stamps="log")
        ok = collector.wait_for("quad", 120) and collector.wait_for("load", 120)
        assert ok, ({k: len(v) for k, v in collector.samples.items()},
                    {k: v for k, v in server.counters.items() if k in ("frames", "sent", "lost")}, bridge.result,
                    bridge.status[-2:])
        frame = MocapFrame("yup")
        t_pub = {r.t_capture_ns: r.t_publish_ns for r in records if r.body == "quad"}
        for body, name in (("quad", "quad"), ("body2", "load")):
            mine = [r for r in records if r.body == body]
            got = collector.samples[name]
            assert [s.seq for s in got] == list(range(120))
            for r, s in zip(mine, got, strict=True):
                assert (s.t_capture_ns, s.t_publish_ns, s.tracked) == (r.t_capture_ns, t_pub[r.t_capture_ns],
                                                                       r.tracked)
                if r.tracked:
                    assert (s.position_ned, s.q_frd_ned) == expected_pose(r, frame)  # bit for bit
                else:
                    assert s.position_ned == (0.0, 0.0, 0.0) and s.q_frd_ned == (1.0, 0.0, 0.0, 0.0)
        assert collector.samples["ghost"] == []
        last, _ = mocap.latest()
        assert last.seq == 119 and (last.position_ned, last.q_frd_ned) == expected_pose(
            [r for r in records if r.body == "quad"][-1], frame)
        assert mocap.rejects["untracked"] == 4 and mocap.accepted == 116
        assert sum(v for k, v in mocap.rejects.items() if k != "untracked") == 0
        mocap.close()
        collector.close()
    assert bridge.error is None
    assert bridge.result["bodies"]["quad"]["untracked"] == 4
    assert any("quad" in line and "load" in line for line in bridge.status)


def _frames(server: NatNetServer, n: int, first: int = 0, t0_ns: int = 0):
    for k in range(first, first + n):
        t = t0_ns + k * 8_333_333
        yield FrameOfData(k, (RigidBodyData(1, (0.01 * k, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)),),
                          mid_exposure_ticks=server.ticks(t), data_received_ticks=server.ticks(t),
                          transmit_ticks=server.ticks(t + 3_000_000))


def _stream(server: NatNetServer, frames, period_s: float = 0.002) -> None:
    for f in frames:
        server.send_frame(f)
        time.sleep(period_s)


def test_packet_loss_leaves_gaps_in_seq(zenoh_endpoint):
    with NatNetServer([RigidBodyDescription("quad", 1)], loss=0.2, seed=3, clock_frequency_hz=NS) as server, \
            BridgeThread(_cfg(server, zenoh_endpoint, bodies=(BodySpec.parse("quad"),), stamp="server")) as bridge, \
            session_to(zenoh_endpoint) as session:
        collector = Collector(session, ["quad"])
        wait_ready(server)
        _stream(server, _frames(server, 300, t0_ns=NS))
        sent = 300 - server.counters["lost"]
        assert collector.wait_for("quad", sent)
        time.sleep(0.1)
        seqs = [s.seq for s in collector.samples["quad"]]
        collector.close()
    assert len(seqs) == sent and seqs == sorted(seqs)
    assert 30 < server.counters["lost"] < 90
    missing = (seqs[-1] - seqs[0] + 1) - len(seqs)
    assert bridge.result["bodies"]["quad"]["lost"] == missing


def test_reordered_frames_are_dropped_as_late(zenoh_endpoint):
    with NatNetServer([RigidBodyDescription("quad", 1)], reorder=True, clock_frequency_hz=NS) as server, \
            BridgeThread(_cfg(server, zenoh_endpoint, bodies=(BodySpec.parse("quad"),), stamp="server")) as bridge, \
            session_to(zenoh_endpoint) as session:
        collector = Collector(session, ["quad"])
        mocap = MocapInput(session, "quad")
        wait_ready(server)
        _stream(server, _frames(server, 100, t0_ns=NS))
        assert collector.wait_for("quad", 50)
        time.sleep(0.2)
        seqs = [s.seq for s in collector.samples["quad"]]
        rejects = mocap.rejects
        mocap.close()
        collector.close()
    # pairs arrive swapped (1, 0), (3, 2), ...: each second one is late and dropped
    assert seqs == list(range(1, 100, 2))
    body = bridge.result["bodies"]["quad"]
    assert body["late"] == 50 and body["restarts"] == 0
    assert rejects["stale_seq"] == 0 and rejects["time_backwards"] == 0


def test_server_restart_is_followed_and_seq_goes_on(zenoh_endpoint):
    port = free_udp_port()
    bodies = [RigidBodyDescription("quad", 1)]
    server = NatNetServer(bodies, command_port=port, clock_frequency_hz=NS)
    with BridgeThread(_cfg(server, zenoh_endpoint, bodies=(BodySpec.parse("quad"),), stamp="server")) as bridge, \
            session_to(zenoh_endpoint) as session:
        collector = Collector(session, ["quad"])
        mocap = MocapInput(session, "quad")
        wait_ready(server)
        _stream(server, _frames(server, 200, first=5000, t0_ns=NS))
        assert collector.wait_for("quad", 200)
        server.close()  # Motive quits
        time.sleep(0.5)
        with NatNetServer(bodies, command_port=port, clock_frequency_hz=NS) as again:  # and starts afresh
            assert again.wait_for_client(5.0)  # the bridge re-sends NAT_CONNECT while frames are missing
            time.sleep(0.3)
            _stream(again, _frames(again, 100, first=0, t0_ns=1000 * NS))
            assert collector.wait_for("quad", 300)
        seqs = [s.seq for s in collector.samples["quad"]]
        rejects, resyncs = mocap.rejects, mocap.resyncs
        mocap.close()
        collector.close()
    assert seqs == list(range(5000, 5300))
    assert bridge.result["bodies"]["quad"]["restarts"] == 1
    assert rejects["stale_seq"] == 0 and resyncs == 0
    assert any("no frames for" in line for line in bridge.status)


def test_a_stream_that_does_not_decode_is_followed_through_the_bitstream_request(zenoh_endpoint):
    # the server info says 4.1 but the frames are 3.1 (another client switched the bitstream): frames fail to
    # decode, the client asks "Bitstream" (the SDK's refresh_configuration) and follows the answer
    with NatNetServer([RigidBodyDescription("quad", 1)], version=(3, 1, 0, 0), announce_version=(4, 1, 0, 0),
                      clock_frequency_hz=NS) as server, \
            BridgeThread(_cfg(server, zenoh_endpoint, bodies=(BodySpec.parse("quad"),), stamp="server")) as bridge, \
            session_to(zenoh_endpoint) as session:
        collector = Collector(session, ["quad"])
        wait_ready(server)
        _stream(server, _frames(server, 200, t0_ns=NS))
        assert collector.wait_for("quad", 150)
        collector.close()
    source = bridge.result["source"]
    assert source["resyncs"] >= 1 and sum(source["decode_errors"].values()) >= 10
    assert "NatNet 3.1" in bridge.result["server"]


def test_unsupported_version_is_one_clear_error(zenoh_endpoint):
    with NatNetServer([RigidBodyDescription("quad", 1)], announce_version=(2, 9, 0, 0)) as server:
        bridge = BridgeThread(_cfg(server, zenoh_endpoint, wait_subscriber_s=0.0))
        bridge.join()
    assert bridge.error is not None
    assert "streams NatNet 2.9; supported: 3.0, 3.1, 4.0, 4.1" in str(bridge.error)


def test_nothing_arrives_says_what_was_heard(zenoh_endpoint):
    port = free_udp_port()  # nobody there
    cfg = MocapBridgeConfig(server="127.0.0.1", port=port, zenoh_listen=(zenoh_endpoint,), timeout_s=1.0)
    bridge = BridgeThread(cfg)
    bridge.join()
    assert f"no answer from the NatNet server 127.0.0.1:{port}" in str(bridge.error)
    with NatNetServer([RigidBodyDescription("quad", 1)]) as server:  # answers, streams nothing
        bridge = BridgeThread(_cfg(server, f"tcp/127.0.0.1:{free_tcp_port()}", timeout_s=1.0, wait_subscriber_s=0))
        bridge.join()
    assert "answered but no frame arrived" in str(bridge.error)
    assert "Motive 3.1.0.0, NatNet 4.1, unicast" in str(bridge.error)


def test_all_bodies_under_sanitised_names_and_by_streaming_id(tmp_path, zenoh_endpoint):
    write_log(tmp_path / "log.mcap")
    server, recs = serve_log(tmp_path / "log.mcap", MOTIVE_NAMES, clock_frequency_hz=NS)
    # the bridge first: without --body it cannot wait for subscribers, so the collector connects to a listening
    # bridge (a peer that connects to nobody retries only later)
    with server, BridgeThread(_cfg(server, zenoh_endpoint, wait_subscriber_s=0.0)) as bridge:
        wait_ready(server)
        with session_to(zenoh_endpoint) as session:
            collector = Collector(session, ["quad", "Rigid_Body_2", "ghost"])
            time.sleep(0.5)
            play(recs, server, speed=4.0, stamps="now")
            ok = collector.wait_for("ghost", 60) and collector.wait_for("Rigid_Body_2", 60)
            collector.close()
        assert ok, (bridge.result, bridge.status, {k: len(v) for k, v in collector.samples.items()})
    assert set(bridge.result["bodies"]) == {"quad", "Rigid_Body_2", "ghost"}
    # by streaming id, whatever the name (ids follow the log's body order)
    server, recs = serve_log(tmp_path / "log.mcap", clock_frequency_hz=NS)
    with server, BridgeThread(_cfg(server, zenoh_endpoint, bodies=(BodySpec.parse("#3=third"),))), \
            session_to(zenoh_endpoint) as session:
        collector = Collector(session, ["third"])
        wait_ready(server)
        play(recs[:30], server, speed=0.0, stamps="now")
        assert collector.wait_for("third", 10)
        got = collector.samples["third"][0]
        collector.close()
    ghost = next(r for r in recs if r.body == "ghost")
    assert got.position_ned == expected_pose(ghost, MocapFrame("yup"))[0]


def test_cli_bridge_and_server_processes(tmp_path):
    write_log(tmp_path / "log.mcap")
    port = free_udp_port()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    server = subprocess.Popen([sys.executable, "-m", "tools.cli", "natnet-server", str(tmp_path / "log.mcap"),
                               "--port", str(port), "--loop", "--speed", "2", "--wait-client", "120"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert "NatNet 4.1 unicast" in server.stdout.readline()
        bridge = subprocess.Popen([sys.executable, "-m", "tools.cli", "mocap-bridge", "--port", str(port),
                                   "--body", "quad", "--zenoh-listen", endpoint, "--status", "0.5", "--json"],
                                  stdout=subprocess.PIPE, text=True)
        for _ in range(240):  # status lines every 0.5 s until poses flow (a loaded machine starts slowly)
            line = bridge.stdout.readline()
            if "% tracked" in line and " 0.0 Hz" not in line:
                break
        time.sleep(1.0)
        bridge.send_signal(signal.SIGTERM)  # ends like Ctrl-C: counters printed, exit 0
        out, _ = bridge.communicate(timeout=10)
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(10)
    assert bridge.returncode == 0, out
    lines = [line, *out.strip().splitlines()]
    assert line.startswith("mocap-bridge Motive 3.1.0.0, NatNet 4.1, unicast: quad")
    stats = json.loads(lines[-1])
    assert stats["bodies"]["quad"]["published"] > 100 and stats["bodies"]["quad"]["untracked"] > 0
