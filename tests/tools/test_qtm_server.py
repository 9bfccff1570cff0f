"""The QTM RT emulator (``sim_bridge/qtm_server.py``, ``pvtol qtm-server``) read by the real clients.

- ``qtm-rt`` 3.1, the official QTM Python SDK: version negotiation, the 6D parameters XML of protocol 1.25 and 1.19,
  every 6D component of streamed frames decoded by its ``QRTPacket`` (``get_6d``, ``get_6d_residual``,
  ``get_6d_euler``, ``get_6d_euler_residual``), NaN for an untracked body, errors for what is not served.
- libmotioncapture's qualisys backend (the ``motioncapture`` package: the Qualisys C++ SDK, protocol 1.19, 6D Euler
  over UDP) inside ``pvtol mocap-bridge --system qualisys``: log -> ``pvtol qtm-server`` -> TCP + UDP -> bridge ->
  Zenoh -> ``MocapInput``, the poses compared with the log's after the frame mapping (``SYSTEM_FRAMES``: Z-up).
"""

from __future__ import annotations

import asyncio
import math
import re
import socket
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from interfaces.frames import MocapFrame, system_frame
from offboard.mocap_input import MocapInput
from sim_bridge.qtm_server import QtmServer
from tests.tools.mocap_fixtures import quat_close, truth
from tests.tools.natnet_fixtures import BridgeThread, Collector, session_to, write_log
from tools.mocap_bridge.config import BodySpec, MocapBridgeConfig
from tools.mocap_log import read_mocap_log
from tools.qtm_play import play, serve_log

qtm_rt = pytest.importorskip("qtm_rt")

UNTRACKED = tuple(range(100, 140))
"""Frames where the first body ("quad") is untracked."""


def _expected_zup(record):
    """The record's pose in QTM's Z-up axes: position [mm], rotation matrix (body axes in the global frame)."""
    p, q = MocapFrame("zup").from_ned(record.position_ned, record.q_frd_ned)
    w, x, y, z = q
    return np.array(p) * 1000.0, Rotation.from_quat([x, y, z, w]).as_matrix()


async def _stream(port: int, version: str, components: list[str], n: int, play_log) -> tuple[list, bytes]:
    conn = await qtm_rt.connect("127.0.0.1", port=port, version=version, timeout=5)
    assert conn is not None
    xml = await conn.get_parameters(["6d"])
    packets = []
    done = asyncio.Event()

    def on_packet(p):
        packets.append(p)
        if len(packets) >= n:
            done.set()

    task = asyncio.get_running_loop().run_in_executor(None, play_log)  # it waits for the stream to start
    assert await conn.stream_frames(components=components, on_packet=on_packet) == b"Ok"
    await asyncio.wait_for(done.wait(), 20)
    await conn.stream_frames_stop()
    await task
    conn.disconnect()
    return packets, xml


def test_qtm_rt_reads_the_6d_components_of_a_log(tmp_path):
    records = write_log(tmp_path / "log.mcap", bodies=("quad", "body2"), n=160, untracked=UNTRACKED)
    server, recs = serve_log(tmp_path / "log.mcap", port=0)
    by_frame = {}
    for r in recs:
        by_frame.setdefault(r.t_capture_ns, {})[r.body] = r
    frames = [by_frame[t] for t in sorted(by_frame)]
    with server:
        packets, xml = asyncio.run(_stream(server.port, "1.25", ["6d", "6dres", "6deuler", "6deulerres"], 160,
                                           lambda: server.wait_for_client(10) and play(recs, server, speed=4.0)))
    root = ET.fromstring(xml.decode())
    assert root.tag == "QTM_Parameters_Ver_1.25"
    assert [b.findtext("Name") for b in root.iter("Body")] == ["quad", "body2"]
    assert len(packets) == 160 and [p.framenumber for p in packets] == list(range(1, 161))
    dt_us = [b.timestamp - a.timestamp for a, b in zip(packets, packets[1:], strict=False)]
    assert all(abs(d - 1e6 / 120) <= 1 for d in dt_us)  # the log's capture times, in µs
    n_untracked = 0
    for p, frame in zip(packets, frames, strict=True):
        (h6, b6), (_, b6r), (_, be), (_, ber) = p.get_6d(), p.get_6d_residual(), p.get_6d_euler(), \
            p.get_6d_euler_residual()
        assert h6.body_count == 2
        for i, body in enumerate(("quad", "body2")):
            r = frame[body]
            pos, mat = b6[i]
            if not r.tracked:
                n_untracked += 1
                assert all(math.isnan(v) for v in (*pos, *mat.matrix, *be[i][0], *be[i][1], b6r[i][2].residual))
                continue
            p_mm, rot = _expected_zup(r)
            assert np.allclose(tuple(pos), p_mm, atol=1e-3) and tuple(b6r[i][0]) == tuple(pos)
            # column by column: the first three floats are the body's x axis in the global frame
            assert np.allclose(np.array(mat.matrix).reshape(3, 3).T, rot, atol=1e-6)
            a1, a2, a3 = be[i][1]
            euler = Rotation.from_euler("XYZ", [a1, a2, a3], degrees=True).as_matrix()  # R = Rx Ry Rz
            assert np.allclose(euler, rot, atol=1e-5) and tuple(ber[i][1]) == tuple(be[i][1])
    assert n_untracked == len(UNTRACKED)
    assert records


