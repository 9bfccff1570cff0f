"""Telemetry streams: arrival rates as the link hears them, requests retried until each stream arrives, and a
pre-arm problem line that names what is missing and what fixes it (issue 10: ArduCopter streams nothing on a port
whose SRn_* rates are 0, ``libraries/GCS_MAVLink/GCS_Common.cpp``)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from interfaces.mavlink import mavlink as M
from offboard.command_runner import Job
from offboard.message_rates import MessageRates
from offboard.stream_requests import StreamRequests, StreamSpec, required_streams

ATT = M.MAVLINK_MSG_ID_ATTITUDE
ESS = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE


def test_rate_counts_the_last_window_and_falls_to_zero_when_the_stream_stops():
    r = MessageRates(window_s=1.0)
    for k in range(250):  # 250 Hz for 1 s
        r.arrived(ATT, k / 250)
    now = 249 / 250
    rate = r.rate(ATT, now)
    assert rate.count == 250 and rate.rate_hz == pytest.approx(250, abs=1) and rate.age_s == pytest.approx(0)
    stopped = r.rate(ATT, now + 1.5)
    assert stopped.rate_hz == 0 and stopped.count == 250 and stopped.age_s == pytest.approx(1.5)
    assert r.rate(ESS, now).count == 0 and r.rate(ESS, now).age_s is None


def test_required_streams_ask_the_loop_rate_and_accept_the_minimum():
    att, ess = required_streams(250.0, 50.0)
    assert (att.name, att.msg_id, att.rate_hz, att.min_rate_hz) == ("ATTITUDE", ATT, 250.0, 50.0)
    assert (ess.name, ess.msg_id, ess.min_rate_hz) == ("EXTENDED_SYS_STATE", ESS, 1.0)
    assert required_streams(30.0, 50.0)[0].min_rate_hz == 30.0  # never more than the loop asks for


class _Vehicle:
    """Streams what was requested (and accepted), at the requested rate, as MessageRates sees it."""

    def __init__(self, accept=True, unasked=()):
        self.rates = MessageRates()
        self.accept = accept
        self.on = {mid: hz for mid, hz in unasked}
        self.sent: list[tuple[str, float]] = []

    def request(self, spec: StreamSpec):
        self.sent.append((spec.name, spec.rate_hz))
        if self.accept:
            self.on[spec.msg_id] = spec.rate_hz
        name = "ACCEPTED" if self.accept else "DENIED"
        return SimpleNamespace(ok=self.accept, result=SimpleNamespace(name=name))

    def run(self, t0: float, t1: float) -> None:
        for mid, hz in self.on.items():
            n = int(round((t1 - t0) * hz))
            for k in range(n):
                self.rates.arrived(mid, t0 + (k + 1) / hz)

    def measure(self, spec):
        return self.rates.rate(spec.msg_id, self.now)


def _submit(name, fn):
    job = Job(name, fn)
    job.run()
    return job


def test_nothing_is_sent_before_the_vehicle_is_known_then_each_stream_is_asked_once():
    v = _Vehicle(unasked=[(ATT, 100.0)])  # PX4-like: ATTITUDE comes unasked, at its own rate
    req = StreamRequests(required_streams(250.0, 50.0), lockstep=False)
    v.now = 0.0
    req.update(0.0, False, v.measure, v.request, _submit)
    assert v.sent == []  # udpin: no address yet, a send would raise NotConnectedError (issue 10, cause 1)
    for k in range(1, 40):
        t = k * 0.1
        v.run(t - 0.1, t)
        v.now = t
        req.update(t, True, v.measure, v.request, _submit)
    # asked once each (the loop's rate for ATTITUDE although 100 Hz already came), never again: both arrive
    assert v.sent == [("ATTITUDE", 250.0), ("EXTENDED_SYS_STATE", 10.0)]
    assert req.ok(v.measure) and req.problems(v.measure, "px4") == []


def test_a_refused_stream_is_asked_again_every_retry_period_and_the_problem_names_the_fix():
    v = _Vehicle(accept=False)  # ArduPilot-like port with SRn_* = 0 and a request that does not take
    req = StreamRequests(required_streams(250.0, 50.0), lockstep=False, retry_s=1.0)
    for k in range(0, 50):  # 0 .. 4.9 s
        t = k * 0.1
        v.now = t
        req.update(t, True, v.measure, v.request, _submit)
    assert req.requests == {"ATTITUDE": 5, "EXTENDED_SYS_STATE": 5}  # at t = 0, 1, 2, 3, 4
    assert not req.ok(v.measure)
    problems = req.problems(v.measure, "ardupilot")
    assert len(problems) == 2
    assert problems[0].startswith("ATTITUDE at >= 50 Hz: got nothing (SET_MESSAGE_INTERVAL sent 5x, last DENIED)")
    assert "SRn_" in problems[0] and "SERIALn_PROTOCOL = 2" in problems[0]
    assert "no SRn_ stream group" in problems[1]


def test_a_stream_below_its_minimum_rate_is_reported_as_a_bandwidth_problem():
    v = _Vehicle(accept=False, unasked=[(ATT, 20.0), (ESS, 5.0)])
    req = StreamRequests(required_streams(250.0, 50.0), lockstep=False)
    v.run(0.0, 2.0)
    v.now = 2.0
    req.update(2.0, True, v.measure, v.request, _submit)
    (problem,) = req.problems(v.measure, "px4")
    assert problem.startswith("ATTITUDE at >= 50 Hz: got 20 Hz") and "baud" in problem


def test_lockstep_asks_once_at_the_first_tick_and_gates_nothing():
    v = _Vehicle(accept=True)
    req = StreamRequests(required_streams(250.0, 50.0), lockstep=True)
    v.now = 0.0
    assert req.ok(v.measure)  # nothing arrived yet: in lockstep the sync is the stream, wall-clock rates mean nothing
    for k in range(10):
        v.now = k * 0.004
        req.update(v.now, True, v.measure, v.request, _submit)
    assert v.sent == [("ATTITUDE", 250.0), ("EXTENDED_SYS_STATE", 10.0)]  # the loop rate is the sync rate
