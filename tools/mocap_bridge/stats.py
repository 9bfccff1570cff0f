"""Per-body counters and the status line: rate, tracked share, latency percentiles over the last interval.

Latency is what the bridge can know: capture -> publish (``t_publish_ns - t_capture_ns``: with ``--stamp latency``
that is Motive's own latency plus the bridge's processing) and, separately, the mocap system's own figure.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from interfaces.pose_wire import PoseSample


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


@dataclass
class BodyStats:
    published: int = 0
    tracked: int = 0
    untracked: int = 0
    lost: int = 0
    """Frame numbers skipped (frames lost on the way, or not streamed)."""
    late: int = 0
    duplicates: int = 0
    restarts: int = 0
    _win_n: int = 0
    _win_tracked: int = 0
    _win_latency_ms: list[float] = field(default_factory=list)
    _win_mocap_ms: list[float] = field(default_factory=list)
    _all_latency_ms: list[float] = field(default_factory=list)

    def record(self, sample: PoseSample, mocap_latency_s: float | None) -> None:
        self.published += 1
        self._win_n += 1
        if sample.tracked:
            self.tracked += 1
            self._win_tracked += 1
        else:
            self.untracked += 1
        lat = (sample.t_publish_ns - sample.t_capture_ns) * 1e-6
        self._win_latency_ms.append(lat)
        if len(self._all_latency_ms) < 100_000:
            self._all_latency_ms.append(lat)
        if mocap_latency_s is not None:
            self._win_mocap_ms.append(mocap_latency_s * 1e3)

    def window(self, interval_s: float) -> dict:
        """Rate and latencies since the last call (then the window starts again)."""
        out = {
            "rate_hz": self._win_n / interval_s if interval_s > 0 else None,
            "tracked_pct": 100.0 * self._win_tracked / self._win_n if self._win_n else None,
            "latency_ms_p50": _pct(self._win_latency_ms, 50),
            "latency_ms_p99": _pct(self._win_latency_ms, 99),
            "mocap_latency_ms_p50": _pct(self._win_mocap_ms, 50),
        }
        self._win_n = self._win_tracked = 0
        self._win_latency_ms, self._win_mocap_ms = [], []
        return out

    def as_dict(self) -> dict:
        return {
            "published": self.published, "tracked": self.tracked, "untracked": self.untracked, "lost": self.lost,
            "late": self.late, "duplicates": self.duplicates, "restarts": self.restarts,
            "latency_ms_p50": _pct(self._all_latency_ms, 50), "latency_ms_p99": _pct(self._all_latency_ms, 99),
        }


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def status_line(what: str, windows: dict[str, dict], totals: dict[str, BodyStats], decode_errors: int,
                silent_s: float | None, reconnects: bool = True) -> str:
    """``natnet (Motive 3.1.0.0, NatNet 4.1, unicast): quad 120.0 Hz 100% tracked, latency 4.1/4.9 ms p50/p99
    (mocap 3.9 ms); lost 0 late 0 restarts 0 decode errors 0``."""
    parts = []
    for name, w in windows.items():
        t = totals[name]
        rate = "-" if w["rate_hz"] is None else f"{w['rate_hz']:.1f}"
        tracked = "-" if w["tracked_pct"] is None else f"{w['tracked_pct']:.0f}"
        parts.append(f"{name} {rate} Hz {tracked}% tracked, latency {_ms(w['latency_ms_p50'])}/"
                     f"{_ms(w['latency_ms_p99'])} ms p50/p99 (mocap {_ms(w['mocap_latency_ms_p50'])} ms); "
                     f"lost {t.lost} late {t.late} restarts {t.restarts}")
    body = " | ".join(parts) if parts else "no bodies yet"
    then = "reconnecting" if reconnects else "ending at the time-out (this source cannot reconnect)"
    gap = f" | no frames for {silent_s:.1f} s, {then}" if silent_s is not None else ""
    return f"{what}: {body} | decode errors {decode_errors}{gap}"