def test_version_negotiation_and_the_old_parameters_layout():
    async def session(port):
        assert await qtm_rt.connect("127.0.0.1", port=port, version="1.26", timeout=2) is None  # newer: refused
        conn = await qtm_rt.connect("127.0.0.1", port=port, version="1.19", timeout=2)
        xml = await conn.get_parameters(["6d"])
        with pytest.raises(qtm_rt.QRTCommandException, match="not supported"):
            await conn.stream_frames(components=["analog"], on_packet=lambda p: None)
        version = await conn.qtm_version()
        order = await conn.byte_order()
        conn.disconnect()
        return xml, version, order

    with QtmServer(["quad", "Rigid Body 2"], port=0) as server:
        xml, version, order = asyncio.run(session(server.port))
    root = ET.fromstring(xml.decode())
    six = root.find("The_6D")
    assert six.findtext("Bodies") == "2" and [b.findtext("Name") for b in six.iter("Body")] == ["quad",
                                                                                             "Rigid Body 2"]
    assert [six.find("Euler").findtext(k) for k in ("First", "Second", "Third")] == ["Roll", "Pitch", "Yaw"]
    assert re.match(rb"QTM Version is \d+\.\d+ \(build \d+\)", version) and order == b"Byte order is little endian"


@pytest.mark.xdist_group(name="qtm-udp-6734")  # libmotioncapture binds UDP port 6734 for the stream, always
def test_log_through_the_emulator_and_libmotioncapture_into_mocap_input(tmp_path, zenoh_endpoint):
    pytest.importorskip("motioncapture")
    write_log(tmp_path / "log.mcap", bodies=("quad", "ghost"), n=240, untracked=UNTRACKED)
    log = read_mocap_log(tmp_path / "log.mcap")
    # in its own process: libmotioncapture's connect holds the GIL until the server answers
    server = subprocess.Popen([sys.executable, "-m", "tools.cli", "qtm-server", str(tmp_path / "log.mcap"),
                               "--port", "0", "--loop"], stdout=subprocess.PIPE, text=True)
    try:
        line = server.stdout.readline()
        base = int(re.search(r"base port (\d+)", line).group(1))
        cfg = MocapBridgeConfig(system="qualisys", server="127.0.0.1", port=base, bodies=(BodySpec.parse("quad"),),
                                zenoh_listen=(zenoh_endpoint,), timeout_s=10.0, wait_subscriber_s=5.0)
        with BridgeThread(cfg) as bridge, session_to(zenoh_endpoint) as session:
            collector = Collector(session, ["quad"])
            mocap = MocapInput(session, "quad")
            ok = collector.wait_for("quad", 220, timeout_s=20.0)
            samples = list(collector.samples["quad"])
            latest = mocap.latest()
            rejects, accepted = mocap.rejects, mocap.accepted
            mocap.close()
            collector.close()
    finally:
        server.terminate()
        server.wait(10)
    assert ok, (bridge.error, line)
    assert bridge.error is None
    frame = system_frame("qualisys")
    assert frame.source == "zup"
    poses = [(r.position_ned, r.q_frd_ned) for r in log.records if r.body == "quad" and r.tracked]
    tracked = [s for s in samples if s.tracked]
    # a body QTM sends as NaN is left out by the library and published untracked; 40 of every 240 frames are
    assert len(tracked) >= 100 and len(samples) - len(tracked) >= 5
    for s in tracked:
        # every published pose is one of the log's (float32 mm and degrees on the wire; libmotioncapture composes
        # the Euler angles back in float32)
        err, k = min((max(abs(a - b) for a, b in zip(s.position_ned, p, strict=True)), k)
                     for k, (p, _) in enumerate(poses))
        assert err < 2e-6
        assert quat_close(s.q_frd_ned, poses[k][1], 2e-6)
    assert latest is not None and rejects["untracked"] >= 5 and accepted >= 100
    assert truth(0.0)[0] == poses[0][0]  # the log holds the known motion (write_log)


