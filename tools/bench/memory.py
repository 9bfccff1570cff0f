"""In-memory campaign flight: real-time factor on one core, where its time goes, and the socket flight beside it.

1. The flight: ``tools.fault_flight.fly_faulted(..., transport="memory")`` of the paper mission (``--mission
   paper``, 60 s) or the campaign's quick one, ``--runs`` times, median kept. Reported: wall time, CPU time of this
   process (everything runs in it: vehicle, loop, log writer), sim time, and sim s per CPU s (the real-time factor one
   core gives; the issue's target is 100).
2. Same-run floors: what the flight cannot do without, timed alone on the flight's own counts: the vehicle's
   physics (``VehicleModel.step``, airborne, every step of the flight) and pymavlink packing + decoding every MAVLink
   message the flight exchanged (ATTITUDE-sized frames). Their sum bounds the real-time factor of any transport that
   keeps the simulated vehicle and pymavlink.
3. ``--udp``: the same flight over UDP + Zenoh (vehicle process, loopback), CPU of both processes.

The machine is shared: the 1-minute load average is printed with the numbers.
"""

from __future__ import annotations

import os
import resource
import statistics
import time


def add_arguments(parser) -> None:
    parser.add_argument("--mission", choices=("paper", "quick"), default="paper", help="paper (60 s, default) or quick")
    parser.add_argument("--controller", default="hsc", help="law flown (default hsc)")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    parser.add_argument("--runs", type=int, default=3, help="flights, median kept (default 3)")
    parser.add_argument("--udp", action="store_true", help="also fly it over UDP + Zenoh (same-run reference)")
    parser.add_argument("--out", default="out/bench-memory", help="flight logs (default out/bench-memory)")


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _fly(args, transport: str) -> dict:
    from tools import faults as F

    cpu0, child0, t0 = time.process_time(), _children_cpu(), time.perf_counter()
    s = F.fly_faulted(args.controller, F.FAULTS["nominal"], quick=args.mission == "quick", out_dir=args.out,
                      autopilot=args.autopilot, transport=transport)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0 + _children_cpu() - child0
    link = s["counters"]["link"]
    sim_s = s["loop"]["ticks"] / s["loop"]["rate_hz"]
    return {"outcome": s["outcome"], "wall_s": wall, "cpu_s": cpu, "sim_s": sim_s,
            "mission_s": s["mission_time_s"], "ticks": s["loop"]["ticks"],
            "messages": link["rx_messages"] + link["tx_messages"], "x_cpu": sim_s / cpu, "x_wall": sim_s / wall}


def _median(runs: list[dict]) -> dict:
    keys = ("wall_s", "cpu_s", "sim_s", "mission_s", "x_cpu", "x_wall", "messages", "ticks")
    return {k: statistics.median(r[k] for r in runs) for k in keys} | {"outcomes": [r["outcome"] for r in runs]}


def _physics_floor(steps: int, autopilot: str) -> float:
    """CPU seconds of ``steps`` airborne ``VehicleModel.step`` calls (``pvtol bench vehicle``'s measurement)."""
    from tools.bench.vehicle import _bench_physics

    return _bench_physics(min(steps, 50_000), 100, autopilot)["vehicle_step"]["median_us"] * 1e-6 * steps


def _mavlink_floor(messages: int) -> float:
    """CPU seconds to pack and decode ``messages`` ATTITUDE frames with pymavlink (the flight's own count)."""
    from interfaces.mavlink import mavlink

    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    dec = mavlink.MAVLink(None)
    msg = enc.attitude_encode(1000, 0.01, 0.02, 0.03, 0.1, 0.2, 0.3)
    t0 = time.process_time()
    for _ in range(messages):
        dec.decode(bytearray(msg.pack(enc)))
    return time.process_time() - t0


def run(args) -> dict:
    load0 = os.getloadavg()[0]
    mem = _median([_fly(args, "memory") for _ in range(max(1, args.runs))])
    steps = round(mem["sim_s"] * 1000)
    physics = _physics_floor(steps, args.autopilot)
    mavlink = _mavlink_floor(int(mem["messages"]))
    out = {"mission": args.mission, "controller": args.controller, "autopilot": args.autopilot, "memory": mem,
           "floors": {"physics_cpu_s": physics, "mavlink_cpu_s": mavlink,
                      "x_cpu_bound": mem["sim_s"] / (physics + mavlink)},
           "target_x": 100.0, "load_average": [load0, os.getloadavg()[0]], "cpus": os.cpu_count()}
    if args.udp:
        out["udp"] = _median([_fly(args, "udp") for _ in range(max(1, args.runs))])
    return out


def format_table(r: dict) -> str:
    m = r["memory"]
    f = r["floors"]
    lines = [f"in-memory flight: {r['controller']} on {r['autopilot']}, {r['mission']} mission, {r['cpus']} CPUs, "
             f"load average {r['load_average'][0]:.1f} -> {r['load_average'][1]:.1f}", "",
             "| flight | outcome | sim [s] | wall [s] | CPU [s] | sim s / CPU s | sim s / wall s |",
             "|---|---|---:|---:|---:|---:|---:|",
             f"| memory | {','.join(m['outcomes'])} | {m['sim_s']:.1f} | {m['wall_s']:.2f} | {m['cpu_s']:.2f} | "
             f"{m['x_cpu']:.1f} | {m['x_wall']:.1f} |"]
    if "udp" in r:
        u = r["udp"]
        lines.append(f"| udp + zenoh (both processes) | {','.join(u['outcomes'])} | {u['sim_s']:.1f} | "
                     f"{u['wall_s']:.2f} | {u['cpu_s']:.2f} | {u['x_cpu']:.1f} | {u['x_wall']:.1f} |")
    lines += ["", f"floors on the flight's own counts ({m['sim_s'] * 1000:.0f} physics steps, {m['messages']:.0f} "
              f"MAVLink messages): physics {f['physics_cpu_s']:.2f} s + pymavlink pack/decode "
              f"{f['mavlink_cpu_s']:.2f} s of CPU -> at most {f['x_cpu_bound']:.0f}x real time on one core with "
              f"these two alone (target {r['target_x']:.0f}x)"]
    return "\n".join(lines)
