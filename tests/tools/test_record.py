"""Recording from real Zenoh sessions: clean stop with a complete file, drop counting by seq gaps, and what a
SIGINT-ed or SIGKILL-ed recorder process leaves behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from interfaces.pose_wire import PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import open_session
from tools.mocap_log import read_mocap_log
from tools.record import RecordConfig, record

REPO = Path(__file__).resolve().parents[2]
GAP = range(100, 105)  # seqs never published: the recorder must count 5 drops


def _samples(n, gap=GAP):
    out = []
    seq = 0
    while len(out) < n:
        if seq not in gap:
            t = 1_700_000_000_000_000_000 + seq * 4_166_667
            if seq % 40 == 13:
                out.append(PoseSample.untracked(seq, t, t + 1000))
            else:
                out.append(PoseSample(seq, t, t + 1000, True, (0.01 * seq, 1.0, -1.5), (1.0, 0.0, 0.0, 0.0)))
        seq += 1
    return out


def _publisher(session, body):
    return session.declare_publisher(
        pose_key(body), congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
    )


def _wait_matching(pub, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while not pub.matching_status.matching:
        assert time.monotonic() < deadline, "the recorder never subscribed"
        time.sleep(0.01)


def _publish(pubs, samples, rate_hz=2000.0):
    for i, s in enumerate(samples):
        for p in pubs:
            p.put(encode_pose(s))
        if i % 20 == 0:
            time.sleep(20 / rate_hz)


def test_record_in_process_stop_event(tmp_path, zenoh_endpoint):
    out = tmp_path / "rec.mcap"
    n = 300
    samples = _samples(n)
    stop = threading.Event()
    live = {}
    cfg = RecordConfig(out=out, connect=(zenoh_endpoint,), progress_interval_s=0.05)
    result = {}
    with open_session(listen=(zenoh_endpoint,)) as session:
        pubs = [_publisher(session, "rb1"), _publisher(session, "rb2")]
        session.put("mocap/rb1/other", b"not a pose key")
        th = threading.Thread(target=lambda: result.update(stats=record(cfg, stop_event=stop,
                                                                         progress=lambda s: live.update(s=s))))
        th.start()
        for p in pubs:
            _wait_matching(p)
        session.put("mocap/rb1/pose", b"short")  # rejected: size
        _publish(pubs, samples)
        deadline = time.monotonic() + 20
        while live.get("s") is None or live["s"].samples < 2 * n:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        stop.set()  # what SIGINT does in the CLI
        th.join(10)
    stats = result["stats"]
    assert stats.samples == 2 * n and stats.queue_drops == 0
    assert stats.bodies["rb1"].seq_drops == len(GAP) and stats.bodies["rb2"].seq_drops == len(GAP)
    assert stats.seq_drops == 2 * len(GAP) and stats.rejected == {"size": 1}
    assert stats.bodies["rb1"].untracked == sum(not s.tracked for s in samples)
    log = read_mocap_log(out)
    assert not log.truncated and len(log.records) == 2 * n
    rb1 = [r for r in log.records if r.body == "rb1"]
    assert [r.seq for r in rb1] == [s.seq for s in samples]
    for r, s in zip(rb1, samples, strict=True):
        assert (r.t_capture_ns, r.t_publish_ns, r.tracked) == (s.t_capture_ns, s.t_publish_ns, s.tracked)
        assert r.position_ned == (s.position_ned if s.tracked else None)
        assert r.t_receive_ns >= s.t_publish_ns - 10**9  # receive time is the local wall clock
    assert "drops: seq 10 queue 0" in stats.progress_line()


def test_record_only_named_bodies_and_max_samples(tmp_path, zenoh_endpoint):
    out = tmp_path / "rec.mcap"
    cfg = RecordConfig(out=out, connect=(zenoh_endpoint,), bodies=("rb2",), max_samples=50)
    result = {}
    with open_session(listen=(zenoh_endpoint,)) as session:
        pubs = [_publisher(session, "rb1"), _publisher(session, "rb2")]
        th = threading.Thread(target=lambda: result.update(stats=record(cfg)))
        th.start()
        _wait_matching(pubs[1])
        _publish(pubs, _samples(80, gap=()))
        th.join(20)
    assert not th.is_alive()
    assert result["stats"].samples == 50
    log = read_mocap_log(out)
    assert log.bodies == ["rb2"] and len(log.records) == 50 and not log.truncated


def _recorder_process(out, endpoint):
    return subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "record", "--out", str(out), "--zenoh-connect", endpoint],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["sigint", "sigkill"])
def test_recorder_process_stopped_or_killed(tmp_path, zenoh_endpoint, sig):
    out = tmp_path / "rec.mcap"
    n = 400
    samples = _samples(n)
    with open_session(listen=(zenoh_endpoint,)) as session:
        pub = _publisher(session, "rb1")
        proc = _recorder_process(out, zenoh_endpoint)
        try:
            _wait_matching(pub)
            _publish([pub], samples)
            time.sleep(0.6)  # > the 0.1 s flush interval: everything received is on disk
            proc.send_signal(sig)
            stdout, stderr = proc.communicate(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    log = read_mocap_log(out)
    assert [r.seq for r in log.records] == [s.seq for s in samples]
    if sig == signal.SIGINT:
        assert proc.returncode == 0, stderr
        assert not log.truncated
        assert f"recorded {n} samples of 1 bodies" in stdout and "seq gaps 5" in stdout
        assert "rec " in stderr and "samples" in stderr  # the progress line
    else:
        assert proc.returncode == -signal.SIGKILL
        assert log.truncated  # no summary, but every sample readable


def test_recorder_killed_while_samples_stream_in(tmp_path, zenoh_endpoint):
    """SIGKILL in the middle of a 1 kHz stream: the file opens, holds a gap-free prefix of the stream, and only
    what arrived in the last few tenths of a second before the kill is missing."""
    out = tmp_path / "rec.mcap"
    samples = _samples(5000, gap=())
    sent_at: list[float] = []
    stop = threading.Event()
    with open_session(listen=(zenoh_endpoint,)) as session:
        pub = _publisher(session, "rb1")
        proc = _recorder_process(out, zenoh_endpoint)
        try:
            _wait_matching(pub)

            def stream():
                for s in samples:
                    if stop.is_set():
                        return
                    pub.put(encode_pose(s))
                    sent_at.append(time.monotonic())
                    time.sleep(0.001)

            th = threading.Thread(target=stream)
            th.start()
            time.sleep(1.0)
            t_kill = time.monotonic()
            proc.kill()
            proc.wait(10)
            stop.set()
            th.join(10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    log = read_mocap_log(out)
    assert log.truncated
    n = len(log.records)
    assert [r.seq for r in log.records] == [s.seq for s in samples[:n]]
    sent_before = sum(t < t_kill - 0.35 for t in sent_at)  # flush interval 0.1 s + slack for a loaded machine
    assert n >= sent_before > 100


def test_config_errors(tmp_path, zenoh_endpoint):
    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"precious")
    with pytest.raises(ValueError, match="exists"):
        RecordConfig(out=existing)
    with pytest.raises(ValueError, match="must match"):
        RecordConfig(out=tmp_path / "x.mcap", bodies=("bad name",))
    with open_session(listen=(zenoh_endpoint,)), pytest.raises(ValueError, match="cannot open the Zenoh session"):
        record(RecordConfig(out=tmp_path / "x.mcap", listen=(zenoh_endpoint,)))  # address in use
    assert existing.read_bytes() == b"precious" and not (tmp_path / "x.mcap").exists()


def test_slow_disk_drops_in_the_queue_never_block_the_callback(tmp_path, zenoh_endpoint, monkeypatch):
    """A writer that falls behind (1 ms per sample) makes the bounded queue overflow: the drops are counted as
    queue drops, not as seq gaps, and what was kept is written."""
    import tools.record as rec_mod

    class SlowWriter(rec_mod.MocapLogWriter):
        def write(self, record, **kw):
            time.sleep(0.001)
            super().write(record, **kw)

    monkeypatch.setattr(rec_mod, "MocapLogWriter", SlowWriter)
    out = tmp_path / "rec.mcap"
    n = 600
    samples = _samples(n)  # with the 5-sample upstream gap
    live = {}
    stop = threading.Event()
    cfg = RecordConfig(out=out, connect=(zenoh_endpoint,), queue_size=16, progress_interval_s=0.05)
    result = {}
    with open_session(listen=(zenoh_endpoint,)) as session:
        pub = _publisher(session, "rb1")
        th = threading.Thread(target=lambda: result.update(
            stats=record(cfg, stop_event=stop, progress=lambda s: live.update(s=s))))
        th.start()
        _wait_matching(pub)
        for s in samples:
            pub.put(encode_pose(s))  # as fast as Zenoh takes them: the callback must keep up
        deadline = time.monotonic() + 20
        while live.get("s") is None or live["s"].samples + live["s"].queue_drops < n:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        # A loaded machine may drop everything after the first few samples; three more, sent once the queue has
        # drained, are always kept, so the upstream gap is always observable behind the queue drops.
        tail = _samples(n + 3)[n:]
        for extra in tail:
            pub.put(encode_pose(extra))
            time.sleep(0.05)
        n += len(tail)
        while live["s"].samples + live["s"].queue_drops < n:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        stop.set()
        th.join(10)
    stats = result["stats"]
    assert stats.queue_drops > 0 and stats.samples + stats.queue_drops == n
    # The callback was never held back by the 1 ms/sample disk: it dropped samples rather than wait (queue_drops
    # above), which a blocking callback never does. (How fast the callback runs is `pvtol bench`'s business.)
    b = stats.bodies["rb1"]
    assert b.queue_drops == stats.queue_drops
    assert b.seq_drops == len(GAP)  # exactly the publisher's gap, our own drops told apart
    assert len(read_mocap_log(out).records) == stats.samples
