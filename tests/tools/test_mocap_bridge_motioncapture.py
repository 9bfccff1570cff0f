"""``pvtol mocap-bridge --system vicon|qualisys|vrpn|optitrack`` through the motioncapture package (libmotioncapture).

No Vicon, Qualisys or VRPN server runs here: their plumbing (connect options, the worker thread, missing bodies as
untracked, the Z-up mapping) is tested with a fake of the library's objects, shaped as its Python binding is
(src/python_bindings.cpp: ``connect(type, dict)``, ``waitForNextFrame()``, ``rigidBodies`` name -> RigidBody with
``position`` (numpy float32[3]) and ``rotation`` (w, x, y, z)). Its NatNet backend (``optitrack``, multicast only,
NatNet <= 4.0) is real: it reads our NatNet emulator, an independent decoder of the emulator's packets.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from interfaces.frames import MocapFrame
from tests.conftest import free_udp_port
from tests.tools.mocap_fixtures import truth
from tests.tools.natnet_fixtures import BridgeThread, Collector, session_to, write_log
from tools.mocap_bridge.config import BodySpec, MocapBridgeConfig


class FakeMocap:
    """libmotioncapture's MotionCapture: a 200 Hz stream of "cf1" at a known Z-up pose; "cf2" only every 3rd."""

    def __init__(self) -> None:
        self.k = 0

    def waitForNextFrame(self) -> None:  # noqa: N802 - the library's name
        time.sleep(0.005)
        self.k += 1

    @property
    def rigidBodies(self):  # noqa: N802
        rot = SimpleNamespace(w=np.float32(0.8), x=np.float32(0.0), y=np.float32(0.0), z=np.float32(0.6))
        bodies = {"cf1": SimpleNamespace(name="cf1", position=np.array([1.0, 2.0, 3.0], np.float32), rotation=rot)}
        if self.k % 3 == 0:
            bodies["cf2"] = SimpleNamespace(name="cf2", position=np.array([0.0, 0.0, 1.0], np.float32), rotation=rot)
        return bodies


class FakeLibrary:
    def __init__(self) -> None:
        self.calls = []

    def connect(self, system, options):
        self.calls.append((system, dict(options)))
        if options["hostname"] == "nowhere":
            raise RuntimeError("Error connecting QTM on address: nowhere:22222")
        return FakeMocap()


def test_vicon_through_the_library_maps_z_up_and_reports_missing_bodies_untracked(zenoh_endpoint):
    lib = FakeLibrary()
    cfg = MocapBridgeConfig(system="vicon", server="10.0.0.5", bodies=(BodySpec.parse("cf1=quad"),
                                                                          BodySpec.parse("cf2")),
                            zenoh_listen=(zenoh_endpoint,), status_s=0.2, wait_subscriber_s=5.0,
                            block_on_congestion=True)  # "no gaps" below: a loaded machine must not drop samples
    with BridgeThread(cfg, library=lib) as bridge, session_to(zenoh_endpoint) as session:
        collector = Collector(session, ["quad", "cf2"])
        assert collector.wait_for("quad", 60) and collector.wait_for("cf2", 60)
        quad = list(collector.samples["quad"])
        cf2 = list(collector.samples["cf2"])
        collector.close()
    assert lib.calls == [("vicon", {"hostname": "10.0.0.5", "interface_ip": "0.0.0.0"})]
    s = quad[-1]
    # Vicon Z-up (x, y, z) -> NED (x, -y, -z); quaternion (w, x, y, z) -> (w, x, -y, -z)
    assert s.tracked and s.position_ned == (1.0, -2.0, -3.0)
    assert s.q_frd_ned == (float(np.float32(0.8)), 0.0, -0.0, -float(np.float32(0.6)))
    assert [x.seq for x in quad] == list(range(quad[0].seq, quad[0].seq + len(quad)))  # counted, no gaps
    assert any(x.tracked for x in cf2) and any(not x.tracked for x in cf2)
    assert all(x.t_publish_ns >= x.t_capture_ns for x in quad)
    assert bridge.error is None and bridge.result["bodies"]["cf2"]["untracked"] > 0
    assert any(line.startswith("mocap-bridge motioncapture vicon: quad") for line in bridge.status)


