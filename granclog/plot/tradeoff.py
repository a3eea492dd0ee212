"""The speed/accuracy figure of ``granclog tradeoff``: cost against the error
of each observable relative to its delta -> 0 limit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._style import new_fig, readable_log_xticks

_MARKERS = "osd^v<>"


def fig_tradeoff(rows: list[dict], path: Path, panels) -> Path:
    """Cost (CPU time per avalanche, drawn in ms) against the error of each observable, relative to
    its delta -> 0 limit, for a `granclog tradeoff` study (rows of tradeoff.summarise).
    ``panels`` lists (column stem, label) pairs. Written as PNG to ``path``.

    Parameters
    ----------
    rows : list of dict
        One row per (delta, epsilon) point, from ``tradeoff.summarise``.
    path : Path
        The PNG file (its folder is created).
    panels : sequence of (str, str)
        Column stem and label of each panel (up to six).

    Returns
    -------
    Path
        ``path``.
    """
    fig = tradeoff_figure(rows, panels)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _series(pts, stem):
    """(cost in ms, error, lower, upper) of the points of one epsilon; the error
    is the L1 distance itself for ``l1_phi``, else the value less its delta -> 0 limit."""
    x = np.array([r["cpu_per_aval"] * 1e3 for r in pts])
    if stem == "l1_phi":
        ref = np.zeros(len(pts))
        y, lo, hi = ([r[k] for r in pts] for k in ("l1_phi", "l1_phi_lo", "l1_phi_hi"))
    else:
        ref = np.array([r[f"{stem}_extrap"] for r in pts])
        y, lo, hi = ([r[k] for r in pts] for k in (stem, f"{stem}_lo", f"{stem}_hi"))
    return x, np.array(y) - ref, np.array(lo) - ref, np.array(hi) - ref


def _panel(ax, rows, stem, label, eps_vals):
    for ie, eps in enumerate(eps_vals):
        pts = sorted((r for r in rows if r["epsilon"] == eps), key=lambda r: r["delta"])
        x, y, lo, hi = _series(pts, stem)
        ok = np.isfinite(x) & (x > 0) & np.isfinite(y) & np.isfinite(lo) & np.isfinite(hi)
        if not ok.any():
            continue
        pts = [r for r, k in zip(pts, ok) if k]
        x, y, lo, hi = x[ok], y[ok], lo[ok], hi[ok]
        ax.errorbar(x, y, yerr=[np.maximum(y - lo, 0), np.maximum(hi - y, 0)],
                    marker=_MARKERS[ie % len(_MARKERS)], ls="-", capsize=3, label=f"eps={eps:g}")
        for xi, yi, r in zip(x, y, pts):
            ax.annotate(f"{r['delta']:g}", (xi, yi), fontsize=7, xytext=(3, 3), textcoords="offset points")
    if stem == "l1_phi":
        noise = [r["l1_noise"] for r in rows if math.isfinite(r["l1_noise"])]
        if noise:
            ax.axhline(float(np.median(noise)), color="k", ls=":", lw=1, label="noise level")
        ax.set_ylabel("L1 distance")
    else:
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel(f"{label} - (delta->0 limit)")


def tradeoff_figure(rows: list[dict], panels):
    """The figure of :func:`fig_tradeoff` (2 x 3 panels), not yet written."""
    fig = new_fig(13, 7.5, layout=None)
    axes = fig.subplots(2, 3)
    eps_vals = sorted({r["epsilon"] for r in rows})
    for ax, (stem, label) in zip(axes.ravel(), panels):
        _panel(ax, rows, stem, label, eps_vals)
        if any(c is not None and c.get_label().startswith("eps=") for c in ax.containers):
            ax.set_xscale("log")
            readable_log_xticks(ax)
        else:
            ax.text(0.5, 0.5, "no reference (needs 2 deltas)", ha="center",
                    transform=ax.transAxes, fontsize=8)
        ax.set_xlabel("cost: CPU ms per avalanche")
        ax.set_title(label, fontsize=10)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("granclog: cost against error (labels: delta; bars: 95% CI)")
    fig.tight_layout()
    return fig
