"""Replay through real Zenoh sessions (peer mode, loopback, explicit endpoints): a Motive CSV of known motion is
imported, replayed and received by a subscriber; poses, gaps, timing, speed max, loops, windows and renames."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from mocap_fixtures import Collector, quat_close, truth, write_motive_csv

from interfaces.pose_wire import body_from_key, decode_pose
from interfaces.zenoh_session import open_session
from tools.importers import ImportConfig, import_file
from tools.replay import ReplayConfig, replay

OCCLUDED = range(100, 112)


@pytest.fixture(scope="module")
def motive_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    src = d / "take.csv"
    expected = write_motive_csv(src, bodies=("drone",), n_frames=480, occluded={"drone": OCCLUDED})
    out = d / "take.mcap"
    import_file(ImportConfig(src, out))
    return out, expected["drone"]


def _run(endpoint, timeout_s=30.0, expect=None, **kw):
    """Replay (connecting) to a subscriber session (listening); returns (stats, [(t_rx, body, sample)])."""
    col = Collector()
    with open_session(listen=(endpoint,)) as session:
        session.declare_subscriber("mocap/**", col)
        stats = replay(ReplayConfig(connect=(endpoint,), wait_subscriber_s=10.0, **kw))
        assert stats.matched
        assert col.wait_for(expect if expect is not None else stats.published, timeout_s)
    got = [(t, body_from_key(k), decode_pose(p)) for t, k, p in col.items]
    return stats, got


@pytest.mark.realtime
def test_motive_import_replayed_at_speed_1(motive_log, zenoh_endpoint):
    log, expected = motive_log
    stats, got = _run(zenoh_endpoint, log=log, speed=1.0)
    assert stats.published == len(got) == 480 and stats.untracked == len(OCCLUDED)
    samples = [s for _, _, s in got]
    assert {b for _, b, _ in got} == {"drone"}
    assert [s.seq for s in samples] == list(range(480))
    for s, (_f, t, tracked) in zip(samples, expected, strict=True):
        assert s.tracked == tracked
        if tracked:
            p, q = truth(t)
            assert s.position_ned == pytest.approx(p, abs=1e-12)
            assert quat_close(s.q_frd_ned, q, 1e-12)
        else:
            assert s.position_ned == (0.0, 0.0, 0.0) and s.q_frd_ned == (1.0, 0.0, 0.0, 0.0)
    # capture times keep the log's spacing; publish time is "now" and never before capture at speed 1
    log_offsets = np.array([round(t * 1e9) for _, t, _ in expected])
    cap = np.array([s.t_capture_ns for s in samples])
    assert np.array_equal(cap - cap[0], log_offsets)
    lag_ms = (np.array([s.t_publish_ns for s in samples]) - cap) / 1e6
    assert np.all(lag_ms > -1.0) and np.percentile(lag_ms, 99) < 20.0
    # timing against the log, measured by the replay and by the receiver (tolerant: a loaded CI machine)
    assert stats.timing_ms()["p99"] < 20.0
    rx = np.array([t for t, _, _ in got])
    err_ms = ((rx - rx[0]) - log_offsets) / 1e6
    err_ms -= np.median(err_ms)
    assert np.percentile(np.abs(err_ms), 99) < 20.0
    assert 1.9 < stats.wall_s < 3.0


def test_speed_max_delivers_every_sample_across_loops(motive_log, zenoh_endpoint):
    log, expected = motive_log
    stats, got = _run(zenoh_endpoint, log=log, speed=None, loop=True, loops=3)
    assert stats.published == len(got) == 3 * 480 and stats.loops_done == 3
    seqs = [s.seq for _, _, s in got]
    assert seqs == list(range(3 * 480))  # monotonic and gap-free across loops
    cap = np.array([s.t_capture_ns for _, _, s in got])
    assert np.all(np.diff(cap) > 0)  # the seams keep the cadence too
    seam = np.diff(cap)[479] / 1e9
    assert seam == pytest.approx(1 / 240, abs=1e-6)
    tracked = [s.tracked for _, _, s in got]
    assert tracked == [t for _ in range(3) for _, _, t in expected]
    assert len(stats.lateness_ns) == 0  # unscheduled


def test_window_rename_and_speed_10(motive_log, zenoh_endpoint):
    log, expected = motive_log
    stats, got = _run(zenoh_endpoint, log=log, speed=10.0, start_s=0.5, end_s=1.5, rename=(("drone", "ghost"),))
    in_window = [(f, t, tr) for f, t, tr in expected if 0.5 <= t <= 1.5 + 1e-12]
    assert len(got) == stats.published == len(in_window)
    assert {b for _, b, _ in got} == {"ghost"}
    for (_, _, s), (_f, t, tracked) in zip(got, in_window, strict=True):
        assert s.tracked == tracked
        if tracked:
            assert s.position_ned == pytest.approx(truth(t)[0], abs=1e-12)
    assert got[0][2].seq == 0
    assert stats.window_s == pytest.approx(1.0, abs=1 / 240)
    assert stats.wall_s > 0.08  # 1 s of log at 10x: paced, not as fast as it can (an upper bound is load's)


@pytest.mark.realtime  # the replay's wall time against a wall-clock timer
def test_stop_event_ends_a_looping_replay(motive_log, zenoh_endpoint):
    log, _ = motive_log
    stop = threading.Event()
    first = threading.Event()

    def stop_0_3_s_after_the_first_sample():  # timed from the first publish, not from before the log is read
        if first.wait(60):
            time.sleep(0.3)
        stop.set()

    with open_session(listen=(zenoh_endpoint,)) as session:
        session.declare_subscriber("mocap/**", lambda _sample: first.set())
        threading.Thread(target=stop_0_3_s_after_the_first_sample, daemon=True).start()
        stats = replay(ReplayConfig(log=log, speed=1.0, loop=True, wait_subscriber_s=0.0), stop_event=stop,
                       session=session)
    assert 0.25 < stats.wall_s < 1.5 and 40 < stats.published < 400


def test_config_errors(motive_log):
    log, _ = motive_log
    with pytest.raises(ValueError, match="holds no samples"):
        replay(ReplayConfig(log=log, start_s=100.0), session=None)
    with pytest.raises(ValueError, match="unknown bodies"):
        replay(ReplayConfig(log=log, rename=(("nobody", "x"),)))
    with pytest.raises(ValueError, match="speed must be"):
        ReplayConfig(log=log, speed=0.0)
