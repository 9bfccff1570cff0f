"""A whole loopback flight with the mocap going through the QTM RT emulator: the vehicle serves its pose as Qualisys
QTM does (``[mocap] transport = "qtm"``), ``pvtol mocap-bridge --system qualisys`` (libmotioncapture's qualisys
backend) puts it on Zenoh, the offboard loop flies on it.

In real time, not lockstep: libmotioncapture gives no frame number nor timestamp, so the bridge stamps the receive
time and the loop cannot tell which pose the vehicle announced. The bridge is a process of its own: the library's
thread does not return once the server is gone.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from offboard.flight_log import read_flight_log
from offboard.missions import SetpointMission
from tests.conftest import free_tcp_port

pytest.importorskip("motioncapture")
pytestmark = pytest.mark.realtime  # a wall-clock flight: run alone (scripts/test.sh step 2), as the others

REPO = Path(__file__).resolve().parents[2]
HOVER = SetpointMission([(0.0, -2.0, 1.0), (3.0, -1.5, 1.0)], 6.0, (-2.0, 1.0))


def _wait_accepting(port: int, timeout_s: float) -> None:
    """Until the vehicle's QTM server accepts connections (libmotioncapture gives up at once otherwise)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), 0.5):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


@pytest.mark.xdist_group(name="qtm-udp-6734")  # libmotioncapture binds UDP port 6734 for the stream, always
def test_loopback_flight_through_qtm_emulator_and_libmotioncapture(fly, monkeypatch, tmp_path):
    import offboard.fly

    rt_port = free_tcp_port()
    bridges: list[subprocess.Popen] = []
    real_run = offboard.fly.run

    def run_with_bridge(cfg, **kw):
        # the vehicle is up (fly_demo started it); the loop connects to cfg's endpoint, where the bridge listens
        _wait_accepting(rt_port, 30)
        bridges.append(subprocess.Popen(
            [sys.executable, "-m", "tools.cli", "mocap-bridge", "--system", "qualisys", "--server", "127.0.0.1",
             "--port", str(rt_port - 1), "--body", "pvtol", "--zenoh-listen", *cfg.zenoh.connect, "--timeout", "30",
             "--status", "1"],
            cwd=REPO, stdout=(tmp_path / "bridge.out").open("w"), stderr=subprocess.STDOUT, text=True))
        return real_run(cfg, **kw)

    monkeypatch.setattr(offboard.fly, "run", run_with_bridge)
    mocap = {"transport": "qtm", "qtm_port": rt_port - 1}
    try:
        result, summary = fly("hsc", mission=HOVER, vehicle={"mocap": mocap}, lockstep=False, max_duration_s=90.0)
    finally:
        for b in bridges:
            b.kill()
            b.wait()
    out = (tmp_path / "bridge.out").read_text()
    assert result.outcome == "completed", (summary, out)
    assert "motioncapture qualisys" in out and "pvtol" in out, out
    log = read_flight_log(result.log_path)
    tracked = [p for p in log.poses if p["tracked"]]
    flown_s = log.ticks[-1]["t"] - log.ticks[0]["t"]
    assert len(tracked) > 0.5 * 120 * flown_s  # most of the 120 Hz QTM frames reached the loop
    assert summary["metrics"]["max_abs_z_error_m"] < 0.3, summary["metrics"]
