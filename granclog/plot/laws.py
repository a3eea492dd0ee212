"""The laws figure: <rho> against R/r with exp(alpha (R/r - 1)) and the
alternative laws, sigma against R/r with a straight line, P(1) against R/r."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from granclog.analysis.summary import laws

from ._style import fmt, new_fig, plain_log_ticks, save, setting_note

#: Line style, colour and label template of the alternative laws of the mean.
_MEAN_LAWS = {
    "area": ("--", "#2e86ab", r"$A\,e^{{C (R/r)^2}}$, $C$ = {C}"),
    "divergence": (":", "#3d8b37", r"$A\,(x_c - R/r)^{{-\gamma}}$, $x_c$ = {xc}, $\gamma$ = {gamma}"),
}


def steps(numbers) -> list:
    """One drawing step (a callable of the figure folder that writes one
    figure) per family of ``numbers.laws`` (:class:`granclog.analysis.summary.Summary`),
    whose tail exponents are those of ``numbers.outflow``."""
    return [partial(draw, lf) for lf in numbers.laws]


def fig_laws(groups, figdir: Path) -> list[Path]:
    """<rho> vs R/r with exp(alpha (R/r-1)), sigma vs R/r with a line, P(1) vs R/r.

    One figure per family of Fig. 4 with at least two hole sizes of two or
    more avalanches each (:func:`granclog.analysis.summary.laws`); the
    alternative laws of :data:`granclog.analysis.MEAN_LAWS` are drawn too.

    Parameters
    ----------
    groups : list of RunGroup
    figdir : Path
        Folder of the figures (created).

    Returns
    -------
    list of Path
        The files written.
    """
    return [p for lf in laws(groups) for p in draw(lf, figdir)]


def draw(lf, figdir: Path) -> list[Path]:
    """Draw one :class:`granclog.analysis.summary.LawsFamily`."""
    return save(laws_figure(lf), figdir, f"laws_outflow{lf.name}")


def _chi2(f) -> str:
    return rf", $\chi^2$/dof = {f.chi2:.1f}/{f.dof}" if f.dof > 0 else ""


def laws_figure(lf):
    """The figure of one :class:`granclog.analysis.summary.LawsFamily`."""
    fig = new_fig(11.0, 4.0)
    a1, a2, a3 = fig.subplots(1, 3)
    _mean_panel(a1, lf)
    _sigma_panel(a2, lf)
    a3.errorbar(lf.R_over_r, lf.column("p1"), yerr=lf.column("p1_err"), fmt="o", color="k", ms=4,
                capsize=2)
    a3.set_xlabel(r"$R/r$")
    a3.set_ylabel(r"$P(1)$")
    a3.set_title("paper: P(1) decreases with R", fontsize=8)
    g0 = lf.groups[0]
    fig.suptitle(f"N = {g0.N}, $L_x$ = {g0.Lx:g}, r = {g0.r:.4g}{setting_note(lf.name)}", fontsize=8)
    return fig


def _mean_panel(a1, lf):
    x, mean = lf.R_over_r, lf.column("mean")
    lo, hi = lf.column("mean_lo"), lf.column("mean_hi")
    methods = sorted({s.method for s in lf.stats})
    a1.errorbar(x, mean, yerr=[mean - lo, hi - mean], fmt="o", color="k", ms=4, capsize=2,
                label=f"measured (95% CI, {' / '.join(methods)})")
    xx = np.linspace(min(1.0, x.min()), x.max() * 1.03, 100)
    ef = lf.exp_fit
    if ef is not None:
        a1.plot(xx, ef(xx), "-", color="#d1495b",
                label=rf"$A\,e^{{\alpha(R/r-1)}}$, $\alpha$ = {fmt(ef.alpha, ef.alpha_err)}" + _chi2(ef))
    # beyond the paper: the outlet-area law and a divergence at a critical R/r
    for law, f in lf.mean_laws.items():
        style, color, label = _MEAN_LAWS[law]
        pv = {k: fmt(v, f.errors[k]) for k, v in f.params.items()}
        a1.plot(xx, f(xx), style, color=color, label=label.format(**pv) + _chi2(f))
    a1.set_yscale("log")
    plain_log_ticks(a1.yaxis)
    a1.set_xlabel(r"$R/r$")
    a1.set_ylabel(r"$\langle\rho\rangle$")
    a1.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    a1.set_title(r"paper: $\alpha$ = 0.7", fontsize=8)


def _sigma_panel(a2, lf):
    xs, sig = lf.sigma_R_over_r, lf.sigma
    if xs:
        a2.errorbar(xs, sig, yerr=lf.sigma_err, fmt="o", color="k", ms=4, capsize=2, label="ML tail fit")
        f = lf.sigma_fit
        if f is not None:
            xx = np.linspace(min(xs) * 0.97, max(xs) * 1.03, 10)
            a2.plot(xx, f(xx), "-", color="#d1495b",
                    label=rf"$\sigma = k\,R/r + \sigma_0$: $k$ = {fmt(f.slope, f.slope_err)}, "
                          rf"$\sigma_0$ = {fmt(f.intercept, f.intercept_err)}" + _chi2(f))
        a2.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    a2.set_xlabel(r"$R/r$")
    a2.set_ylabel(r"$\sigma$")
    a2.set_title(r"$P(\rho)\sim\rho^{-\sigma}$; paper: $\sigma = k\,R/r$, $k$ = 1.6", fontsize=8)
