"""``pvtol demo``: start the simulated vehicle, fly the paper mission over loopback MAVLink + Zenoh, print results.

Argument parsing and printing only; the work is :mod:`tools.demo`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from tools.demo import LAWS


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("demo", help="fly the paper mission on the built-in simulated vehicle",
                              description="Starts `pvtol vehicle` (lockstep unless --realtime) and flies the paper "
                                          "mission with `pvtol fly` over loopback UDP MAVLink and Zenoh.")
    p.add_argument("--controller", default="hsc", choices=(*LAWS, "all"), help="law, or all four (default hsc)")
    p.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"), help="vehicle flavour (default px4)")
    p.add_argument("--params", default="sim", help="parameter preset (default sim)")
    p.add_argument("--realtime", action="store_true", help="fly against the wall clock instead of lockstep")
    p.add_argument("--json", action="store_true", help="print exactly one JSON document")
    p.add_argument("--plot", metavar="DIR", help="write the paper's figures (PNG) for the flown mission(s)")
    p.add_argument("--out", metavar="DIR", default="out/demo", help="where flight logs go (default out/demo)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from tools.demo import fly_demo, write_figures

    laws = LAWS if args.controller == "all" else (args.controller,)
    summaries, results = [], {}
    for law in laws:
        if not args.json:
            print(f"flying {law} on the simulated {args.autopilot} vehicle "
                  f"({'real time' if args.realtime else 'lockstep'}) ...", file=sys.stderr, flush=True)
        result, summary = fly_demo(law, autopilot=args.autopilot, params=args.params, lockstep=not args.realtime,
                                   out_dir=args.out)
        summaries.append(summary)
        results[law] = result
    figures = write_figures(results, args.plot) if args.plot else []
    if args.json:
        doc = summaries if args.controller == "all" else summaries[0]
        print(json.dumps(doc, indent=2))
    else:
        print(format_table(summaries))
        for path in figures:
            print(f"figure: {path}")
    return 0 if all(s["outcome"] == "completed" for s in summaries) else 1


def format_table(rows: list[dict]) -> str:
    head = (f"{'law':<4} {'autopilot':<9} {'outcome':<10} | {'IAE x':>7} {'ITAE x':>8} {'IAE z':>7} | "
            f"{'|th|max':>8} {'drop':>8} {'|u2|max':>7} | {'settling [s]':<20} | {'ticks':>6} {'lat p50/p99 ms':>15} "
            f"{'wall s':>6}")
    lines = [head, "-" * len(head)]
    for r in rows:
        m = r["metrics"]
        lat = r["loop"]["latency_ms"]
        lat_s = "-" if lat["p50"] is None else f"{lat['p50']:.1f}/{lat['p99']:.1f}"
        if m is None:
            metrics = f"{'n/a':>7} {'n/a':>8} {'n/a':>7} | {'n/a':>8} {'n/a':>8} {'n/a':>7} | {'':<20}"
        else:
            settle = ", ".join("-" if s is None else f"{s:.2f}" for s in m["settling_time_s"])
            metrics = (f"{m['x']['iae']:7.2f} {m['x']['itae']:8.1f} {m['z']['iae']:7.3f} | "
                       f"{math.degrees(m['peak_abs_theta_rad']):7.2f}d {m['max_altitude_drop_m']:8.2e} "
                       f"{m['peak_abs_u2']:7.3f} | {settle:<20}")
        lines.append(f"{r['controller']:<4} {r['autopilot']:<9} {r['outcome']:<10} | {metrics} | "
                     f"{r['loop']['ticks']:>6} {lat_s:>15} {r['wall_s']:6.1f}")
    wall = sum(r["wall_s"] for r in rows)
    flown = sum(r["flown_s"] for r in rows)
    lines.append(f"wall time {wall:.1f} s for {flown:.1f} s of flight ({flown / wall:.1f}x real time)"
                 + (f", {wall / len(rows):.1f} s per law" if len(rows) > 1 else ""))
    lines.append("Mission metrics as `pvtol sim` computes them (mission time from 0 at the mission start); latency is "
                 "pose capture -> setpoint sent, in sim time under lockstep.")
    return "\n".join(lines)
