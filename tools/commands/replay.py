"""``pvtol replay``: publish a mocap log on Zenoh with its original timing (or faster, or as fast as possible);
with ``--offline``, run the estimator and a control law on the log instead, with no vehicle and no network; with
``--lockstep``, publish it on Zenoh to that same controller replay, one sync point per tick.

Argument parsing only: the work is :func:`tools.replay.replay`, :func:`tools.offline_replay.replay_offline` and
:func:`tools.replay_lockstep_run.run_lockstep`.
"""

from __future__ import annotations

import argparse
import math
import sys
from functools import partial
from pathlib import Path

from controllers.registry import LAWS
from interfaces.zenoh_session import DEFAULT_LISTEN
from tools.commands._foxglove import add_foxglove_argument, open_live_view
from tools.commands._progress import run_until_stopped
from tools.commands.record import add_zenoh_arguments, zenoh_endpoints
from tools.replay import DEFAULT_WAIT_SUBSCRIBER_S

LAW_NAMES = tuple(LAWS)


def _speed(text: str) -> float | None:
    if text.strip().lower() == "max":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number or 'max', got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be > 0 or 'max', got {text!r}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be >= 0 s, got {text!r}")
    return value


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "replay",
        help="publish a mocap log on Zenoh with its original timing",
        description="Publish the poses of a mocap log (pvtol record / pvtol import) on mocap/<body>/pose. "
        "Capture times are re-stamped to now keeping the log's spacing; t_publish is the publish time; seq "
        "continues across loops.",
    )
    p.add_argument("log", type=Path, metavar="LOG", help="mocap log (.mcap)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="S|max",
                   help="speed factor (default 1 = original timing) or 'max' (as fast as possible; publishers block "
                   "instead of dropping, so every sample reaches a subscriber that matched before the start: see "
                   "--wait-subscriber)")
    add_zenoh_arguments(p, "listen")
    p.add_argument("--loop", action="store_true", help="start over at the end (until Ctrl-C, or --loops)")
    p.add_argument("--loops", type=int, default=None, metavar="N", help="with --loop: stop after N passes")
    p.add_argument("--start", type=_seconds, default=None, metavar="T", help="window start [s from the log start]")
    p.add_argument("--end", type=_seconds, default=None, metavar="T", help="window end [s from the log start]")
    p.add_argument("--body", action="append", default=None, metavar="OLD=NEW",
                   help="rename a body (repeatable); with --offline / --lockstep: NAME, the mocap body to replay")
    p.add_argument("--wait-subscriber", type=_seconds, default=None, metavar="S",
                   help=f"before the first sample, wait up to S seconds (default {DEFAULT_WAIT_SUBSCRIBER_S:g}) for a "
                   "subscriber to match every body, or one body and no other for 0.5 s; then start, and report "
                   "the wait and any body nobody subscribed to (0 = start at once)")
    p.add_argument("--no-wait-subscriber", action="store_true",
                   help="start at once (samples published before a subscriber matches are lost to it)")
    add_foxglove_argument(p, "the replayed poses (the samples as published, not a Zenoh subscriber of its own, "
                             "so the wait above still waits for yours)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    off = p.add_argument_group(
        "offline controller replay (--offline)",
        "Run the estimator and a law on the log's inputs, tick by tick, and write what the law would have commanded "
        "as a flight log (no vehicle, no Zenoh). A flight log replays its logged ticks, phases and references; a "
        "mocap-only log (pvtol record / import) flies --mission with the attitude from the mocap quaternion. "
        "With --offline or --lockstep, --body NAME picks the mocap body.")
    off.add_argument("--offline", action="store_true", help="offline controller replay instead of publishing")
    off.add_argument("--lockstep", action="store_true",
                     help="publish on Zenoh in lockstep with the offline controller replay as the consumer (same "
                     "options as --offline, plus the Zenoh endpoints and --start/--end): the replay and the "
                     "controller advance together, one sync point per tick, deterministically")
    off.add_argument("--controller", default=None, choices=LAW_NAMES,
                     help="law to run (default: the logged one; hsc for a mocap-only log)")
    off.add_argument("--params", default=None, help="preset of the law (default: the logged one, else sim)")
    off.add_argument("--out", type=Path, default=None, metavar="OUT.mcap",
                     help="output flight log (default: <log stem>-offline-<law>.mcap beside the log; "
                     "-lockstep-<law>.mcap with --lockstep)")
    off.add_argument("--mission", default=None, metavar="SPEC",
                     help="mocap-only logs: reference to fly, 'paper' (default), a t,x,z .csv or a .toml mission")
    off.add_argument("--mission-start", type=_seconds, default=None, metavar="T",
                     help="mocap-only logs: mission time 0 at T seconds after the first pose (default 0)")
    off.add_argument("--rate", type=float, default=None, metavar="HZ",
                     help="mocap-only logs: tick rate (default 250)")
    off.add_argument("--hover-thrust", type=float, default=None, metavar="H",
                     help="mocap-only logs: hover thrust of the thrust map (default 0.5)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    if args.foxglove is not None and (args.offline or args.lockstep):
        raise ValueError("--foxglove serves the published poses: not with --offline or --lockstep (open the output "
                         "flight log in Foxglove)")
    if args.lockstep:
        return lockstep_handler(args)
    if args.offline:
        return offline_handler(args)
    offline_only = [name for name, v in (("--controller", args.controller), ("--params", args.params),
                                         ("--out", args.out), ("--mission", args.mission),
                                         ("--mission-start", args.mission_start), ("--rate", args.rate),
                                         ("--hover-thrust", args.hover_thrust)) if v is not None]
    if offline_only:
        verb = "needs" if len(offline_only) == 1 else "need"
        raise ValueError(f"{', '.join(offline_only)} {verb} --offline or --lockstep (controller replay without "
                         "a vehicle)")
    return publish_handler(args)


def _body_name(args: argparse.Namespace, mode: str) -> str | None:
    if args.body is not None and (len(args.body) != 1 or "=" in args.body[0]):
        raise ValueError(f"with {mode}, --body takes one body name (the mocap body to replay), not OLD=NEW")
    return args.body[0] if args.body else None


def offline_handler(args: argparse.Namespace) -> int:
    from tools.offline_replay import replay_offline

    online = [name for name, used in (
        ("--speed", args.speed != 1.0), ("--loop", args.loop), ("--loops", args.loops is not None),
        ("--wait-subscriber", args.wait_subscriber is not None), ("--no-wait-subscriber", args.no_wait_subscriber),
        ("--zenoh-connect/--zenoh-listen/--zenoh-config",
         bool(args.zenoh_connect or args.zenoh_listen or args.zenoh_config))) if used]
    if online:
        verb = "does" if len(online) == 1 else "do"
        raise ValueError(f"{', '.join(online)} {verb} not apply to --offline (nothing is published)")
    result = replay_offline(
        args.log, args.controller, args.params, args.out,
        mission=args.mission, mission_start_s=args.mission_start or 0.0,
        body=_body_name(args, "--offline"), rate_hz=args.rate, hover_thrust=args.hover_thrust,
        keep_records=False, start_s=args.start, end_s=args.end)
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(result.summary_line())
    return 0


def lockstep_handler(args: argparse.Namespace) -> int:
    from tools.replay_lockstep import LockstepStopped
    from tools.replay_lockstep_run import LockstepConfig, run_lockstep

    if args.offline:
        raise ValueError("--lockstep and --offline exclude each other (--lockstep runs the offline replay as the "
                         "consumer of the published log)")
    timed = [name for name, used in (
        ("--speed", args.speed != 1.0), ("--loop", args.loop), ("--loops", args.loops is not None),
        ("--wait-subscriber", args.wait_subscriber is not None),
        ("--no-wait-subscriber", args.no_wait_subscriber)) if used]
    if timed:
        verb = "does" if len(timed) == 1 else "do"
        raise ValueError(f"{', '.join(timed)} {verb} not apply with --lockstep (the consumer's ticks set the pace, "
                         "one pass)")
    listen, connect = zenoh_endpoints(args, DEFAULT_LISTEN)
    cfg = LockstepConfig(
        log=args.log, controller=args.controller, params=args.params, out=args.out, mission=args.mission,
        mission_start_s=args.mission_start or 0.0, body=_body_name(args, "--lockstep"), rate_hz=args.rate,
        hover_thrust=args.hover_thrust, start_s=args.start, end_s=args.end, listen=listen, connect=connect,
        zenoh_config=args.zenoh_config)
    try:
        result = run_until_stopped(run_lockstep, cfg, quiet=args.quiet)
    except LockstepStopped:
        print("pvtol replay: stopped (no output written)", file=sys.stderr)
        return 130
    for w in result.offline.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(result.summary_line())
    return 0


def publish_handler(args: argparse.Namespace) -> int:
    from tools.importers import parse_renames
    from tools.replay import ReplayConfig, replay

    if args.loops is not None and not args.loop:
        raise ValueError("--loops needs --loop")
    if args.no_wait_subscriber and args.wait_subscriber is not None:
        raise ValueError("--wait-subscriber and --no-wait-subscriber exclude each other")
    wait_s = 0.0 if args.no_wait_subscriber else (
        DEFAULT_WAIT_SUBSCRIBER_S if args.wait_subscriber is None else args.wait_subscriber)
    listen, connect = zenoh_endpoints(args, DEFAULT_LISTEN)
    cfg = ReplayConfig(
        log=args.log,
        speed=args.speed,
        connect=connect,
        listen=listen,
        zenoh_config=args.zenoh_config,
        loop=args.loop,
        loops=args.loops,
        start_s=args.start,
        end_s=args.end,
        rename=parse_renames(args.body),
        wait_subscriber_s=wait_s,
    )
    if args.foxglove is None:
        stats = run_until_stopped(replay, cfg, quiet=args.quiet)
    else:
        live = open_live_view(args.foxglove)
        try:
            stats = run_until_stopped(partial(replay, on_publish=live.pose, on_bodies=live.declare_bodies), cfg,
                                      quiet=args.quiet)
        finally:
            live.close()
    speed = "max" if cfg.speed is None else f"{cfg.speed:g}x"
    line = (f"replayed {stats.published} samples ({stats.untracked} untracked) of {len(stats.per_body)} bodies, "
            f"{stats.loops_done} pass(es), {stats.wall_s:.2f} s wall at {speed}: {stats.rate_hz:.0f} samples/s, "
            f"{stats.realtime_factor:.1f}x real time")
    if stats.lateness_ns:
        t = stats.timing_ms()
        line += f"; timing error p50 {t['p50']:.3f} ms, p99 {t['p99']:.3f} ms, max {t['max']:.3f} ms"
    if stats.log_truncated:
        line += " (log was truncated: replayed what it holds)"
    print(line)
    if stats.wait_timeout_s > 0 and stats.matched:
        print(f"subscriber matched after {stats.waited_s:.2f} s", file=sys.stderr)
    if not stats.matched:
        print(f"warning: no subscriber matched within {stats.wait_timeout_s:g} s: started anyway, so a subscriber "
              "that joined later missed the samples before it matched", file=sys.stderr)
    elif stats.unmatched:
        print(f"warning: no subscriber for {', '.join(stats.unmatched)} when the replay started (waited "
              f"{stats.waited_s:.2f} s)", file=sys.stderr)
    return 0
