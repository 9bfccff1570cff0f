"""``pvtol faults``: a fault campaign (every law x a fault matrix, lockstep) or a seeded Monte Carlo of random faults.

Argument parsing and printing only: the work is :mod:`tools.faults`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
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
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="Dask LocalCluster worker processes (default: the core count)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run on this Dask scheduler's workers (started with dask-worker) instead of a LocalCluster")
    p.add_argument("--inline", action="store_true", help="fly in this process, one at a time, without Dask")
    p.add_argument("--transport", choices=("memory", "udp"), default="memory",
                   help="memory (default: the same flight with both wires in memory, bit for bit) or udp (real "
                   "UDP + Zenoh on loopback, the vehicle in its own process)")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4", help="vehicle flavour (default px4)")
    p.add_argument("--paper-exact", action="store_true",
                   help="the laws as published, as pvtol fly --paper-exact ([assist] enabled = false)")
    p.add_argument("--results", default=None, metavar="FILE.jsonl",
                   help="results file, one row per flight as it ends; a re-run with the same arguments resumes from it "
                   "(default: OUT/campaign-<key of the arguments>.jsonl)")
    p.add_argument("--replay-draw", type=int, default=None, metavar="K",
                   help="fly draw K alone (every selected law), here, and compare with the campaign's rows if any")
    p.add_argument("--config", default=None, metavar="FILE.toml",
                   help="offboard configuration every flight starts from (as pvtol fly --config), e.g. "
                   "[thrust] estimate_hover = true")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--report", default=None, metavar="FILE.jsonl",
                   help="fly nothing: print a results file's tables (success with Wilson intervals, McNemar between "
                   "laws on the same draws, failure modes, success against each error)")
    p.add_argument("--figure", default=None, metavar="FILE.png", help="with --report: also write its figure")
    p.add_argument("--out", default="out/faults", help="directory for the flight logs and results (default out/faults)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from tools import faults as F
    from tools.campaign import Campaign, run_campaign

    if args.list:
        for f in F.fault_matrix():
            print(f.name)
        return 0
    if args.report:
        return _report(args)
    laws = F.parse_laws(args.controller)
    faults = tuple(f.name for f in F.parse_faults(args.faults)) if args.faults else ()
    if args.monte_carlo and args.faults:
        raise ValueError("--faults selects matrix cells; it does not apply with --monte-carlo")
    if args.scheduler and (args.workers or args.inline):
        raise ValueError("--scheduler runs on that cluster's workers: --workers and --inline do not apply")
    campaign = Campaign(tuple(laws), kind="monte_carlo" if args.monte_carlo else "matrix", n=args.monte_carlo or 0,
                        seed=args.seed, faults=faults, quick=args.quick, transport=args.transport,
                        autopilot=args.autopilot, paper_exact=args.paper_exact, config=args.config)
    if args.config:
        campaign.base_config()  # a bad file: one clear line now, not one error row per flight
    if args.replay_draw is not None:
        return _replay(campaign, args)
    with _interrupted_by_signals():
        run = run_campaign(campaign, out_dir=Path(args.out), results_path=args.results, workers=args.workers,
                           scheduler=args.scheduler, inline=args.inline, progress=not args.no_progress)
    results = run.rows
    doc: dict = {"mission": "quick" if args.quick else "paper", "seed": args.seed, "laws": laws,
                 "rows": [F.row(r) for r in results], "flights": results,
                 "campaign": {"results": str(run.results_path), "transport": args.transport,
                              "autopilot": args.autopilot, "paper_exact": args.paper_exact, "flown": run.flown,
                              "resumed": run.resumed, "workers": run.workers, "wall_s": run.wall_s,
                              "flights_per_s": run.flown / run.wall_s if run.wall_s > 0 else None}}
    if args.monte_carlo:
        doc["monte_carlo"] = {"n": args.monte_carlo, "success": F.success_rates(results)}
    _print(doc, args)
    print(f"{len(results)} flights ({run.flown} flown, {run.resumed} from {run.results_path}) in {run.wall_s:.0f} s "
          f"on {run.workers} worker(s)", file=sys.stderr)
    errors = [r for r in results if r.get("outcome") == "error"]
    return 1 if errors else 0


def _print(doc: dict, args: argparse.Namespace) -> None:
    from tools import faults as F

    if args.json:
        print(json.dumps(doc, indent=2, default=str))
        return
    print(F.markdown_table(doc["flights"]))
    if "monte_carlo" in doc:
        print()
        print("| law | completed | n | rate | 95 % CI |")
        print("|---|---:|---:|---:|---|")
        for law, s in doc["monte_carlo"]["success"].items():
            print(f"| {law} | {s['successes']} | {s['n']} | {s['rate']:.2f} | "
                  f"[{s['ci95'][0]:.2f}, {s['ci95'][1]:.2f}] |")


def _replay(campaign, args: argparse.Namespace) -> int:
    """``--replay-draw K``: draw K of the campaign, every law, flown here; compared with its rows in the campaign's
    results file when there are any (a draw is a function of the seed alone, so they must agree)."""
    from tools import faults as F
    from tools.campaign import fly_task
    from tools.campaign_results import ResultsFile

    tasks = [t for t in campaign.tasks() if t["draw"] == args.replay_draw]
    if not tasks:
        raise ValueError(f"--replay-draw {args.replay_draw}: the campaign has draws 0..{len(campaign.draws()) - 1}")
    path = Path(args.results) if args.results else campaign.default_results(args.out)
    known = {}
    if path.exists():
        with ResultsFile(path, campaign.spec()) as results:
            known = results.rows
    out = Path(args.out) / f"replay-draw-{args.replay_draw}"
    rows = [fly_task(t, campaign, str(out)) for t in tasks]
    for r in rows:
        old = known.get(r["id"])
        r["campaign_row"] = None if old is None else ("same" if (old["outcome"], old["metrics"]) == (
            r["outcome"], r["metrics"]) else "differs")
    doc = {"mission": "quick" if args.quick else "paper", "seed": args.seed, "laws": list(campaign.laws),
           "draw": args.replay_draw, "fault": tasks[0]["fault"].name, "rows": [F.row(r) for r in rows],
           "flights": rows}
    _print(doc, args)
    for r in rows:
        if r["campaign_row"] is not None:
            print(f"draw {args.replay_draw} {r['law']}: {r['campaign_row']} as in {path}", file=sys.stderr)
    return 1 if any(r["campaign_row"] == "differs" or r["outcome"] == "error" for r in rows) else 0


def _report(args: argparse.Namespace) -> int:
    from tools.campaign_report import complete_draws, markdown, read_rows

    spec, rows = read_rows(args.report)
    paired = complete_draws(rows)
    if not paired:
        raise ValueError(f"{args.report}: no draw flown by every law yet")
    if args.json:
        from tools.campaign_stats import failure_modes, paired_table, success_table

        print(json.dumps({"campaign": spec, "draws": len({r["draw"] for r in paired}), "success": success_table(paired),
                          "paired": paired_table(paired), "failures": failure_modes(paired)}, indent=2, default=str))
    else:
        print(f"{len({r['draw'] for r in paired})} draws flown by every law ({', '.join(spec['laws'])}), "
              f"{'paper-exact' if spec.get('paper_exact') else 'default pvtol fly configuration'}, "
              f"{'quick' if spec.get('quick') else 'paper'} mission, {spec.get('autopilot')}\n")
        print(markdown(paired))
    if args.figure:
        from tools.plots import write_campaign_figure

        title = (f"Monte Carlo, {'paper-exact laws' if spec.get('paper_exact') else 'default pvtol fly'}: "
                 f"{len({r['draw'] for r in paired})} paired draws (seed {spec.get('seed')})")
        write_campaign_figure(paired, args.figure, title)
    return 0


@contextlib.contextmanager
def _interrupted_by_signals():
    """SIGINT and SIGTERM end a campaign as Ctrl-C does (KeyboardInterrupt: the cluster is shut down, every row
    written so far stays in the results file, the CLI exits 130), even where the shell started it with SIGINT
    ignored (a background job)."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
