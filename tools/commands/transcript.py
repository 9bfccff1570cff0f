"""``pvtol transcript``: play the MAVLink conformance script against a vehicle, save or compare the transcript."""

from __future__ import annotations

import argparse
import json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "transcript", help="record how a vehicle answers a scripted MAVLink sequence (real SITL vs pvtol vehicle)",
        description="Sends the scripted requests of tools/transcript.py (streams, parameters, modes, arming) with a "
                    "plain pymavlink client and prints the normalised answers as JSON; --out saves them, --compare "
                    "lists the differences from a saved transcript. Arms the vehicle on the ground: never point it at "
                    "a vehicle with propellers on.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--mavlink", metavar="CONNSTR", help="e.g. udpin:0.0.0.0:14540")
    src.add_argument("--sitl", choices=("ardupilot", "px4"),
                     help="start that SITL with scripts/sitl/ (binaries: PVTOL_ARDUCOPTER / PVTOL_PX4) and probe it")
    p.add_argument("--out", metavar="FILE.json", help="save the transcript")
    p.add_argument("--compare", metavar="REF.json", help="print the differences from a saved transcript")
    p.add_argument("--prearm-timeout", type=float, default=60.0, metavar="S", help="wait for pre-arm checks")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tools.transcript import compare, record, save

    if args.sitl:
        import tempfile

        from tools.sitl import running_sitl

        with tempfile.TemporaryDirectory(prefix="pvtol-transcript-") as tmp, running_sitl(args.sitl, tmp) as conn:
            transcript = record(conn, prearm_timeout_s=args.prearm_timeout)
        transcript["connstr"] = f"{args.sitl} SITL (scripts/sitl/), {conn}"
    else:
        transcript = record(args.mavlink, prearm_timeout_s=args.prearm_timeout)
    if args.out:
        save(transcript, args.out)
    if args.compare:
        diffs = compare(json.loads(Path(args.compare).read_text()), transcript)
        for line in diffs:
            print(line)
        return 1 if diffs else 0
    print(json.dumps(transcript, indent=1))
    return 0
