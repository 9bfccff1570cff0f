"""The ``--foxglove [PORT]`` option of ``pvtol fly`` / ``vehicle`` / ``replay`` (``tools.foxglove_live``).

Light on purpose: every command's parser is built at start-up, and ``foxglove`` is imported only when the option
is used.
"""

from __future__ import annotations

import sys

DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port."""


def add_foxglove_argument(parser, what: str) -> None:
    """Add ``--foxglove [PORT]`` (``what``: what the command serves, for the help)."""
    parser.add_argument("--foxglove", type=int, nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
                        help=f"serve {what} live to Foxglove (ws://127.0.0.1:PORT, default {DEFAULT_PORT}, "
                             "0 = any free port) with a 3D scene; off by default")


def open_live_view(port: int, **kwargs):
    """A ``LiveView`` on ``port``, its address on stderr; ``ValueError`` (one line) when the server cannot start."""
    from tools.foxglove_live import LiveView

    try:
        live = LiveView(port, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the server's own error types (port in use, ...)
        raise ValueError(f"--foxglove {port}: {exc}") from None
    print(f"foxglove: ws://127.0.0.1:{live.port}", file=sys.stderr)
    return live