@pytest.mark.xdist_group(name="qtm-udp-6734")
def test_vehicle_mocap_qtm_through_libmotioncapture_and_qtm_rt(zenoh_endpoint):
    """``pvtol vehicle --mocap qtm``: the simulated vehicle's pose as QTM serves it, read by both clients at once."""
    pytest.importorskip("motioncapture")
    from tests.conftest import free_udp_port

    vehicle = subprocess.Popen([sys.executable, "-m", "tools.cli", "vehicle", "--mocap", "qtm", "--qtm-port", "0",
                                "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}", "--udp-local-port", "0"],
                               stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        base = None
        for _ in range(50):
            m = re.search(r"QTM RT on 127\.0\.0\.1:(\d+) \(base port (\d+)\)", vehicle.stderr.readline())
            if m:
                port, base = int(m.group(1)), int(m.group(2))
                break
        assert base is not None and port == base + 1

        async def read_qtm_rt():
            conn = await qtm_rt.connect("127.0.0.1", port=port, version="1.25", timeout=5)
            packets = []
            done = asyncio.Event()

            def on_packet(p):
                packets.append(p)
                if len(packets) >= 30:
                    done.set()

            await conn.stream_frames(components=["6d"], on_packet=on_packet)
            await asyncio.wait_for(done.wait(), 20)
            await conn.stream_frames_stop()
            conn.disconnect()
            return packets

        packets = asyncio.run(read_qtm_rt())
        cfg = MocapBridgeConfig(system="qualisys", server="127.0.0.1", port=base, bodies=(BodySpec.parse("pvtol"),),
                                zenoh_listen=(zenoh_endpoint,), timeout_s=10.0, wait_subscriber_s=5.0)
        with BridgeThread(cfg) as bridge, session_to(zenoh_endpoint) as session:
            collector = Collector(session, ["pvtol"])
            ok = collector.wait_for("pvtol", 60, timeout_s=20.0)
            samples = list(collector.samples["pvtol"])
            collector.close()
    finally:
        vehicle.terminate()
        vehicle.wait(10)
    assert ok, bridge.error
    numbers = [p.framenumber for p in packets]
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))  # frame number = the mocap seq
    # the timestamp is the sample's capture stamp (the wall clock in real time): 120 Hz on average
    dt_us = [b.timestamp - a.timestamp for a, b in zip(packets, packets[1:], strict=False)]
    assert all(d > 0 for d in dt_us) and abs(sum(dt_us) / len(dt_us) - 1e6 / 120) < 1e6 / 120 * 0.1
    frame = system_frame("qualisys")
    pos, mat = packets[-1].get_6d()[1][0]
    w_x_y_z = Rotation.from_matrix(np.array(mat.matrix).reshape(3, 3).T).as_quat()
    p_ned, q_ned = frame.to_ned(tuple(v / 1000.0 for v in pos), (w_x_y_z[3], *w_x_y_z[:3]))
    # the vehicle sits on its pad, no mocap noise by default: both clients see one pose
    assert all(s.tracked for s in samples)
    for s in samples[-20:]:
        assert max(abs(a - b) for a, b in zip(s.position_ned, p_ned, strict=True)) < 1e-5
        assert quat_close(s.q_frd_ned, q_ned, 1e-5)


