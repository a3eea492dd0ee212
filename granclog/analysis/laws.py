"""Laws of the mean outflow in the hole size, ``<rho>(R/r)``.

The paper's exponential (:func:`fit_mean_outflow`) and the alternatives of
:data:`MEAN_LAWS` (:func:`fit_mean_law`), weighted fits with
``scipy.optimize.curve_fit`` (imported inside the function).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .fits import fit_linear

__all__ = ["ExpLawFit", "fit_mean_outflow", "MEAN_LAWS", "MeanLawFit", "fit_mean_law"]


@dataclass(frozen=True)
class ExpLawFit:
    """``<rho> = A exp(alpha (R/r - 1))`` with 1-sigma errors.

    Calling the fit, ``fit(R_over_r)``, evaluates the law.

    Attributes
    ----------
    alpha, alpha_err : float
        Exponent and its error.
    A, A_err : float
        Prefactor and its error.
    chi2 : float
        Chi-square of the weighted fit.
    dof : int
        Degrees of freedom (points - 2).
    cov : tuple
        Covariance of (A, alpha), as nested tuples.
    """

    alpha: float
    alpha_err: float
    A: float
    A_err: float
    chi2: float
    dof: int
    cov: tuple = field(repr=False)

    def __call__(self, R_over_r):
        return self.A * np.exp(self.alpha * (np.asarray(R_over_r, dtype=float) - 1.0))


def fit_mean_outflow(R_over_r, mean_rho, err) -> ExpLawFit:
    """Weighted fit of ``<rho> = A exp(alpha (R/r - 1))``: ``fit_mean_law``
    with the paper's law, as an :class:`ExpLawFit`.

    Parameters
    ----------
    R_over_r, mean_rho, err : array_like
        Hole sizes in grain radii, mean outflows and their 1-sigma errors.

    Returns
    -------
    ExpLawFit

    Raises
    ------
    ValueError, RuntimeError
        As :func:`fit_mean_law`.
    """
    f = fit_mean_law(R_over_r, mean_rho, err, "paper")
    return ExpLawFit(alpha=f.params["alpha"], alpha_err=f.errors["alpha"], A=f.params["A"],
                     A_err=f.errors["A"], chi2=f.chi2, dof=f.dof, cov=f.cov)


@dataclass(frozen=True)
class MeanLawFit:
    """A weighted fit of one law for ``<rho>(R/r)``: parameter values and
    1-sigma errors by name, chi^2 and degrees of freedom.

    Calling the fit, ``fit(R_over_r)``, evaluates the law.

    Attributes
    ----------
    law : str
        Its name in :data:`MEAN_LAWS`.
    formula : str
        The law as text.
    params, errors : dict
        Parameter values and their 1-sigma errors, by name, in the law's order.
    chi2 : float
        Chi-square of the fit.
    dof : int
        Degrees of freedom (points - parameters).
    cov : tuple
        Covariance of the parameters, as nested tuples.
    """

    law: str
    formula: str
    params: dict
    errors: dict
    chi2: float
    dof: int
    cov: tuple = field(repr=False)

    def __call__(self, R_over_r):
        return MEAN_LAWS[self.law][2](np.asarray(R_over_r, dtype=float), *self.params.values())


def _law_paper(x, A, alpha):
    return A * np.exp(alpha * (x - 1.0))


def _law_gauss(x, A, C):
    return A * np.exp(C * x * x)


def _law_divergence(x, A, xc, gamma):
    with np.errstate(invalid="ignore", divide="ignore"):
        return A * np.power(np.where(xc > x, xc - x, np.nan), -gamma)


#: name -> (formula, parameter names, model): the paper's exponential in R/r;
#: exp(C (R/r)^2), the mean discharge growing with the outlet area in 2D
#: (Thomas & Durian, PRL 114, 178001, 2015: no clogging transition); a power
#: law diverging at a critical outlet (Zuriguel et al. 2005, Janda et al. 2008).
MEAN_LAWS = {
    "paper": ("A exp(alpha (R/r - 1))", ("A", "alpha"), _law_paper),
    "area": ("A exp(C (R/r)^2)", ("A", "C"), _law_gauss),
    "divergence": ("A (xc - R/r)^(-gamma)", ("A", "xc", "gamma"), _law_divergence),
}


def fit_mean_law(R_over_r, mean_rho, err, law: str = "paper") -> MeanLawFit:
    """Weighted least-squares fit of one of :data:`MEAN_LAWS` to ``<rho>(R/r)``.

    ``err`` are the 1-sigma errors of the means; parameter errors come from
    them (``scipy.optimize.curve_fit`` with ``absolute_sigma=True``). Start
    values: a straight line through ``log <rho>`` against R/r or (R/r)^2; for
    the divergence, xc is scanned over a grid above the largest R/r and the
    best straight line of ``log <rho>`` against ``log(xc - R/r)`` seeds the fit.

    Parameters
    ----------
    R_over_r, mean_rho : array_like
        Hole sizes in grain radii and mean outflows (positive), of equal length.
    err : float or array_like
        1-sigma errors of the means (positive, finite).
    law : {"paper", "area", "divergence"}
        The law (:data:`MEAN_LAWS`).

    Returns
    -------
    MeanLawFit

    Raises
    ------
    ValueError
        An unknown law, fewer points than parameters or arrays of unequal
        length, or means or errors that are not positive.
    RuntimeError
        ``curve_fit`` did not converge.
    """
    if law not in MEAN_LAWS:
        raise ValueError(f"unknown law {law!r}; one of {sorted(MEAN_LAWS)}")
    formula, names, model = MEAN_LAWS[law]
    x = np.asarray(R_over_r, dtype=float)
    y = np.asarray(mean_rho, dtype=float)
    s = np.broadcast_to(np.asarray(err, dtype=float), x.shape).copy()
    if x.shape != y.shape or x.size < len(names):
        raise ValueError(f"need at least {len(names)} (R/r, <rho>) points of equal length")
    if np.any(y <= 0) or np.any(s <= 0) or not np.all(np.isfinite(s)):
        raise ValueError("means and errors must be positive")
    ly, ls = np.log(y), s / y
    if law == "paper":
        st = fit_linear(x - 1.0, ly, ls)
        p0 = (math.exp(st.intercept), st.slope)
    elif law == "area":
        st = fit_linear(x * x, ly, ls)
        p0 = (math.exp(st.intercept), st.slope)
    else:
        best = None
        for xc in x.max() + np.geomspace(1e-3, 1e2, 200) * max(x.max() - x.min(), 1e-3):
            st = fit_linear(np.log(xc - x), ly, ls)
            if best is None or st.chi2 < best[0]:
                best = (st.chi2, xc, st)
        _, xc, st = best
        p0 = (math.exp(st.intercept), xc, -st.slope)
    from scipy import optimize

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optimize.OptimizeWarning)
        kw = {}
        if law == "divergence":
            kw["bounds"] = ([0.0, x.max() + 1e-9, -np.inf], [np.inf, np.inf, np.inf])
        popt, pcov = optimize.curve_fit(model, x, y, p0=p0, sigma=s, absolute_sigma=True,
                                        maxfev=20000, **kw)
    chi2 = float(np.sum(((y - model(x, *popt)) / s) ** 2))
    perr = np.sqrt(np.diag(pcov))
    return MeanLawFit(law=law, formula=formula, params=dict(zip(names, map(float, popt))),
                      errors=dict(zip(names, map(float, perr))), chi2=chi2,
                      dof=int(x.size - len(names)), cov=tuple(map(tuple, pcov)))
