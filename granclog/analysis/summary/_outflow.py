"""The numbers of Fig. 4 and of the laws figure: P(rho) of each hole size with
its maximum-likelihood tail fit, and <rho>, sigma and P(1) against R/r with
the fitted laws."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from granclog import analysis as an

from ..groups import RunGroup, family_names, outflow_families

__all__ = ["OutflowCurve", "OutflowFamily", "LawsFamily", "tail_fit", "outflow", "laws"]


def tail_fit(rho, min_n: int = 50):
    """ML tail fit of the outflow (:func:`granclog.analysis.fit_tail`, discrete).

    Its ``alpha_err`` is the larger of the ML error (independent samples) and
    the delete-one-batch jackknife (correlated avalanches).

    Returns
    -------
    TailFit or None
        None with fewer than ``min_n`` samples or three distinct values, or
        when the fit fails.
    """
    if len(rho) < min_n or len(np.unique(rho)) < 3:
        return None
    try:
        f = an.fit_tail(rho, discrete=True)
    except ValueError:
        return None
    jk = an.tail_alpha_jackknife(rho, f.xmin)
    if np.isfinite(jk) and jk > f.alpha_err:
        f = dataclasses.replace(f, alpha_err=jk)
    return f


def _tail_laws(fit, rho):
    """The fitted power law and geometric law above ``xmin``, scaled to the
    fraction of samples in the tail: (rho values, power law, geometric)."""
    from scipy.special import zeta

    frac = fit.n_tail / len(rho)
    k = np.unique(np.round(np.geomspace(fit.xmin, max(rho.max(), fit.xmin + 1), 40)))
    q = math.exp(-fit.lam)
    return k, frac * k ** (-fit.alpha) / zeta(fit.alpha, fit.xmin), frac * (1 - q) * q ** (k - fit.xmin)


@dataclass
class OutflowCurve:
    """P(rho) of one group.

    Attributes
    ----------
    group : RunGroup
    rho : ndarray
        Outflow of the complete measured avalanches.
    density : tuple of ndarray
        ``(centres, density, counts)`` log-binned, 10 bins per decade.
    fit : TailFit or None
        :func:`tail_fit`.
    tail_laws : tuple of ndarray or None
        ``(rho, power law, geometric)``: the two fitted laws above ``xmin``,
        scaled to the fraction of samples in the tail.
    """

    group: RunGroup
    rho: np.ndarray = field(repr=False)
    density: tuple = field(repr=False)
    fit: object
    tail_laws: tuple | None = field(repr=False)

    def summary(self) -> dict:
        """The summary.json entry: R, R/r, avalanches, runs, P(1), mean and the tail fit."""
        g, rho = self.group, self.rho
        entry = {"R": g.R, "R_over_r": g.R / g.r, "avalanches": int(len(rho)), "runs": len(g.runs),
                 "P1": float(np.mean(rho == 1)), "mean": float(np.mean(rho))}
        if self.fit is not None:
            entry["tail"] = self.fit.as_dict()
        return entry


@dataclass
class OutflowFamily:
    """The outflow of a family of hole sizes (:func:`granclog.analysis.groups.outflow_families`).

    Attributes
    ----------
    curves : list of OutflowCurve
        Sorted by R.
    name : str
        ``_N<N>_Lx<Lx>[_R<R>]`` and the keys that tell the family apart from
        the others (:func:`granclog.analysis.groups.family_names`): the end of
        its figure's file name.
    """

    curves: list
    name: str = ""

    @property
    def groups(self) -> list:
        """The groups of the family."""
        return [c.group for c in self.curves]

    def summary(self) -> dict:
        """Per group tag its entry."""
        return {c.group.tag: c.summary() for c in self.curves}


def _curve(g):
    rho = g.rho()
    f = tail_fit(rho)
    return OutflowCurve(g, rho, an.log_binned_density(rho, bins_per_decade=10, discrete=True), f,
                        _tail_laws(f, rho) if f is not None else None)


def outflow(groups) -> list[OutflowFamily]:
    """The numbers of Fig. 4: one :class:`OutflowFamily` per family of hole sizes.

    Parameters
    ----------
    groups : iterable of RunGroup
        Groups whose outflow never exceeds 1 are left out.

    Returns
    -------
    list of OutflowFamily
    """
    fams = outflow_families(groups)
    return [OutflowFamily([_curve(g) for g in fam], name) for fam, name in zip(fams, family_names(fams))]


@dataclass
class LawsFamily:
    """<rho>, sigma and P(1) against R/r for one family, with the fitted laws.

    Attributes
    ----------
    groups : list of RunGroup
        The family (groups with fewer than two avalanches are not in the arrays).
    stats : list of OutflowStats
        :func:`granclog.analysis.outflow_stats` of each group in the arrays:
        batch means within each run, and the scatter between runs when there
        are three or more.
    R_over_r : ndarray
        R/r of each entry of ``stats``.
    sigma_R_over_r, sigma, sigma_err : list of float
        The tail exponents of the groups that have a tail fit.
    exp_fit : ExpLawFit or None
        ``A exp(alpha (R/r - 1))`` (:func:`granclog.analysis.fit_mean_outflow`).
    mean_laws : dict
        The alternative laws ``"area"`` and ``"divergence"`` that could be
        fitted (:func:`granclog.analysis.fit_mean_law`).
    sigma_fit : LineFit or None
        ``sigma = k R/r + sigma_0``.
    name : str
        The name of the family of :func:`outflow` (:attr:`OutflowFamily.name`).
    """

    groups: list
    stats: list
    R_over_r: np.ndarray
    sigma_R_over_r: list
    sigma: list
    sigma_err: list
    exp_fit: object = None
    mean_laws: dict = field(default_factory=dict)
    sigma_fit: object = None
    name: str = ""

    @property
    def family_tag(self) -> str:
        """``N<N>_Lx<Lx>`` and the keys that tell the family apart (:attr:`name`
        without its first ``_``): its key in summary.json."""
        return self.name[1:]

    def column(self, name) -> np.ndarray:
        """The field ``name`` of :attr:`stats` (``mean``, ``mean_lo``, ...) as an array."""
        return np.asarray([getattr(s, name) for s in self.stats], dtype=float)

    @property
    def fit_errors(self) -> np.ndarray:
        """Errors of the means used in the fits: zero errors replaced by the largest."""
        err = self.column("mean_err")
        return np.where(err > 0, err, np.max(err[err > 0], initial=1.0))

    def summary(self) -> dict:
        """The summary.json entry: the means with their intervals, the batches
        of the batch-means intervals (``tau_int`` of rho in avalanches, the
        effective sample size ``ess``, the batch length ``batch_len`` and in units
        of tau_int ``batch_tau``, and ``batches_short``: batches under 5 tau_int
        or a run under 50 tau_int, so that the interval covers less than it says),
        P(1), the tail exponents and the fits."""
        s = self.stats
        entry = {"R_over_r": self.R_over_r.tolist(), "mean_rho": [x.mean for x in s],
                 "ci_lo": [x.mean_lo for x in s], "ci_hi": [x.mean_hi for x in s],
                 "ci_method": [x.method for x in s], "run_means": [list(x.run_means) for x in s],
                 "tau_int": [x.tau_int for x in s], "ess": [x.ess for x in s],
                 "batch_len": [x.batch_len for x in s], "batch_tau": [x.batch_tau for x in s],
                 "batches_short": [bool(x.batches_short) for x in s],
                 "P1": [x.p1 for x in s], "P1_err": [x.p1_err for x in s],
                 "sigma_R_over_r": self.sigma_R_over_r, "sigma": self.sigma, "sigma_err": self.sigma_err}
        ef = self.exp_fit
        if ef is not None:
            entry["exp_fit"] = {"alpha": ef.alpha, "alpha_err": ef.alpha_err, "A": ef.A,
                                "A_err": ef.A_err, "chi2": ef.chi2, "dof": ef.dof}
        if self.mean_laws:
            entry["mean_laws"] = {law: {"formula": lf.formula, "params": lf.params, "errors": lf.errors,
                                        "chi2": lf.chi2, "dof": lf.dof}
                                  for law, lf in self.mean_laws.items()}
        lf = self.sigma_fit
        if lf is not None:
            entry["sigma_fit"] = {"k": lf.slope, "k_err": lf.slope_err, "intercept": lf.intercept,
                                  "intercept_err": lf.intercept_err, "chi2": lf.chi2, "dof": lf.dof}
        return entry


def _fit_laws(lf: LawsFamily) -> None:
    """Fill the fits of ``lf`` (those that fail are left out)."""
    x, mean, err = lf.R_over_r, lf.column("mean"), lf.fit_errors
    try:
        lf.exp_fit = an.fit_mean_outflow(x, mean, err)
    except (ValueError, RuntimeError):
        pass
    # beyond the paper: the outlet-area law and a divergence at a critical R/r
    for law in ("area", "divergence"):
        try:
            lf.mean_laws[law] = an.fit_mean_law(x, mean, err, law)
        except (ValueError, RuntimeError):
            continue
    if len(lf.sigma_R_over_r) >= 2:
        try:
            lf.sigma_fit = an.fit_linear(lf.sigma_R_over_r, lf.sigma, lf.sigma_err)
        except ValueError:
            pass


def laws(groups, outflow_numbers=None) -> list[LawsFamily]:
    """The numbers of the laws figure: one :class:`LawsFamily` per family of
    :func:`outflow` with at least two hole sizes of two or more avalanches each.

    Parameters
    ----------
    groups : iterable of RunGroup
    outflow_numbers : list of OutflowFamily, optional
        :func:`outflow` of the same groups, whose tail fits are used; computed
        when not given.

    Returns
    -------
    list of LawsFamily
    """
    if outflow_numbers is None:
        outflow_numbers = outflow(groups)
    out = []
    for fam in outflow_numbers:
        if len({g.R for g in fam.groups}) < 2:
            continue
        curves = [c for c in fam.curves if len(c.rho) >= 2]
        if len(curves) < 2:
            continue
        tails = [c for c in curves if c.fit is not None]
        lf = LawsFamily(
            fam.groups, [an.outflow_stats([r for r in c.group.rho_per_run() if len(r)]) for c in curves],
            np.asarray([c.group.R / c.group.r for c in curves]),
            [c.group.R / c.group.r for c in tails], [c.fit.alpha for c in tails],
            [c.fit.alpha_err for c in tails], name=fam.name)
        _fit_laws(lf)
        out.append(lf)
    return out
