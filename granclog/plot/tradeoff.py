"""The figure of ``granclog tradeoff``: each observable's deviation from the limit
against the cost of the setting (CPU time per avalanche over the default's)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._style import new_fig, readable_log_xticks, save, style


def fig_tradeoff(rows: list[dict], observables, tolerance: dict, figdir: Path, name: str = "tradeoff") -> list[Path]:
    """Draw :func:`tradeoff_figure` and write it as ``figdir/name.png`` and ``.pdf``.

    Parameters
    ----------
    rows : list of dict
        One per setting, from ``granclog.runner.tradeoff.summarise``.
    observables : sequence of Observable
        One panel each.
    tolerance : dict
        ``--tolerance`` by observable name (a band on its panel); may be empty.
    figdir : Path
        The folder (created).
    name : str
        The file stem.

    Returns
    -------
    list of Path
        The PNG and the PDF.
    """
    return save(tradeoff_figure(rows, observables, tolerance), Path(figdir), name)


def _series(rows):
    """The rows grouped by ``series`` (the values of the axes other than the line's), in the
    order of the rows: one line each through its points in ``order``."""
    keys = list(dict.fromkeys(r.get("series", "") for r in rows))
    return [(k, sorted((r for r in rows if r.get("series", "") == k), key=lambda r: r.get("order", 0)))
            for k in keys]


def _panel(ax, rows, obs, tol):
    scale = 100.0 if obs.relative else 1.0
    for i, (series, pts) in enumerate(_series(rows)):
        x = np.array([r["cost_ratio"] for r in pts])
        y, lo, hi = (np.array([r[f"{obs.name}_dev{s}"] for r in pts]) * scale for s in ("", "_lo", "_hi"))
        ok = np.isfinite(x) & (x > 0) & np.isfinite(y)
        if not ok.any():
            continue
        colour, marker = style(i)
        err = np.where(np.isfinite(lo) & np.isfinite(hi), [y - lo, hi - y], 0.0)
        ax.errorbar(x[ok], y[ok], yerr=err[:, ok], color=colour, marker=marker, ls="-", capsize=3,
                    label=series or None)
        for r, xi, yi in zip(pts, x, y):
            if math.isfinite(xi) and xi > 0 and math.isfinite(yi):
                ax.annotate(r.get("point", "") + (" (ref)" if r["reference"] else ""), (xi, yi),
                            fontsize=7, xytext=(3, 3), textcoords="offset points")
    if not ax.has_data():
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center", color="0.4")
        ax.set_xticks([])
        ax.set_yticks([])
    else:
        ax.axhline(0.0, color="k", lw=0.8)
        if obs.name in tol:
            ax.axhspan(-tol[obs.name] * scale, tol[obs.name] * scale, color="0.85", zorder=0, label="tolerance")
    ax.set_title(obs.label, fontsize=10)
    ax.set_ylabel("deviation from the limit" + (" (%)" if obs.relative else ""))
    ax.set_xlabel("cost / unit's")


def tradeoff_figure(rows: list[dict], observables, tolerance: dict):
    """The figure of :func:`fig_tradeoff`, not yet written: one panel per observable, four
    to a row, the settings of one series joined in order of the line axis (labels: its
    values), bars the 95% intervals of the deviations (paired or unpaired, as the rows
    say), the tolerance a grey band; a panel without a value says "no data"."""
    n = max(1, len(observables))
    ncols = min(4, n)
    nrows = math.ceil(n / ncols)
    fig = new_fig(3.6 * ncols, 3.1 * nrows + 0.5)
    for i, obs in enumerate(observables):
        ax = fig.add_subplot(nrows, ncols, i + 1)
        _panel(ax, rows, obs, tolerance)
        if ax.has_data():
            ax.set_xscale("log")
            readable_log_xticks(ax)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    name = rows[0].get("point_name", "delta") if rows else "delta"
    kinds = sorted({r.get("deviation", "paired") for r in rows if not r["reference"]})
    unit = rows[0].get("cost_unit", "the default") if rows else "the default"
    fig.suptitle(f"granclog tradeoff: deviation from the reference against cost (CPU per measured avalanche "
                 f"over {unit}'s)\nlabels: {name}; bars: 95% over the seeds ({', '.join(kinds) or 'paired'})",
                 fontsize=10)
    return fig
