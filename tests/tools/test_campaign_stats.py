"""Campaign statistics and the report: McNemar against its textbook values, sweeps, failure modes, the CLI."""

from __future__ import annotations

import json

import pytest

from tools.campaign_results import ResultsFile
from tools.campaign_stats import error_magnitudes, failure_modes, mcnemar, paired_table, success_table, sweep
from tools.cli import main as cli_main


def test_mcnemar_exact_p_value_and_paired_difference():
    # 10 draws only A flies, 2 only B flies: two-sided exact binomial p = 2 * P(X <= 2 | 12, 1/2) = 0.0386
    a = [True] * 80 + [True] * 10 + [False] * 2 + [False] * 8
    b = [True] * 80 + [False] * 10 + [True] * 2 + [False] * 8
    r = mcnemar(a, b)
    assert (r["both"], r["only_a"], r["only_b"], r["neither"]) == (80, 10, 2, 8)
    assert r["p_value"] == pytest.approx(0.03857, abs=1e-4)
    assert r["diff"] == pytest.approx(0.08)
    lo, hi = r["diff_ci95"]
    assert 0.0 < lo < 0.08 < hi < 0.16  # Agresti-Min: excludes 0, as the test says
    same = mcnemar([True, False] * 10, [True, False] * 10)
    assert same["p_value"] == 1.0 and same["diff"] == 0.0
    with pytest.raises(ValueError):
        mcnemar([True], [True, False])


def _row(draw: int, law: str, ok: bool, hover: float, why: str = "mocap lost") -> dict:
    return {"id": f"{draw}:{law}", "draw": draw, "law": law, "outcome": "completed" if ok else "failsafe_land",
            "failsafes": [] if ok else [why], "metrics": {}, "end_reason": None,
            "vehicle": {"airframe": {"hover_thrust": hover, "mass_kg": 1.0}, "mocap": {"latency_s": 0.01}},
            "relay_fault": {"loss_up": 0.02, "loss_down": 0.02} if draw % 2 else None}


def _rows() -> list[dict]:
    rows = []
    for d in range(40):
        hover = 0.5 * (0.95 + 0.1 * d / 39)  # true/reported 0.95 .. 1.05
        rows.append(_row(d, "ns", True, hover))
        rows.append(_row(d, "lb", hover < 0.51, hover))  # LB fails when the vehicle needs more thrust than reported
    return rows


def test_success_sweep_and_failure_modes():
    rows = _rows()
    s = success_table(rows)
    assert s["ns"]["successes"] == 40 and s["lb"]["successes"] == sum(1 for r in rows if r["law"] == "lb" and
                                                                      r["outcome"] == "completed")
    assert error_magnitudes(rows[3])["hover"] == pytest.approx(0.95 + 0.1 / 39)
    assert error_magnitudes(rows[3])["mavlink_loss"] == 0.02 and error_magnitudes(rows[0])["mavlink_loss"] == 0.0
    lb = sweep(rows, "hover")["lb"]
    assert len(lb) == 5 and sum(c["n"] for c in lb) == 40
    assert lb[0]["rate"] == 1.0 and lb[-1]["rate"] == 0.0  # success falls with the lift error
    assert [c["lo"] for c in sweep(rows, "mavlink_loss")["ns"]] == [0.0, 0.02]  # a discrete error: one bin a value
    assert failure_modes(rows) == {"lb": {"failsafe_land: mocap lost": 40 - s["lb"]["successes"]}}
    (pair,) = paired_table(rows)
    assert (pair["a"], pair["b"], pair["only_a"], pair["only_b"]) == ("ns", "lb", 40 - s["lb"]["successes"], 0)


def test_cli_report_reads_a_results_file(tmp_path, capsys):
    path = tmp_path / "r.jsonl"
    spec = {"laws": ["ns", "lb"], "kind": "monte_carlo", "seed": 1, "quick": True, "autopilot": "px4",
            "paper_exact": False}
    with ResultsFile(path, spec) as f:
        for r in _rows():
            f.append(r)
        f.append({**_row(40, "ns", True, 0.5)})  # a draw LB has not flown: left out of the paired tables
    figure = tmp_path / "fig.png"
    assert cli_main(["faults", "--report", str(path), "--figure", str(figure)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("40 draws flown by every law (ns, lb)")
    assert "| ns vs lb |" in out and "| ns | 40 | 40 | 1.000 |" in out
    assert figure.stat().st_size > 10_000
    assert cli_main(["faults", "--report", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["draws"] == 40 and doc["paired"][0]["only_b"] == 0
    (tmp_path / "bad.jsonl").write_text("not json\n")
    assert cli_main(["faults", "--report", str(tmp_path / "bad.jsonl")]) == 2
