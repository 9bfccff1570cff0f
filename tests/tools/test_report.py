"""``pvtol report`` (``tools.report``) on real demo flight logs: sections, numbers (the metrics are
``scenario_metrics`` of the same ticks, and what ``pvtol demo`` printed), figures, comparison, HTML, truncated logs,
failsafes."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from flight_fixtures import demo_flights

from offboard.flight_log import FlightLogWriter, read_flight_log
from tools.cli import main
from tools.metrics import scenario_metrics
from tools.plots import FIGURES
from tools.report import fmt_num, make_report

SECTIONS = ("## Summary", "## Mission metrics", "## Loop timing", "## Events and failsafes", "## Figures")

# The session cache of demo flights lives in one worker: these modules share it there (scripts/test.sh runs
# pytest-xdist with --dist loadgroup), so the flights are flown once per run, not once per worker.
pytestmark = pytest.mark.xdist_group("demo_flights")


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    return demo_flights(tmp_path_factory)


def _signals(ticks):
    """The mission phase of a flight log as the tools.metrics signal dict, built here independently."""
    m = [t for t in ticks if t["mission"] and t["estimate"] and t["command"] and t["reference"]]
    est = lambda k: np.array([t["estimate"][k] for t in m])  # noqa: E731
    return {"t": np.array([t["t_phase"] for t in m]), "x": est("x"), "z": est("z"), "theta": est("theta"),
            "x_r": np.array([t["reference"]["x_d"] for t in m]), "z_r": np.array([t["reference"]["z_d"] for t in m]),
            "u2": np.array([t["command"]["u2"] for t in m])}


def _row(md: str, name: str) -> list[str]:
    line = next(ln for ln in md.splitlines() if ln.startswith(f"| {name} |"))
    return [c.strip() for c in line.strip("|").split("|")][1:]


def _check_figures(out_dir, text: str, html: bool) -> None:
    for name in FIGURES:
        png = out_dir / name
        assert png.is_file() and png.stat().st_size > 5000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (f'<img src="{name}"' if html else f"]({name})") in text


def test_single_flight_markdown_report(flights, tmp_path):
    flight = flights["hsc"]
    path = make_report([flight.log], tmp_path / "rep")
    assert path == tmp_path / "rep" / "report.md"
    md = path.read_text()
    assert md.startswith("# Flight report: hsc-px4.mcap")
    positions = [md.index(s) for s in SECTIONS]
    assert positions == sorted(positions)
    assert "Warning" not in md

    log = read_flight_log(flight.log)
    data = json.loads((tmp_path / "rep" / "report.json").read_text())
    f = data["flights"][0]
    expected = scenario_metrics(_signals(log.ticks))
    assert f["metrics"] == expected  # exactly: same ticks, same function
    assert f["metrics"] == flight.summary["metrics"]  # what `pvtol demo` printed for this flight
    assert f["mission_ticks"] == sum(t["mission"] for t in log.ticks) > 1900 and f["mission_ticks_skipped"] == 0
    assert _row(md, "IAE x") == [fmt_num(expected["x"]["iae"])]
    assert _row(md, "ITSE z") == [fmt_num(expected["z"]["itse"])]
    assert _row(md, "peak abs(u2) [N m]") == [fmt_num(expected["peak_abs_u2"])]
    assert _row(md, "settling time, set-point 1 [s]") == [fmt_num(expected["settling_time_s"][0])
                                                          if expected["settling_time_s"][0] is not None
                                                          else "not settled"]
    assert _row(md, "outcome") == ["completed"] and _row(md, "controller / params") == ["hsc / sim"]

    # loop timing from the tick times (lockstep: 4 ms, unless a loaded machine made the vehicle fall back to real
    # time for a while), latency as the loop measured it in the law phases
    tm = f["timing"]
    periods = np.diff([t["t"] for t in log.ticks]) * 1e3
    assert tm["ticks"] == len(log.ticks) and tm["period_ms"]["mean"] == pytest.approx(np.mean(periods), abs=1e-6)
    assert tm["period_ms"]["max"] == pytest.approx(np.max(periods), abs=1e-6)
    assert tm["jitter_ms"]["max"] == pytest.approx(np.max(np.abs(periods - 4.0)), abs=1e-6)
    assert tm["overrun_periods"] == int(np.sum(periods > 6.0 + 1e-6))
    assert np.median(periods) == pytest.approx(4.0, abs=1e-6) and tm["rate_hz_nominal"] == 250.0
    lat = [t["timing"]["latency_ms"] for t in log.ticks
           if t["state"] in ("takeoff", "mission", "land") and t["timing"]["latency_ms"] is not None]
    assert tm["latency_ms"]["p50"] == pytest.approx(np.percentile(lat, 50))
    assert tm["latency_ms"]["max"] == max(lat) == flight.summary["loop"]["latency_ms"]["max"]
    assert _row(md, "ticks") == [str(len(log.ticks))]

    # every state transition with its reason, and no failsafe
    states = [e for e in log.events if e["type"] == "state"]
    assert [(e["from"], e["to"], e["reason"]) for e in f["transitions"]] == \
        [(e["from"], e["to"], e["reason"]) for e in states]
    assert "| takeoff | mission | at the mission start |" in md
    assert "| mission | land | mission complete: landing |" in md
    assert "No failsafe." in md
    _check_figures(tmp_path / "rep", md, html=False)


def test_two_flights_side_by_side_html_via_cli(flights, tmp_path, capsys):
    out = tmp_path / "cmp"
    a, b = flights["hsc"].log, flights["lb"].log
    assert main(["report", str(a), str(b), "--out", str(out), "--format", "html"]) == 0
    printed = capsys.readouterr().out
    assert f"report: {out / 'report.html'}" in printed and "6 figures" in printed
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<title>Flight comparison: hsc vs lb</title>" in page
    for title in ("Summary", "Mission metrics", "Loop timing", "Events and failsafes", "Figures"):
        assert f"<h2>{title}</h2>" in page
    assert "<h3>hsc</h3>" in page and "<h3>lb</h3>" in page
    data = json.loads((out / "report.json").read_text())
    assert [f["label"] for f in data["flights"]] == ["hsc", "lb"]
    # one column per flight: the metrics row holds both flights' numbers, in order
    for flight, f in zip((flights["hsc"], flights["lb"]), data["flights"], strict=True):
        assert f["metrics"] == scenario_metrics(_signals(read_flight_log(flight.log).ticks))
    m_hsc, m_lb = (f["metrics"] for f in data["flights"])
    row = re.search(r"<tr><td>IAE x</td><td>([^<]*)</td><td>([^<]*)</td></tr>", page)
    assert row is not None and row.groups() == (fmt_num(m_hsc["x"]["iae"]), fmt_num(m_lb["x"]["iae"]))
    assert m_hsc["peak_abs_u2"] != m_lb["peak_abs_u2"]
    _check_figures(out, page, html=True)


def test_truncated_log_still_reports_with_a_warning(flights, tmp_path):
    data = flights["lb"].log.read_bytes()
    cut = tmp_path / "crashed.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert read_flight_log(cut).truncated
    md = make_report([cut], tmp_path / "rep").read_text()
    warning = next(ln for ln in md.splitlines() if ln.startswith("> **Warning:**"))
    assert "crashed.mcap is truncated" in warning and "covers the" in warning
    assert _row(md, "truncated log") == ["yes"]
    for s in SECTIONS:
        assert s in md
    f = json.loads((tmp_path / "rep" / "report.json").read_text())["flights"][0]
    assert f["truncated"] and f["outcome"] == "truncated" and 0 < f["ticks"] < len(read_flight_log(
        flights["lb"].log).ticks)


def test_failsafes_and_other_events_are_tabled(flights, tmp_path):
    """A log cut off by a geofence failsafe in TAKEOFF: no mission, so no metrics and no figures, but the
    failsafe, the transition with its reason and the rejected input are in the report."""
    log = read_flight_log(flights["hsc"].log)
    takeoff = [t for t in log.ticks if t["state"] == "takeoff"][:100]
    path = tmp_path / "failsafe.mcap"
    with FlightLogWriter.open(path) as w:
        w.log_config(log.config)
        w.log_event({"t": 3.0, "type": "state", "from": "enter_offboard", "to": "takeoff",
                     "reason": "vehicle in offboard mode"})
        for t in takeoff:
            w.log_tick(t)
        t_fs = takeoff[-1]["t"]
        w.log_event({"t": t_fs, "type": "reject", "source": "attitude", "reason": "ATTITUDE values must be finite"})
        w.log_event({"t": t_fs, "type": "failsafe", "kind": "geofence", "action": "land",
                     "detail": "x = 6.7 m outside [-3.5, 6.5]"})
        w.log_event({"t": t_fs, "type": "state", "from": "takeoff", "to": "failsafe_land",
                     "reason": "failsafe: geofence | land"})
    out = tmp_path / "rep"
    md = make_report([path], out).read_text()
    assert "| geofence | land | x = 6.7 m outside [-3.5, 6.5] |" in md
    assert "| takeoff | failsafe_land | failsafe: geofence \\| land |" in md  # a pipe in a cell is escaped
    assert "| reject | source=attitude, reason=ATTITUDE values must be finite |" in md
    assert _row(md, "outcome") == ["failsafe"]
    assert "No mission phase" in md and "No figures" in md
    assert not any((out / name).exists() for name in FIGURES)
    assert "fewer than 2 usable MISSION ticks" in md


def test_bad_inputs(flights, tmp_path):
    with pytest.raises(ValueError, match="format"):
        make_report([flights["hsc"].log], tmp_path, "pdf")
    mocap_only = tmp_path / "poses.mcap"
    from tools.mocap_log import MocapLogWriter, read_mocap_log

    with MocapLogWriter(mocap_only) as w:
        w.write_all(read_mocap_log(flights["hsc"].log).records[:10])
    with pytest.raises(ValueError, match="not a flight log"):
        make_report([mocap_only], tmp_path)
    assert main(["report", str(tmp_path / "missing.mcap")]) == 2
