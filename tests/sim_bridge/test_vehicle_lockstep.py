"""Lockstep over real UDP + Zenoh: determinism run to run, waiting for the answer, re-sends, mocap agreement."""

from __future__ import annotations

import math
import threading
import time

import pytest

from interfaces.pose_wire import decode_pose, pose_key
from interfaces.zenoh_session import open_session
from tests.sim_bridge.helpers import Client, LockstepDriver, M, start_vehicle, vehicle_config

NOISY = {"attitude_noise_rad": 0.002, "gyro_noise_rad_s": 0.01, "position_noise_m": 0.001, "seed": 7}


def _scripted_flight(t_end: float = 4.0) -> list[tuple]:
    cfg, port = vehicle_config("px4", mocap=True, sensors=NOISY, params=(("COM_DISARM_PRFLT", -1.0),))
    c = Client(port)
    v = start_vehicle(cfg)
    rows: list[tuple] = []
    try:
        drv = LockstepDriver(c)

        def alt():
            return -c.seen.lpn.z if c.seen.lpn else 0.0

        def vz_up():
            return -c.seen.lpn.vz if c.seen.lpn else 0.0

        def tick(t):
            if t < 1.1:
                return 0.0, 0.0
            theta = 0.05 if t > 2.5 else 0.0
            a = 3.0 * (1.0 - alt()) - 3.0 * vz_up()
            return theta, min(1.0, max(0.0, 0.5 * (1 + a / 9.81) / math.cos(theta)))

        drv.step(lambda t: None)
        assert c.arm() == M.MAV_RESULT_ACCEPTED
        while True:
            T = drv.step(tick)
            if T == 1104:
                assert c.set_mode(6) == M.MAV_RESULT_ACCEPTED
            lpn, att = c.seen.lpn, c.seen.attitude
            rows.append((T, lpn.time_boot_ms, lpn.x, lpn.z, lpn.vz, att.pitch, att.pitchspeed, drv.lk_seq))
            if t_end <= T / 1000:
                break
    finally:
        v.stop()
        v.close()
        c.close()
    return rows


def test_two_runs_of_the_same_script_give_identical_trajectories():
    a = _scripted_flight()
    b = _scripted_flight()
    assert len(a) == len(b) > 900
    assert a == b
    # and the script did fly: up to ~1 m, pitched, mocap seq advancing at 120 Hz
    assert -a[-1][3] == pytest.approx(1.0, abs=0.3)
    assert a[-1][5] == pytest.approx(0.05, abs=0.02)
    assert a[-1][7] == pytest.approx(4.0 * 120, abs=3)


def test_vehicle_waits_for_the_answer_and_resends():
    cfg, port = vehicle_config("px4", lockstep={"enabled": True, "timeout_s": 5.0})
    c = Client(port)
    v = start_vehicle(cfg)
    try:
        drv = LockstepDriver(c)
        drv.step(lambda t: None)
        drv.step(lambda t: None)
        # no answer: the clock stops, the sync point is re-sent every 0.1 s of wall time
        t_ms = drv.T_ms + 4
        seen = []
        deadline = time.monotonic() + 0.25
        while time.monotonic() < deadline:
            m = c.recv(0.02)
            if m is not None and m.get_type() == "ATTITUDE":
                seen.append(m.time_boot_ms)
        assert seen and set(seen) == {t_ms}, seen
        assert len(seen) >= 2, "re-sent while waiting"
        assert v.sim.t_ns == t_ms * 1_000_000
        # an answer to an older sync point does not release it; the right one does
        c.setpoint(t_ms - 4, 0.0, 0.0)
        time.sleep(0.05)
        assert v.sim.t_ns == t_ms * 1_000_000
        drv.step(lambda t: None)
        assert drv.T_ms == t_ms
        drv.step(lambda t: None)
        assert drv.T_ms == t_ms + 4
    finally:
        v.stop()
        v.close()
        c.close()


def test_before_any_answer_the_vehicle_waits_indefinitely():
    cfg, port = vehicle_config("px4", lockstep=True)
    c = Client(port)
    v = start_vehicle(cfg)
    try:
        time.sleep(0.5)  # longer than lockstep.timeout_s (0.3 s): nobody ever answered, so no real-time fallback
        assert v.sim.t_ns == 0
        assert not v.sync.realtime
        drv = LockstepDriver(c)
        drv.step(lambda t: None)
        assert drv.T_ms == 0
    finally:
        v.stop()
        v.close()
        c.close()


