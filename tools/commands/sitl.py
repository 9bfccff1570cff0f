"""``pvtol sitl``: fly laws against a real autopilot's SITL (``tools.sitl``) and print the results table."""

from __future__ import annotations

import argparse
import json
import sys

LAWS = ("lb", "nlb", "ns", "hsc")
AUTOPILOTS = ("ardupilot", "px4")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sitl", help="fly the paper mission against ArduCopter / PX4 SITL (binaries from the environment)",
        description="Starts the SITL with scripts/sitl/ (PVTOL_ARDUCOPTER + PVTOL_ARDUCOPTER_DEFAULTS, PVTOL_PX4 + "
                    "PVTOL_PX4_ETC), republishes its ground truth as mocap, flies `pvtol fly` in real time and "
                    "prints one row per flight. One SITL at a time.")
    p.add_argument("--autopilot", choices=(*AUTOPILOTS, "all"), default="all")
    p.add_argument("--controller", choices=(*LAWS, "all"), default="all")
    p.add_argument("--out", default="out/sitl", help="one folder per flight: SITL, mocap and fly logs, flight.mcap")
    p.add_argument("--json", action="store_true", help="print the summaries as one JSON list")
    p.add_argument("fly_args", nargs=argparse.REMAINDER, help="after --: extra `pvtol fly` arguments")
    p.set_defaults(func=handler)


def row(s: dict) -> str:
    m = s.get("metrics") or {}
    settle = ", ".join("-" if v is None else f"{v:.1f}" for v in m.get("settling_time_s") or [])
    iae = (m.get("x") or {}).get("iae")
    z = m.get("max_abs_z_error_m")
    th = m.get("peak_abs_theta_rad")
    return (f"{s['controller']:<4} {s['autopilot']:<9} {s['outcome']:<14} {str(s.get('landing')):<15} "
            f"{'-' if iae is None else f'{iae:7.2f}':>7} {'-' if z is None else f'{z:6.3f}':>6} "
            f"{'-' if th is None else f'{th * 57.29578:5.1f}':>5}  {settle}")


def handler(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tools.sitl import SitlBinaries, fly_sitl

    binaries = SitlBinaries.from_env()
    aps = AUTOPILOTS if args.autopilot == "all" else (args.autopilot,)
    laws = LAWS if args.controller == "all" else (args.controller,)
    for ap in aps:
        if (why := binaries.missing(ap)) is not None:
            raise ValueError(f"no {ap} SITL: {why}")
    extra = tuple(a for a in args.fly_args if a != "--")
    results = []
    if not args.json:
        print("law  autopilot outcome        landing          IAE x  max|ez| pitch  settling [s]")
    for ap in aps:
        for law in laws:
            try:
                s = fly_sitl(ap, law, work_dir=Path(args.out) / f"{ap}-{law}", binaries=binaries, fly_args=extra)
            except RuntimeError as exc:
                s = {"controller": law, "autopilot": ap, "outcome": f"error: {exc}"}
            s.setdefault("controller", law)
            results.append(s)
            if not args.json:
                print(row(s) if "metrics" in s else f"{law:<4} {ap:<9} {s['outcome']}", flush=True)
    if args.json:
        json.dump(results, sys.stdout, indent=2)
        print()
    return 0 if all(r.get("outcome") == "completed" for r in results) else 1