@pytest.mark.xdist_group(name="qtm-udp-6734")
def test_bridge_ends_with_one_line_when_qtm_goes_away(tmp_path, zenoh_endpoint):
    """libmotioncapture cannot follow a QTM that went away (its waitForNextFrame loops on the dead connection): the
    bridge says so and exits 1 after --timeout, instead of "reconnecting" for ever. Both are processes here: the
    library's thread never returns, so it must not be in the test's process."""
    pytest.importorskip("motioncapture")
    write_log(tmp_path / "log.mcap", bodies=("quad",), n=240, untracked=())
    server = subprocess.Popen([sys.executable, "-m", "tools.cli", "qtm-server", str(tmp_path / "log.mcap"),
                               "--port", "0", "--loop"], stdout=subprocess.PIPE, text=True)
    bridge = None
    try:
        base = int(re.search(r"base port (\d+)", server.stdout.readline()).group(1))
        bridge = subprocess.Popen([sys.executable, "-m", "tools.cli", "mocap-bridge", "--system", "qualisys",
                                   "--server", "127.0.0.1", "--port", str(base), "--body", "quad", "--zenoh-listen",
                                   zenoh_endpoint, "--timeout", "2", "--status", "0.5"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = bridge.stdout.readline()  # a status line: frames are flowing
        assert "quad" in first and "Hz" in first, first
        server.terminate()
        server.wait(10)
        out, err = bridge.communicate(timeout=30)
    finally:
        for p in (server, bridge):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    assert bridge.returncode == 1, (out, err)
    last = out.strip().splitlines()[-1]  # the bridge writes its lines, the error too, on stdout
    assert "Traceback" not in err + out
    assert last.startswith("pvtol mocap-bridge: no frame from the qualisys server 127.0.0.1 for ")
    assert "cannot reconnect: start the bridge again" in last
    # while it waits for the time-out, the status line does not promise a reconnect
    assert "ending at the time-out" in out and "reconnecting" not in out


def _recv_packet(sock) -> tuple[int, bytes]:
    head = b""
    while len(head) < 8:
        chunk = sock.recv(8 - len(head))
        if not chunk:
            raise ConnectionError("closed")
        head += chunk
    size, kind = struct.unpack("<II", head)
    body = b""
    while len(body) < size - 8:
        body += sock.recv(size - 8 - len(body))
    return kind, body


def _command(sock, text: str) -> None:
    data = text.encode() + b"\0"
    sock.sendall(struct.pack("<II", 8 + len(data), 1) + data)


def test_raw_protocol_udp_divisor_current_frame_errors_and_a_hostile_client():
    """The packets as the protocol documentation lays them out, read with plain sockets."""
    with QtmServer(["quad"], port=0) as server, socket.create_connection(("127.0.0.1", server.port), 5) as tcp, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        tcp.settimeout(5)
        udp.bind(("127.0.0.1", 0))
        udp.settimeout(2)
        assert _recv_packet(tcp) == (1, b"QTM RT Interface connected\0")
        _command(tcp, "Version 1.25")
        assert _recv_packet(tcp) == (1, b"Version set to 1.25\0")
        _command(tcp, "Version")
        assert _recv_packet(tcp) == (1, b"Version is 1.25\0")
        _command(tcp, "GetCurrentFrame 6D")
        assert _recv_packet(tcp) == (4, b"")  # no frame yet: "no more data"
        _command(tcp, "New")
        kind, text = _recv_packet(tcp)
        assert kind == 0 and b"not supported" in text
        _command(tcp, f"StreamFrames FrequencyDivisor:2 UDP:{udp.getsockname()[1]} 6D")
        assert server.wait_for_client(5)
        pose = ((1.0, -2.0, 0.5), np.eye(3))
        for k in range(4):
            server.send_frame(k, 1000 * k, [pose if k != 2 else None])
        got = []
        for _ in range(2):
            data, _ = udp.recvfrom(65536)
            size, kind = struct.unpack_from("<II", data)
            stamp, number, n_comp = struct.unpack_from("<qII", data, 8)
            c_size, c_type = struct.unpack_from("<II", data, 24)
            bodies, drop, sync = struct.unpack_from("<IHH", data, 32)
            floats = struct.unpack_from("<12f", data, 40)
            assert (size, kind, n_comp, c_size, c_type, bodies) == (len(data), 3, 1, 8 + 8 + 48, 5, 1)
            got.append((number, stamp, floats))
        assert [g[:2] for g in got] == [(0, 0), (2, 2000)]  # every 2nd frame
        assert got[0][2] == (1000.0, -2000.0, 500.0, 1, 0, 0, 0, 1, 0, 0, 0, 1)
        assert all(math.isnan(v) for v in got[1][2])  # untracked
        _command(tcp, "GetCurrentFrame 6DEuler")
        kind, body = _recv_packet(tcp)
        assert kind == 3 and struct.unpack_from("<qI", body) == (3000, 3)
        assert struct.unpack_from("<6f", body, 16 + 16) == (1000.0, -2000.0, 500.0, 0.0, 0.0, 0.0)
        # a hostile client (a size that cannot be) is dropped; the server goes on serving others
        with socket.create_connection(("127.0.0.1", server.port), 5) as bad:
            bad.settimeout(5)
            _recv_packet(bad)
            bad.sendall(struct.pack("<II", 3, 1))
            assert bad.recv(100) == b""
        _command(tcp, "QTMVersion")
        assert _recv_packet(tcp)[1].startswith(b"QTM Version is ")
