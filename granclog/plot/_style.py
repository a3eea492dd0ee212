"""What the figures share: colours and markers, Agg figures and their files,
number formats, the setting in a title, and tick formats of log axes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import (FixedLocator, FuncFormatter, LogLocator, MaxNLocator, NullFormatter,
                               NullLocator)

from granclog.analysis.groups import suffix_items

MARKERS = "osD^v<>ph*"
COLORS = ["#1b4f9c", "#d1495b", "#2e8540", "#edae49", "#6a4c93", "#00798c", "#8c564b", "#444444"]


def style(i: int) -> tuple[str, str]:
    """(colour, marker) of the ``i``-th series of a figure."""
    return COLORS[i % len(COLORS)], MARKERS[i % len(MARKERS)]


def new_fig(w, h, layout="constrained") -> Figure:
    """A ``w`` x ``h`` inch figure on an Agg canvas (no pyplot, no global state)."""
    fig = Figure(figsize=(w, h), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save(fig, figdir: Path, name: str) -> list[Path]:
    """Write ``fig`` as ``figdir/name.png`` (150 dpi) and ``.pdf``; return both paths."""
    figdir.mkdir(parents=True, exist_ok=True)
    out = []
    for ext in ("png", "pdf"):
        p = figdir / f"{name}.{ext}"
        fig.savefig(p, dpi=150 if ext == "png" else None)
        out.append(p)
    return out


def fmt(v, e, digits=2) -> str:
    """``v ± e`` to the first two significant digits of ``e``; ``v`` alone (to
    ``digits`` decimals) when ``e`` is missing, not finite or not positive."""
    if e is None or not np.isfinite(e) or e <= 0:
        return f"{v:.{digits}f}"
    d = max(0, -int(math.floor(math.log10(e))) + 1)
    d = min(d, 6)
    return f"{v:.{d}f} ± {e:.{d}f}"


def setting_note(name: str) -> str:
    """``"; edge = line, delta = 0.05"``: the keys that tell a figure's data apart
    from those of the figures beside it (the ``_<key>=<value>`` parts of its
    name, :func:`granclog.analysis.groups.family_names`), for its title; "" for none."""
    items = suffix_items(name)
    return "; " + ", ".join(f"{k} = {v}" for k, v in items) if items else ""


def plain_log_ticks(axis):
    """Plain numbers (2, 5, 10, ...) instead of 2x10^0 on a log axis of small range."""
    def minor(v, _):
        m = v / 10 ** math.floor(math.log10(v) + 1e-9) if v > 0 else 0
        return f"{v:g}" if round(m) in (2, 3, 5) and abs(m - round(m)) < 1e-6 else ""

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(FuncFormatter(minor))


def readable_log_xticks(ax, max_ticks: int = 5):
    """A few labelled ticks on a log x axis, as plain numbers (45, 100, 2000).

    Never the crowded 4.4x10^1 4.6x10^1 ... that matplotlib puts on the minor
    ticks when the data span less than a decade or two. Below a decade: the
    most (up to ``max_ticks``, none closer than 1/7 of the axis) of 1-2-5 steps
    or round values evenly spaced in x; then 1-2-5 steps while they are at most
    seven (about two decades); beyond, whole decades, thinned to
    ``max_ticks`` + 1. Minor ticks (unlabelled) only on axes beyond a decade.
    """
    lo, hi = ax.get_xlim()
    if not (lo > 0 and hi > lo):
        return
    ax.set_xlim(lo, hi)                         # freeze: the ticks are for these limits
    ratio = hi / lo
    k = np.arange(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
    one_two_five = (10.0 ** k[:, None] * np.array([1.0, 2.0, 5.0])).ravel()
    one_two_five = one_two_five[(one_two_five >= lo) & (one_two_five <= hi)]
    if ratio < 10:
        # the most ticks, up to max_ticks, no two closer than 1/7 of the axis, of:
        # 1-2-5 steps, or round values evenly spaced in x (which crowd to the right
        # on a log axis)
        span = math.log10(ratio)

        def fits(t):
            return len(t) <= max_ticks and (len(t) < 2 or np.diff(np.log10(t)).min() >= span / 7)

        cands = [one_two_five]
        for nb in range(max_ticks + 1, 0, -1):
            t = MaxNLocator(nbins=nb, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
            cands.append(t[(t >= lo) & (t <= hi)])
        ax.xaxis.set_major_locator(FixedLocator(max((t for t in cands if fits(t)), key=len,
                                                    default=np.zeros(0))))
        ax.xaxis.set_minor_locator(NullLocator())
    else:
        if len(one_two_five) <= 7:          # 1-2-5 steps, short labels (two decades or so)
            ax.xaxis.set_major_locator(FixedLocator(one_two_five))
        else:
            ax.xaxis.set_major_locator(LogLocator(base=10, numticks=max_ticks + 1))
        ax.xaxis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10) * 1.0, numticks=12))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.4g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
