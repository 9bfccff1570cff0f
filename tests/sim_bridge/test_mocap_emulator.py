"""Mocap emulator: rate, latency, noise statistics, dropouts (pure sampler), then the format over real Zenoh."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from interfaces.frames import (
    IDENTITY,
    euler_from_quat,
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    rotation_vector_from_quat,
)
from interfaces.pose_wire import SIZE, decode_pose
from interfaces.zenoh_session import wait_for_subscribers
from sim_bridge.mocap_emulator import Dropout, MocapEmulator, MocapSampler, OcclusionBursts, PoseJump

MS = 1_000_000
POS = (1.0, -2.0, -3.0)
Q = quat_from_euler(0.1, -0.2, 0.3)


def run(sampler: MocapSampler, t_end_s: float, step_ns: int = MS, pose=(POS, Q)):
    """Step from 0 to t_end_s (exclusive) in lockstep (stamp = sim time); returns (published samples, step times)."""
    out = []
    for t in range(0, round(t_end_s * 1e9), step_ns):
        for s in sampler.step(t, *pose, stamp_ns=t):
            out.append((t, s))
    return out


@pytest.mark.parametrize("rate_hz, step_ns", [(120.0, MS), (100.0, MS // 2), (250.0, MS), (30.0, 3 * MS)])
def test_stream_rate_counts_over_a_sim_interval(rate_hz, step_ns):
    pub = run(MocapSampler(rate_hz), 2.0, step_ns)
    assert abs(len(pub) - 2.0 * rate_hz) <= 1
    caps = np.array([s.t_capture_ns for _, s in pub])
    periods = np.diff(caps)
    # captures fall on the first step at or after each due time: never early, at most one step late
    assert periods.mean() == pytest.approx(1e9 / rate_hz, rel=2e-3)
    assert periods.min() >= 1e9 / rate_hz - step_ns and periods.max() <= 1e9 / rate_hz + step_ns
    assert [s.seq for _, s in pub] == list(range(len(pub)))


def test_exact_grid_and_format_fields():
    pub = run(MocapSampler(100.0), 0.05)
    assert [s.t_capture_ns for _, s in pub] == [0, 10 * MS, 20 * MS, 30 * MS, 40 * MS]
    for t, s in pub:
        assert s.t_publish_ns == s.t_capture_ns == t and s.tracked
        assert s.position_ned == POS and s.q_frd_ned == pytest.approx(Q, abs=1e-15)


def test_latency_shifts_publication_in_sim_time():
    sampler = MocapSampler(100.0, latency_s=0.025)
    pub = []
    max_queue = 0
    for t in range(0, 1_000 * MS, MS):
        pub += [(t, s) for s in sampler.step(t, POS, Q, stamp_ns=t)]
        max_queue = max(max_queue, sampler.queued)
    assert pub[0][0] == 25 * MS and pub[0][1].t_capture_ns == 0
    assert all(s.t_publish_ns - s.t_capture_ns == 25 * MS and t == s.t_publish_ns for t, s in pub)
    assert max_queue <= math.ceil(0.025 * 100) + 1  # bounded by latency * rate
    assert len(pub) == 98  # the last two captures are still in flight at t = 1 s


def test_steps_before_next_event_change_nothing():
    """``next_event_ns``: stepping only at and after it publishes exactly what stepping every 1 ms step does (the
    vehicle skips the calls in between), with latency, noise and dropouts; 0 before the first step."""
    kw = dict(latency_s=0.0123, position_noise_m=0.01, dropouts=[(0.1, 0.05, "untracked"), (0.3, 0.02, "silent")])
    every, skipping = MocapSampler(120.0, **kw), MocapSampler(120.0, **kw)
    assert skipping.next_event_ns() == 0
    a, b, calls = [], [], 0
    for t in range(0, 500 * MS, MS):
        a += every.step(t, POS, Q, stamp_ns=t)
        if t >= skipping.next_event_ns():
            calls += 1
            b += skipping.step(t, POS, Q, stamp_ns=t)
            assert skipping.next_event_ns() > t
    assert b == a and len(a) > 50 and calls < 150


def test_publish_stamp_in_another_clock_domain():
    # real time: the caller passes time.time_ns()-like stamps; sim time only drives due times and latency
    sampler = MocapSampler(50.0, latency_s=0.01)
    wall0 = 1_700_000_000_000_000_000
    out = []
    for t in range(0, 100 * MS, MS):
        out += sampler.step(t, POS, Q, stamp_ns=wall0 + 2 * t, publish_stamp_ns=wall0 + 2 * t + 7)
    assert [s.t_capture_ns - wall0 for s in out] == [0, 40 * MS, 80 * MS, 120 * MS, 160 * MS]
    assert all(s.t_publish_ns - s.t_capture_ns == 20 * MS + 7 for s in out)


def test_noise_statistics_are_seeded_and_gaussian():
    sigma_p, sigma_a = 0.005, 0.01
    pub = run(MocapSampler(1000.0, 0, sigma_p, sigma_a, seed=7), 5.0)
    assert len(pub) == 5000
    p = np.array([s.position_ned for _, s in pub]) - POS
    assert np.all(np.abs(p.mean(axis=0)) < 4 * sigma_p / math.sqrt(len(p)))
    assert np.allclose(p.std(axis=0), sigma_p, rtol=0.05)
    err = np.array([rotation_vector_from_quat(quat_multiply(quat_conjugate(Q), s.q_frd_ned)) for _, s in pub])
    assert np.allclose(err.std(axis=0), sigma_a, rtol=0.05)  # body-frame rotation vector, per axis
    assert np.all(np.abs(err.mean(axis=0)) < 4 * sigma_a / math.sqrt(len(err)))
    norms = np.array([np.linalg.norm(s.q_frd_ned) for _, s in pub])
    assert np.allclose(norms, 1.0, atol=1e-12)
    again = run(MocapSampler(1000.0, 0, sigma_p, sigma_a, seed=7), 0.1)
    other = run(MocapSampler(1000.0, 0, sigma_p, sigma_a, seed=8), 0.1)
    assert [s for _, s in again] == [s for _, s in pub[:100]]
    assert [s.position_ned for _, s in other] != [s.position_ned for _, s in again]


def test_dropouts_untracked_and_silent():
    dropouts = [(0.2, 0.1, "untracked"), Dropout(0.5, 0.05, "silent")]
    sampler = MocapSampler(100.0, dropouts=dropouts)
    pub = [s for _, s in run(sampler, 1.0)]
    untracked = [s for s in pub if not s.tracked]
    assert [s.t_capture_ns for s in untracked] == [t * MS for t in range(200, 300, 10)]
    assert all(s.position_ned == (0.0, 0.0, 0.0) and s.q_frd_ned == IDENTITY for s in untracked)
    caps = [s.t_capture_ns for s in pub]
    assert not any(500 * MS <= c < 550 * MS for c in caps)  # silent: a gap in capture times ...
    assert [s.seq for s in pub] == list(range(len(pub)))  # ... but not in seq
    assert len(pub) == 95 and sampler.untracked == 10 and sampler.silent == 5


def _moving(sampler: MocapSampler, t_end_s: float) -> list:
    """Step 1 ms at a time with a pose that moves along north (x = t [m]); returns the published samples."""
    out = []
    for t in range(0, round(t_end_s * 1e9), MS):
        out += sampler.step(t, (t * 1e-9, 0.0, -1.0), Q, stamp_ns=t)
    return out


def test_frozen_pose_repeats_the_last_tracked_pose_with_fresh_stamps_and_seq():
    sampler = MocapSampler(100.0, position_noise_m=0.01, dropouts=[(0.2, 0.1, "frozen")], seed=3)
    pub = _moving(sampler, 0.5)
    frozen = [s for s in pub if 200 * MS <= s.t_capture_ns < 300 * MS]
    before = next(s for s in pub if s.t_capture_ns == 190 * MS)
    assert len(frozen) == 10 and sampler.frozen == 10
    assert all(s.tracked and s.position_ned == before.position_ned and s.q_frd_ned == before.q_frd_ned
               for s in frozen)  # a stuck rigid body: the same (noisy) values, tracked
    assert [s.t_capture_ns for s in frozen] == [t * MS for t in range(200, 300, 10)]  # fresh timestamps ...
    assert [s.seq for s in pub] == list(range(len(pub)))  # ... and seq
    after = next(s for s in pub if s.t_capture_ns == 300 * MS)
    assert after.position_ned[0] == pytest.approx(0.3, abs=0.05)  # moving again
    # a freeze from the very first capture holds that one
    first = _moving(MocapSampler(100.0, dropouts=[(0.0, 0.05, "frozen")]), 0.06)
    assert [s.position_ned[0] for s in first] == [0.0] * 5 + [pytest.approx(0.05)]


def test_occlusion_bursts_are_short_seeded_and_independent_of_the_noise():
    kw = {"occlusion_rate_hz": 2.0, "occlusion_mean_s": 0.04, "occlusion_max_s": 0.15}
    a = MocapSampler(120.0, **kw, seed=5)
    pub = [s for _, s in run(a, 30.0)]
    lost = [s.tracked for s in pub].count(False)
    assert lost == a.untracked == a.occluded and len(pub) == 3600
    bursts = OcclusionBursts(2.0, 0.04, 0.15, seed=5).episodes(30.0)
    assert 40 <= len(bursts) <= 80 and max(d for _, d in bursts) == pytest.approx(0.15)  # capped
    assert lost / len(pub) == pytest.approx(sum(d for _, d in bursts) / 30.0, abs=0.01)  # ~2 x 0.04 s per second
    # untracked runs are a few frames long, never more than 0.15 s
    runs, n = [], 0
    for s in pub:
        n = n + 1 if not s.tracked else 0
        if n:
            runs.append(n)
    assert max(runs) <= math.ceil(0.15 * 120) + 1
    # the same seed with noise on: the same frames are lost (their own generator)
    b = MocapSampler(120.0, position_noise_m=0.01, **kw, seed=5)
    assert [s.tracked for _, s in run(b, 30.0)] == [s.tracked for s in pub]
    c = MocapSampler(120.0, **kw, seed=6)
    assert [s.tracked for _, s in run(c, 30.0)] != [s.tracked for s in pub]
    silent = MocapSampler(120.0, **kw, occlusion_mode="silent", seed=5)
    assert len(run(silent, 30.0)) == len(pub) - lost and silent.silent == lost
    with pytest.raises(ValueError, match="occlusion_max_s"):
        MocapSampler(occlusion_rate_hz=1.0, occlusion_mean_s=0.2, occlusion_max_s=0.1)


def test_pose_jump_for_good_and_for_a_while():
    psi = math.radians(90.0)  # the flight line points east
    jumps = [PoseJump(0.1, None, dx_m=0.2, dz_m=-0.1), PoseJump(0.2, 0.05, dz_m=0.3, dpitch_rad=0.1, dyaw_rad=0.2)]
    q0 = quat_from_euler(0.0, 0.05, psi)
    sampler = MocapSampler(100.0, jumps=jumps, psi_line_rad=psi)
    pub = [s for _, s in run(sampler, 0.4, pose=(POS, q0))]
    by_t = {s.t_capture_ns // MS: s for s in pub}
    assert by_t[90].position_ned == POS and by_t[90].q_frd_ned == q0
    # from 0.1 s for good: 0.2 m along the line (east), 0.1 m lower (down +0.1)
    for t in (100, 190, 250, 390):
        n, e, d = by_t[t].position_ned
        assert (n, e) == pytest.approx((POS[0], POS[1] + 0.2), abs=1e-12)
    assert by_t[190].position_ned[2] == pytest.approx(POS[2] + 0.1)
    # 0.2 - 0.25 s: a marker swap on top, 0.3 m up, pitched up 0.1 rad, yawed 0.2 rad
    assert by_t[200].position_ned[2] == pytest.approx(POS[2] + 0.1 - 0.3)
    roll, pitch, yaw = euler_from_quat(by_t[240].q_frd_ned)
    assert (roll, pitch, yaw) == pytest.approx((0.0, 0.15, psi + 0.2), abs=1e-9)
    assert by_t[250].position_ned[2] == pytest.approx(POS[2] + 0.1) and by_t[250].q_frd_ned == q0
    assert sampler.jumped == len(pub) - 10
    with pytest.raises(ValueError, match="duration_s"):
        PoseJump(1.0, 0.0)


def test_long_steps_capture_once_per_step():
    sampler = MocapSampler(120.0)
    pub = run(sampler, 1.0, step_ns=50 * MS)
    assert len(pub) == 20 and sampler.missed == 115 - 20  # due times up to 950 ms: 115


def test_seq_wraps():
    pub = run(MocapSampler(100.0, first_seq=(1 << 32) - 2), 0.04)
    assert [s.seq for _, s in pub] == [(1 << 32) - 2, (1 << 32) - 1, 0, 1]


def test_bad_arguments_name_the_parameter():
    for kwargs, name in [
        ({"rate_hz": 0}, "rate_hz"),
        ({"latency_s": -1}, "latency_s"),
        ({"position_noise_m": math.nan}, "position_noise_m"),
        ({"dropouts": [(0, 1, "lost")]}, "mode"),
        ({"dropouts": [(0, 0, "silent")]}, "duration_s"),
        ({"occlusion_rate_hz": -1.0}, "occlusion_rate_hz"),
        ({"occlusion_rate_hz": 1.0, "occlusion_mode": "lost"}, "occlusion_mode"),
        ({"jumps": [(1.0, None, math.inf)]}, "dx_m"),
    ]:
        with pytest.raises(ValueError, match=name):
            MocapSampler(**kwargs)
    s = MocapSampler()
    s.step(10 * MS, POS, Q, 0)
    with pytest.raises(ValueError, match="backwards"):
        s.step(5 * MS, POS, Q, 0)




def test_publishes_native_v1_on_the_body_key(sessions):
    pub_session, sub_session = sessions
    got: list[tuple[str, bytes]] = []
    done = threading.Event()

    def on_sample(sample):
        got.append((str(sample.key_expr), sample.payload.to_bytes()))
        if len(got) == 12:
            done.set()

    sub = sub_session.declare_subscriber("mocap/**", on_sample)
    # The burst of 12 samples leaves faster than real time: a full queue must block, not drop (the default
    # DROP lost samples under xdist load in CI).
    with MocapEmulator(
        pub_session,
        "quad_1",
        rate_hz=100.0,
        latency_s=0.02,
        dropouts=[(0.05, 0.02, "untracked")],
        block_on_congestion=True,
    ) as emu:
        assert emu.last_seq == -1
        assert wait_for_subscribers(emu.publisher, 10.0)
        for t in range(0, 131 * MS, MS):
            emu.update(t, POS, Q, stamp_ns=t)
        assert done.wait(10.0), f"received {len(got)} of 12 samples"
        assert emu.last_seq == 11
    sub.undeclare()
    assert {k for k, _ in got} == {"mocap/quad_1/pose"}
    assert all(len(p) == SIZE for _, p in got)
    samples = [decode_pose(p) for _, p in got]
    assert [s.seq for s in samples] == list(range(12))
    assert [s.tracked for s in samples] == [True] * 5 + [False] * 2 + [True] * 5
    assert all(s.t_publish_ns - s.t_capture_ns == 20 * MS for s in samples)
    assert samples[0].position_ned == POS


def test_update_after_close_is_an_error(sessions):
    emu = MocapEmulator(sessions[0], "b")
    emu.close()
    emu.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        emu.update(0, POS, Q, 0)


def test_real_time_use(sessions):
    """The real-time pattern: stamps from time.time_ns(), sim time from a monotonic clock."""
    pub_session, sub_session = sessions
    got = []
    sub = sub_session.declare_subscriber("mocap/rt/pose", lambda s: got.append(decode_pose(s.payload.to_bytes())))
    with MocapEmulator(pub_session, "rt", rate_hz=200.0) as emu:
        wait_for_subscribers(emu.publisher, 2.0)
        t0 = time.monotonic_ns()
        while time.monotonic_ns() - t0 < 100 * MS:
            emu.update(time.monotonic_ns() - t0, POS, Q, stamp_ns=time.time_ns())
            time.sleep(0.0005)
        time.sleep(0.05)
    sub.undeclare()
    assert 15 <= len(got) <= 21
    assert all(abs(s.t_capture_ns - time.time_ns()) < 5e9 for s in got)
