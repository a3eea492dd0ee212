"""Least-squares straight lines and the finite-size extrapolation.

:func:`fit_linear` (weighted, or ordinary least squares with
``scipy.stats.linregress``), the slope of a log-log density
(:func:`fit_loglog_slope`) and the extrapolation of a size-dependent quantity
in ``L**power`` (:func:`extrapolate_finite_size`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# scipy is imported inside the functions that use it: importing scipy.stats takes
# seconds, and `granclog info` or `--help` should not pay for it

__all__ = ["LineFit", "fit_linear", "fit_loglog_slope", "FiniteSizeFit", "extrapolate_finite_size"]


@dataclass(frozen=True)
class LineFit:
    """``y = slope * x + intercept`` with 1-sigma standard errors.

    ``chi2``/``dof`` are given for weighted fits (``nan`` when unweighted).
    Calling the fit, ``fit(x)``, evaluates the line.

    Attributes
    ----------
    slope, slope_err : float
        Slope and its standard error (nan for an unweighted line through two points).
    intercept, intercept_err : float
        Intercept and its standard error.
    cov : tuple
        2 x 2 covariance of (slope, intercept), as nested tuples.
    n : int
        Number of points.
    chi2 : float
        Chi-square of a weighted fit; nan when unweighted.
    dof : int
        Degrees of freedom, ``n - 2``.
    weighted : bool
        The fit used the stated errors.
    """

    slope: float
    slope_err: float
    intercept: float
    intercept_err: float
    cov: tuple = field(repr=False)
    n: int
    chi2: float = float("nan")
    dof: int = 0
    weighted: bool = False

    def __call__(self, x):
        return self.slope * np.asarray(x, dtype=float) + self.intercept


def fit_linear(x, y, err=None) -> LineFit:
    """Straight-line least squares ``y = k x + b``.

    With ``err`` (1-sigma errors of ``y``) the fit is weighted and the errors of
    ``k, b`` come from the stated ``err`` (``absolute_sigma``); the reduced
    chi-square tells whether the errors are consistent with the scatter.
    Without ``err`` it is ordinary least squares (``scipy.stats.linregress``),
    errors from the residual scatter.

    Parameters
    ----------
    x, y : array_like
        1-D, of equal length >= 2.
    err : float or array_like, optional
        1-sigma errors of ``y`` (broadcast to ``x``), positive and finite.

    Returns
    -------
    LineFit
        Two points without ``err``: the line through them, errors nan.

    Raises
    ------
    ValueError
        Bad shapes, fewer than two points, errors that are not positive and
        finite, or (weighted) degenerate ``x`` values.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError("x and y must be 1-D arrays of the same length")
    if x.size < 2:
        raise ValueError("need at least two points for a line")
    if err is None:
        if x.size == 2:
            k = (y[1] - y[0]) / (x[1] - x[0])
            b = y[0] - k * x[0]
            return LineFit(k, float("nan"), b, float("nan"), ((np.nan, np.nan), (np.nan, np.nan)), 2)
        from scipy import stats

        r = stats.linregress(x, y)
        sxx = np.sum((x - x.mean()) ** 2)
        cov_kb = -x.mean() * r.stderr ** 2 if sxx > 0 else np.nan
        cov = ((r.stderr ** 2, cov_kb), (cov_kb, r.intercept_stderr ** 2))
        return LineFit(float(r.slope), float(r.stderr), float(r.intercept),
                       float(r.intercept_stderr), cov, int(x.size), dof=int(x.size - 2))
    s = np.broadcast_to(np.asarray(err, dtype=float), x.shape)
    if np.any(~np.isfinite(s)) or np.any(s <= 0):
        raise ValueError("errors must be positive and finite")
    w = 1.0 / s ** 2
    # closed-form weighted least squares (same as curve_fit with absolute_sigma)
    S, Sx, Sy = w.sum(), (w * x).sum(), (w * y).sum()
    Sxx, Sxy = (w * x * x).sum(), (w * x * y).sum()
    D = S * Sxx - Sx ** 2
    if D <= 0:
        raise ValueError("degenerate x values")
    k = (S * Sxy - Sx * Sy) / D
    b = (Sxx * Sy - Sx * Sxy) / D
    cov = ((S / D, -Sx / D), (-Sx / D, Sxx / D))
    chi2 = float(np.sum(w * (y - k * x - b) ** 2))
    return LineFit(float(k), float(math.sqrt(S / D)), float(b), float(math.sqrt(Sxx / D)),
                   cov, int(x.size), chi2, int(x.size - 2), True)


