"""What a Monte Carlo campaign's rows say: success rates with Wilson intervals, the paired comparison of two laws on
the same draws (McNemar), success against each error's magnitude, and why the failures failed.

A flight succeeds when its outcome is ``completed`` (the mission flown and the vehicle landed and disarmed, or
handed to the autopilot's LAND, without a failsafe taking over). Rows are ``tools.campaign`` results rows.
"""

from __future__ import annotations

import math
from collections import Counter

from tools.faults import REPORTED_HOVER, success_rates, wilson

__all__ = ["success", "success_table", "mcnemar", "paired_table", "error_magnitudes", "sweep", "failure_modes",
           "ERRORS"]


def success(row: dict) -> bool:
    return row.get("outcome") == "completed"


def success_table(rows) -> dict[str, dict]:
    """Per law: successes, n, rate, 95 % Wilson interval (``tools.faults.success_rates`` on the rows' ``law``)."""
    return success_rates(rows, law_key="law")


def mcnemar(a: list[bool], b: list[bool]) -> dict:
    """Paired comparison of two laws flown on the same draws (``a[i]``, ``b[i]``: success on draw i).

    Exact McNemar test: under "equally robust" the discordant draws split 50/50, so the two-sided p-value is the
    binomial one of the smaller discordant count (scipy's ``binomtest``). The difference in success rate
    ``rate(a) - rate(b)`` with the Agresti-Min (2005) interval (0.5 added to each cell of the paired table).
    """
    from scipy.stats import binomtest

    if len(a) != len(b):
        raise ValueError(f"paired outcomes must have the same length, got {len(a)} and {len(b)}")
    n = len(a)
    only_a = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
    only_b = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
    both = sum(1 for x, y in zip(a, b, strict=True) if x and y)
    discordant = only_a + only_b
    p = binomtest(min(only_a, only_b), discordant, 0.5).pvalue if discordant else 1.0
    diff = (only_a - only_b) / n if n else 0.0
    b1, c1, m = only_a + 0.5, only_b + 0.5, n + 2
    d_adj = (b1 - c1) / m
    se = math.sqrt(max(0.0, (b1 + c1) - (b1 - c1) ** 2 / m)) / m
    return {"n": n, "both": both, "only_a": only_a, "only_b": only_b, "neither": n - both - discordant,
            "p_value": float(p), "diff": diff, "diff_ci95": [d_adj - 1.96 * se, d_adj + 1.96 * se]}


def paired_table(rows) -> list[dict]:
    """McNemar for every pair of laws, on the draws both flew."""
    outcome: dict[str, dict[int, bool]] = {}
    for r in rows:
        outcome.setdefault(r["law"], {})[r["draw"]] = success(r)
    laws = list(outcome)
    out = []
    for i, a in enumerate(laws):
        for b in laws[i + 1:]:
            draws = sorted(set(outcome[a]) & set(outcome[b]))
            res = mcnemar([outcome[a][d] for d in draws], [outcome[b][d] for d in draws])
            out.append({"a": a, "b": b, **res})
    return out


ERRORS = {
    "hover": ("true / reported hover thrust", ""),
    "mass_kg": ("mass", "kg"),
    "inertia_scale": ("inertia J / nominal", ""),
    "eps": ("eps (thrust-torque coupling)", ""),
    "mocap_latency_ms": ("mocap latency", "ms"),
    "mavlink_loss": ("MAVLink loss (each way)", ""),
}
"""The continuous errors of a Monte Carlo draw (``tools.faults.random_fault``): key -> (label, unit)."""


def error_magnitudes(row: dict) -> dict[str, float]:
    """The draw's continuous errors, from the vehicle overrides and relay of its row."""
    v = row.get("vehicle") or {}
    air = v.get("airframe") or {}
    mocap = v.get("mocap") or {}
    relay = row.get("relay_fault") or {}
    return {
        "hover": air.get("hover_thrust", REPORTED_HOVER) / REPORTED_HOVER,
        "mass_kg": air.get("mass_kg", 1.0),
        "inertia_scale": air.get("inertia_scale", air.get("inertia_kgm2", 1.0)),
        "eps": air.get("eps", 0.0),
        "mocap_latency_ms": 1e3 * mocap.get("latency_s", 0.0),
        "mavlink_loss": relay.get("loss_up", 0.0),
    }


def sweep(rows, error: str, bins: int = 5) -> dict[str, list[dict]]:
    """Success against ``error``'s magnitude: per law, the draws split into ``bins`` equal-count bins of that error
    (a discrete error, e.g. the loss, one bin per value), each with its range, n, rate and Wilson interval."""
    import numpy as np

    values = sorted({error_magnitudes(r)[error] for r in rows})
    if len(values) <= 8:
        edges = [(v, v) for v in values]
    else:
        all_v = np.array([error_magnitudes(r)[error] for r in rows])
        qs = np.quantile(all_v, np.linspace(0.0, 1.0, bins + 1))
        edges = [(float(qs[i]), float(qs[i + 1])) for i in range(bins)]
    out: dict[str, list[dict]] = {}
    for law in dict.fromkeys(r["law"] for r in rows):
        cells = []
        for i, (lo, hi) in enumerate(edges):
            last = i == len(edges) - 1
            sel = [success(r) for r in rows if r["law"] == law and (
                lo <= error_magnitudes(r)[error] <= hi if last or lo == hi else lo <= error_magnitudes(r)[error] < hi)]
            k, n = sum(sel), len(sel)
            ci = wilson(k, n)
            cells.append({"lo": lo, "hi": hi, "n": n, "successes": k, "rate": k / n if n else None,
                          "ci95": list(ci)})
        out[law] = cells
    return out


def failure_modes(rows) -> dict[str, Counter]:
    """Per law: how its failed flights ended (outcome and the first failsafe or the reason the flight phase ended)."""
    out: dict[str, Counter] = {}
    for r in rows:
        if success(r):
            continue
        first = (r.get("failsafes") or [None])[0]
        why = first or r.get("end_reason") or r.get("error") or "?"
        out.setdefault(r["law"], Counter())[f"{r.get('outcome')}: {str(why)[:60]}"] += 1
    return out
