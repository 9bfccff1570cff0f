"""One faulted lockstep flight (``fly_faulted``), over real UDP + Zenoh or in memory, and the facts a campaign keeps
of it.

Both transports fly the same configuration: ``tools.demo``'s vehicle settings with the fault's overrides, the same
offboard configuration and log. ``transport="udp"`` (the reference, and what ``pvtol demo`` does): the vehicle is its
own process, MAVLink goes through loopback UDP (and a ``sim_bridge.udp_relay.LossyRelay`` for MAVLink faults), the
pose through a Zenoh session on loopback; the ports and the Zenoh endpoint come from ``ports`` (a
``tools.campaign_ports.PortBlock``: each campaign worker has its own) or are free ones. ``transport="memory"``: the
same flight in this process with both wires in memory (``tools.memory_flight``), identical bit for bit and several
times cheaper: a campaign's default.
"""

from __future__ import annotations

import contextlib
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

TRANSPORTS = ("memory", "udp")
# Lockstep settings of a flight behind a *lossy* relay (the other relay faults keep the defaults), chosen so a lost
# message costs a little wall time and never the determinism. A lost sync (ATTITUDE / NAMED_VALUE_INT, downlink) is
# re-sent by the vehicle after FAULT_RESEND_S of wall time (default 0.1 s); a lost answer (SET_ATTITUDE_TARGET,
# uplink) is re-sent by the offboard LockstepTicker after FAULT_ANSWER_RESEND_S while the vehicle's clock stands
# still (default 0.15 s; a duplicate is harmless). Both come well before the vehicle gives up on the client after
# FAULT_TIMEOUT_S and drops to real time (wall-clock timed, so not deterministic): at 30 % loss both ways that takes
# ~6 consecutive losses of one exchange. Before the answer re-send existed, the vehicle timeout was the only recovery
# (a 1 % loss quick flight took 96 s instead of 14 s with the 1 s default); with a 0.1 s timeout behind the 0.15 s
# re-send, every lost answer dropped the vehicle to real time (a paper-mission flight at 10 % loss ran > 4 min).
FAULT_RESEND_S = 0.005
FAULT_ANSWER_RESEND_S = 0.005
FAULT_TIMEOUT_S = 0.5


def build_mission(quick: bool):
    from offboard.missions import SetpointMission, paper_mission

    if quick:
        return SetpointMission([(0.0, 2.0, 1.0), (10.0, 4.0, 1.0)], 20.0, (-2.0, 1.0))
    return paper_mission()


def log_name(controller: str, fault_name: str) -> str:
    """The flight's file stem in ``out_dir``: law and fault name, safe for a file system."""
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in fault_name)[:60]
    return f"{controller}-{safe}"


def fly_faulted(controller: str, fault, *, quick: bool = False, out_dir: str | Path = "out/faults",
                autopilot: str = "px4", params: str = "sim", max_duration_s: float = 300.0,
                mission=None, base=None, transport: str = "udp", ports=None, stem: str | None = None) -> dict:
    """One lockstep flight of ``controller`` under ``fault`` (a ``tools.faults.Fault``); returns the ``tools.demo``
    summary plus fault info, and writes it next to the log as JSON.

    ``mission``: a ``offboard.missions`` mission; default the paper mission, or the short one with ``quick``.
    ``base``: the ``OffboardConfig`` to start from (default the defaults). ``transport``: ``"udp"`` or
    ``"memory"`` (module docstring); ``ports``: UDP ports and Zenoh endpoint of a socket flight (default free ones).
    ``stem``: the log's file name without extension (default law and fault name).
    """
    from tools.demo import fly_config, merge, summarize, vehicle_settings

    if transport not in TRANSPORTS:
        raise ValueError(f"transport must be one of {', '.join(TRANSPORTS)}, got {transport!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if ports is None:
        from tools.campaign_ports import free_ports

        ports = free_ports()
    cfg = fly_config(controller, params=params, udp_port=ports.offboard_udp, zenoh_endpoint=ports.zenoh_endpoint,
                     lockstep=True, autopilot=autopilot, base=base)
    stem = stem or log_name(controller, fault.name)
    log_path = out / f"{stem}.mcap"
    overrides = dict(fault.vehicle)
    lossy = fault.relay is not None and (fault.relay.get("loss_up", 0.0) > 0 or fault.relay.get("loss_down", 0.0) > 0)
    if lossy:
        overrides = merge(overrides, {"lockstep": {"resend_s": FAULT_RESEND_S, "timeout_s": FAULT_TIMEOUT_S}})
        cfg = replace(cfg, lockstep_resend_s=FAULT_ANSWER_RESEND_S)
    mission = mission if mission is not None else build_mission(quick)
    settings = merge(vehicle_settings(autopilot, udp_port=ports.offboard_udp, local_port=ports.vehicle_udp,
                                      zenoh_listen=ports.zenoh_endpoint, lockstep=True, body=cfg.body), overrides)
    fly = _udp_flight if transport == "udp" else _memory_flight
    result, wall, vehicle_log, relay_counts = fly(cfg, settings, fault, mission, log_path, max_duration_s, ports)
    summary = summarize(result, controller=controller, params=params, rate_hz=cfg.rate_hz, autopilot=autopilot,
                        lockstep=True, wall_s=wall)
    summary["fault"] = fault.name
    summary["transport"] = transport
    summary["relay"] = relay_counts
    summary.update(log_facts(log_path))
    summary["events"] = [_event_text(f) for f in result.failsafes]
    if result.outcome != "completed":
        summary["vehicle_log_tail"] = vehicle_log[-20:]
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=1, default=str), encoding="utf-8")
    return summary


