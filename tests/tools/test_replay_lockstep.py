"""Lockstep replay (``tools.replay_lockstep``, ``pvtol replay LOG --lockstep``) through real Zenoh sessions (peer
mode, loopback, explicit endpoints): the consumer, the offline replay engine fed by the offboard's ``MocapInput``,
commands exactly what ``--offline`` commands on the same log; runs repeat exactly; hostile poses on the same key are
rejected without changing anything; a missing side is a quick, named timeout; the CLI's argument errors."""

from __future__ import annotations

import math
import struct
import threading

import pytest
from flight_fixtures import demo_flights
from mocap_fixtures import write_motive_csv

from interfaces.pose_wire import PoseSample, encode_pose, pose_key
from interfaces.zenoh_session import open_session
from offboard.flight_log import read_flight_log
from tools.cli import main
from tools.importers import ImportConfig, import_file
from tools.offline_replay import replay_offline
from tools.replay_lockstep import LockstepPoses, LockstepPublisher, LockstepTimeout, ack_key, sync_key
from tools.replay_lockstep_run import LockstepConfig, run_lockstep

OCCLUDED = range(100, 112)

# The session cache of demo flights lives in one worker: these modules share it there (scripts/test.sh runs
# pytest-xdist with --dist loadgroup), so the flights are flown once per run, not once per worker.
pytestmark = pytest.mark.xdist_group("demo_flights")


@pytest.fixture(scope="module")
def mocap_logs(tmp_path_factory):
    """Two imported Motive takes of 2 s with an occlusion: 240 Hz (at most one pose per 250 Hz tick) and 600 Hz
    (two or three poses per tick: the consumer must get each through its newest-only input)."""
    d = tmp_path_factory.mktemp("lockstep")
    logs = {}
    for rate in (240, 600):
        src = d / f"take{rate}.csv"
        write_motive_csv(src, n_frames=2 * rate, rate_hz=float(rate), occluded={"drone": OCCLUDED})
        logs[rate] = d / f"take{rate}.mcap"
        import_file(ImportConfig(src, logs[rate]))
    return logs


def _ticks(records):
    """Tick records without the replay's own compute time (wall clock, the one field that may differ)."""
    return [{k: v for k, v in r.items() if k != "offline_compute_us"} for r in records]


def _pose_values(poses):
    return [(p["seq"], p["t_capture_ns"], p["t_publish_ns"], p["tracked"], p["position_ned"], p["q_frd_ned"])
            for p in poses]


def _lockstep(log, endpoint, tmp_path, name="lk.mcap", **kw):
    kw.setdefault("keep_records", True)
    return run_lockstep(LockstepConfig(log, out=tmp_path / name, listen=(endpoint,), **kw))


@pytest.mark.parametrize("rate", [240, 600])
def test_mocap_only_log_lockstep_equals_offline(mocap_logs, zenoh_endpoint, tmp_path, rate):
    log = mocap_logs[rate]
    off = replay_offline(log, "hsc", None, tmp_path / "off.mcap", mission_start_s=0.2)
    res = _lockstep(log, zenoh_endpoint, tmp_path, controller="hsc", mission_start_s=0.2)
    o, r, c = res.offline, res.replay, res.consumer
    assert o.mode == "mocap" and o.ticks == off.ticks == (449 if rate == 240 else 450)  # 0.2 s .. the end, 250 Hz
    assert _ticks(o.records) == _ticks(off.records)  # commands, setpoints, estimates, inputs: bit for bit
    # every pose went through Zenoh and the offboard's input, untracked ones included, none rejected
    assert r.published == c.received == c.consumed == o.poses_used == off.poses_used > 2 * rate - 10
    assert r.untracked == len(OCCLUDED) and c.rejects["untracked"] == len(OCCLUDED) and c.rejected == 0
    # one sync per tick from the first pose to the end of the log; at 600 Hz one per pose (2-3 due in each tick)
    assert r.sync_points == c.sync_points == (499 if rate == 240 else r.published)
    assert "in lockstep through hsc/sim: " in res.summary_line() and str(tmp_path / "lk.mcap") in res.summary_line()
    back, ref = read_flight_log(tmp_path / "lk.mcap"), read_flight_log(tmp_path / "off.mcap")
    assert _ticks(back.ticks) == _ticks(ref.ticks)
    assert _pose_values(back.poses) == _pose_values(ref.poses)  # the log's own stamps, not re-stamped
    assert back.config["offline"]["pose_source"]["sync_key"] == sync_key()


def test_flight_log_lockstep_equals_offline(tmp_path_factory, zenoh_endpoint, tmp_path):
    flight = demo_flights(tmp_path_factory)["hsc"]  # shared with test_offline_replay / test_report
    off = replay_offline(flight.log, None, None, None, write=False)
    res = _lockstep(flight.log, zenoh_endpoint, tmp_path)
    o = res.offline
    assert o.mode == "flight" and o.same_law and o.ticks == off.ticks > 3000
    assert _ticks(o.records) == _ticks(off.records)
    assert o.comparison == off.comparison and o.comparison["u1"] == o.comparison["u2"] == 0.0
    assert res.replay.published == res.consumer.consumed == o.poses_used == off.poses_used
    assert res.consumer.rejected == 0
    assert "vs logged commands" in res.summary_line() and "max |diff|: u1 0, u2 0, theta_d 0" in res.summary_line()


