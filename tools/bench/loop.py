"""Offboard loop in real time against the simulated vehicle: latency, jitter, overruns, CPU per tick.

Phases in one run, so the numbers compare against baselines measured on the same machine at the same time:
1. ticker baseline: the loop's own ``RealtimeTicker`` with no work (what the OS gives a 250 Hz sleeper here);
2. sender baseline: a bare pymavlink sender that encodes and sends one SET_ATTITUDE_TARGET from inside the Zenoh
   callback of each pose (the floor of capture -> socket latency: transport + one encode + sendto);
3. the real flights: ``pvtol fly`` hovering the HSC for ``--duration`` seconds, once per ``[loop] trigger``
   (``--trigger``: pose, timer or both).
"capture -> setpoint" is per new pose: its capture -> the first setpoint computed from it leaving the socket
(transport + reaction). "pose age at each setpoint" is per tick: a fixed-rate loop sends each pose up to twice, the
second time one period older. ``--busy N`` runs N busy processes (``stress``-like load) for the whole run. The
targets of issue 13 are checked against the pose-triggered flight and printed with the table.
"""

from __future__ import annotations

import os
import resource
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

from interfaces.mavlink import mavlink as M
from interfaces.pose_wire import decode_pose, pose_key
from interfaces.zenoh_session import open_session
from offboard.config import OffboardConfig
from offboard.loop_stats import Samples
from offboard.missions import SetpointMission
from offboard.ticker import RealtimeTicker


def add_arguments(parser) -> None:
    parser.add_argument("--duration", type=float, default=60.0, help="flight (hover) duration [s], default 60")
    parser.add_argument("--rate", type=float, default=250.0, help="loop rate [Hz], default 250")
    parser.add_argument("--mocap-rate", type=float, default=120.0, help="mocap rate [Hz], default 120")
    parser.add_argument("--baseline", type=float, default=8.0, help="each baseline phase [s], default 8")
    parser.add_argument("--controller", default="hsc", help="law flown (default hsc)")
    parser.add_argument("--trigger", default="both", choices=("pose", "timer", "both"),
                        help="[loop] trigger of the flight(s), default both (one flight each)")
    parser.add_argument("--busy", type=int, default=0, metavar="N",
                        help="run N busy processes (stress-like load) during the whole run, default 0")


TARGETS = {"p50_ms": 0.4, "p50_over_sender": 2.0, "p99_ms": 2.0, "overruns": 0}
"""Issue 13's targets for capture -> setpoint (per new pose) of the pose-triggered loop."""


def _stats(values) -> dict:
    samples = Samples()
    for v in values:
        samples.append(float(v))
    return samples.summary()


def ticker_baseline(rate_hz: float, seconds: float) -> dict:
    ticker = RealtimeTicker(rate_hz, 1e-4, 0.1)
    late, periods = [], []
    t_prev = None
    end = time.monotonic() + seconds
    while True:
        tick = ticker.next()
        if tick.index > 0:
            late.append(tick.late_s * 1e3)
            periods.append((tick.t - t_prev) * 1e3)
        t_prev = tick.t
        if tick.t > end:
            break
    return {"jitter_ms": _stats(late), "period_ms": _stats(periods), "overruns": ticker.overruns}


