"""``pvtol demo``: the simulated vehicle and the offboard loop on loopback, flying the paper mission.

The vehicle runs as its own process (``pvtol vehicle``), exactly as a user would start it, so the loop reaches it
only through UDP MAVLink and Zenoh. Lockstep by default (deterministic, faster than real time); ``realtime=True``
flies against the wall clock.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from interfaces.config_schema import dumps
from offboard.config import OffboardConfig
from offboard.flight_result import FlightResult
from tools.metrics import scenario_metrics

LAWS = ("lb", "nlb", "ns", "hsc")
PAPER_START_X = -2.0


def _free_port(kind: int) -> int:
    import socket

    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


DEMO_LOCKSTEP_TIMEOUT_S = 3.0
"""The demo vehicle's ``lockstep.timeout_s`` (client silence before it free-runs)."""


def vehicle_settings(autopilot: str, *, udp_port: int, local_port: int, zenoh_listen: str, lockstep: bool,
                     body: str = "pvtol") -> dict:
    """The vehicle's configuration: on the ground under the mission start, ArduPilot taking thrust as thrust."""
    settings: dict = {
        "autopilot": autopilot,
        "mavlink": {"connstr": f"udpout:127.0.0.1:{udp_port}", "udp_local_port": local_port},
        "zenoh": {"listen": [zenoh_listen]},
        "mocap": {"body": body},
        # 3 s of client silence before the vehicle free-runs: a loaded machine can stall a starting client for over
        # a second; a killed loop still hands the vehicle to its own offboard-loss failsafe within seconds.
        "lockstep": {"enabled": lockstep, "timeout_s": DEMO_LOCKSTEP_TIMEOUT_S},
        "sim": {"initial_state": [PAPER_START_X, 0.0, 0.0, 0.0, 0.0, 0.0]},
    }
    if autopilot == "ardupilot":
        settings["params"] = [["GUID_OPTIONS", 8.0]]
    return settings


def merge(base: dict, overrides: Mapping | None) -> dict:
    """``base`` with ``overrides`` applied section by section (nested dicts merge, other values replace)."""
    out = dict(base)
    for key, value in (overrides or {}).items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def to_toml(data: Mapping) -> str:
    """The vehicle config table as TOML text (``interfaces.config_schema.dumps``)."""
    return dumps(data)


@contextlib.contextmanager
def vehicle_process(toml_text: str, workdir: Path, *, log_name: str = "vehicle.log"):
    """Start ``pvtol vehicle --config`` in a subprocess; stop it (SIGTERM, then SIGKILL) on exit."""
    cfg_path = workdir / "vehicle.toml"
    cfg_path.write_text(toml_text, encoding="utf-8")
    log = open(workdir / log_name, "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "vehicle", "--config", str(cfg_path)],
                            stdout=log, stderr=subprocess.STDOUT, cwd=os.getcwd(), env=_child_env())
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        log.close()


def _child_env() -> dict:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def fly_config(controller: str, *, params: str, udp_port: int, zenoh_endpoint: str, lockstep: bool,
               autopilot: str, base: OffboardConfig | None = None) -> OffboardConfig:
    base = base if base is not None else OffboardConfig()
    return replace(base, controller=controller, params=params, lockstep=lockstep,
                   mavlink=replace(base.mavlink, connstr=f"udpin:127.0.0.1:{udp_port}", flavour=autopilot),
                   zenoh=replace(base.zenoh, connect=(zenoh_endpoint,), listen=()))


def fly_demo(controller: str, *, autopilot: str = "px4", params: str = "sim", lockstep: bool = True,
             out_dir: str | Path = "out/demo", vehicle_overrides: Mapping | None = None,
             base: OffboardConfig | None = None, mission=None,
             max_duration_s: float = 300.0, on_status=None) -> tuple[FlightResult, dict]:
    """One demo flight; returns the loop's result and the JSON summary."""
    from offboard.fly import run as fly_run

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    udp_port, local_port = _free_port(2), _free_port(2)
    endpoint = f"tcp/127.0.0.1:{_free_port(1)}"
    cfg = fly_config(controller, params=params, udp_port=udp_port, zenoh_endpoint=endpoint, lockstep=lockstep,
                     autopilot=autopilot, base=base)
    log_path = out / f"{controller}-{autopilot}.mcap"
    with tempfile.TemporaryDirectory(prefix="pvtol-demo-") as tmp:
        settings = merge(vehicle_settings(autopilot, udp_port=udp_port, local_port=local_port,
                                          zenoh_listen=endpoint, lockstep=lockstep, body=cfg.body), vehicle_overrides)
        with vehicle_process(to_toml(settings), Path(tmp)) as proc:
            wait_listening(proc, Path(tmp) / "vehicle.log")
            wait_first_datagram(proc, Path(tmp) / "vehicle.log", udp_port)
            t0 = time.perf_counter()
            result = fly_run(cfg, mission=mission, log_path=log_path, max_duration_s=max_duration_s,
                             on_status=on_status)
            wall = time.perf_counter() - t0
            vehicle_log = (Path(tmp) / "vehicle.log").read_text(errors="replace")
    summary = summarize(result, controller=controller, params=params, rate_hz=cfg.rate_hz, autopilot=autopilot,
                        lockstep=lockstep, wall_s=wall)
    if result.outcome != "completed":
        summary["vehicle_log_tail"] = vehicle_log.splitlines()[-20:]
    return result, summary


