"""``pvtol faults``: a fault campaign (every law x a fault matrix, lockstep) or a seeded Monte Carlo of random faults.

Argument parsing and printing only: the work is :mod:`tools.faults`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "faults",
        help="fly every law against a matrix of faults (lockstep) and print outcomes and metrics",
        description="Fault campaign on the simulated vehicle: MAVLink loss, latency, jitter, duplication and "
        "reordering through a UDP relay; mocap latency, rate, dropouts, occlusion bursts, frozen pose and pose jumps; "
        "hover-thrust, mass and inertia mismatch, eps, a weak motor; an autopilot reboot mid-flight. Progress on "
        "stderr; table (or --json) on stdout.",
    )
    p.add_argument("--controller", default="all", help="all (default) or a comma list of lb,nlb,ns,hsc")
    p.add_argument("--faults", default=None, metavar="NAME,...",
                   help="subset of the matrix by name (default: the whole matrix; see --list)")
    p.add_argument("--list", action="store_true", help="list the fault names and exit")
    p.add_argument("--quick", action="store_true", help="a 20 s two-set-point mission instead of the paper's 60 s")
    p.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    p.add_argument("--monte-carlo", type=_positive_int, default=None, metavar="N",
                   help="instead of the matrix, N random seeded fault combinations per law; success rates with "
                   "95%% Wilson intervals")
    p.add_argument("--seed", type=int, default=0, help="Monte Carlo / relay seed (default 0)")
    p.add_argument("--workers", type=_positive_int, default=2, help="flights at a time (default 2)")
    p.add_argument("--out", default="out/faults", help="directory for the flight logs (default out/faults)")
    p.add_argument("--config", default=None, metavar="FILE.toml",
                   help="offboard configuration every flight starts from (as pvtol fly --config), e.g. "
                   "[thrust] estimate_hover = true")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from tools import faults as F

    if args.list:
        for f in F.fault_matrix():
            print(f.name)
        return 0
    laws = F.parse_laws(args.controller)
    if args.monte_carlo:
        matrix = F.monte_carlo_faults(args.monte_carlo, args.seed)
    else:
        matrix = [F.with_seed(f, args.seed) for f in F.parse_faults(args.faults)]
    out = Path(args.out)
    base = None
    if args.config:
        from offboard.config import load_config

        base = load_config(args.config)
    results = F.run_campaign(laws, matrix, quick=args.quick, out_dir=out, workers=min(args.workers, 2),
                             progress=F.progress_printer(sys.stderr), base=base)
    doc: dict = {"mission": "quick" if args.quick else "paper", "seed": args.seed, "laws": laws,
                 "rows": [F.row(r) for r in results], "flights": results}
    if args.monte_carlo:
        doc["monte_carlo"] = {"n": args.monte_carlo, "success": F.success_rates(results)}
    if args.json:
        print(json.dumps(doc, indent=2, default=str))
    else:
        print(F.markdown_table(results))
        if args.monte_carlo:
            print()
            print("| law | completed | n | rate | 95 % CI |")
            print("|---|---:|---:|---:|---|")
            for law, s in doc["monte_carlo"]["success"].items():
                print(f"| {law} | {s['successes']} | {s['n']} | {s['rate']:.2f} | "
                      f"[{s['ci95'][0]:.2f}, {s['ci95'][1]:.2f}] |")
    errors = [r for r in results if r.get("outcome") == "error"]
    return 1 if errors else 0
