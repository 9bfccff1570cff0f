"""MAVSDK-Python's own example files, run literally (tests/clients/mavsdk_python_examples/) on pip ``mavsdk-grpc``.

Each example runs as a process of its own (``grpc_example_runner.py``) with the real ``mavsdk_server`` the wheel
ships, started by the example's own ``System.connect()``. The one change to its text is the connection URL,
``"udpin://0.0.0.0:14540"`` -> ``"udpin://127.0.0.1:<the test's port>"`` (as ``sed
's#udpin://0.0.0.0:14540#udpin://127.0.0.1:PORT#'`` would); the runner checks the rest against the upstream git
blob id in the file's header. What a test sees is what a user sees: the exit code and the printed lines.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from tests.conftest import free_tcp_port

__all__ = ["EXAMPLES_DIR", "ExampleProcess", "VehicleProcess", "mavsdk_server_missing"]

HERE = Path(__file__).resolve().parent
EXAMPLES_DIR = HERE / "mavsdk_python_examples"
RUNNER = HERE / "grpc_example_runner.py"
_SERVER_LOG = re.compile(r"^(INFO|WARNING|ERROR|DEBUG):mavsdk_server:|\(\w+\.(cpp|hpp|h):\d+\)$")


def mavsdk_server_missing() -> str | None:
    """Why the literal examples cannot run here (``None``: they can): no ``mavsdk-grpc`` or no server binary."""
    try:
        import mavsdk_grpc.bin as bin_pkg
    except ImportError:
        return "pip mavsdk-grpc is not installed (the test extra has it: bash scripts/bootstrap.sh)"
    server = Path(bin_pkg.__file__).parent / "mavsdk_server"
    if not os.access(server, os.X_OK):
        return f"mavsdk-grpc ships no runnable mavsdk_server for this platform ({server})"
    return None


class ExampleProcess:
    """One example running against ``url``; its stdout+stderr lines are collected as they come."""

    def __init__(self, name: str, url: str) -> None:
        self.name = name
        self.lines: list[str] = []
        self._cv = threading.Condition()
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(HERE.parents[1])}
        self.proc = subprocess.Popen(
            [sys.executable, str(RUNNER), str(EXAMPLES_DIR / f"{name}.py"), url, str(free_tcp_port())],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, env=env,
            start_new_session=True,  # its mavsdk_server too: one process group to end
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()

    def wait_for(self, text: str, timeout_s: float) -> bool:
        """Whether a line containing ``text`` was printed within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while not any(text in line for line in self.lines):
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    return False
                self._cv.wait(min(left, 0.2))
        return True

    def wait(self, timeout_s: float) -> int:
        """The exit code; the example is ended (SIGKILL of its group) if it has not ended by ``timeout_s``."""
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.close()
            raise AssertionError(f"{self.name} still running after {timeout_s} s; printed: {self.lines}") from None
        finally:
            self._reader.join(2.0)

    def interrupt(self, timeout_s: float = 10.0) -> int:
        """Ctrl-C, as a user ends the examples that run forever; returns the exit code."""
        os.killpg(self.proc.pid, signal.SIGINT)
        return self.wait(timeout_s)

    def close(self) -> None:
        """End the example's process group (its mavsdk_server too, should the example have ended without it)."""
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(5.0)

    def printed(self) -> list[str]:
        with self._cv:
            return list(self.lines)

    def example_lines(self) -> list[str]:
        """What the example printed itself: without mavsdk_server's log lines (relayed through Python logging, as
        "INFO:mavsdk_server:..." where the example configured logging, else bare; each ends "(file.cpp:N)")."""
        return [line for line in self.printed() if not _SERVER_LOG.search(line)]


class VehicleProcess:
    """``pvtol vehicle`` as a user starts it (``--config FILE.toml``, ``--json``), sending MAVLink to ``port``."""

    def __init__(self, port: int, config: Path, autopilot: str = "px4") -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", "vehicle", "--autopilot", autopilot, "--mavlink",
             f"udpout:127.0.0.1:{port}", "--udp-local-port", "0", "--no-mocap", "--config", str(config), "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
            cwd=str(HERE.parents[1]),
        )

    def stop(self, timeout_s: float = 15.0) -> tuple[dict, list[str]]:
        """SIGINT, as a user ends it: (its statistics JSON, its log lines)."""
        self.proc.send_signal(signal.SIGINT)
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
            raise AssertionError(f"pvtol vehicle did not end on SIGINT; log: {err}") from None
        assert self.proc.returncode == 0, err
        return json.loads(out), err.splitlines()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