def test_qualisys_port_and_connection_error_are_one_line(zenoh_endpoint):
    lib = FakeLibrary()
    cfg = MocapBridgeConfig(system="qualisys", server="nowhere", port=22223, zenoh_listen=(zenoh_endpoint,),
                            timeout_s=1.0)
    bridge = BridgeThread(cfg, library=lib)
    bridge.join()
    assert lib.calls[0][1]["port"] == "22223" and lib.calls[0][1]["port_command"] == "22223"
    assert str(bridge.error) == "motioncapture qualisys at nowhere: Error connecting QTM on address: nowhere:22222"


def test_missing_library_is_named(zenoh_endpoint, monkeypatch):
    monkeypatch.setitem(sys.modules, "motioncapture", None)
    bridge = BridgeThread(MocapBridgeConfig(system="vrpn", zenoh_listen=(zenoh_endpoint,), timeout_s=1.0))
    bridge.join()
    assert "needs the motioncapture package" in str(bridge.error)


def test_stamp_server_needs_natnet():
    with pytest.raises(ValueError, match="needs NatNet's timestamps"):
        MocapBridgeConfig(system="vicon", stamp="server")


def test_libmotioncapture_natnet_backend_reads_the_emulator(tmp_path, zenoh_endpoint):
    pytest.importorskip("motioncapture")
    write_log(tmp_path / "log.mcap", bodies=("quad",), n=240, untracked=())
    port, data_port = free_udp_port(), free_udp_port()
    # in its own process: libmotioncapture's connect holds the GIL until the server answers
    server = subprocess.Popen([sys.executable, "-m", "tools.cli", "natnet-server", str(tmp_path / "log.mcap"),
                               "--port", str(port), "--data-port", str(data_port), "--multicast", "--version", "3.1",
                               "--loop"], stdout=subprocess.PIPE, text=True)
    try:
        assert "NatNet 3.1 multicast" in server.stdout.readline()
        cfg = MocapBridgeConfig(system="optitrack", server="127.0.0.1", port=port, interface="127.0.0.1",
                                bodies=(BodySpec.parse("quad"),), zenoh_listen=(zenoh_endpoint,),
                                timeout_s=10.0, wait_subscriber_s=5.0)
        with BridgeThread(cfg) as bridge, session_to(zenoh_endpoint) as session:
            collector = Collector(session, ["quad"])
            ok = collector.wait_for("quad", 50, timeout_s=15.0)
            samples = list(collector.samples["quad"])
            collector.close()
    finally:
        server.terminate()
        server.wait(10)
    assert ok, bridge.error
    assert bridge.error is None
    # every published pose is the known motion at some log time, to float32 precision (libmotioncapture gives
    # no frame number or timestamp: match by nearest pose)
    grid = [truth(k / 120.0) for k in range(240)]
    frame = MocapFrame("yup")  # the optitrack system's default: Motive's Y-up passed through
    assert cfg.system == "optitrack" and frame.source == "yup"
    tracked = [s for s in samples if s.tracked]
    assert len(tracked) >= 40
    for s in tracked[-20:]:
        err = min(max(abs(a - b) for a, b in zip(s.position_ned, p, strict=True)) for p, _ in grid)
        assert err < 1e-6


def test_worker_thread_keeps_the_loop_interruptible(zenoh_endpoint):
    class Stuck(FakeLibrary):
        def connect(self, system, options):
            return SimpleNamespace(waitForNextFrame=lambda: threading.Event().wait(), rigidBodies={})

    bridge = BridgeThread(MocapBridgeConfig(system="vrpn", zenoh_listen=(zenoh_endpoint,), timeout_s=0.5),
                          library=Stuck())
    bridge.join(5.0)
    assert "no frame from the vrpn server 127.0.0.1" in str(bridge.error)


def test_cli_choices_match_the_bridge():
    from tools.commands import mocap_bridge as cli
    from tools.mocap_bridge import config

    assert cli.SYSTEMS == config.SYSTEMS and cli.STAMPS == config.STAMPS
