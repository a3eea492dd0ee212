"""Fig. 2: P(phi), initial deposit against steady state, at the stored bin
width and rebinned to 5 deg."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from granclog.analysis.summary import Angles, angles

from ._style import new_fig, save, setting_note


def steps(numbers) -> list:
    """One drawing step (a callable of the figure folder that writes one
    figure) per group of ``numbers`` (:class:`granclog.analysis.summary.Summary`)
    with contact angles."""
    return [partial(draw, a) for g in numbers.groups if (a := numbers.angles(g)) is not None]


def fig_angles(group, figdir: Path) -> list[Path]:
    """Fig. 2: P(phi) of the initial deposit and of the steady state.

    Parameters
    ----------
    group : RunGroup
        Its ``angles_initial`` and steady-state ``angles`` histograms are
        summed (:func:`granclog.analysis.summary.angles`).
    figdir : Path
        Folder of the figure (created).

    Returns
    -------
    list of Path
        The PNG and PDF written; empty when neither histogram holds counts.

    Notes
    -----
    One panel at the stored bin width and, when it divides 5 deg, a second
    one rebinned to 5-deg bins centred on the multiples of 5.
    """
    return draw(angles(group), figdir)


def draw(a: Angles | None, figdir: Path) -> list[Path]:
    """Draw the numbers of :func:`granclog.analysis.summary.angles` (nothing for None)."""
    if a is None:
        return []
    fig = new_fig(5.0 * len(a.panels), 3.6)
    axes = fig.subplots(1, len(a.panels), squeeze=False)[0]
    for ax, p in zip(axes, a.panels):
        _panel(ax, p)
    axes[0].legend(fontsize=7, loc="upper right")
    g = a.group
    fig.suptitle(f"contact angles: N = {g.N}, $L_x$ = {g.Lx:g}, R = {g.R:g}{setting_note(g.suffix)}; "
                 f"steady state averaged over {a.samples} configurations, {len(g.runs)} run(s)",
                 fontsize=8)
    return save(fig, figdir, f"fig2_angles_{g.tag}")


def _panel(ax, p):
    c = p.centres
    o = np.argsort(c)
    bd = p.bin_deg
    if p.initial is not None:
        ax.plot(c[o], p.initial[o], "o", ms=2.2 if bd < 3 else 3.5, color="k", label="initial (BDRM)")
    if p.steady is not None:
        ax.plot(c[o], p.steady[o], "o", ms=3.0 if bd < 3 else 4.5, mfc="none", mec="#d1495b",
                mew=0.8, label="steady state")
    ax.axhline(bd / 360.0, color="0.5", lw=0.7, ls=":", label="uniform")
    ax.set_xlim(0, 360)
    ax.set_xticks(np.arange(0, 361, 60))
    ax.set_xlabel(r"$\phi$ (degrees)")
    ax.set_ylabel(r"$P(\phi)$")
    if p.start_deg:
        ax.set_title(f"{bd:g}° bins [{bd:g}k{p.start_deg:+g}°, {bd:g}k{p.start_deg + bd:+g}°): "
                     f"centred on multiples of {bd:g}°", fontsize=9)
    else:
        ax.set_title(f"{bd:g}° bins", fontsize=9)
    ymax = max(np.max(p.initial) if p.initial is not None else 0,
               np.max(p.steady) if p.steady is not None else 0)
    ax.set_ylim(0, max(0.03 if bd <= 1.0 else 0.0, 1.08 * ymax))