def test_two_lockstep_runs_are_identical(mocap_logs, zenoh_endpoint, tmp_path):
    log = mocap_logs[240]
    a = _lockstep(log, zenoh_endpoint, tmp_path, "a.mcap", controller="lb")
    b = _lockstep(log, zenoh_endpoint, tmp_path, "b.mcap", controller="lb")
    assert _ticks(a.offline.records) == _ticks(b.offline.records)
    fa, fb = read_flight_log(tmp_path / "a.mcap"), read_flight_log(tmp_path / "b.mcap")
    assert _ticks(fa.ticks) == _ticks(fb.ticks) and fa.poses == fb.poses  # receive times too: the sync times
    assert fa.log_times_ns == fb.log_times_ns and fa.events == fb.events


def test_hostile_peer_on_the_pose_key_is_rejected_and_changes_nothing(mocap_logs, zenoh_endpoint, tmp_path):
    """A third peer publishes malformed poses (wrong size, version, NaN, non-unit quaternion) on mocap/drone/pose
    in the middle of the run: the offboard input rejects and counts each, and the commands do not change. All three
    connect to a Zenoh router (``--zenoh-connect``): peers do not forward for each other, and the lockstep
    consumer listens on nothing."""
    log = mocap_logs[240]
    off = replay_offline(log, "hsc", None, None, write=False)
    good = encode_pose(PoseSample(10**6, 0, 0, True, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0)))
    bad_version = bytes([2]) + good[1:]
    nan = encode_pose(PoseSample(10**6, 0, 0, True, (math.nan, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0)))
    non_unit = good[:-32] + struct.pack("<4d", 2.0, 0.0, 0.0, 0.0)
    hostile = [good[:40], bad_version, nan, non_unit] * 10
    sent = threading.Event()
    with open_session(listen=(zenoh_endpoint,), mode="router"), open_session(connect=(zenoh_endpoint,)) as evil:
        pub = evil.declare_publisher(pose_key("drone"))

        def attack(stats):  # called by the replay between two syncs, ~0.02 s into the run
            if not sent.is_set() and stats.sync_points > 20:
                for payload in hostile:
                    pub.put(payload)
                sent.set()

        res = run_lockstep(LockstepConfig(log, controller="hsc", write=False, keep_records=True,
                                          connect=(zenoh_endpoint,), progress_interval_s=0.02), progress=attack)
    assert sent.is_set()
    assert _ticks(res.offline.records) == _ticks(off.records)
    c = res.consumer
    assert c.rejected == len(hostile) and c.received == res.replay.published + len(hostile)
    assert {r: c.rejects[r] for r in ("size", "version", "nonfinite", "quaternion")} == dict.fromkeys(
        ("size", "version", "nonfinite", "quaternion"), 10)


def test_a_missing_side_is_a_quick_named_timeout(mocap_logs, zenoh_endpoint):
    log = mocap_logs[240]
    with open_session(listen=(zenoh_endpoint,)) as s:
        with pytest.raises(LockstepTimeout, match=f"no consumer said hello on {ack_key()} within 0.3 s"):
            LockstepPublisher(s, log, hello_timeout_s=0.3).run()
        lonely = LockstepPoses(s, hello_timeout_s=0.3)
        try:
            with pytest.raises(LockstepTimeout, match=f"no lockstep replay subscribed to {ack_key()} within 0.3 s"):
                lonely.start("drone")
        finally:
            lonely.close()
    # a consumer that says hello and then never acks: the replay names the sync that was not acknowledged
    with open_session(listen=(zenoh_endpoint,)) as s, open_session(connect=(zenoh_endpoint,)) as c:
        silent = LockstepPoses(c, name="mute", timeout_s=0.3, hello_timeout_s=5.0)
        errors = []

        def replay_side():
            try:
                LockstepPublisher(s, log, name="mute", timeout_s=0.3).run()
            except LockstepTimeout as exc:
                errors.append(str(exc))

        t = threading.Thread(target=replay_side)
        t.start()
        try:
            silent.start("drone")
            t.join(5.0)
        finally:
            silent.close()
    assert errors == [f"lockstep replay: no ack of the ready sync on {ack_key('mute')} within 0.3 s: the consumer "
                      "stopped answering"]


def test_cli(mocap_logs, zenoh_endpoint, tmp_path, capsys):
    log = mocap_logs[240]
    out, ref = tmp_path / "cli-lk.mcap", tmp_path / "cli-off.mcap"
    window = ["--start", "0.5", "--end", "1.5", "--controller", "nlb"]
    assert main(["replay", str(log), "--lockstep", "--zenoh-listen", zenoh_endpoint, "--out", str(out), "-q",
                 *window]) == 0
    captured = capsys.readouterr()
    assert "in lockstep through nlb/sim: 251 sync points" in captured.out and captured.err == ""
    assert main(["replay", str(log), "--offline", "--out", str(ref), *window]) == 0
    capsys.readouterr()
    assert _ticks(read_flight_log(out).ticks) == _ticks(read_flight_log(ref).ticks)
    for argv, message in (
        (["--lockstep", "--speed", "2"], "--speed does not apply with --lockstep"),
        (["--lockstep", "--loop", "--loops", "2"], "--loop, --loops do not apply with --lockstep"),
        (["--lockstep", "--wait-subscriber", "1"], "--wait-subscriber does not apply with --lockstep"),
        (["--lockstep", "--offline"], "--lockstep and --offline exclude each other"),
        (["--lockstep", "--body", "drone=quad"], "with --lockstep, --body takes one body name"),
        (["--lockstep", "--zenoh-listen", zenoh_endpoint, "--body", "quad"], "no body 'quad' in the log"),
        (["--mission", "paper"], "--mission needs --offline or --lockstep"),
    ):
        assert main(["replay", str(log), *argv]) == 2, argv
        assert message in capsys.readouterr().err, argv
