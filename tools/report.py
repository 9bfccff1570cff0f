"""Flight report: ``make_report(paths, out_dir, fmt) -> Path`` (the body of ``pvtol report``).

From one or more flight logs (``pvtol fly``, ``pvtol demo``, ``pvtol replay --offline``; ``offboard.flight_log``):

- **Summary**: law and preset, autopilot flavour and hover thrust, lockstep or real time, outcome (final state,
  mission completed), ticks, mission time.
- **Mission metrics**: ``tools.metrics.scenario_metrics`` (IAE, ISE, ITAE, ITSE of x and z, peak |theta|, altitude
  error and drop, peak |u2|, settling times) on the MISSION-phase ticks, with mission time ``t_phase`` from 0 at the
  mission start: the same ticks and signals ``pvtol demo`` scores (``tools.demo.signals``), so the numbers are the
  ones ``pvtol sim`` prints for a simulated run. Ticks without an estimate or a finite command are left out (and
  counted).
- **Loop timing**: tick period (from the tick times) and its jitter against ``1 / rate_hz``, ``late_ms`` (tick start
  after its deadline: real time only), ``compute_us`` (tick start -> setpoint sent, wall time), latency (pose
  capture -> setpoint sent, in the law phases, as the loop counts it) as p50 / p99 / max, and the overrun-like ticks:
  a period over 1.5 periods, or a start more than one period late. In lockstep the tick times are the vehicle's
  simulated clock (periods exact by construction); compute time is still wall time.
- **Events and failsafes**: every state transition with its reason, every failsafe (kind, action, detail), and the
  other events (rejected inputs, send and law errors, STATUSTEXT, ...).
- **Figures**: the paper's Figs. 2-7 (``tools.plots.write_scenario_figures``) as PNGs beside the report.
- For an offline replay (``pvtol replay --offline``): what was replayed, and the largest difference between the
  replayed and the logged commands.

Several logs make a side-by-side comparison: every table has one column per flight and the figures overlay them
(e.g. two controllers, or before/after a change). A truncated log (a crashed or killed run) still reports what it
holds, under a warning line. Logs are streamed (only the few numbers per tick the report needs are kept). Output:
``report.md`` (Markdown, default) or ``report.html`` (one self-contained page referencing the PNGs), plus
``report.json`` with the numbers, all in ``out_dir``.
"""

from __future__ import annotations

import html
import json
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
from tools.plots import FIGURES, write_scenario_figures

__all__ = ["FORMATS", "FlightReport", "analyse_flight", "make_report", "mission_signals", "timing_stats", "fmt_num"]

FORMATS = ("md", "html")
OVERRUN_PERIOD_FACTOR = 1.5
"""A tick period above this many nominal periods counts as an overrun-like tick."""

_FIGURE_TITLES = {
    "fig2_x.png": "Fig. 2: longitudinal position x",
    "fig3_theta.png": "Fig. 3: pitch angle theta",
    "fig4_z.png": "Fig. 4: altitude z",
    "fig5_xz.png": "Fig. 5: path in the x-z plane",
    "fig6_u1.png": "Fig. 6: thrust u1",
    "fig7_u2.png": "Fig. 7: pitch torque u2",
}
_SIGNAL_KEYS = ("x", "xdot", "z", "zdot", "theta", "thetadot")


