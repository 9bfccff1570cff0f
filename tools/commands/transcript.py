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
    p.add_argument("--mavlink", required=True, metavar="CONNSTR", help="e.g. udpin:0.0.0.0:14540")
    p.add_argument("--out", metavar="FILE.json", help="save the transcript")
    p.add_argument("--compare", metavar="REF.json", help="print the differences from a saved transcript")
    p.add_argument("--prearm-timeout", type=float, default=60.0, metavar="S", help="wait for pre-arm checks")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tools.transcript import compare, record, save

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
