"""The paper's Figs. 2-7 as PNG, for simulated runs now and flight logs later.

Matplotlib's object API with the Agg canvas (no pyplot, no global state, no display needed).

Input: ``runs``, a mapping of a label (controller name) -> signal dict (the contract of :mod:`tools.metrics`:
1-D arrays ``t``, ``x``, ``z``, ``x_r``, ``z_r``, ``theta``, ``u1``, ``u2``, optionally ``theta_d`` with NaN where
a law gives none). Several runs are overlaid, one colour per label.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = [
    "FIGURES",
    "figure_x",
    "figure_theta",
    "figure_z",
    "figure_xz",
    "figure_u1",
    "figure_u2",
    "write_scenario_figures",
]

Runs = Mapping[str, Mapping[str, np.ndarray]]

_COLOURS = {"lb": "tab:blue", "nlb": "tab:orange", "ns": "tab:green", "hsc": "tab:red"}
# Dashes tell overlapping lines apart (e.g. the classical laws' altitude, all exactly z_d in the ideal model).
_STYLES = {"lb": "-", "nlb": (0, (5, 2)), "ns": (0, (1.5, 1.5)), "hsc": "-"}
_MAX_POINTS = 3000
_SIZE = (7.0, 3.6)
_DPI = 110


def _colour(label: str, i: int) -> str:
    return _COLOURS.get(label.lower(), f"C{(i + 4) % 10}")


def _style(label: str) -> str | tuple:
    return _STYLES.get(label.lower(), "-")


def _decimate(t: np.ndarray, *ys: np.ndarray):
    """At most ~2 _MAX_POINTS points per line, keeping each bucket's first sample and the min and max of the first
    signal (spikes such as u2 at a set-point switch survive; keeps the PNGs small)."""
    n = len(t)
    k = max(1, math.ceil(n / _MAX_POINTS))
    if k <= 2:
        return (t, *ys)
    ref = np.asarray(ys[0]) if ys else np.asarray(t)
    m = (n // k) * k
    starts = np.arange(0, m, k)
    body = ref[:m].reshape(-1, k)
    finite = np.where(np.isfinite(body), body, 0.0)
    idx = np.concatenate(
        [starts, starts + np.argmin(finite, axis=1), starts + np.argmax(finite, axis=1), np.arange(m, n), [n - 1]]
    )
    idx = np.unique(idx)
    return (t[idx], *(y[idx] for y in ys))


def _new(title: str, xlabel: str, ylabel: str):
    fig = Figure(figsize=_SIZE, dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _reference_step(ax, runs: Runs, key: str, label: str) -> None:
    """The set-point of the first run, dashed black (all runs of one figure share the scenario)."""
    first = next(iter(runs.values()))
    t, r = _decimate(np.asarray(first["t"]), np.asarray(first[key]))
    ax.plot(t, r, "k--", lw=1.0, label=label, drawstyle="steps-post")


def _lines(ax, runs: Runs, key: str, scale: float = 1.0) -> None:
    for i, (label, s) in enumerate(runs.items()):
        t, y = _decimate(np.asarray(s["t"]), np.asarray(s[key]) * scale)
        ax.plot(t, y, color=_colour(label, i), ls=_style(label), lw=1.3, label=label.upper())


def figure_x(runs: Runs) -> Figure:
    """Fig. 2: longitudinal position x(t) with the set-points."""
    fig, ax = _new("Fig. 2: longitudinal position", "t [s]", "x [m]")
    _reference_step(ax, runs, "x_r", "x_r")
    _lines(ax, runs, "x")
    ax.legend(fontsize=8, ncol=5, loc="lower right")
    return fig


def figure_theta(runs: Runs) -> Figure:
    """Fig. 3: pitch theta(t) [deg], with theta_d (dotted) for laws that impose one (the HSC)."""
    fig, ax = _new("Fig. 3: pitch angle (theta_d dotted: HSC)", "t [s]", "theta [deg]")
    _lines(ax, runs, "theta", 180.0 / math.pi)
    for i, (label, s) in enumerate(runs.items()):
        td = s.get("theta_d")
        if td is None or not np.any(np.isfinite(td)):
            continue
        t, y = _decimate(np.asarray(s["t"]), np.asarray(td) * (180.0 / math.pi))
        ax.plot(t, y, ":", color=_colour(label, i), lw=1.6, label=f"{label.upper()} theta_d")
    ax.legend(fontsize=8, ncol=5, loc="upper right")
    return fig


def figure_z(runs: Runs) -> Figure:
    """Fig. 4: altitude z(t) with its set-point."""
    fig, ax = _new("Fig. 4: altitude", "t [s]", "z [m]")
    _reference_step(ax, runs, "z_r", "z_d")
    _lines(ax, runs, "z")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.legend(fontsize=8, ncol=5, loc="lower right")
    return fig


def figure_xz(runs: Runs) -> Figure:
    """Fig. 5: path in the x-z plane, with the way-points (x_r, z_r) marked."""
    fig, ax = _new("Fig. 5: x-z plane", "x [m]", "z [m]")
    for i, (label, s) in enumerate(runs.items()):
        _, z, x = _decimate(np.asarray(s["t"]), np.asarray(s["z"]), np.asarray(s["x"]))  # keep z extremes
        ax.plot(x, z, color=_colour(label, i), ls=_style(label), lw=1.3, label=label.upper())
    first = next(iter(runs.values()))
    pts = np.unique(np.column_stack([np.asarray(first["x_r"]), np.asarray(first["z_r"])]), axis=0)
    ax.plot(pts[:, 0], pts[:, 1], "kx", ms=8, mew=2, label="x_r")
    x0, z0 = float(np.asarray(first["x"])[0]), float(np.asarray(first["z"])[0])
    ax.plot([x0], [z0], "ko", ms=5, mfc="none", label="start")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.legend(fontsize=8, ncol=6, loc="lower right")
    return fig


def figure_u1(runs: Runs) -> Figure:
    """Fig. 6: thrust u1(t)."""
    fig, ax = _new("Fig. 6: thrust u1", "t [s]", "u1 [N]")
    _lines(ax, runs, "u1")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.legend(fontsize=8, ncol=4, loc="upper right")
    return fig


def figure_u2(runs: Runs) -> Figure:
    """Fig. 7: pitch torque u2(t)."""
    fig, ax = _new("Fig. 7: pitch torque u2", "t [s]", "u2 [N m]")
    _lines(ax, runs, "u2")
    ax.legend(fontsize=8, ncol=4, loc="upper right")
    return fig


FIGURES = {
    "fig2_x.png": figure_x,
    "fig3_theta.png": figure_theta,
    "fig4_z.png": figure_z,
    "fig5_xz.png": figure_xz,
    "fig6_u1.png": figure_u1,
    "fig7_u2.png": figure_u2,
}
"""File name -> figure function, in the paper's order."""


