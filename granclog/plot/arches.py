"""The arch figure: P(grains per arch), and mean grains and span against R/r
with the hole width 2R for comparison."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from granclog.analysis.summary import arch_families, arches

from ._style import new_fig, save, setting_note, style


def steps(numbers) -> list:
    """One drawing step (a callable of the figure folder that writes one
    figure) per family of ``numbers.arches`` (:class:`granclog.analysis.summary.Summary`,
    :func:`granclog.analysis.summary.arch_families`)."""
    return [partial(_draw_family, name, points) for name, points in arch_families(numbers.arches)]


def fig_arches(groups, figdir: Path) -> list[Path]:
    """Arch statistics: P(grains per arch) and mean grains / span against R/r,
    with the hole width 2R for comparison.

    One figure ``arches_stats<name>`` per family of groups that agree on every
    model key but R and the grain radius
    (:func:`granclog.analysis.summary.arch_families`).

    Parameters
    ----------
    groups : list of RunGroup
        Groups with at least two arch records (``arch_size`` > 0,
        :func:`granclog.analysis.summary.arch_records`) are drawn.
    figdir : Path
        Folder of the figures (created).

    Returns
    -------
    list of Path
        The PNG and PDF written of each figure; empty without arch records.
    """
    return draw(arches(groups), figdir)


def draw(points, figdir: Path) -> list[Path]:
    """Draw the :class:`granclog.analysis.summary.ArchPoint` list, a figure per
    family (nothing when empty)."""
    return [p for name, pts in arch_families(points) for p in _draw_family(name, pts, figdir)]


def _draw_family(name: str, points, figdir: Path) -> list[Path]:
    fig = arches_figure(points)
    g0 = points[0].group
    fig.suptitle(f"N = {g0.N}, $L_x$ = {g0.Lx:g}{setting_note(name)}", fontsize=8)
    return save(fig, figdir, f"arches_stats{name}")


def arches_figure(points):
    """The arch figure of a non-empty list of :class:`granclog.analysis.summary.ArchPoint`."""
    fig = new_fig(12.0, 3.8)
    a1, a2, a3 = fig.subplots(1, 3)
    for i, p in enumerate(points):
        col, mk = style(i)
        m = p.size_prob > 0
        a1.plot(p.size_values[m], p.size_prob[m], mk + "-", ms=3.5, color=col, mfc="none", lw=0.7,
                label=f"R/r = {p.R_over_r:.2f}")
    a1.set_yscale("log")
    a1.set_xlabel("grains per arch")
    a1.set_ylabel("P(grains per arch)")
    a1.legend(fontsize=7)
    x = np.asarray([p.R_over_r for p in points])
    ms = np.asarray([p.size.mean() for p in points])
    mse = np.asarray([p.mean_grains_ci for p in points], dtype=float)
    a2.errorbar(x, ms, yerr=[ms - mse[:, 0], mse[:, 1] - ms], fmt="o", color="k", ms=4, capsize=2)
    a2.set_xlabel(r"$R/r$")
    a2.set_ylabel("mean grains per arch")
    a2.set_title(f"95% CI ({' / '.join(sorted(set().union(*(p.methods for p in points))))})", fontsize=8)
    pad = 0.06 * (x.max() - x.min()) if x.max() > x.min() else 0.1 * max(x.max(), 0.1)
    xlim = (x.min() - pad, x.max() + pad)
    a2.set_xlim(*xlim)                # the two panels against R/r share their x range
    _span_panel(a3, points, x, xlim)
    return fig


def _span_panel(a3, points, x, xlim):
    sp = np.asarray([p.span.mean() for p in points])
    spe = np.asarray([p.mean_span_ci for p in points], dtype=float)
    a3.errorbar(x, sp, yerr=[sp - spe[:, 0], spe[:, 1] - sp], fmt="s", color="k", ms=4, capsize=2,
                mfc="none", label="mean span")
    # the hole width, across the whole panel (also for a single R), inside the y range
    radii = {p.group.r for p in points}
    hole = np.asarray([2 * p.group.R for p in points])
    if len(radii) == 1:            # 2R = 2 r (R/r): a straight line across the panel
        hx = np.asarray(xlim)
        hole = 2 * radii.pop() * hx
        a3.plot(hx, hole, ":", color="0.4", lw=1.4, label="hole width 2R")
    else:                          # grains of several sizes: 2R at each point
        a3.plot(x, hole, ":", marker="_", ms=10, color="0.4", lw=1.4, label="hole width 2R")
    a3.set_xlim(*xlim)
    ys = np.concatenate([sp, spe.ravel(), hole])
    ys = ys[np.isfinite(ys)]
    y0, y1 = float(ys.min()), float(ys.max())
    m = 0.08 * (y1 - y0) if y1 > y0 else 0.1 * max(abs(y1), 1.0)
    a3.set_ylim(y0 - m, y1 + m)
    a3.set_xlabel(r"$R/r$")
    a3.set_ylabel("mean arch span")
    a3.legend(fontsize=7, loc="best")
