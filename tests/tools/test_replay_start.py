"""``pvtol replay`` loses nothing by default: it waits for a matched subscriber before the first sample.

Zenoh routes a put only to subscribers whose declaration has reached the publisher's session; a replay that
publishes as soon as its session is open loses the start of the log to a subscriber that is already listening (the
issue: 10-40 % of 2 340 samples at ``--speed max`` on a loaded 2-core machine). The subscriber here is another
process (real Zenoh sessions on loopback), listening before the replay starts, and the replay is the CLI with its
defaults.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from interfaces.frames import quat_from_euler
from tools.mocap_log import MocapLogWriter, MocapRecord

REPO = Path(__file__).resolve().parents[2]

# Counts every sample per body and checks that each body's seq runs 0, 1, 2, ... with nothing missing.
_SUBSCRIBER = r"""
import json, sys, threading, time
from interfaces.pose_wire import body_from_key, decode_pose
from interfaces.zenoh_session import open_session
ep, n, timeout = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
seqs, lock, done = {}, threading.Lock(), threading.Event()
count = 0
def cb(sample):
    global count
    body = body_from_key(str(sample.key_expr))
    s = decode_pose(sample.payload.to_bytes()).seq
    with lock:
        seqs.setdefault(body, []).append(s)
        count += 1
        if count >= n:
            done.set()
with open_session(listen=(ep,)) as session:
    sub = session.declare_subscriber("mocap/**", cb)
    print("ready", flush=True)
    done.wait(timeout)
    time.sleep(0.3)
    sub.undeclare()
out = {b: {"n": len(v), "first": v[0], "in_order": v == list(range(v[0], v[0] + len(v)))} for b, v in seqs.items()}
print(json.dumps(out), flush=True)
"""

_BUSY = "import time\nend = time.monotonic() + float(__import__('sys').argv[1])\nwhile time.monotonic() < end: pass\n"


def _two_body_log(path: Path, minutes: float, rate_hz: float) -> int:
    """A mocap log of two bodies at ``rate_hz`` for ``minutes`` (as `pvtol record` writes it); samples per body."""
    n = int(round(minutes * 60 * rate_hz))
    t0 = 1_700_000_000_000_000_000
    with MocapLogWriter(path, flush_interval_s=1.0, chunk_size=1 << 20) as w:
        for i in range(n):
            t = t0 + round(i * 1e9 / rate_hz)
            for k, body in enumerate(("lead", "follower")):
                q = quat_from_euler(0.0, 0.05 * k, 1e-3 * i)
                w.write(MocapRecord(body, i, t, t, t, True, (1e-4 * i, float(k), -1.0), q))
    return n


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(REPO)}


def _listen(endpoint: str, expected: int, timeout_s: float) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", _SUBSCRIBER, endpoint, str(expected), str(timeout_s)], cwd=REPO,
                            stdout=subprocess.PIPE, text=True, env=_env())
    assert proc.stdout.readline().strip() == "ready"
    return proc


def _replay_cli(log: Path, endpoint: str, *extra: str, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", "replay", str(log), "--speed", "max", "-q",
                           "--zenoh-connect", endpoint, *extra], cwd=REPO, capture_output=True, text=True,
                          env=_env(), timeout=timeout_s)


def _deliver(log: Path, endpoint: str, n_per_body: int, timeout_s: float, *extra: str):
    sub = _listen(endpoint, 2 * n_per_body, timeout_s)
    try:
        res = _replay_cli(log, endpoint, *extra, timeout_s=timeout_s)
        out, _ = sub.communicate(timeout=timeout_s)
    finally:
        if sub.poll() is None:
            sub.kill()
            sub.wait()
    assert res.returncode == 0, res.stderr
    return json.loads(out.strip().splitlines()[-1]), res


def _assert_all_delivered(got: dict, n_per_body: int) -> None:
    assert set(got) == {"lead", "follower"}
    for body, g in got.items():
        assert g == {"n": n_per_body, "first": 0, "in_order": True}, body


def test_speed_max_delivers_the_start_to_a_listening_subscriber(tmp_path):
    """The issue's case (2 340 samples: 1 170 per body at 120 Hz), replay CLI defaults; three runs."""
    log = tmp_path / "two.mcap"
    n = _two_body_log(log, 1170 / 120 / 60, 120.0)
    for _ in range(3):
        got, res = _deliver(log, f"tcp/127.0.0.1:{free_tcp_port()}", n, 60.0)
        _assert_all_delivered(got, n)
        assert "replayed 2340 samples" in res.stdout
        assert "subscriber matched after" in res.stderr and "warning" not in res.stderr


def _replay_listening(log: Path, endpoint: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", "replay", str(log), "--speed", "max", "-q",
                           "--zenoh-listen", endpoint, *extra], cwd=REPO, capture_output=True, text=True,
                          env=_env(), timeout=60)


def test_no_subscriber_times_out_and_says_so_opt_out_starts_at_once(tmp_path):
    log = tmp_path / "two.mcap"
    _two_body_log(log, 0.01, 120.0)
    res = _replay_listening(log, f"tcp/127.0.0.1:{free_tcp_port()}", "--wait-subscriber", "0.3")
    assert res.returncode == 0, res.stderr
    assert "warning: no subscriber matched within 0.3 s" in res.stderr
    res = _replay_listening(log, f"tcp/127.0.0.1:{free_tcp_port()}", "--no-wait-subscriber")
    assert res.returncode == 0 and "warning" not in res.stderr and "matched" not in res.stderr
    res = _replay_listening(log, f"tcp/127.0.0.1:{free_tcp_port()}", "--no-wait-subscriber", "--wait-subscriber", "2")
    assert res.returncode != 0 and "exclude each other" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.realtime
def test_ten_minute_two_body_log_all_delivered_on_a_loaded_machine(tmp_path, zenoh_endpoint):
    """Issue 12's "done when": 10 minutes, two bodies, 120 Hz (144 000 samples), two busy processes running."""
    log = tmp_path / "ten.mcap"
    n = _two_body_log(log, 10.0, 120.0)
    busy = [subprocess.Popen([sys.executable, "-c", _BUSY, "600"]) for _ in range(2)]
    try:
        got, res = _deliver(log, zenoh_endpoint, n, 600.0)
    finally:
        for p in busy:
            p.kill()
            p.wait()
    _assert_all_delivered(got, n)
    assert f"replayed {2 * n} samples" in res.stdout


def test_consumer_of_one_body_starts_the_replay_after_the_grace(tmp_path, zenoh_endpoint):
    """The offboard loop subscribes to its own body only: the replay must not sit out the whole time-out."""
    from mocap_fixtures import Collector

    from interfaces.zenoh_session import open_session
    from tools.replay import MATCH_GRACE_S, ReplayConfig, replay

    log = tmp_path / "two.mcap"
    n = _two_body_log(log, 0.05, 120.0)
    col = Collector()
    with open_session(listen=(zenoh_endpoint,)) as session:
        session.declare_subscriber("mocap/lead/pose", col)
        stats = replay(ReplayConfig(log=log, speed=None, connect=(zenoh_endpoint,), wait_subscriber_s=30.0))
        assert col.wait_for(n, 30.0)
    assert stats.matched and stats.unmatched == ["follower"]
    assert MATCH_GRACE_S * 0.9 < stats.waited_s < 10.0
    assert len(col.items) == n and stats.published == 2 * n
