"""Shared test helpers: free loopback ports so parallel runs never collide."""

from __future__ import annotations

import socket

import pytest
from hypothesis import settings

from interfaces.zenoh_session import open_session
from tools.demo import DEMO_LOCKSTEP_TIMEOUT_S

# Property tests check values, not time: Hypothesis's 200 ms per-example deadline is a timing assertion, and on a
# loaded 2-core machine (parallel workers, a SITL beside them) examples took 300-570 ms and failed as "flaky".
settings.register_profile("pvtol", deadline=None)
settings.load_profile("pvtol")

POSE_TIMEOUT_S = DEMO_LOCKSTEP_TIMEOUT_S - 1.0
"""``lockstep_pose_timeout_s`` of lockstep test flights against the demo vehicle (tests/e2e/conftest.py ``fly``,
tests/tools/flight_fixtures.py). The loop's default, 0.5 s, suits a default vehicle (1 s lockstep timeout); the demo
vehicle waits ``DEMO_LOCKSTEP_TIMEOUT_S``, and a pose held up by a loaded machine (a Zenoh thread not scheduled for
half a second) must not make a flight start or go on at another sim time."""


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port() -> int:
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    return _free_port(socket.SOCK_STREAM)


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


@pytest.fixture
def tcp_port() -> int:
    return free_tcp_port()


@pytest.fixture
def zenoh_endpoint() -> str:
    """A fresh loopback TCP endpoint for a Zenoh peer to listen on."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture
def sessions(zenoh_endpoint):
    """Two Zenoh peer sessions on one loopback endpoint: (publisher side, listening; subscriber side, connecting)."""
    pub = open_session(listen=[zenoh_endpoint])
    sub = open_session(connect=[zenoh_endpoint])
    yield pub, sub
    sub.close()
    pub.close()
