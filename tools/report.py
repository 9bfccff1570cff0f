"""Flight report: ``make_report(paths, out_dir, fmt) -> Path`` (the body of ``pvtol report``).

This module writes the document; the numbers come from ``tools.report_analysis`` (``analyse_flight``).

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
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from tools.plots import FIGURES, write_scenario_figures
from tools.report_analysis import (
    OVERRUN_PERIOD_FACTOR,
    FlightReport,
    analyse_flight,
    label_reports,
    mission_signals,
    timing_stats,
)

__all__ = ["FORMATS", "FlightReport", "analyse_flight", "make_report", "mission_signals", "timing_stats", "fmt_num"]

FORMATS = ("md", "html")
_FIGURE_TITLES = {
    "fig2_x.png": "Fig. 2: longitudinal position x",
    "fig3_theta.png": "Fig. 3: pitch angle theta",
    "fig4_z.png": "Fig. 4: altitude z",
    "fig5_xz.png": "Fig. 5: path in the x-z plane",
    "fig6_u1.png": "Fig. 6: thrust u1",
    "fig7_u2.png": "Fig. 7: pitch torque u2",
}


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
    label_reports(reports)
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