def _udp_flight(cfg, settings, fault, mission, log_path, max_duration_s, ports):
    """The socket flight: ``pvtol vehicle`` in a subprocess, the loop here (result, wall, vehicle log, relay)."""
    from offboard.fly import run as fly_run
    from sim_bridge.udp_relay import LossyRelay
    from tools.demo import merge, to_toml, vehicle_process, wait_first_datagram, wait_listening

    with contextlib.ExitStack() as stack:
        relay = None
        if fault.relay is not None:
            relay = stack.enter_context(LossyRelay(ports.relay_udp, ("127.0.0.1", ports.offboard_udp),
                                                   **fault.relay))
            settings = merge(settings, {"mavlink": {"connstr": f"udpout:127.0.0.1:{relay.listen_port}"}})
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="pvtol-faults-")))
        proc = stack.enter_context(vehicle_process(to_toml(settings), tmp))
        wait_listening(proc, tmp / "vehicle.log")
        wait_first_datagram(proc, tmp / "vehicle.log", ports.offboard_udp)
        t0 = time.perf_counter()
        result = fly_run(cfg, mission=mission, log_path=log_path, max_duration_s=max_duration_s)
        wall = time.perf_counter() - t0
        vehicle_log = (tmp / "vehicle.log").read_text(errors="replace").splitlines()
        relay_counts = relay.counters.as_dict() if relay is not None else None
    return result, wall, vehicle_log, relay_counts


def _memory_flight(cfg, settings, fault, mission, log_path, max_duration_s, ports):
    """The same flight in this process, both wires in memory (``tools.memory_flight``)."""
    from tools.memory_flight import fly_memory

    flight = fly_memory(cfg, settings, mission=mission, log_path=log_path, relay=fault.relay,
                        max_duration_s=max_duration_s)
    return flight.result, flight.wall_s, flight.vehicle_log, flight.relay


def _event_text(event) -> str:
    if isinstance(event, dict):
        return ", ".join(f"{k}={v}" for k, v in event.items() if k not in ("t_ns",))[:200]
    return str(event)[:200]


FLIGHT_STATES = ("takeoff", "mission")
ENDING_STATES = ("land", "failsafe_land", "disarm", "aborted", "done", "pilot_override")


def log_facts(log_path: str | Path, window_s: float = 3.0) -> dict:
    """From the flight log: the state transitions, why the flight left its flight phases, and the steady altitude
    offset (mean ``z - z_d`` over the last ``window_s`` of TAKEOFF/MISSION ticks) [m]."""
    from offboard.flight_log import read_flight_log

    try:
        log = read_flight_log(log_path, raw=("ticks", "poses"))
    except (ValueError, OSError) as exc:
        return {"transitions": [], "end_reason": f"log unreadable: {exc}", "steady_z_error_m": None}
    transitions = [f"t={e.get('t', 0):.2f} {e['from']}->{e['to']}: {e.get('reason', '')}"
                   for e in log.events if e.get("type") == "state"]
    end_reason = next((e.get("reason") for e in log.events if e.get("type") == "state"
                       and e.get("from") in FLIGHT_STATES and e.get("to") not in FLIGHT_STATES), None)
    if end_reason is None:  # ended before TAKEOFF: the first step towards the end
        end_reason = next((e.get("reason") for e in log.events if e.get("type") == "vehicle_lost"
                           or (e.get("type") == "state" and e.get("to") in ENDING_STATES)), None)
    errs = _window_errors(log, window_s)
    return {"transitions": transitions, "end_reason": end_reason,
            "steady_z_error_m": float(np.mean(errs)) if errs else None}


def _flight_tick(data: bytes) -> dict | None:
    """A tick (JSON bytes) of TAKEOFF/MISSION with an estimate and a reference, decoded; None otherwise."""
    try:
        tk = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return None
    return tk if tk.get("state") in FLIGHT_STATES and tk.get("estimate") and tk.get("reference") else None


def _window_errors(log, window_s: float) -> list[float]:
    """``z - z_d`` of the TAKEOFF/MISSION ticks within ``window_s`` of the last one, in log order.

    Decoding every tick was most of the cost of a campaign flight's summary, so when the log times of the ticks
    strictly increase in a lockstep log (they are the ticks' sim times, rounded to ns: so ``t`` does too), the ticks
    are decoded from the end back to the first one before the window; otherwise all of them."""
    raw = log.ticks
    times = log.log_times_ns["ticks"]
    lockstep = isinstance(log.config, dict) and log.config.get("lockstep") is True
    if not (lockstep and all(a < b for a, b in zip(times, times[1:], strict=False))):
        ticks = [tk for tk in map(_flight_tick, raw) if tk is not None]
        if not ticks:
            return []
        t_end = ticks[-1]["t"]
        return [tk["estimate"]["z"] - tk["reference"]["z_d"] for tk in ticks if tk["t"] >= t_end - window_s]
    errs: list[float] = []
    t_end = None
    for data in reversed(raw):
        tk = _flight_tick(data)
        if tk is None:
            continue
        if t_end is None:
            t_end = tk["t"]
        if tk["t"] < t_end - window_s:
            break
        errs.append(tk["estimate"]["z"] - tk["reference"]["z_d"])
    errs.reverse()
    return errs
