"""Fig. 3: P(Delta s) on log-log axes for each family of sizes, the fitted
slopes against L^-1/2 with their extrapolation, and |Delta x|, |Delta y|."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from granclog.analysis.groups import value_text
from granclog.analysis.summary import displacements

from ._style import fmt, new_fig, save, setting_note, style


def steps(numbers) -> list:
    """The drawing steps (callables of the figure folder that write one figure
    each) of every family of ``numbers.displacements``
    (:class:`granclog.analysis.summary.Summary`): its densities, and its
    components when it has any."""
    return [partial(f, fam) for fam in numbers.displacements
            for f in ((_draw_densities, _draw_components) if fam.has_components else (_draw_densities,))]


def fig_displacements(groups, figdir: Path, disp_range=None, power: float = -0.5) -> list[Path]:
    """Fig. 3: P(Delta s) for the family of sizes, slopes, and their L^power extrapolation.

    Groups with displacement histograms are split into families of equal hole,
    grain radius and dynamics (differing in N and Lx); each family gets its own
    figure pair (``fig3_displacements<name>``, ``fig3_components<name>``: the
    family's name, :attr:`granclog.analysis.summary.DispFamily.name`). The
    extrapolation needs two or more distinct Lx.

    Parameters
    ----------
    groups : list of RunGroup
        Groups without displacement histograms are skipped.
    figdir : Path
        Folder of the figures (created).
    disp_range : (float, float), optional
        Fit range of the slopes; default
        :data:`granclog.analysis.summary.DISP_FIT_DECADES`.
    power : float
        Exponent of the finite-size correction (``L**power``).

    Returns
    -------
    list of Path
        The files written (PNG and PDF of each figure).
    """
    return [p for fam in displacements(groups, disp_range, power) for p in draw(fam, figdir)]


def draw(fam, figdir: Path) -> list[Path]:
    """Draw one :class:`granclog.analysis.summary.DispFamily`:
    the densities with the slopes, and the components when there are any."""
    return _draw_densities(fam, figdir) + (_draw_components(fam, figdir) if fam.has_components else [])


def _draw_densities(fam, figdir: Path) -> list[Path]:
    fig = new_fig(9.0, 4.0)
    ax, ax2 = fig.subplots(1, 2, width_ratios=[1.6, 1.0])
    _densities(ax, fam)
    _extrapolation(ax2, fam)
    return save(fig, figdir, "fig3_displacements" + fam.name)


def _draw_components(fam, figdir: Path) -> list[Path]:
    return save(_components(fam), figdir, "fig3_components" + fam.name)


def _label(g, fam):
    """N and Lx of the curve of ``g``, and the keys that tell it apart from the
    other curves of the family of the same N and Lx (Ly, the burn-in)."""
    twins = [o for o in fam.groups if o is not g and (o.N, o.Lx) == (g.N, g.Lx)]
    keys = [k for k, v in g.setting.items() if any(o.setting[k] != v for o in twins)]
    return f"N = {g.N}, $L_x$ = {g.Lx:g}" + "".join(f", {k} = {value_text(g.setting[k])}" for k in keys)


def _points(ax, dd, i, label):
    """The density ``dd`` as the markers of the ``i``-th series (empty bins left out)."""
    col, mk = style(i)
    m = dd.counts > 0
    ax.plot(dd.centres[m], dd.density[m], mk, ms=3, color=col, mfc="none", mew=0.8, label=label)


def _log_axes(ax, sym):
    """Log-log axes of P(``sym``) against ``sym`` (TeX), legend at the lower left."""
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"${sym}$")
    ax.set_ylabel(f"$P({sym})$")
    ax.legend(fontsize=7, loc="lower left")


def _densities(ax, fam):
    for i, c in enumerate(fam.curves):
        col = style(i)[0]
        dd, lab = c.density, _label(c.group, fam)
        if c.fit is not None:
            lab += f": slope {fmt(c.fit.slope, c.slope_err)}"
            xx = np.geomspace(*c.fit_range, 20)
            yy = 10 ** c.fit(np.log10(xx))
            ax.plot(xx, yy, "-", color="k", lw=2.2, zorder=4)
            ax.plot(xx, yy, "-", color=col, lw=1.2, zorder=5)
        _points(ax, dd, i, lab)
    _log_axes(ax, r"\Delta s")
    c0 = fam.curves[0]
    xr0 = c0.fit_range
    ax.set_title(f"R = {c0.group.R:g}, r = {c0.group.r:.4g}{setting_note(fam.name)}; lines: least "
                 f"squares over {xr0[0]:.0e} ≤ Δs ≤ {xr0[1]:.2g}", fontsize=8)


def _extrapolation(ax2, fam):
    power = fam.power
    ax2.set_xlabel(rf"$L_x^{{{power:g}}}$")
    ax2.set_ylabel(r"$-$slope of $P(\Delta s)$")
    fitted = fam.fitted
    Ls = np.asarray([c.group.Lx for c in fitted], dtype=float)
    Lp = Ls ** power
    if fitted:
        slopes = [-c.fit.slope for c in fitted]
        ax2.errorbar(Lp, slopes, yerr=[c.slope_err for c in fitted], fmt="o", color="k", ms=4,
                     capsize=2, label="measured")
        for L, x, y in zip(Ls, Lp, slopes):
            ax2.annotate(f"{L:g}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ext = fam.extrapolation
    if ext is not None:
        xx = np.linspace(0, max(Lp) * 1.1, 50)
        ax2.plot(xx, ext.fit(xx), "-", color="#d1495b", lw=1)
        ax2.errorbar([0], [ext.value], yerr=[ext.value_err] if np.isfinite(ext.value_err) else None,
                     fmt="s", color="#d1495b", ms=5, capsize=3,
                     label=rf"$L\to\infty$: {fmt(ext.value, ext.value_err)}")
    ax2.axhline(0.97, color="0.4", lw=0.8, ls="--", label="paper: 0.97 ± 0.05")
    ax2.axhspan(0.92, 1.02, color="0.85", zorder=0)
    ax2.set_xlim(left=-0.01)
    ax2.legend(fontsize=7, loc="best")
    ax2.set_title("finite-size extrapolation", fontsize=8)


def _components(fam):
    fig = new_fig(9.0, 3.8)
    axes = fig.subplots(1, 2, sharey=True)
    curves = [c for c in fam.curves if c.has_components]
    for a, (lab, sym) in zip(axes, (("x", r"|\Delta x|"), ("y", r"|\Delta y|"))):
        for i, c in enumerate(curves):
            dd, f = c.components[lab]
            if dd is None:
                continue
            txt = _label(c.group, fam)
            if f is not None:
                txt += f": slope {fmt(f.slope, f.slope_err)}"
            _points(a, dd, i, txt)
        _log_axes(a, sym)
    return fig
