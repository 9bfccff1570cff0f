"""Nothing lost (issue 6): a log that cannot be written fails before anything reaches the vehicle; a disk that
fills up or stalls in flight never stops or delays the loop, and the log keeps what was flushed."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from offboard.flight_log import read_flight_log
from tests.conftest import free_udp_port
from tools.demo import fly_demo
from tools.disk_faults import FullDisk, SlowDisk, log_file_fault

REPO = Path(__file__).resolve().parents[2]


def _fly_cli(tmp_path: Path, log: str, *extra: str) -> tuple[subprocess.CompletedProcess, list[bytes]]:
    """``pvtol fly`` towards a UDP socket standing in for the vehicle; returns the run and what the socket got."""
    port = free_udp_port()
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", port))
    vehicle.settimeout(0.2)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "tools.cli", "fly", "--controller", "hsc", "--mavlink",
             f"udpout:127.0.0.1:{port}", "--zenoh-listen", "tcp/127.0.0.1:0", "--log", log, *extra],
            cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True, timeout=60,
            stdin=subprocess.DEVNULL)
        got = []
        while True:
            try:
                got.append(vehicle.recv(65536))
            except TimeoutError:
                break
    finally:
        vehicle.close()
    return proc, got


@pytest.mark.parametrize("case", ["disk_full", "not_a_directory", "too_little_free_space"])
def test_unwritable_log_fails_before_anything_is_sent(tmp_path, case):
    extra: tuple[str, ...] = ()
    if case == "disk_full":
        log = "/dev/full"  # every write fails with ENOSPC, as on a full file system
    elif case == "not_a_directory":
        (tmp_path / "plain").write_text("x")
        log = str(tmp_path / "plain" / "f.mcap")
    else:
        (tmp_path / "lab.toml").write_text("[log]\nmin_free_mb = 1e8\n")  # 100 TB
        log, extra = str(tmp_path / "f.mcap"), ("--config", str(tmp_path / "lab.toml"))
    proc, got = _fly_cli(tmp_path, log, *extra)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    expected = {"disk_full": "No space left", "not_a_directory": "cannot create flight log",
                "too_little_free_space": "bytes free"}[case]
    assert expected in proc.stderr and "flight log" in proc.stderr
    assert got == []  # the MAVLink link was never opened: not a heartbeat, let alone an arm command


def test_disk_full_in_flight_keeps_flying_and_keeps_what_was_flushed(tmp_path):
    full = FullDisk(capacity=120_000)  # fills up a few seconds into the flight
    with log_file_fault(full):
        result = _fly_short(tmp_path)
    assert result.outcome == "completed"
    assert "log_error" in result.counters and "No space left" in result.counters["log_error"]
    assert result.counters["log_dropped"] > 0
    log = read_flight_log(result.log_path)
    assert log.truncated  # no summary/footer: the disk was full
    assert 0 < len(log.ticks) < result.stats.ticks  # everything up to the last complete chunk, then the tear
    ks = [t["t"] for t in log.ticks]
    assert ks == sorted(ks)


def test_slow_disk_does_not_delay_the_stream(tmp_path):
    slow = SlowDisk(write_s=0.001, flush_s=0.05, stall_every=10, stall_s=1.0)  # a 1 s hang every 10 flushes
    with log_file_fault(slow):
        result = _fly_short(tmp_path)
    assert result.outcome == "completed"
    assert slow.stalled_s > 1.0  # the faults really happened while the loop flew
    # A tick that waited for the disk would take a whole stall (1 s) from its start to its setpoint.
    assert result.stats.compute_us.max() < 0.5e6
    log = read_flight_log(result.log_path)
    assert not log.truncated
    assert len(log.ticks) + result.counters["log_dropped"] >= result.stats.ticks


def _fly_short(tmp_path):
    from offboard.missions import SetpointMission

    mission = SetpointMission([(0.0, -2.0, 1.0)], 6.0, (-2.0, 1.0))
    result, _ = fly_demo("hsc", lockstep=True, out_dir=tmp_path, mission=mission, max_duration_s=60.0)
    return result