def wait_listening(proc: subprocess.Popen, log_path: Path) -> None:
    # The loop's inputs wait on their own; this only turns a vehicle that died at start (bad config) into a clear
    # error with the vehicle's own message.
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            tail = log_path.read_text(errors="replace").strip().splitlines()[-3:]
            raise RuntimeError(f"simulated vehicle exited at start (code {proc.returncode}): " + " | ".join(tail))
        time.sleep(0.05)


VEHICLE_START_GUARD_S = 300.0
"""How long a flight waits for its vehicle process's first datagram: a hang guard, not a timing bound."""


def wait_first_datagram(proc: subprocess.Popen, log_path: Path, port: int,
                        timeout_s: float = VEHICLE_START_GUARD_S) -> None:
    """Block until the vehicle's first datagram reaches the offboard UDP ``port`` (directly or through a relay).

    The loop gives up on a lockstep vehicle that sends no sync within a few seconds of its start; on a loaded
    machine the vehicle process's imports alone took longer (``vehicle_lost`` at t = 0, no tick: 8 socket flights
    of one test run at load 20+). The vehicle re-sends its first sync until answered, and streams its telemetry in
    real time, so what this probe eats is sent again once the loop has the port.
    """
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", port))
        probe.settimeout(0.2)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                wait_listening(proc, log_path)  # raises with the vehicle's own last lines
            try:
                probe.recvfrom(65535)
                return
            except TimeoutError:
                continue
    raise RuntimeError(f"simulated vehicle sent nothing within {timeout_s:g} s")


def signals(result: FlightResult) -> dict[str, np.ndarray]:
    """The mission phase as the ``tools.metrics`` signal dict."""
    tr = result.trace
    st = np.asarray(tr.state, dtype=float).reshape(-1, 6)
    return {"t": np.asarray(tr.t), "x": st[:, 0], "xdot": st[:, 1], "z": st[:, 2], "zdot": st[:, 3],
            "theta": st[:, 4], "thetadot": st[:, 5], "x_r": np.asarray(tr.x_ref), "z_r": np.asarray(tr.z_ref),
            "u1": np.asarray(tr.u1), "u2": np.asarray(tr.u2), "theta_d": np.asarray(tr.theta_d)}


def _pct(values, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def _p50_p99_max(samples) -> dict:
    return {"p50": samples.percentile(50), "p99": samples.percentile(99), "max": samples.max()}


def summarize(result: FlightResult, *, controller: str, params: str, rate_hz: float, autopilot: str,
              lockstep: bool, wall_s: float) -> dict:
    sig = signals(result)
    metrics = scenario_metrics(sig) if len(sig["t"]) >= 2 else None
    lat = result.stats.latency_ms
    return {
        "controller": controller,
        "params": params,
        "dt": 1.0 / rate_hz,
        "autopilot": autopilot,
        "lockstep": lockstep,
        "metrics": metrics,
        "outcome": result.outcome,
        "landing": result.landing,
        "failsafes": [f.get("kind", f.get("name")) for f in result.failsafes],
        "loop": {
            "rate_hz": rate_hz,
            "ticks": result.stats.ticks,
            "overruns": result.stats.overruns,
            "latency_ms": _p50_p99_max(lat),
            "compute_us_p50": result.stats.compute_us.percentile(50),
            # real time only (empty in lockstep): per new pose, capture -> first setpoint using it, and its wait
            # for a tick (``offboard.loop_stats``)
            "pose_latency_ms": _p50_p99_max(result.stats.pose_latency_ms),
            "pose_wait_ms": _p50_p99_max(result.stats.pose_wait_ms),
        },
        "mission_time_s": float(sig["t"][-1]) if len(sig["t"]) else 0.0,
        "wall_s": wall_s,
        # simulated (lockstep) or flown (real time) seconds: one tick per loop period
        "flown_s": result.stats.ticks / rate_hz,
        "speed_x": result.stats.ticks / rate_hz / wall_s if wall_s > 0 else None,
        "log": result.log_path,
        "final_state": result.final_state,
        "counters": result.counters,
    }


def write_figures(results: Mapping[str, FlightResult], out_dir: str | Path) -> list[Path]:
    from tools.plots import write_scenario_figures

    runs = {name: signals(r) for name, r in results.items() if len(r.trace.t) >= 2}
    return write_scenario_figures(runs, out_dir) if runs else []