def fmt_num(v, digits: int = 4) -> str:
    """How the report prints a number: ``digits`` significant digits, ``-`` for none."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    v = float(v)
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


# ------------------------------------------------------------------------------------------------ analysis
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


def _labels(reports: Sequence[FlightReport]) -> None:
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


# ------------------------------------------------------------------------------------------------ document
# A tiny document model rendered to Markdown or HTML, so both formats carry the same content.
def _table(header: Sequence[str], rows: Sequence[Sequence]) -> tuple:
    return ("table", list(header), [[fmt_num(c) if not isinstance(c, str) else c for c in row] for row in rows])


def _metric_rows(reports: Sequence[FlightReport]) -> list[list]:
    rows: list[list] = []

    def row(name: str, get) -> None:
        vals = []
        for r in reports:
            m = r.summary["metrics"]
            vals.append(None if m is None else get(m))
        rows.append([name, *vals])

    for axis in ("x", "z"):
        for idx in ("iae", "ise", "itae", "itse"):
            row(f"{idx.upper()} {axis}", lambda m, a=axis, i=idx: m[a][i])
    row("peak abs(theta) [deg]", lambda m: math.degrees(m["peak_abs_theta_rad"]))
    row("max abs(z error) [m]", lambda m: m["max_abs_z_error_m"])
    row("max altitude drop [m]", lambda m: m["max_altitude_drop_m"])
    row("peak abs(u2) [N m]", lambda m: m["peak_abs_u2"])
    n_seg = max((len(r.summary["metrics"]["settling_time_s"]) for r in reports if r.summary["metrics"]), default=0)
    for k in range(n_seg):
        vals = []
        for r in reports:
            m = r.summary["metrics"]
            st = m["settling_time_s"] if m else []
            v = st[k] if k < len(st) else None
            vals.append("not settled" if m and k < len(st) and v is None else v)
        rows.append([f"settling time, set-point {k + 1} [s]", *vals])
    return rows


def _timing_rows(reports: Sequence[FlightReport]) -> list[list]:
    def g(key, sub=None):
        out = []
        for r in reports:
            v = r.summary["timing"].get(key)
            out.append(v.get(sub) if sub is not None and isinstance(v, Mapping) else v)
        return out

    return [
        ["ticks", *g("ticks")],
        ["duration [s]", *g("duration_s")],
        ["nominal rate [Hz]", *g("rate_hz_nominal")],
        ["mean rate [Hz]", *g("rate_hz_mean")],
        ["period mean [ms]", *g("period_ms", "mean")],
        ["period std [ms]", *g("period_ms", "std")],
        ["period min / max [ms]", *[f"{fmt_num(a)} / {fmt_num(b)}" for a, b in
                                    zip(g("period_ms", "min"), g("period_ms", "max"), strict=True)]],
        ["jitter abs(period - nominal) p50 / p99 / max [ms]", *_triples(reports, "jitter_ms")],
        ["late start p50 / p99 / max [ms]", *_triples(reports, "late_ms")],
        ["compute p50 / p99 / max [us]", *_triples(reports, "compute_us")],
        ["latency capture -> setpoint p50 / p99 / max [ms]", *_triples(reports, "latency_ms")],
        [f"ticks with period > {OVERRUN_PERIOD_FACTOR:g} x nominal", *g("overrun_periods")],
        ["ticks started > 1 period late", *g("late_over_one_period")],
        ["ticks computing > 1 period", *g("compute_over_period")],
    ]


def _triples(reports: Sequence[FlightReport], key: str) -> list[str]:
    out = []
    for r in reports:
        d = r.summary["timing"][key]
        out.append(" / ".join(fmt_num(d[k]) for k in ("p50", "p99", "max")))
    return out


def _summary_rows(reports: Sequence[FlightReport]) -> list[list]:
    def g(key):
        return [r.summary.get(key) for r in reports]

    def txt(v):
        return "-" if v is None else str(v)

    rows = [
        ["log", *[r.path.name for r in reports]],
        ["controller / params", *[f"{txt(r.summary['controller'])} / {txt(r.summary['params'])}" for r in reports]],
        ["autopilot", *[txt(v) for v in g("autopilot")]],
        ["hover thrust", *g("hover_thrust")],
        ["clock", *["lockstep (sim time)" if v else "real time" for v in g("lockstep")]],
        ["outcome", *[txt(v) for v in g("outcome")]],
        ["final state", *[txt(v) for v in g("final_state")]],
        ["mission completed", *g("mission_completed")],
        ["truncated log", *g("truncated")],
        ["ticks / events / poses", *[f"{r.summary['ticks']} / {r.summary['events']} / {r.summary['poses']}"
                                     for r in reports]],
        ["mission ticks (left out)", *[f"{r.summary['mission_ticks']} ({r.summary['mission_ticks_skipped']})"
                                       for r in reports]],
        ["mission time [s]", *g("mission_time_s")],
    ]
    if any(r.summary.get("mission") for r in reports):
        rows.append(["mission", *[txt(v) for v in g("mission")]])
    return rows


def _build(reports: Sequence[FlightReport], figures: list[Path]) -> list[tuple]:
    names = [r.label for r in reports]
    many = len(reports) > 1
    title = ("Flight comparison: " + " vs ".join(names)) if many else f"Flight report: {reports[0].path.name}"
    doc: list[tuple] = [("h1", title)]
    for r in reports:
        for w in r.warnings:
            doc.append(("warn", w))
    head = ["", *names]
    doc.append(("h2", "Summary"))
    doc.append(_table(head, _summary_rows(reports)))
    for r in reports:
        off = r.summary.get("offline")
        if off:
            text = (f"{r.label}: offline replay ({off.get('mode')}) of {off.get('source')} through "
                    f"{r.summary['controller']}/{r.summary['params']}")
            if off.get("logged_controller"):
                text += f" (flown with {off['logged_controller']}/{off.get('logged_params')})"
            cmp = r.summary.get("offline_vs_logged")
            if cmp:
                text += "; largest abs(replayed - logged) over {} ticks: {}".format(
                    cmp["ticks"], ", ".join(f"{k} {fmt_num(cmp[k], 3)}" for k in ("u1", "u2", "theta_d")
                                            if k in cmp))
            doc.append(("p", text + ". The inputs are the logged flight's (open loop): the vehicle's response to "
                                    "the replayed commands is not in the log."))
    doc.append(("h2", "Mission metrics"))
    doc.append(("p", "tools.metrics.scenario_metrics on the MISSION ticks, mission time from 0 at the mission "
                     "start (as `pvtol sim` and `pvtol demo`); errors against the set-point active at each tick; "
                     "settling band 0.05 m."))
    if any(r.summary["metrics"] for r in reports):
        doc.append(_table(["metric", *names], _metric_rows(reports)))
    else:
        doc.append(("p", "No mission phase with at least 2 usable ticks."))
    doc.append(("h2", "Loop timing"))
    doc.append(("p", "Period from the tick times (sim clock in lockstep, so exact there); late start, compute "
                     "(tick start -> setpoint sent, wall time) and latency (pose capture -> setpoint sent, "
                     "TAKEOFF/MISSION/LAND ticks) as logged by the loop."))
    doc.append(_table(["", *names], _timing_rows(reports)))
    doc.append(("h2", "Events and failsafes"))
    for r in reports:
        s = r.summary
        if many:
            doc.append(("h3", r.label))
        counts = ", ".join(f"{k} {v}" for k, v in sorted(s["event_counts"].items()))
        doc.append(("p", f"{s['events']} events ({counts or 'none'})."))
        if s["transitions"]:
            doc.append(_table(["t [s]", "from", "to", "reason"],
                              [[e["t"], str(e["from"]), str(e["to"]), str(e["reason"])] for e in s["transitions"]]))
        else:
            doc.append(("p", "No state transition."))
        if s["failsafes"]:
            doc.append(_table(["t [s]", "failsafe", "action", "detail"],
                              [[e["t"], str(e["kind"]), str(e["action"]), str(e["detail"])] for e in s["failsafes"]]))
        else:
            doc.append(("p", "No failsafe."))
        if s["other_events"]:
            rows = []
            for e in s["other_events"][:50]:
                rest = ", ".join(f"{k}={v}" for k, v in e.items() if k not in ("t", "type"))
                rows.append([e.get("t"), str(e.get("type")), rest])
            doc.append(_table(["t [s]", "event", "details"], rows))
            if len(s["other_events"]) > 50:
                doc.append(("p", f"... and {len(s['other_events']) - 50} more (see report.json)."))
    doc.append(("h2", "Figures"))
    if figures:
        doc.append(("p", "The paper's Figs. 2-7 for the mission phase" + (", overlaid." if many else ".")))
        for p in figures:
            doc.append(("img", p.name, _FIGURE_TITLES.get(p.name, p.stem)))
    else:
        doc.append(("p", "No figures: no log has a mission phase with at least 2 usable ticks."))
    return doc


def _md_cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def _render_md(doc: list[tuple]) -> str:
    out: list[str] = []
    for block in doc:
        kind = block[0]
        if kind in ("h1", "h2", "h3"):
            out += ["#" * int(kind[1]) + " " + block[1], ""]
        elif kind == "p":
            out += [block[1], ""]
        elif kind == "warn":
            out += [f"> **Warning:** {block[1]}", ""]
        elif kind == "table":
            _, header, rows = block
            out.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
            out.append("|" + "|".join("---" for _ in header) + "|")
            out += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
            out.append("")
        elif kind == "img":
            out += [f"![{block[2]}]({block[1]})", ""]
    return "\n".join(out).rstrip() + "\n"


_CSS = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;margin:0.5em 0 1.2em}td,th{border:1px solid #ccc;padding:3px 8px;"
        "text-align:left;font-size:0.9em}th{background:#f0f0f0}.warn{background:#fff3cd;border:1px solid #e0b000;"
        "padding:0.5em 1em}figure{margin:1em 0}img{max-width:100%}")


def _render_html(doc: list[tuple]) -> str:
    e = html.escape
    title = next((b[1] for b in doc if b[0] == "h1"), "Flight report")
    out = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">", f"<title>{e(title)}</title>",
           f"<style>{_CSS}</style></head><body>"]
    for block in doc:
        kind = block[0]
        if kind in ("h1", "h2", "h3"):
            out.append(f"<{kind}>{e(block[1])}</{kind}>")
        elif kind == "p":
            out.append(f"<p>{e(block[1])}</p>")
        elif kind == "warn":
            out.append(f"<p class=\"warn\"><strong>Warning:</strong> {e(block[1])}</p>")
        elif kind == "table":
            _, header, rows = block
            out.append("<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr></thead><tbody>")
            out += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in rows]
            out.append("</tbody></table>")
        elif kind == "img":
            out.append(f"<figure><img src=\"{e(block[1])}\" alt=\"{e(block[2])}\">"
                       f"<figcaption>{e(block[2])}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    return obj


def default_out_dir(paths: Sequence[str | Path]) -> Path:
    """``<stem>-report`` beside the (first) log; ``<stem1>-vs-<stem2>...-report`` for several."""
    ps = [Path(p) for p in paths]
    return ps[0].parent / ("-vs-".join(p.stem for p in ps) + "-report")


def make_report(paths: Sequence[str | Path], out_dir: str | Path | None = None, fmt: str = "md") -> Path:
    """Write the report of ``paths`` (one flight, or several side by side) into ``out_dir`` (created; default
    ``default_out_dir``): ``report.md`` or ``report.html``, ``report.json`` and the figure PNGs. Returns the
    report's path. ``ValueError`` for no paths, an unknown format, or a file that is not a flight log."""
    if isinstance(paths, str | Path):
        paths = [paths]
    if not paths:
        raise ValueError("make_report needs at least one flight log")
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    reports = [analyse_flight(p) for p in paths]
    _labels(reports)
    out = Path(out_dir) if out_dir is not None else default_out_dir(paths)
    out.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:  # figures of an earlier report in the same directory must not survive unnoticed
        (out / name).unlink(missing_ok=True)
    runs = {r.label: r.signals for r in reports if r.signals is not None}
    figures = write_scenario_figures(runs, out) if runs else []
    doc = _build(reports, figures)
    text = _render_md(doc) if fmt == "md" else _render_html(doc)
    path = out / f"report.{fmt}"
    path.write_text(text, encoding="utf-8")
    data = {"format": fmt, "report": path.name, "figures": [p.name for p in figures],
            "warnings": [w for r in reports for w in r.warnings], "flights": [r.summary for r in reports]}
    (out / "report.json").write_text(json.dumps(_json_safe(data), indent=1, allow_nan=False) + "\n",
                                     encoding="utf-8")
    return path
