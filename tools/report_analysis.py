"""The analysis behind ``pvtol report`` (``tools.report``): one flight log streamed into the numbers the report
prints: the mission's signals and metrics, the loop's timing, the outcome and the events (a ``FlightReport``)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from offboard.flight_log import CONFIG_TOPIC, EVENT_TOPIC, TICK_TOPIC
from offboard.flight_state import flight_outcome
from tools.metrics import scenario_metrics
from tools.offline_replay import iter_log_messages

OVERRUN_PERIOD_FACTOR = 1.5
"""A tick period above this many nominal periods counts as an overrun-like tick."""

_SIGNAL_KEYS = ("x", "xdot", "z", "zdot", "theta", "thetadot")



def _f(v) -> float:
    return math.nan if v is None else float(v)


_LAW_STATES = ("takeoff", "mission", "land")


class _Ticks:
    """What the report needs from the ticks, accumulated one tick at a time (a long log is never held in memory)."""

    def __init__(self) -> None:
        self.n = 0
        self.t: list[float] = []
        self.late: list[float] = []
        self.compute: list[float] = []
        self.latency: list[float] = []
        self.rows: list[tuple] = []
        self.skipped = 0
        self.last_state = None
        self.offline_n = 0
        self.offline_diffs: dict[str, float] = {}

    def add(self, tk: Mapping) -> None:
        self.n += 1
        t = _f(tk.get("t"))
        if math.isfinite(t):
            self.t.append(t)
        self.last_state = tk.get("state", self.last_state)
        timing = tk.get("timing") or {}
        if timing.get("late_ms") is not None:
            self.late.append(float(timing["late_ms"]))
        if timing.get("compute_us") is not None:
            self.compute.append(float(timing["compute_us"]))
        if tk.get("state") in _LAW_STATES and timing.get("latency_ms") is not None:
            self.latency.append(float(timing["latency_ms"]))
        cmd = tk.get("command")
        logged = (tk.get("logged") or {}).get("command")
        if logged and cmd:
            self.offline_n += 1
            for k in ("u1", "u2", "theta_d"):
                x, y = logged.get(k), cmd.get(k)
                if x is not None and y is not None:
                    self.offline_diffs[k] = max(self.offline_diffs.get(k, 0.0), abs(float(x) - float(y)))
        if tk.get("mission"):
            self._mission_row(tk, cmd)

    def _mission_row(self, tk: Mapping, cmd) -> None:
        est, ref = tk.get("estimate"), tk.get("reference")
        if est is None or ref is None or cmd is None or tk.get("t_phase") is None:
            self.skipped += 1
            return
        row = (_f(tk["t_phase"]), *(_f(est.get(k)) for k in _SIGNAL_KEYS), _f(ref.get("x_d")), _f(ref.get("z_d")),
               _f(cmd.get("u1")), _f(cmd.get("u2")), _f(cmd.get("theta_d")))
        if not all(math.isfinite(v) for v in row[:-1]) or (self.rows and row[0] <= self.rows[-1][0]):
            self.skipped += 1  # theta_d (last) is NaN for the torque laws; time must increase
            return
        self.rows.append(row)

    def signals(self) -> dict[str, np.ndarray] | None:
        if len(self.rows) < 2:
            return None
        a = np.asarray(self.rows, dtype=float)
        keys = ("t", *_SIGNAL_KEYS, "x_r", "z_r", "u1", "u2", "theta_d")
        return {k: a[:, i] for i, k in enumerate(keys)}

    def timing(self, rate_hz: float | None) -> dict:
        t = np.asarray(self.t, dtype=float)
        nominal_ms = 1e3 / rate_hz if rate_hz else None
        out: dict = {"ticks": self.n, "rate_hz_nominal": rate_hz, "period_nominal_ms": nominal_ms,
                     "duration_s": float(t[-1] - t[0]) if len(t) >= 2 else 0.0}
        # rounded to 1 ns: sim-clock tick times are sums of floats, whose last bits are not jitter
        periods = np.round(np.diff(t) * 1e3, 6) if len(t) >= 2 else np.zeros(0)
        out["rate_hz_mean"] = (len(t) - 1) / out["duration_s"] if out["duration_s"] > 0 else None
        if len(periods):
            out["period_ms"] = {"mean": float(np.mean(periods)), "std": float(np.std(periods)),
                                "min": float(np.min(periods)), "max": float(np.max(periods))}
        else:
            out["period_ms"] = {"mean": None, "std": None, "min": None, "max": None}
        jitter = np.round(np.abs(periods - nominal_ms), 6) if nominal_ms is not None and len(periods) else []
        out["jitter_ms"] = _pcts(jitter)
        out["late_ms"] = _pcts(self.late)
        out["compute_us"] = _pcts(self.compute)
        out["latency_ms"] = _pcts(self.latency)
        if nominal_ms is not None:
            out["overrun_periods"] = int(np.sum(periods > OVERRUN_PERIOD_FACTOR * nominal_ms))
            out["late_over_one_period"] = int(sum(1 for v in self.late if v > nominal_ms))
            out["compute_over_period"] = int(sum(1 for v in self.compute if v > nominal_ms * 1e3))
        else:
            out["overrun_periods"] = out["late_over_one_period"] = out["compute_over_period"] = None
        return out

    def offline_comparison(self) -> dict | None:
        return {"ticks": self.offline_n, **self.offline_diffs} if self.offline_n else None


def mission_signals(ticks: Sequence[Mapping]) -> tuple[dict[str, np.ndarray] | None, int]:
    """The MISSION-phase ticks as the ``tools.metrics`` signal dict (time = ``t_phase``), and how many mission ticks
    were left out (no estimate, reference or command, or a non-finite value). ``None`` if fewer than 2 remain."""
    acc = _Ticks()
    for tk in ticks:
        acc.add(tk)
    return acc.signals(), acc.skipped


def _pcts(values) -> dict[str, float | None]:
    if len(values) == 0:
        return {"p50": None, "p99": None, "max": None}
    a = np.asarray(values, dtype=float)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(np.max(a))}


def timing_stats(ticks: Sequence[Mapping], rate_hz: float | None) -> dict:
    """Loop timing of ``ticks`` (see the module docstring); periods and jitter in ms, compute in us."""
    acc = _Ticks()
    for tk in ticks:
        acc.add(tk)
    return acc.timing(rate_hz)


@dataclass
class FlightReport:
    """One log, analysed. ``summary`` is JSON-ready; ``signals`` (mission phase) feed the figures."""

    path: Path
    label: str
    summary: dict
    signals: dict[str, np.ndarray] | None
    warnings: list[str] = field(default_factory=list)


def _known(flavour):
    return None if flavour in (None, "auto") else flavour


def _outcome(events: Sequence[Mapping], last_state, truncated: bool, offline: Mapping | None = None) -> dict:
    """Outcome as ``pvtol fly`` names it, from the events (an offline replay of a mocap log has none)."""
    if offline and offline.get("mode") == "mocap":
        return {"final_state": None, "mission_completed": None, "outcome": "offline replay of a mocap log"}
    states = [e for e in events if e.get("type") == "state"]
    final = states[-1].get("to") if states else last_state
    completed = any(e.get("from") == "mission" and "mission complete" in str(e.get("reason", "")) for e in states)
    decisive = any(e.get("type") in ("failsafe", "vehicle_lost") for e in events) or any(
        e.get("to") == "pilot_override" for e in states)
    if final in ("done", "aborted") or decisive:  # a log cut off in a failsafe landing still says why
        outcome = flight_outcome(
            final_state=final, mission_completed=completed,
            failsafes=[str(e.get("kind")) for e in events if e.get("type") == "failsafe"],
            pilot_override=any(e.get("to") == "pilot_override" for e in states),
            vehicle_lost=any(e.get("type") == "vehicle_lost" for e in events))
    elif truncated:
        outcome = "truncated"
    else:
        outcome = "incomplete"
    return {"final_state": final, "mission_completed": completed, "outcome": outcome}


def analyse_flight(path: str | Path, label: str | None = None) -> FlightReport:
    """Read (streaming) and analyse one flight log. ``ValueError`` if it is missing, not MCAP, or not a flight log
    (no ticks)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"flight log {str(path)!r} does not exist")
    state: dict = {}
    cfg: dict = {}
    events: list[dict] = []
    poses = 0
    acc = _Ticks()
    for topic, msg, _ in iter_log_messages(path, state):
        if topic == TICK_TOPIC:
            acc.add(msg)
        elif topic == EVENT_TOPIC:
            events.append(msg)
        elif topic == CONFIG_TOPIC:
            cfg = msg
        elif topic.startswith("/mocap/"):
            poses += 1
    truncated = state["truncated"]
    if not acc.n:
        raise ValueError(f"{path}: not a flight log (no /pvtol/tick messages); for a mocap log run "
                         "`pvtol replay LOG --offline` first and report its output")
    controller = str(cfg.get("controller", "?"))
    warnings = []
    timing = acc.timing(cfg.get("rate_hz"))
    if truncated:
        warnings.append(f"{path.name} is truncated (the run crashed or was killed before the log was closed): "
                        f"this report covers the {timing['duration_s']:.2f} s it holds")
    meta = state["metadata"].get("pvtol.flight_log", {})
    dropped = int(meta.get("dropped", "0") or 0)
    if dropped:
        warnings.append(f"{path.name}: the logger dropped {dropped} messages (queue full or write error)")
    signals = acc.signals()
    metrics = scenario_metrics(signals) if signals is not None else None
    if signals is None:
        warnings.append(f"{path.name}: fewer than 2 usable MISSION ticks: no mission metrics or figures")
    prepared = next((e for e in events if e.get("type") == "prepared"), {})
    offline = cfg.get("offline")
    summary = {
        "path": str(path),
        "label": label or controller,
        "controller": controller,
        "params": cfg.get("params"),
        "autopilot": prepared.get("flavour") or _known((cfg.get("mavlink") or {}).get("flavour")),
        "hover_thrust": prepared.get("hover_thrust") or (cfg.get("thrust") or {}).get("hover_thrust"),
        "lockstep": cfg.get("lockstep"),
        "rate_hz": cfg.get("rate_hz"),
        "mission": cfg.get("mission_repr"),
        "truncated": truncated,
        **_outcome(events, acc.last_state, truncated, offline),
        "ticks": acc.n,
        "events": len(events),
        "poses": poses,
        "mission_ticks": 0 if signals is None else len(signals["t"]),
        "mission_ticks_skipped": acc.skipped,
        "mission_time_s": 0.0 if signals is None else float(signals["t"][-1] - signals["t"][0]),
        "metrics": metrics,
        "timing": timing,
        "transitions": [{k: e.get(k) for k in ("t", "from", "to", "reason")} for e in events
                        if e.get("type") == "state"],
        "failsafes": [{k: e.get(k) for k in ("t", "kind", "action", "detail")} for e in events
                      if e.get("type") == "failsafe"],
        "other_events": [e for e in events if e.get("type") not in ("state", "failsafe", "prepared")],
        "event_counts": dict(Counter(str(e.get("type")) for e in events)),
        "offline": offline,
        "offline_vs_logged": acc.offline_comparison() if offline else None,
        "log_dropped": dropped,
    }
    return FlightReport(path, summary["label"], summary, signals, warnings)


def label_reports(reports: Sequence[FlightReport]) -> None:
    """Unique labels: the controller name where it is unique, else ``controller:file-stem`` (then numbered)."""
    counts = Counter(r.label for r in reports)
    seen: set[str] = set()
    for r in reports:
        label = r.label if counts[r.label] == 1 else f"{r.label}:{r.path.stem}"
        base, i = label, 2
        while label in seen:
            label, i = f"{base}#{i}", i + 1
        seen.add(label)
        r.label = label
        r.summary["label"] = label
