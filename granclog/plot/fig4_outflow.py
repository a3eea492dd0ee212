"""Fig. 4: P(rho) on log-log axes for each family of hole sizes, with the
maximum-likelihood tail fits."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from granclog.analysis.summary import outflow

from ._style import fmt, new_fig, save, setting_note, style


def steps(numbers) -> list:
    """One drawing step (a callable of the figure folder that writes one
    figure) per family of ``numbers.outflow`` (:class:`granclog.analysis.summary.Summary`)."""
    return [partial(draw, fam) for fam in numbers.outflow]


def fig_outflow(groups, figdir: Path) -> list[Path]:
    """Fig. 4: P(rho) on log-log axes for each R family, with tail fits.

    A family is the groups that agree on every model key but R, each drawn as
    ``fig4_outflow<name>`` (:attr:`granclog.analysis.summary.OutflowFamily.name`:
    N, Lx, and the keys that tell it apart from the other families); groups
    whose outflow never exceeds 1 (no grain passes the hole) are left out
    (:func:`granclog.analysis.summary.outflow`).

    Parameters
    ----------
    groups : list of RunGroup
    figdir : Path
        Folder of the figures (created).

    Returns
    -------
    list of Path
        The files written (PNG and PDF per family).
    """
    return [p for fam in outflow(groups) for p in draw(fam, figdir)]


def draw(fam, figdir: Path) -> list[Path]:
    """Draw one :class:`granclog.analysis.summary.OutflowFamily`."""
    fig = new_fig(6.4, 4.6)
    ax = fig.add_subplot()
    dmin, dmax = np.inf, 0.0
    for i, cv in enumerate(fam.curves):
        g, f = cv.group, cv.fit
        col, mk = style(i)
        c, d, n = cv.density
        m = n > 0
        dmin, dmax = min(dmin, d[m].min()), max(dmax, d[m].max())
        lab = f"R = {g.R:g} (R/r = {g.R / g.r:.2f})"
        if f is not None:
            lab += (rf": $\sigma$ = {fmt(f.alpha, f.alpha_err)}, $\rho_{{min}}$ = {f.xmin:g}; "
                    f"LR {f.R:+.1f} (p = {f.p:.2g})")
            k, power_law, geometric = cv.tail_laws
            ax.plot(k, power_law, "-", color=col, lw=1.0)
            ax.plot(k, geometric, ":", color=col, lw=1.0)
        ax.plot(c[m], d[m], mk, ms=3.5, color=col, mfc="none", mew=0.9, label=lab)
    ax.set_xscale("log")
    ax.set_yscale("log")
    if dmin < np.inf:
        ax.set_ylim(0.2 * dmin, 2.0 * dmax)
    ax.set_xlabel(r"$\rho$")
    ax.set_ylabel(r"$P(\rho)$")
    g0 = fam.groups[0]
    ax.set_title(f"N = {g0.N}, $L_x$ = {g0.Lx:g}, r = {g0.r:.4g}{setting_note(fam.name)}\n"
                 r"solid: power law above $\rho_{min}$, dotted: geometric (ML fits); "
                 "LR > 0 favours the power law", fontsize=8)
    ax.legend(fontsize=7, loc="lower left")
    return save(fig, figdir, f"fig4_outflow{fam.name}")
