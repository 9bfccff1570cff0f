"""What a running in-process vehicle does while a client flies it: its true altitude and its mode transitions."""

from __future__ import annotations

import threading

__all__ = ["Altitudes"]


class Altitudes:
    """Samples the true altitude of a running vehicle (in-process observer, 50 Hz)."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.z: list[float] = []
        self.modes: list[str] = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self._sample()

    def _sample(self) -> None:
        self.z.append(self.v.truth()[1][2])
        mode = self.v.autopilot.mode.key
        if not self.modes or self.modes[-1] != mode:
            self.modes.append(mode)

    def close(self) -> None:
        self._stop.set()
        self._t.join(1.0)
        self._sample()  # the state the flow left (its last command was acknowledged)
