"""Unit tests of the loop's own machinery: tickers, the command runner, abort edges, crash detection."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import pytest

from controllers.types import PlanarState
from offboard.command_runner import CommandRunner
from offboard.crash_check import CrashCheck
from offboard.flight_state import FlightState
from offboard.landing import GroundReference
from offboard.request_edges import RequestEdges
from offboard.ticker import LockstepTicker, RealtimeTicker


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


def test_realtime_ticker_keeps_absolute_deadlines_and_counts_overruns():
    clock = FakeClock()
    ticker = RealtimeTicker(250.0, 1e-4, 0.02, clock=clock, sleep=clock.sleep, spin_s=0.0)
    ticks = [ticker.next() for _ in range(5)]
    assert [round(t.t - ticks[0].t, 6) for t in ticks] == [0.0, 0.004, 0.008, 0.012, 0.016]
    assert ticker.overruns == 0
    clock.t += 0.011  # the work of one tick took almost three periods
    late = ticker.next()
    assert ticker.overruns == 1
    assert late.dt == pytest.approx(0.011, abs=1e-9) and late.late_s < 0.004  # re-anchored, no burst
    nxt = ticker.next()
    # Deadlines stay on the original grid (t0 + k * period): the skipped ones are dropped, not replayed.
    k = (nxt.t - ticks[0].t) / 0.004
    assert k == pytest.approx(round(k), abs=1e-6) and nxt.t > late.t


def test_realtime_ticker_clamps_dt():
    clock = FakeClock()
    ticker = RealtimeTicker(250.0, 0.001, 0.006, clock=clock, sleep=clock.sleep, spin_s=0.0)
    ticker.next()
    clock.t += 1.0
    assert ticker.next().dt == 0.006


class FakeLink:
    def __init__(self, attitudes) -> None:
        self.attitudes = list(attitudes)

    def wait_attitude_after(self, ms, timeout_s):
        while self.attitudes:
            a = self.attitudes.pop(0)
            if a.time_boot_ms > ms:
                return a
        return None

    def snapshot(self):
        return SimpleNamespace(attitude=None)  # never a reboot


class FakeMocap:
    def __init__(self) -> None:
        self.waited: list[int] = []

    def wait_for_seq(self, seq, timeout_s):
        self.waited.append(seq)
        return seq < 10


def _att(ms, seq):
    return SimpleNamespace(time_boot_ms=ms, lk_pose_seq=seq)


def test_lockstep_ticker_follows_the_vehicle_clock_and_waits_for_the_announced_pose():
    link = FakeLink([_att(0, -1), _att(4, 0), _att(4, 0), _att(8, 12), _att(12, 1)])
    mocap = FakeMocap()
    ticker = LockstepTicker(link, mocap, 1e-4, 0.02, timeout_s=0.01)
    ticks = [ticker.next() for _ in range(4)]
    assert [t.t for t in ticks] == [0.0, 0.004, 0.008, 0.012]  # the duplicate sync at 4 ms is skipped
    assert [t.answer_ms for t in ticks] == [0, 4, 8, 12]
    assert ticks[1].dt == pytest.approx(0.004)
    assert mocap.waited == [0, 12, 1]  # -1 (nothing published yet) is not waited for
    assert ticker.pose_waits_failed == 1  # seq 12 never arrived
    assert ticker.next() is None and ticker.timeouts == 1


def test_command_runner_inline_and_threaded():
    inline = CommandRunner(inline=True)
    job = inline.submit("x", lambda: SimpleNamespace(ok=False))
    assert job.done and not job.ok  # a refused command is not ok
    with CommandRunner(inline=False) as threaded:
        started = threading.Event()

        def slow():
            started.set()
            time.sleep(0.05)
            return 42

        job = threaded.submit("slow", slow)
        assert started.wait(1.0) and not job.done  # the caller was not blocked
        assert job.wait(2.0) and job.ok and job.result == 42
        boom = threaded.submit("boom", lambda: 1 / 0)
        assert boom.wait(2.0) and not boom.ok and isinstance(boom.error, ZeroDivisionError)


def test_abort_requests_are_edges():
    class Flag:
        count = 0

        def __call__(self):
            return self.count > 0

    flag = Flag()
    edge = RequestEdges(flag)
    assert not edge()
    flag.count = 1
    assert edge() and not edge()  # one Ctrl-C is one request, however many ticks follow
    flag.count = 2
    assert edge()  # the second one is a new request (escalates)
    level = {"v": False}
    edge = RequestEdges(lambda: level["v"])
    level["v"] = True
    assert edge() and not edge()


def _est(z):
    return SimpleNamespace(state=PlanarState(0.0, 0.0, z, 0.0, 0.0, 0.0))


def test_crash_is_ground_contact_after_being_airborne_outside_landing():
    snap = SimpleNamespace(landed_state=2)  # in air
    crash_check = CrashCheck(GroundReference())
    check = crash_check.check
    S = FlightState
    assert check(S.TAKEOFF, snap, _est(0.0)) is None  # on the ground before lifting off: fine
    assert check(S.TAKEOFF, snap, _est(0.5)) is None and crash_check.airborne
    assert check(S.LAND, snap, _est(0.01)) is None  # landing is expected to reach the ground
    crash = check(S.MISSION, snap, _est(0.02))
    assert crash is not None and crash.name == "crash" and crash_check.crashed
    crash_check = CrashCheck(GroundReference())
    assert crash_check.check(S.MISSION, snap, _est(0.5)) is None  # lifts off: airborne from now on
    assert crash_check.check(S.MISSION, SimpleNamespace(landed_state=1), _est(0.2)) is not None  # vehicle: landed
    # a body origin 8 cm above the floor (a real quad on its legs): the ground is where it rested before arming
    ground = GroundReference()
    for _ in range(10):
        ground.observe(0.08)
    crash_check = CrashCheck(ground)
    assert crash_check.check(S.TAKEOFF, snap, _est(0.5)) is None and crash_check.airborne
    assert crash_check.check(S.MISSION, snap, _est(0.12)) is not None  # 4 cm above that ground


def test_lockstep_ticker_resends_the_last_answer_while_the_vehicle_clock_stands_still():
    class SlowLink:
        def __init__(self) -> None:
            self.calls = 0

        def wait_attitude_after(self, ms, timeout_s):
            self.calls += 1
            if ms < 0:
                return _att(0, -1)
            time.sleep(timeout_s)
            return _att(4, -1) if self.calls > 3 else None  # the answer to T = 0 got lost twice

        def snapshot(self):
            return SimpleNamespace(attitude=_att(0, -1))  # the vehicle's clock stands still at T = 0

    link = SlowLink()
    ticker = LockstepTicker(link, FakeMocap(), 1e-4, 0.02, timeout_s=2.0, resend_s=0.01)
    resent = []
    ticker.set_resend(lambda: resent.append(1))
    assert ticker.next().t == 0.0
    assert ticker.next().t == 0.004
    assert len(resent) == 2 and ticker.resends == 2 and ticker.timeouts == 0


def test_lockstep_ticker_follows_a_vehicle_reboot_with_a_continuous_loop_time():
    class Link:  # the newest ATTITUDE, as MavlinkLink keeps it
        newest = None

        def wait_attitude_after(self, ms, timeout_s):
            if self.newest is not None and self.newest.time_boot_ms > ms:
                return self.newest
            time.sleep(timeout_s)
            return None

        def snapshot(self):
            return SimpleNamespace(attitude=self.newest)

    link = Link()
    ticker = LockstepTicker(link, FakeMocap(), 1e-4, 0.02, timeout_s=0.05, resend_s=0.01)
    resent = []
    ticker.set_resend(lambda: resent.append(1))
    link.newest = _att(5000, -1)
    assert ticker.next().t == 5.0
    link.newest = _att(4990, -1)  # a late old sync: not a reboot, the clock has not moved
    assert ticker.next() is None and ticker.reboots == 0 and resent
    resent.clear()
    link.newest = _att(0, -1)  # the vehicle rebooted: time_boot_ms restarted
    tick = ticker.next()
    assert ticker.reboots == 1 and not resent  # the old answer is not sent to the new boot
    assert tick.answer_ms == 0 and tick.t == pytest.approx(5.0 + 1e-4)  # the loop time goes on
    link.newest = _att(10, -1)
    tick = ticker.next()
    assert tick.answer_ms == 10 and tick.t == pytest.approx(5.0 + 1e-4 + 0.010) and tick.dt == pytest.approx(0.01)
