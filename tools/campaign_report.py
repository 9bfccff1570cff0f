"""A campaign's results file as Markdown (``pvtol faults --report FILE.jsonl``) and its figure.

Tables: each law's success rate with its 95 % Wilson interval; the paired comparison of every two laws on the same
draws (exact McNemar p-value, difference in success rate with its interval); how the failures ended; success
against each error's magnitude. The figure is ``tools.plots.figure_campaign``.
"""

from __future__ import annotations

import json
from pathlib import Path

from tools.campaign_stats import ERRORS, failure_modes, paired_table, success_table, sweep


def read_rows(path: str | Path) -> tuple[dict, list[dict]]:
    """(the campaign's spec, its rows) from a results file (cut-off lines skipped; the newest row of a flight)."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    if not lines:
        raise ValueError(f"{path}: empty results file")
    try:
        spec = json.loads(lines[0])["campaign"]
    except (json.JSONDecodeError, KeyError, TypeError):
        raise ValueError(f"{path}: not a campaign results file") from None
    rows: dict[str, dict] = {}
    for line in lines[1:]:
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and "id" in row and row.get("outcome") != "error":
            rows[row["id"]] = row
    order = {law: i for i, law in enumerate(spec.get("laws") or ())}
    return spec, sorted(rows.values(), key=lambda r: (r["draw"], order.get(r["law"], len(order)), r["law"]))


def complete_draws(rows: list[dict]) -> list[dict]:
    """The rows of the draws every law of the campaign has flown (paired comparisons need all of them)."""
    laws = {r["law"] for r in rows}
    by_draw: dict[int, set] = {}
    for r in rows:
        by_draw.setdefault(r["draw"], set()).add(r["law"])
    keep = {d for d, flown in by_draw.items() if flown == laws}
    return [r for r in rows if r["draw"] in keep]


def markdown(rows: list[dict], *, sweeps: bool = True) -> str:
    out = ["| law | completed | n | rate | 95 % Wilson |", "|---|---:|---:|---:|---|"]
    for law, s in success_table(rows).items():
        out.append(f"| {law} | {s['successes']} | {s['n']} | {s['rate']:.3f} | [{s['ci95'][0]:.3f}, "
                   f"{s['ci95'][1]:.3f}] |")
    out += ["", "| A vs B | both | only A | only B | neither | rate A - B [95 % CI] | McNemar p |",
            "|---|---:|---:|---:|---:|---|---:|"]
    for p in paired_table(rows):
        out.append(f"| {p['a']} vs {p['b']} | {p['both']} | {p['only_a']} | {p['only_b']} | {p['neither']} | "
                   f"{p['diff']:+.3f} [{p['diff_ci95'][0]:+.3f}, {p['diff_ci95'][1]:+.3f}] | {p['p_value']:.2g} |")
    modes = failure_modes(rows)
    if modes:
        out += ["", "| law | failed flights: how they ended |", "|---|---|"]
        for law, counts in modes.items():
            out.append(f"| {law} | " + "; ".join(f"{n} x {why}" for why, n in counts.most_common(6)) + " |")
    if sweeps:
        for error, (label, unit) in ERRORS.items():
            table = sweep(rows, error)
            laws = list(table)
            cells = table[laws[0]]
            out += ["", f"| {label}" + (f" [{unit}]" if unit else "") + " | " + " | ".join(laws) + " |",
                    "|---|" + "---:|" * len(laws)]
            for i, c in enumerate(cells):
                span = f"{c['lo']:.3g}" if c["lo"] == c["hi"] else f"{c['lo']:.3g} .. {c['hi']:.3g}"
                out.append(f"| {span} | " + " | ".join(
                    f"{table[law][i]['successes']}/{table[law][i]['n']}" for law in laws) + " |")
    return "\n".join(out)
