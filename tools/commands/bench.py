"""``pvtol bench TARGET``: benchmarks that print numbers (medians and p99, with a same-run baseline)."""

from __future__ import annotations

import argparse
import importlib
import json

TARGETS = ("controllers", "vehicle", "loop", "log", "replay", "fuzz", "memory", "campaign")


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its numbers")
    targets = parser.add_subparsers(dest="target", metavar="TARGET")
    targets.required = True
    for name in TARGETS:
        try:
            module = importlib.import_module(f"tools.bench.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"tools.bench.{name}":
                continue
            raise
        sub = targets.add_parser(name, help=(module.__doc__ or "").strip().splitlines()[0])
        sub.add_argument("--json", action="store_true", help="print one JSON document instead of a table")
        module.add_arguments(sub)
        sub.set_defaults(func=_handler(module))


def _handler(module):
    def handler(args: argparse.Namespace) -> int:
        result = module.run(args)
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            print(module.format_table(result))
        return 0

    return handler
