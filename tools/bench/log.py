"""Flight log on a slow disk: does a stalling disk delay setpoints? Same real-time hover, normal vs slow disk.

Two real-time ``pvtol fly`` hovers (HSC, 250 Hz) against one simulated vehicle process, one after the other in the
same run: the first logs to the normal disk (the baseline), the second through ``tools.disk_faults.SlowDisk``
(every flush of the log file stalls ``--flush-ms``, every ``--stall-every``-th flush hangs ``--stall-ms``; the
writer thread flushes every 50 ms). Compared: tick jitter (tick start after its deadline), compute per tick (start
-> setpoint sent), overruns, and the records the log dropped because the disk fell behind (counted, never waited
for). If the loop ever waited for the disk, the slow run's max compute would be a whole stall.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

from offboard.config import OffboardConfig
from offboard.missions import SetpointMission
from tools.disk_faults import SlowDisk, log_file_fault


def add_arguments(parser) -> None:
    parser.add_argument("--duration", type=float, default=20.0, help="each hover [s], default 20")
    parser.add_argument("--rate", type=float, default=250.0, help="loop rate [Hz], default 250")
    parser.add_argument("--flush-ms", type=float, default=20.0, help="stall of every log flush [ms], default 20")
    parser.add_argument("--stall-every", type=int, default=20, help="every N-th flush hangs (default 20 = 1 s)")
    parser.add_argument("--stall-ms", type=float, default=500.0, help="that hang [ms], default 500")


def _flight(cfg, duration_s: float, log_path: Path) -> dict:
    from offboard.fly import run as fly_run

    mission = SetpointMission([(0.0, -2.0, 1.0)], duration_s, (-2.0, 1.0))
    t0 = time.perf_counter()
    flight = fly_run(cfg, mission=mission, log_path=log_path, max_duration_s=duration_s + 60)
    st = flight.stats
    return {"outcome": flight.outcome, "ticks": st.ticks, "overruns": st.overruns, "wall_s": time.perf_counter() - t0,
            "jitter_ms": st.jitter_ms.summary(), "compute_ms": st.compute_us.summary(scale=1e-3),
            "log_dropped": flight.counters.get("log_dropped"), "log_error": flight.counters.get("log_error")}


def run(args) -> dict:
    from tools.demo import _free_port, fly_config, to_toml, vehicle_process, vehicle_settings

    udp, local = _free_port(2), _free_port(2)
    endpoint = f"tcp/127.0.0.1:{_free_port(1)}"
    slow = SlowDisk(flush_s=args.flush_ms * 1e-3, stall_every=args.stall_every, stall_s=args.stall_ms * 1e-3)
    result: dict = {"rate_hz": args.rate, "duration_s": args.duration,
                    "slow_disk": {"flush_ms": args.flush_ms, "stall_every": args.stall_every,
                                  "stall_ms": args.stall_ms}}
    with tempfile.TemporaryDirectory(prefix="pvtol-bench-log-") as tmp:
        settings = vehicle_settings("px4", udp_port=udp, local_port=local, zenoh_listen=endpoint, lockstep=False)
        with vehicle_process(to_toml(settings), Path(tmp)):
            time.sleep(1.0)
            cfg = fly_config("hsc", params="sim", udp_port=udp, zenoh_endpoint=endpoint, lockstep=False,
                             autopilot="px4", base=replace(OffboardConfig(), rate_hz=args.rate))
            result["normal"] = _flight(cfg, args.duration, Path(tmp) / "normal.mcap")
            with log_file_fault(slow):
                result["slow"] = _flight(cfg, args.duration, Path(tmp) / "slow.mcap")
    result["slow"]["disk_stalled_s"] = slow.stalled_s
    result["slow"]["flushes"] = slow.flushes
    return result


def format_table(r: dict) -> str:
    n, s = r["normal"], r["slow"]
    d = r["slow_disk"]

    def row(name, key):
        a, b = n[key], s[key]
        return (f"{name:<34} {a['p50']:8.3f} {a['p99']:8.3f} {a['max']:8.3f}   "
                f"{b['p50']:8.3f} {b['p99']:8.3f} {b['max']:8.3f}  ms")

    return "\n".join([
        f"pvtol bench log: {r['rate_hz']:g} Hz real-time hover, {r['duration_s']:g} s each; slow disk: every flush "
        f"+{d['flush_ms']:g} ms, every {d['stall_every']}th flush +{d['stall_ms']:g} ms "
        f"(stalled {s['disk_stalled_s']:.1f} s in {s['flushes']} flushes)",
        f"{'':<34} {'normal disk':^26}   {'slow disk':^26}",
        f"{'':<34} {'p50':>8} {'p99':>8} {'max':>8}   {'p50':>8} {'p99':>8} {'max':>8}",
        row("tick jitter (start after deadline)", "jitter_ms"),
        row("compute per tick (start -> send)", "compute_ms"),
        f"{'overruns':<34} {n['overruns']:>8} of {n['ticks']:<10}    {s['overruns']:>8} of {s['ticks']}",
        f"{'log records dropped (disk behind)':<34} {n['log_dropped']:>8}               {s['log_dropped']:>8}",
        f"outcomes: {n['outcome']} / {s['outcome']}" + (f"; slow-disk log error: {s['log_error']}"
                                                         if s["log_error"] else ""),
    ])
