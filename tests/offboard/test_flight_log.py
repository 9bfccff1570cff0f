"""Flight log: layout, strict JSON, failing early, never blocking, truncation tolerance and the SIGKILL rule."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from interfaces.pose_wire import PoseSample
from offboard.flight_log import (
    CONFIG_TOPIC,
    EVENT_TOPIC,
    POSE_SCHEMA,
    TICK_TOPIC,
    FlightLogWriter,
    encode_json,
    read_flight_log,
)
from tools.disk_faults import FullDisk, SlowDisk, log_file_fault

ROOT = Path(__file__).resolve().parents[2]


def _pose(seq, tracked=True):
    if not tracked:
        return PoseSample.untracked(seq, 1000 + seq, 1001 + seq)
    return PoseSample(seq, 1000 + seq, 1001 + seq, True, (1.0, 2.0, -1.0), (1.0, 0.0, 0.0, 0.0))


def test_round_trip_layout(tmp_path):
    path = tmp_path / "f.mcap"
    with FlightLogWriter.open(path) as log:
        assert log.log_config({"rate_hz": 250, "controller": "hsc"}, log_time_ns=1)
        for k in range(100):
            assert log.log_tick({"k": k, "t": k * 0.004, "state": "mission"}, log_time_ns=10 + k)
        log.log_event({"type": "state", "from": "takeoff", "to": "mission", "reason": "at the mission start"})
        log.log_pose("quad_1", _pose(5), t_receive_ns=2000)
        log.log_pose("quad_1", _pose(6, tracked=False), t_receive_ns=2001)
    assert (log.queued, log.written, log.dropped) == (104, 104, 0)
    fl = read_flight_log(path)
    assert not fl.truncated and fl.skipped == 0
    assert fl.config == {"rate_hz": 250, "controller": "hsc"}
    assert [t["k"] for t in fl.ticks] == list(range(100))
    assert fl.log_times_ns["ticks"] == [10 + k for k in range(100)]
    assert fl.events[0]["to"] == "mission"
    assert fl.poses[0] == {"body": "quad_1", "seq": 5, "t_capture_ns": 1005, "t_publish_ns": 1006,
                           "t_receive_ns": 2000, "tracked": True, "position_ned": [1.0, 2.0, -1.0],
                           "q_frd_ned": [1.0, 0.0, 0.0, 0.0]}
    assert fl.poses[1]["tracked"] is False and fl.poses[1]["position_ned"] is None
    assert fl.log_times_ns["poses"] == [2000, 2001]
    assert fl.metadata["pvtol.flight_log"]["dropped"] == "0"


def test_standard_reader_sees_json_channels_with_jsonschema(tmp_path):
    path = tmp_path / "f.mcap"
    with FlightLogWriter.open(path) as log:
        log.log_config({"a": 1})
        log.log_tick({"k": 1})
        log.log_event({"type": "failsafe"})
        log.log_pose("b", _pose(1), 5)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        assert set(topics) == {CONFIG_TOPIC, TICK_TOPIC, EVENT_TOPIC, "/mocap/b/pose"}
        for ch in topics.values():
            assert ch.message_encoding == "json"
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "jsonschema"
            json.loads(schema.data)
        assert summary.schemas[topics["/mocap/b/pose"].schema_id].name == "pvtol.MocapPose"
        assert len(list(reader.iter_messages())) == 4


def test_pose_schema_matches_the_mocap_log_and_its_reader(tmp_path):
    mocap_log = pytest.importorskip("tools.mocap_log")
    assert POSE_SCHEMA == mocap_log.SCHEMA
    path = tmp_path / "f.mcap"
    with FlightLogWriter.open(path) as log:
        log.log_tick({"k": 1})
        log.log_pose("b", _pose(7), 99)
    records = mocap_log.read_mocap_log(path).records
    assert [(r.body, r.seq, r.t_receive_ns) for r in records] == [("b", 7, 99)]


def test_non_finite_values_become_null(tmp_path):
    assert json.loads(encode_json({"a": math.nan, "b": [1.0, math.inf], "c": (1, 2)})) == {"a": None,
                                                                                         "b": [1.0, None],
                                                                                         "c": [1, 2]}
    path = tmp_path / "f.mcap"
    with FlightLogWriter.open(path) as log:
        log.log_tick({"x": math.nan, "y": 1.5})
    assert read_flight_log(path).ticks == [{"x": None, "y": 1.5}]


def test_open_fails_early_naming_the_path(tmp_path):
    missing = tmp_path / "no_such_dir" / "f.mcap"
    with pytest.raises(OSError, match=r"cannot create flight log .*no_such_dir"):
        FlightLogWriter.open(missing)
    afile = tmp_path / "plain.txt"
    afile.write_text("x")
    with pytest.raises(OSError, match="plain.txt"):
        FlightLogWriter.open(afile / "f.mcap")
    with pytest.raises(OSError, match="is a directory"):
        FlightLogWriter.open(tmp_path)
    with pytest.raises(OSError, match=r"f\.mcap.*bytes free"):
        FlightLogWriter.open(tmp_path / "f.mcap", min_free_bytes=1 << 62)
    with pytest.raises(ValueError, match="flush_interval_s"):
        FlightLogWriter.open(tmp_path / "g.mcap", flush_interval_s=1.0)


@pytest.mark.realtime  # a wall-clock bound on each call: on a loaded machine a preemption can exceed it
@pytest.mark.parametrize("switch_s", [None, 0.0005], ids=["default-switch", "flight-switch"])
def test_logging_never_blocks_and_counts_drops(tmp_path, switch_s):
    """A disk that stalls 200 ms per write and flush: ``log_tick`` never waits for it, and every record is either
    written or counted as dropped. Under the interpreter's default thread switch interval and under the flight's
    (``offboard.fly.SWITCH_INTERVAL_S``: there the writer thread gets the GIL more often and drains more of the
    queue into its chunk before the disk stalls it, so fewer records are dropped)."""
    from offboard.fly import SWITCH_INTERVAL_S

    previous = sys.getswitchinterval()
    sys.setswitchinterval(previous if switch_s is None else SWITCH_INTERVAL_S)
    disk = SlowDisk(write_s=0.2, flush_s=0.2, stall_every=0)
    try:
        with log_file_fault(disk):
            log = FlightLogWriter.open(tmp_path / "slow.mcap", queue_size=64)
            worst = 0.0
            results = []
            for k in range(2000):
                t0 = time.perf_counter()
                results.append(log.log_tick({"k": k}))
                worst = max(worst, time.perf_counter() - t0)
            # Never waits for the disk: one wait would cost a 200 ms stall (a loaded machine may preempt a call for
            # a few ms).
            assert worst < 0.025
            assert log.dropped > 0 and results.count(False) == log.dropped
            log.close()
    finally:
        sys.setswitchinterval(previous)
    fl = read_flight_log(tmp_path / "slow.mcap")
    assert len(fl.ticks) == 2000 - log.dropped
    assert fl.metadata["pvtol.flight_log"]["dropped"] == str(log.dropped)


def test_a_flight_restores_the_thread_switch_interval(tmp_path):
    """``offboard.fly.run`` shortens the switch interval for the flight only: a process that flies in-process (a
    test, a campaign worker) gets its own thread schedule back."""
    from tools import faults as F

    previous = sys.getswitchinterval()
    sys.setswitchinterval(0.004)  # not the interpreter's default, not the flight's
    try:
        F.fly_faulted("hsc", F.FAULTS["nominal"], quick=True, out_dir=tmp_path, transport="memory",
                      max_duration_s=1.0)
        assert sys.getswitchinterval() == pytest.approx(0.004)
    finally:
        sys.setswitchinterval(previous)


def test_write_error_stops_the_writer_not_the_loop(tmp_path):
    with log_file_fault(FullDisk(capacity=0)):  # the disk fills up once the log is open
        log = FlightLogWriter.open(tmp_path / "full.mcap")
        log.log_tick({"k": 0})
        deadline = time.monotonic() + 2.0
        while log.error is None and time.monotonic() < deadline:
            time.sleep(0.005)
        assert isinstance(log.error, OSError) and not log.healthy
        assert log.log_tick({"k": 1}) is False  # no exception for the loop
        log.close()
    assert log.dropped >= 1


def _truncate_and_read(path: Path, size: int):
    cut = path.with_name(f"cut_{size}.mcap")
    cut.write_bytes(path.read_bytes()[:size])
    return read_flight_log(cut)


def test_truncated_files_still_open(tmp_path):
    path = tmp_path / "f.mcap"
    with FlightLogWriter.open(path, flush_interval_s=0.01, compression="none") as log:
        for k in range(300):
            log.log_tick({"k": k, "pad": "x" * 50})
            if k % 30 == 0:
                time.sleep(0.02)  # several chunks
    full = path.stat().st_size
    whole = read_flight_log(path)
    assert len(whole.ticks) == 300
    previous = -1
    for frac in (0.3, 0.6, 0.9, 0.99):
        fl = _truncate_and_read(path, int(full * frac))
        assert fl.truncated
        ks = [t["k"] for t in fl.ticks]
        assert ks == list(range(len(ks)))  # an intact prefix
        assert len(ks) >= previous
        previous = len(ks)
    assert previous > 200
    with pytest.raises(ValueError, match="not an MCAP file"):
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(b"not mcap at all")
        read_flight_log(bad)
    with pytest.raises(ValueError, match="does not exist"):
        read_flight_log(tmp_path / "none.mcap")


CHILD = textwrap.dedent(
    """
    import sys, time
    from offboard.flight_log import FlightLogWriter
    log = FlightLogWriter.open(sys.argv[1])
    log.log_config({"child": True})
    print("ready", flush=True)
    period = 1.0 / 250.0
    next_t = time.monotonic()
    k = 0
    while True:
        log.log_tick({"k": k, "t_mono": time.monotonic(), "pad": [0.1] * 20})
        k += 1
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))
    """
)


@pytest.mark.realtime  # the child writes in wall time; a loaded machine stalls it
def test_sigkill_loses_at_most_the_last_0_2_s(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        time.sleep(1.0)
        t_kill = time.monotonic()  # CLOCK_MONOTONIC is system-wide: comparable with the child's
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        proc.stdout.close()
        proc.stderr.close()
    fl = read_flight_log(path)
    assert fl.truncated
    assert fl.config == {"child": True}
    ks = [t["k"] for t in fl.ticks]
    assert ks == list(range(len(ks)))
    assert len(ks) > 150  # ~1 s at 250 Hz
    last = fl.ticks[-1]["t_mono"]
    print(f"lost {t_kill - last:.3f} s")
    assert t_kill - last < 0.2, f"lost {t_kill - last:.3f} s"