def write_scenario_figures(runs: Runs, out_dir, prefix: str = "") -> list[Path]:
    """Write Figs. 2-7 of ``runs`` into ``out_dir`` (created if missing); returns the PNG paths."""
    if not runs:
        raise ValueError("runs must hold at least one run")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in FIGURES.items():
        fig = make(runs)
        path = out / f"{prefix}{name}"
        fig.savefig(path, format="png", metadata={"Software": None})
        paths.append(path)
    return paths


# ---------------------------------------------------------------------------------------------------- campaigns
def figure_campaign(rows, title: str) -> Figure:
    """One Monte Carlo campaign (``tools.campaign`` rows): each law's success rate with its 95 % Wilson interval,
    then success against each error's magnitude (``tools.campaign_stats.sweep``, equal-count bins)."""
    from tools.campaign_stats import ERRORS, success_table, sweep

    fig = Figure(figsize=(13.0, 6.0), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(title, fontsize=10)
    axes = fig.subplots(2, 4).ravel()
    table = success_table(rows)
    ax = axes[0]
    for i, (law, s) in enumerate(table.items()):
        lo, hi = s["ci95"]
        ax.errorbar([i], [s["rate"]], yerr=[[s["rate"] - lo], [hi - s["rate"]]], fmt="o", capsize=4,
                    color=_colour(law, i))
    ax.set_xticks(range(len(table)), [f"{law}\nn={s['n']}" for law, s in table.items()])
    ax.axhline(0.95, color="k", ls=":", lw=0.8)
    ax.set_ylabel("success rate (95 % Wilson)")
    ax.set_title("success by law", fontsize=9)
    ax.grid(True, alpha=0.3)
    for ax, (error, (label, unit)) in zip(axes[1:], ERRORS.items(), strict=False):
        for i, (law, cells) in enumerate(sweep(rows, error).items()):
            cells = [c for c in cells if c["n"]]
            x = [0.5 * (c["lo"] + c["hi"]) for c in cells]
            ax.plot(x, [c["rate"] for c in cells], marker="o", ms=3, color=_colour(law, i), ls=_style(law),
                    label=law)
            ax.fill_between(x, [c["ci95"][0] for c in cells], [c["ci95"][1] for c in cells],
                            color=_colour(law, i), alpha=0.12, lw=0)
        ax.set_xlabel(f"{label}" + (f" [{unit}]" if unit else ""), fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(True, alpha=0.3)
    axes[1].set_ylabel("success rate")
    axes[1].legend(fontsize=7)
    axes[-1].axis("off")
    return fig


def write_campaign_figure(rows, path, title: str) -> Path:
    """``figure_campaign`` as a PNG at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure_campaign(list(rows), title).savefig(path, format="png", metadata={"Software": None})
    return path
