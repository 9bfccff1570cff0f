"""End-to-end flights: the simulated vehicle as its own process, the offboard loop in this one, real UDP MAVLink and
real Zenoh on loopback, lockstep unless a test is about timing.

A test whose claim is about a law's behaviour or metrics, not about the sockets, flies ``transport="memory"``: the
same lockstep flight with both wires in memory (``tools.memory_flight``), the vehicle on a thread of this process.
It is the UDP + Zenoh flight bit for bit (tests/tools/test_memory_flight.py proves it for every law on both
flavours), costs a fraction of the CPU (one process instead of two, no sockets to poll), and cannot leave lockstep on
a loaded machine."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from offboard.config import OffboardConfig
from offboard.flight_log import read_flight_log
from tests.conftest import POSE_TIMEOUT_S, fly_demo_in_memory
from tools.demo import fly_demo, signals


def check_log(result) -> None:
    """Every flight's log opens and holds its ticks (all of them: the writer never dropped one)."""
    log = read_flight_log(result.log_path)
    assert not log.truncated
    assert len(log.ticks) == result.stats.ticks
    assert log.config is not None
    # The first tick waits for inputs (or leaves that state at once: inputs already fresh, or a config refused).
    assert log.ticks[0]["state"] in ("wait_inputs", "stream_idle", "aborted")


@pytest.fixture
def fly(tmp_path):
    def _fly(controller="hsc", *, autopilot="px4", params="sim", vehicle=None, base=None, mission=None,
             lockstep=True, max_duration_s=200.0, on_status=None, transport="udp", **top):
        cfg = base if base is not None else OffboardConfig()
        if lockstep and "lockstep" not in (vehicle or {}):
            cfg = replace(cfg, lockstep_pose_timeout_s=POSE_TIMEOUT_S)
        if top:
            cfg = replace(cfg, **top)
        if transport == "memory":
            assert lockstep and on_status is None, "an in-memory flight is a lockstep flight without status calls"
            result, summary = fly_demo_in_memory(controller, autopilot=autopilot, params=params, out_dir=tmp_path,
                                                 vehicle_overrides=vehicle, base=cfg, mission=mission,
                                                 max_duration_s=max_duration_s)
        else:
            result, summary = fly_demo(controller, autopilot=autopilot, params=params, lockstep=lockstep,
                                       out_dir=tmp_path, vehicle_overrides=vehicle, base=cfg, mission=mission,
                                       max_duration_s=max_duration_s, on_status=on_status)
        check_log(result)
        return result, summary

    return _fly


def segment_end_errors(result, switch_times=(0.0, 20.0, 40.0)) -> list[float]:
    """|x - x_r| just before each segment ends."""
    sig = signals(result)
    t, x, xr = sig["t"], sig["x"], sig["x_r"]
    ends = [*switch_times[1:], t[-1] + 1e-9]
    out = []
    for end in ends:
        i = int(np.searchsorted(t, end)) - 1
        out.append(abs(float(x[i] - xr[i])))
    return out
