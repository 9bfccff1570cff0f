"""MAVProxy (pip ``MAVProxy``) as a ground-station process: commands on its stdin, its console lines read back.

``MavproxyProcess(master)`` starts ``mavproxy.py --master=<master>`` with its default modules (wp, rally, fence,
ftp, param, arm, mode, cmdlong, ...) and a private state directory; ``send(cmd)`` types a command; ``expect(regex)``
waits for a console line matching it and returns the match. Always closed (``with``): SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

__all__ = ["MavproxyProcess"]


def _mavproxy() -> list[str]:
    exe = Path(sys.executable).with_name("mavproxy.py")
    if exe.exists():
        return [sys.executable, str(exe)]
    found = shutil.which("mavproxy.py")
    if found is None:
        raise FileNotFoundError("mavproxy.py not found (pip install MAVProxy)")
    return [sys.executable, found]


class MavproxyProcess:
    def __init__(self, master: str) -> None:
        self._dir = tempfile.TemporaryDirectory(prefix="pvtol-mavproxy-")
        env = dict(os.environ, HOME=self._dir.name, MAVLINK20="1", PYTHONUNBUFFERED="1")
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(
            [*_mavproxy(), f"--master={master}", f"--state-basedir={self._dir.name}", "--nowait"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
            cwd=self._dir.name, env=env,
        )
        self.lines: list[tuple[float, str]] = []
        self._q: queue.Queue[tuple[float, str]] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            item = (time.monotonic(), line.rstrip("\n"))
            self.lines.append(item)
            self._q.put(item)

    def send(self, cmd: str) -> None:
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 10.0) -> tuple[float, re.Match]:
        """(monotonic time of the line, match) of the first new console line matching ``pattern``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                tail = "\n".join(text for _t, text in self.lines[-25:])
                raise AssertionError(f"MAVProxy printed no line matching {pattern!r} in {timeout_s} s; last:\n{tail}")
            try:
                t, line = self._q.get(timeout=min(left, 0.2))
            except queue.Empty:
                continue
            m = rx.search(line)
            if m:
                return t, m

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._dir.cleanup()

    def __enter__(self) -> MavproxyProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