def test_mocap_poses_agree_with_local_position_ned(zenoh_endpoint):
    """The client side of the contract: wait for the pose seq announced by lk_pose_seq; compare with LPN."""
    cfg, port = vehicle_config("px4", mocap=True, zenoh={"listen": (zenoh_endpoint,)}, psi_line_deg=30.0)
    poses = []
    lock = threading.Lock()
    cond = threading.Condition(lock)

    def on_sample(sample):
        p = decode_pose(bytes(sample.payload))
        with cond:
            poses.append(p)
            cond.notify_all()

    c = Client(port)
    v = start_vehicle(cfg)
    session = open_session(connect=(zenoh_endpoint,))
    sub = session.declare_subscriber(pose_key(cfg.mocap.body), on_sample)
    try:
        deadline = time.monotonic() + 5.0
        while not v.mocap.publisher.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)  # answer T = 0 only once our subscription reached the vehicle
        drv = LockstepDriver(c)
        pairs = []

        def tick(t):
            want = drv.lk_seq
            with cond:
                ok = cond.wait_for(lambda: want == -1 or (poses and poses[-1].seq >= want), timeout=2.0)
            assert ok, f"pose seq {want} never arrived"
            if t < 1.1:
                return 0.0, 0.0
            return 0.08, 0.62

        drv.step(lambda t: None)
        assert c.arm() == M.MAV_RESULT_ACCEPTED
        while drv.T_ms < 3000:
            drv.step(tick)
            if drv.T_ms == 1104:
                assert c.set_mode(6) == M.MAV_RESULT_ACCEPTED
            lpn = c.seen.lpn
            if lpn is not None and (not pairs or pairs[-1][0] != lpn.time_boot_ms):
                pairs.append((lpn.time_boot_ms, lpn.x, lpn.y, lpn.z))
        with lock:
            by_time = {p.t_capture_ns // 1_000_000: p for p in poses}
        assert poses[-1].t_capture_ns <= drv.T_ms * 1_000_000
        matched = 0
        for t_ms, x, y, z in pairs:
            p = by_time.get(t_ms)
            if p is None:
                continue
            matched += 1
            assert p.position_ned == pytest.approx((x, y, z), abs=1e-4)
        assert matched >= 10
        assert -pairs[-1][3] > 0.5, "it climbed"
        # the flight line heading 30 deg: NED position on the line (cos 30, sin 30), lateral offset 0; nose-up pitch
        # tilts the thrust backwards, so x along the line went negative; yaw 30 deg in the quaternion
        last = poses[-1]
        n, e, _ = last.position_ned
        psi = math.radians(30.0)
        assert -math.sin(psi) * n + math.cos(psi) * e == pytest.approx(0.0, abs=1e-9)
        assert math.cos(psi) * n + math.sin(psi) * e < -0.05
        w, qx, qy, qz = last.q_frd_ned
        yaw = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        assert yaw == pytest.approx(math.radians(30.0), abs=1e-6)
        # lockstep clock on the wire: capture = publish = sim time
        assert last.t_publish_ns == last.t_capture_ns
        assert all(p.t_capture_ns % 1_000_000 == 0 for p in poses[-20:])
    finally:
        sub.undeclare()
        session.close()
        v.stop()
        v.close()
        c.close()


def test_no_wall_clock_heartbeat_once_a_client_has_answered():
    # A slow client (here: one that pauses) must not get HEARTBEATs at wall-timed sim times: the loop acts on their
    # armed / mode state, which made a lockstep flight behind a 5 ms relay non-deterministic (the fault campaign).
    cfg, port = vehicle_config("px4", lockstep={"enabled": True, "timeout_s": 5.0})
    c = Client(port)
    v = start_vehicle(cfg)
    try:
        drv = LockstepDriver(c)
        for _ in range(3):
            drv.step(lambda t: None)
        beats = []
        deadline = time.monotonic() + 1.4  # no answer: the clock stands still for > 1 s of wall time
        while time.monotonic() < deadline:
            m = c.recv(0.05)
            if m is not None and m.get_type() == "HEARTBEAT":
                beats.append(m)
        assert beats == []
        drv.step(lambda t: None)  # still in lockstep, at the same sync point
        assert drv.T_ms == 12
    finally:
        v.stop()
        v.close()
        c.close()