def fit_loglog_slope(centres, density, xrange, counts=None) -> LineFit:
    """Least-squares slope of ``log10(density)`` against ``log10(x)``.

    Only bins with ``xrange[0] <= centre <= xrange[1]`` and positive density
    enter. With ``counts`` (the number of samples per bin) the fit is weighted
    by the Poisson error of each bin, ``sigma(log10 P) = 1/(ln10 sqrt(counts))``;
    otherwise all bins weigh the same and the slope error comes from the
    scatter. The returned ``LineFit`` is in log10 units: ``P ~ 10**intercept *
    x**slope``.

    Parameters
    ----------
    centres, density : array_like
        Bin centres and densities (e.g. from :func:`log_binned_density`).
    xrange : (float, float)
        The fitted range of centres, both ends included.
    counts : array_like, optional
        Samples per bin; bins with none are left out.

    Returns
    -------
    LineFit
        Of ``log10(density)`` against ``log10(centre)``.

    Raises
    ------
    ValueError
        Fewer than two usable bins in ``xrange``, or as :func:`fit_linear`.
    """
    c = np.asarray(centres, dtype=float)
    d = np.asarray(density, dtype=float)
    lo, hi = xrange
    m = (c >= lo) & (c <= hi) & (d > 0) & np.isfinite(d)
    if counts is not None:
        n = np.asarray(counts, dtype=float)
        m &= n > 0
    if m.sum() < 2:
        raise ValueError(f"fewer than two non-empty bins in range {xrange}")
    lx, ly = np.log10(c[m]), np.log10(d[m])
    if counts is None:
        return fit_linear(lx, ly)
    return fit_linear(lx, ly, 1.0 / (math.log(10) * np.sqrt(n[m])))


@dataclass(frozen=True)
class FiniteSizeFit:
    """``slope(L) = value + b * L**power``; ``value`` is the L -> infinity limit.

    Calling it, ``fit(L)``, evaluates the line at ``L**power``.

    Attributes
    ----------
    value, value_err : float
        The limit (the intercept) and its error.
    power : float
        The exponent of L.
    fit : LineFit
        The straight line against ``L**power``.
    """

    value: float
    value_err: float
    power: float
    fit: LineFit

    def __call__(self, L):
        return self.fit(np.asarray(L, dtype=float) ** self.power)


def extrapolate_finite_size(L, slopes, errs=None, power: float = -0.5) -> FiniteSizeFit:
    """Extrapolate a size-dependent quantity to ``L -> infinity``.

    Weighted straight line of ``slopes`` against ``L**power`` (``power < 0``);
    the intercept is the limit and its error comes from ``errs`` (ordinary
    least squares from the scatter if ``errs`` is None). With only two sizes the
    line goes through both points and the error comes from ``errs`` alone.

    Parameters
    ----------
    L : array_like
        System sizes (positive).
    slopes : array_like
        The quantity at each size.
    errs : array_like, optional
        Its 1-sigma errors.
    power : float
        Exponent of the correction, negative.

    Returns
    -------
    FiniteSizeFit

    Raises
    ------
    ValueError
        ``power >= 0``, a size that is not positive, or as :func:`fit_linear`.
    """
    if power >= 0:
        raise ValueError("power must be negative, so that L**power -> 0")
    L = np.asarray(L, dtype=float)
    if np.any(L <= 0):
        raise ValueError("sizes must be positive")
    f = fit_linear(L ** power, slopes, errs)
    return FiniteSizeFit(value=f.intercept, value_err=f.intercept_err, power=power, fit=f)
