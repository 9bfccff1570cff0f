"""Shared test helpers: free loopback ports so parallel runs never collide, the demo flight in memory, and the
order the suite's tests are handed to pytest-xdist's workers (the longest first)."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from hypothesis import settings

from interfaces.zenoh_session import open_session
from tools.demo import DEMO_LOCKSTEP_TIMEOUT_S, fly_config, merge, summarize, vehicle_settings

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


def fly_demo_in_memory(controller: str, *, autopilot: str = "px4", params: str = "sim", out_dir, vehicle_overrides=None,
                       base=None, mission=None, max_duration_s: float = 300.0):
    """``tools.demo.fly_demo``'s lockstep flight (its offboard and vehicle configurations, log name and summary)
    with both wires in memory (``tools.memory_flight``): the UDP + Zenoh flight bit for bit
    (tests/tools/test_memory_flight.py), in this process, at a fraction of the CPU, and it cannot leave lockstep on a
    loaded machine. For tests whose claim is a law's behaviour, a metric or a log, not the sockets. The ports are
    only names here: nothing binds them. Returns ``(FlightResult, summary)`` as ``fly_demo`` does."""
    from tools.memory_flight import fly_memory

    cfg = fly_config(controller, params=params, udp_port=1, zenoh_endpoint="tcp/127.0.0.1:1", lockstep=True,
                     autopilot=autopilot, base=base)
    settings = merge(vehicle_settings(autopilot, udp_port=1, local_port=2, zenoh_listen="tcp/127.0.0.1:1",
                                      lockstep=True, body=cfg.body), vehicle_overrides)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    flight = fly_memory(cfg, settings, mission=mission, log_path=out / f"{controller}-{autopilot}.mcap",
                        max_duration_s=max_duration_s)
    summary = summarize(flight.result, controller=controller, params=params, rate_hz=cfg.rate_hz,
                        autopilot=autopilot, lockstep=True, wall_s=flight.wall_s)
    if flight.result.outcome != "completed":
        summary["vehicle_log_tail"] = flight.vehicle_log[-20:]
    return flight.result, summary


# The modules whose tests fly whole flights, heaviest first (CPU seconds per run, measured with --durations=0 and
# per-test CPU on the 2-core VM; docs/development/tests.md). pytest-xdist (--dist loadgroup) hands tests to its workers
# in collection order, after the xdist_group scopes: with these first, the long flights start at once and the
# thousand sub-second tests fill in around them, instead of one flight starting last while the other worker idles.
# A module keeps its own order and stays in one piece (its module-scoped fixtures are built once per worker).
LONGEST_FIRST = (
    "tests/tools/test_campaign.py",
    "tests/e2e/test_failsafes.py",
    "tests/e2e/test_paper_mission.py",
    "tests/tools/test_memory_flight.py",
    "tests/e2e/test_multi_vehicle.py",
    "tests/e2e/test_natnet_flight.py",
    "tests/tools/test_faults.py",
    "tests/e2e/test_log_failures.py",
    "tests/sim_bridge/test_vehicle_sensors_sih.py",
    "tests/e2e/test_sim_agreement.py",
    "tests/e2e/test_signed_flight.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}
    root = Path(str(config.rootpath))

    def key(item) -> int:
        try:
            rel = Path(str(item.path)).relative_to(root).as_posix()
        except ValueError:
            return len(rank)
        return rank.get(rel, len(rank))

    items[:] = sorted(items, key=key)  # stable: the rest keep their order
