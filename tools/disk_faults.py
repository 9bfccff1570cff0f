"""Disk faults for the flight log, for tests and ``pvtol bench log``: a slow disk and a disk that fills up.

The flight log opens its file with the builtin ``open`` (``offboard/flight_log.py``); :func:`log_file_fault`
shadows that name in the module for the duration, so the real writer, the real MCAP encoder and the real loop run
unchanged on top of a file object whose ``write``/``flush`` stall or fail. A stall is a ``time.sleep``, which
releases the GIL exactly as a ``write(2)`` blocked in the kernel does.
"""

from __future__ import annotations

import builtins
import contextlib
import errno
import threading
import time
from collections.abc import Callable, Iterator
from unittest import mock


class FaultyFile:
    """Delegates to a real binary file; ``write``/``flush`` first call ``before(kind, nbytes)``."""

    def __init__(self, raw, before: Callable[[str, int], None]) -> None:
        self._raw = raw
        self._before = before

    def write(self, data) -> int:
        self._before("write", len(data))
        return self._raw.write(data)

    def flush(self) -> None:
        self._before("flush", 0)
        self._raw.flush()

    def __getattr__(self, name):
        return getattr(self._raw, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._raw.close()


class SlowDisk:
    """Every ``flush`` stalls ``flush_s`` and every ``write`` ``write_s``; every ``stall_every``-th flush stalls
    ``stall_s`` instead (a disk that sometimes hangs for a long time, e.g. an SD card's garbage collection)."""

    def __init__(self, write_s: float = 0.0, flush_s: float = 0.02, stall_every: int = 20, stall_s: float = 0.5):
        self.write_s, self.flush_s, self.stall_every, self.stall_s = write_s, flush_s, stall_every, stall_s
        self.flushes = 0
        self.stalled_s = 0.0
        self._lock = threading.Lock()

    def __call__(self, kind: str, nbytes: int) -> None:
        if kind == "write":
            delay = self.write_s
        else:
            with self._lock:
                self.flushes += 1
                n = self.flushes
            delay = self.stall_s if self.stall_every and n % self.stall_every == 0 else self.flush_s
        if delay > 0:
            time.sleep(delay)
            with self._lock:
                self.stalled_s += delay


class FullDisk:
    """Raises ``ENOSPC`` once ``capacity`` bytes have been written (what a full file system does)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.written = 0

    def __call__(self, kind: str, nbytes: int) -> None:
        if kind == "write":
            if self.written + nbytes > self.capacity:
                raise OSError(errno.ENOSPC, "No space left on device")
            self.written += nbytes


@contextlib.contextmanager
def log_file_fault(before: Callable[[str, int], None], *, after_open: bool = True) -> Iterator[None]:
    """Within the block, flight logs are written through :class:`FaultyFile` with ``before``.

    ``after_open``: the fault starts once ``FlightLogWriter.open`` has returned (its pre-flight checks pass, as
    they would on a disk that degrades in flight); ``False`` applies it from the first byte.
    """
    import offboard.flight_log as fl

    armed = threading.Event()
    if not after_open:
        armed.set()

    def gated(kind: str, nbytes: int) -> None:
        if armed.is_set():
            before(kind, nbytes)

    def faulty_open(file, mode="r", *args, **kwargs):
        raw = builtins.open(file, mode, *args, **kwargs)  # noqa: SIM115 - the writer owns and closes it
        return FaultyFile(raw, gated) if "w" in mode else raw

    real_open_cls = fl.FlightLogWriter.open.__func__

    def open_then_arm(cls, *args, **kwargs):
        writer = real_open_cls(cls, *args, **kwargs)
        armed.set()
        return writer

    with mock.patch.object(fl, "open", faulty_open, create=True), \
            mock.patch.object(fl.FlightLogWriter, "open", classmethod(open_then_arm)):
        yield