def sender_baseline(endpoint: str, body: str, seconds: float) -> dict:
    """Capture -> sendto of a bare pymavlink sender answering each pose inside the Zenoh callback."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = sink.getsockname()
    mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
    lat: list[float] = []
    lock = threading.Lock()

    def on_sample(sample) -> None:
        pose = decode_pose(sample.payload.to_bytes())
        msg = mav.set_attitude_target_encode(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
        out.sendto(msg.pack(mav), dest)
        t = time.time_ns()
        with lock:
            lat.append((t - pose.t_capture_ns) * 1e-6)

    with open_session(connect=[endpoint]) as session:
        sub = session.declare_subscriber(pose_key(body), on_sample)
        deadline = time.monotonic() + 15.0  # a loaded machine may take seconds to start the vehicle
        while not lat and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(seconds)
        sub.undeclare()
    sink.close()
    out.close()
    return {"latency_ms": _stats(lat)}


def run(args) -> dict:
    from tools.demo import _free_port, merge, to_toml, vehicle_process, vehicle_settings

    if args.busy < 0:
        raise SystemExit("pvtol bench loop: --busy must be >= 0")
    triggers = ("pose", "timer") if args.trigger == "both" else (args.trigger,)
    result: dict = {"rate_hz": args.rate, "mocap_rate_hz": args.mocap_rate, "duration_s": args.duration,
                    "busy_processes": args.busy, "load_average_1min": os.getloadavg()[0], "flights": {}}
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    try:
        result["ticker_baseline"] = ticker_baseline(args.rate, args.baseline)
        for trig in triggers:  # each flight against a fresh vehicle (on the ground, disarmed)
            udp, local = _free_port(2), _free_port(2)
            endpoint = f"tcp/127.0.0.1:{_free_port(1)}"
            with tempfile.TemporaryDirectory(prefix="pvtol-bench-") as tmp:
                settings = merge(vehicle_settings("px4", udp_port=udp, local_port=local, zenoh_listen=endpoint,
                                                  lockstep=False), {"mocap": {"rate_hz": args.mocap_rate}})
                with vehicle_process(to_toml(settings), Path(tmp)):
                    time.sleep(1.0)
                    if "sender_baseline" not in result:
                        result["sender_baseline"] = sender_baseline(endpoint, "pvtol", args.baseline)
                    result["flights"][trig] = _flight(args, trig, udp, endpoint, Path(tmp))
    finally:
        for p in busy:
            p.kill()
            p.wait()
    result["load_average_1min_after"] = os.getloadavg()[0]
    result["flight"] = result["flights"][triggers[0]]
    if "pose" in result["flights"]:
        result["targets"] = check_targets(result["flights"]["pose"], result["sender_baseline"])
    return result


def _flight(args, trigger: str, udp: int, endpoint: str, tmp: Path) -> dict:
    """Hover ``--duration`` s in real time with ``[loop] trigger = trigger``."""
    from offboard.fly import run as fly_run
    from offboard.trigger import LoopConfig
    from tools.demo import fly_config

    base = replace(OffboardConfig(), rate_hz=args.rate, loop=LoopConfig(trigger=trigger))
    cfg = fly_config(args.controller, params="sim", udp_port=udp, zenoh_endpoint=endpoint, lockstep=False,
                     autopilot="px4", base=base)
    mission = SetpointMission([(0.0, -2.0, 1.0)], args.duration, (-2.0, 1.0))
    cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    flight = fly_run(cfg, mission=mission, log_path=tmp / f"bench-{trigger}.mcap", max_duration_s=args.duration + 60)
    cpu1, wall1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    st = flight.stats
    cpu_s = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    return {
        "trigger": trigger,
        "outcome": flight.outcome,
        "ticks": st.ticks,
        "pose_ticks": flight.counters.get("trigger_pose_ticks"),
        "overruns": st.overruns,
        "pose_latency_ms": st.pose_latency_ms.summary(),
        "latency_ms": st.latency_ms.summary(),
        "transport_ms": st.transport_ms.summary(),
        "reaction_ms": st.reaction_ms.summary(),
        "pose_wait_ms": st.pose_wait_ms.summary(),
        "jitter_ms": st.jitter_ms.summary(),
        "compute_us": st.compute_us.summary(),
        "cpu_us_per_tick": cpu_s / max(st.ticks, 1) * 1e6,
        "cpu_load_pct": 100.0 * cpu_s / (wall1 - wall0),
        "log_dropped": flight.counters.get("log_dropped"),
    }


def check_targets(flight: dict, sender: dict) -> dict:
    """Each target of ``TARGETS``: the measured value and whether it is met."""
    lat, base = flight["pose_latency_ms"], sender["latency_ms"]
    ratio = None if lat["p50"] is None or not base["p50"] else lat["p50"] / base["p50"]
    measured = {"p50_ms": lat["p50"], "p50_over_sender": ratio, "p99_ms": lat["p99"], "overruns": flight["overruns"]}
    return {k: {"value": v, "limit": TARGETS[k], "met": v is not None and v <= TARGETS[k]} for k, v in measured.items()}


def format_table(r: dict) -> str:
    def row(name, s, unit="ms"):
        if s["p50"] is None:
            return f"{name:<46} {'n/a':>9}"
        return f"{name:<46} {s['p50']:9.3f} {s['p99']:9.3f} {s['max']:9.3f} {unit}  (n={s['n']})"

    lines = [f"pvtol bench loop: {r['rate_hz']:g} Hz loop, {r['mocap_rate_hz']:g} Hz mocap, {r['duration_s']:g} s "
             f"hover per trigger, {r['busy_processes']} busy processes, load average "
             f"{r['load_average_1min']:.2f} -> {r['load_average_1min_after']:.2f}",
             f"{'':<46} {'p50':>9} {'p99':>9} {'max':>9}",
             row("baseline: bare pymavlink sender (same run)", r["sender_baseline"]["latency_ms"]),
             row("baseline: idle ticker jitter (same run)", r["ticker_baseline"]["jitter_ms"])]
    for trig, f in r["flights"].items():
        lines += [f"[loop] trigger = {trig!r}: outcome {f['outcome']}",
                  row("  capture -> setpoint sent (per new pose)", f["pose_latency_ms"]),
                  row("    transport capture -> our Zenoh input", f["transport_ms"]),
                  row("    reaction input -> first setpoint using it", f["reaction_ms"]),
                  row("      wait input -> start of the tick using it", f["pose_wait_ms"]),
                  row("  pose age at each setpoint (per tick)", f["latency_ms"]),
                  row("  tick jitter (start after deadline)", f["jitter_ms"]),
                  row("  compute per tick (start -> send)", f["compute_us"], "us"),
                  f"  overruns: {f['overruns']} of {f['ticks']} ticks"
                  + (f" ({f['pose_ticks']} on a pose)" if f["pose_ticks"] is not None else "")
                  + f" (idle ticker: {r['ticker_baseline']['overruns']}); CPU {f['cpu_us_per_tick']:.0f} us per tick "
                  f"({f['cpu_load_pct']:.0f}% of one core, all threads); log drops: {f['log_dropped']}"]
    if "targets" in r:
        parts = []
        for k, t in r["targets"].items():
            v = "n/a" if t["value"] is None else f"{t['value']:.3g}"
            parts.append(f"{k} {v} (<= {t['limit']:g}: {'met' if t['met'] else 'MISSED'})")
        lines.append("targets (pose trigger, capture -> setpoint): " + "; ".join(parts))
    return "\n".join(lines)
