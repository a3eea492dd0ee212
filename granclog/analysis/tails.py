"""Maximum-likelihood tail fits with the ``powerlaw`` package.

Power law above ``xmin`` against the exponential (geometric for discrete
data) alternative, with the normalised log-likelihood ratio test (Clauset,
Shalizi & Newman 2009; :func:`fit_tail`), and a delete-one-batch jackknife of
the exponent for correlated series (:func:`tail_alpha_jackknife`).
``powerlaw`` is imported inside :func:`fit_tail`: it is slow to import.
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from dataclasses import asdict, dataclass

import numpy as np

from .binning import is_integer_valued

__all__ = ["TailFit", "fit_tail", "tail_alpha_jackknife", "ALPHA_RANGE"]


@dataclass(frozen=True)
class TailFit:
    """Maximum-likelihood fit of a distribution's tail above ``xmin``.

    ``alpha`` is the power-law exponent (the paper's sigma for ``P(rho)``),
    ``alpha_err`` its standard error ``(alpha-1)/sqrt(n_tail)`` (Clauset et al.
    2009, eq. 3.2). ``lam`` is the exponential rate of the alternative,
    ``p(x) ~ exp(-lam x)`` above ``xmin`` (for discrete data the geometric law
    ``(1-e^-lam) e^{-lam (x-xmin)}``), ``lam_err`` its asymptotic standard
    error from the Fisher information (``lam/sqrt(n_tail)`` for the continuous
    law, ``(1-q)/sqrt(n_tail q)`` with ``q = e^-lam`` for the geometric one).
    ``R`` is the normalised log-likelihood
    ratio power law vs exponential (``R > 0``: power law more likely), ``p`` its
    two-sided significance (Vuong test). ``verdict`` reads the test at
    ``p < 0.1``.

    Attributes
    ----------
    alpha, alpha_err : float
        Power-law exponent and its standard error.
    xmin : float
        Lower bound of the fitted tail.
    xmin_fixed : bool
        ``xmin`` was given, not estimated.
    n_tail : int
        Samples in the tail.
    n : int
        Positive samples (up to ``xmax``).
    lam, lam_err : float
        Rate of the exponential (geometric) alternative and its error.
    R, p : float
        Normalised log-likelihood ratio and its significance.
    verdict : str
        ``"power law favoured"``, ``"exponential favoured"`` or ``"cannot tell"``.
    discrete : bool
        The data were fitted as integers.
    ks_D : float
        Kolmogorov-Smirnov distance between the tail and the power-law fit.
    """

    alpha: float
    alpha_err: float
    xmin: float
    xmin_fixed: bool
    n_tail: int
    n: int
    lam: float
    lam_err: float
    R: float
    p: float
    verdict: str
    discrete: bool
    ks_D: float

    def as_dict(self) -> dict:
        """The fields as a plain dict."""
        return asdict(self)


def _verdict(R: float, p: float, threshold: float = 0.1) -> str:
    if not np.isfinite(p) or p >= threshold:
        return "cannot tell"
    return "power law favoured" if R > 0 else "exponential favoured"


#: Range searched for the power-law exponent. ``powerlaw`` defaults to
#: ``[0, 3]``, which silently caps steep tails (such as P(rho) at small R) at 3.
ALPHA_RANGE = (1.0 + 1e-6, 20.0)


def _pl_fit(powerlaw, x, discrete, xmin, xmax):
    return powerlaw.Fit(x, discrete=discrete, xmin=xmin, xmax=xmax,
                        estimate_discrete=False if discrete else None,
                        parameter_ranges={"alpha": list(ALPHA_RANGE)}, verbose=0)


def _xmin_candidates(x, xmin_range, max_candidates, min_tail):
    """Candidate xmin values: unique samples (in range, leaving >= min_tail above),
    thinned to about ``max_candidates`` values evenly spaced in log x."""
    u = np.unique(x)
    if xmin_range is not None:
        u = u[(u >= min(xmin_range)) & (u < max(xmin_range))]
    if u.size == 0:
        return u
    n_above = x.size - np.searchsorted(x, u, side="left")
    u = u[n_above >= min_tail]
    if u.size > max_candidates:
        grid = np.geomspace(u[0], u[-1], max_candidates)
        idx = np.unique(np.clip(np.searchsorted(u, grid), 0, u.size - 1))
        u = u[idx]
    return u


def _best_xmin(powerlaw, x, discrete, xmax, cands):
    """The candidate xmin whose power-law fit has the smallest KS distance D."""
    if cands.size == 0:
        raise ValueError("no candidate xmin leaves enough samples in the tail")
    best, best_D = None, np.inf
    for c in cands:
        d = float(_pl_fit(powerlaw, x, discrete, float(c), xmax).power_law.D)
        if np.isfinite(d) and d < best_D:
            best, best_D = float(c), d
    if best is None:
        raise ValueError("power-law fit failed for every candidate xmin")
    return best


def _lam_err(lam, nt, discrete):
    """Asymptotic standard error of the exponential (geometric) rate from nt tail samples."""
    if discrete:
        q = math.exp(-lam)
        return (1 - q) / math.sqrt(nt * q) if 0 < q < 1 else float("nan")
    return lam / math.sqrt(nt)


def _fit_samples(samples, discrete, xmax):
    """The samples a tail fit uses: the finite positive ones up to ``xmax``, sorted.

    Raises ValueError for fewer than 10 of them, or for non-integers when ``discrete``.
    """
    x = np.asarray(samples, dtype=float).ravel()
    x = np.sort(x[np.isfinite(x) & (x > 0)])
    if xmax is not None:
        x = x[x <= xmax]
    if x.size < 10:
        raise ValueError(f"too few positive samples for a tail fit ({x.size})")
    if discrete and not is_integer_valued(x):
        raise ValueError("discrete=True but the samples are not integers")
    return x


def fit_tail(samples, discrete: bool = True, xmin=None, xmax=None,
             xmin_range=None, max_candidates: int = 60, min_tail: int = 50) -> TailFit:
    """Fit a power law above ``xmin`` and compare it with an exponential tail.

    Uses ``powerlaw.Fit`` (Clauset, Shalizi & Newman 2009; Alstott et al. 2014)
    for every fit and for the likelihood-ratio test.

    Parameters
    ----------
    samples : array_like
        Positive samples (non-positive ones are dropped).
    discrete : bool
        Integer data. The power law is then the discrete (Hurwitz-zeta
        normalised) law fitted *exactly* by numerical maximum likelihood
        (``estimate_discrete=False``), and the exponential alternative is the
        discrete one ``powerlaw`` uses for ``discrete=True``, i.e. the geometric
        law ``P(k) = (1 - e^-lam) e^{-lam (k - xmin)}``, ``k >= xmin``.
    xmin : float, optional
        Lower bound of the tail. Default: estimated as in Clauset et al. by
        minimising the Kolmogorov-Smirnov distance ``D`` between the data above
        ``xmin`` and its power-law fit. ``powerlaw`` tries every unique value,
        which costs minutes for 10^5 distinct values; here, when there are more
        than ``max_candidates`` candidates, they are thinned to about that many
        unique values evenly spaced in ``log x``, each fitted by ``powerlaw``.
        Candidates leave at least ``min_tail`` samples in the tail.
    xmax : float, optional
        Upper bound of the fitted range (default none).
    xmin_range : (float, float), optional
        Range searched for ``xmin`` when it is estimated (lower end included,
        upper end excluded).
    max_candidates : int
        About how many candidate ``xmin`` values are tried.
    min_tail : int
        Samples a candidate ``xmin`` must leave in the tail (at most half of
        the samples are asked for).

    Returns
    -------
    TailFit
        With ``alpha`` searched in :data:`ALPHA_RANGE` (not ``powerlaw``'s
        default ``[0, 3]``).

    Raises
    ------
    ValueError
        Fewer than 10 positive samples (up to ``xmax``), ``discrete=True``
        with non-integer samples, no candidate ``xmin`` (in ``xmin_range``,
        leaving enough samples in the tail), or a power-law fit that fails
        for every candidate.
    """
    import powerlaw  # imported here: it is slow to import

    x = _fit_samples(samples, discrete, xmax)
    sink = io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stdout(sink), \
            contextlib.redirect_stderr(sink), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        if xmin is None:
            cands = _xmin_candidates(x, xmin_range, max_candidates, min(min_tail, x.size // 2))
            use_xmin = _best_xmin(powerlaw, x, discrete, xmax, cands)
        else:
            use_xmin = float(xmin)
        fit = _pl_fit(powerlaw, x, discrete, use_xmin, xmax)
        pl = fit.power_law
        ex = fit.exponential
        R, p = fit.distribution_compare("power_law", "exponential", normalized_ratio=True)
        alpha, alpha_err, lam = float(pl.alpha), float(pl.standard_err), float(ex.Lambda)
        D = float(pl.D)
    R, p = float(R), float(p)
    nt = int(fit.n_tail)
    return TailFit(alpha=alpha, alpha_err=alpha_err, xmin=float(fit.xmin),
                   xmin_fixed=xmin is not None, n_tail=nt, n=int(x.size),
                   lam=lam, lam_err=_lam_err(lam, nt, discrete), R=R, p=p, verdict=_verdict(R, p),
                   discrete=bool(discrete), ks_D=D)


def tail_alpha_jackknife(samples, xmin: float, n_batches: int = 20, discrete: bool = True) -> float:
    """Standard error of the tail exponent from a delete-one-batch jackknife.

    ``samples`` in their time order (one run, or runs one after another) are
    cut into ``n_batches`` consecutive batches; the power law is refitted
    (``fit_tail`` at the fixed ``xmin``) without each batch in turn. Unlike
    ``TailFit.alpha_err``, which counts every tail sample as independent, this
    sees correlations shorter than a batch.

    Parameters
    ----------
    samples : array_like
        The samples, in time order.
    xmin : float
        Fixed lower bound of the tail (e.g. ``fit_tail(samples).xmin``).
    n_batches : int
        Number of consecutive batches.
    discrete : bool
        As for :func:`fit_tail`.

    Returns
    -------
    float
        ``sqrt((k-1)/k * sum((alpha_i - mean)**2))`` over the ``k`` refits;
        nan when a refit fails (ValueError of :func:`fit_tail`).
    """
    x = np.asarray(samples, dtype=float).ravel()
    parts = np.array_split(np.arange(x.size), n_batches)
    est = []
    for idx in parts:
        keep = np.ones(x.size, dtype=bool)
        keep[idx] = False
        try:
            est.append(fit_tail(x[keep], discrete=discrete, xmin=xmin).alpha)
        except ValueError:
            return float("nan")
    a = np.asarray(est)
    k = a.size
    return float(math.sqrt((k - 1) / k * np.sum((a - a.mean()) ** 2)))
