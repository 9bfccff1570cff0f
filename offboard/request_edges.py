"""Abort and stop requests as the loop sees them: each request once (``RequestEdges``)."""

from __future__ import annotations

from collections.abc import Callable


class RequestEdges:
    """New requests since the last call of a request flag: the CLI's flags count requests (``count``), so the state
    machine acts on each one once (a second Ctrl-C escalates); a plain boolean callable gives one request per rising
    edge."""

    def __init__(self, flag: Callable[[], bool]) -> None:
        self.flag = flag
        self._prev = False
        self._count = 0

    def __call__(self) -> bool:
        count = getattr(self.flag, "count", None)
        if count is None:
            now = bool(self.flag())
            edge = now and not self._prev
            self._prev = now
            return edge
        edge = count > self._count
        self._count = count
        return edge
