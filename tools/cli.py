"""The ``pvtol`` command line: argument parsing only.

Each subcommand lives in ``tools/commands/<name>.py`` and exposes
``add_parser(subparsers)`` which registers its arguments and sets ``func`` (a
callable taking the parsed namespace and returning an exit code). The work
itself is a plain importable function in the packages.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Order shown in --help.
SUBCOMMANDS = (
    "sim",
    "bench",
    "vehicle",
    "mocap_from_mavlink",
    "mocap_bridge",
    "natnet_server",
    "qtm_server",
    "fly",
    "demo",
    "record",
    "import_log",
    "replay",
    "report",
    "faults",
    "sitl",
    "transcript",
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole parser, or (``command``) one with just that subcommand when its module is named after it: each
    module imports what its command needs (``report`` matplotlib, ``sim`` the scenario), and a process that runs
    ``pvtol vehicle`` (every simulated flight starts one) should not pay for the others' imports."""
    parser = argparse.ArgumentParser(
        prog="pvtol",
        description="PVTOL offboard flight control: control laws, simulated vehicle, MAVLink/Zenoh runtime, log tools.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    names = SUBCOMMANDS
    if command is not None and command.replace("-", "_") in SUBCOMMANDS:
        names = (command.replace("-", "_"),)
    for name in names:
        try:
            module = importlib.import_module(f"tools.commands.{name}")
        except ModuleNotFoundError as exc:
            # A subcommand not built yet is simply absent; any other missing module is a real error.
            if exc.name == f"tools.commands.{name}":
                continue
            raise
        module.add_parser(subparsers)
    if command is not None and command not in subparsers.choices:
        return build_parser()  # the command's module is named otherwise: the whole parser finds it (or says no)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv and not argv[0].startswith("-") else None)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, OSError) as exc:
        # Configuration and I/O errors are the user's to fix: one clear line, no traceback.
        text = str(exc)
        if isinstance(exc, OSError) and exc.strerror and exc.filename and str(exc.filename) in exc.strerror:
            text = f"[Errno {exc.errno}] {exc.strerror}"  # our messages already name the file: do not repeat it
        print(f"pvtol {args.command}: error: {text}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
