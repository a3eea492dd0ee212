"""Statistical analysis of granclog measurements.

Pure numpy / scipy / powerlaw; no plotting here (see :mod:`granclog.plot`).

What is in here, and which library does the work:

- log-binned densities of raw samples (:func:`log_binned_density`, integer-aware
  for discrete data such as the outflow ``rho``) and of histograms accumulated
  by the engine (:func:`density_from_histogram`, for ``disp_s/x/y``);
- maximum-likelihood tail fits with the ``powerlaw`` package (Clauset, Shalizi &
  Newman 2009): power law above ``xmin`` against the exponential (geometric for
  discrete data) alternative, with the normalised log-likelihood ratio test
  (:func:`fit_tail`);
- least-squares lines: slope of a log-log density (:func:`fit_loglog_slope`),
  weighted straight lines (:func:`fit_linear`), the exponential law of the mean
  outflow (:func:`fit_mean_outflow`, ``scipy.optimize.curve_fit``; two
  alternative laws in :func:`fit_mean_law`) and the
  finite-size extrapolation in ``L**power`` (:func:`extrapolate_finite_size`);
- bootstrap confidence intervals (:func:`bootstrap_ci`, ``scipy.stats.bootstrap``
  for independent samples, a moving-block bootstrap for correlated series);
- means of long-correlated series and of independent runs (:func:`runs_mean_ci`:
  batch means, and the scatter between runs; used for <rho>, P(1) and arches),
  with a test of the batch means' independence (:func:`batch_correlation`);
- contact-angle peak heights and widths (:func:`contact_angle_summary`,
  :func:`rebin`, :func:`l1_distance`).
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

# scipy is imported inside the functions that use it: importing scipy.stats takes
# seconds, and `granclog info` or `--help` should not pay for it

__all__ = [
    "log_binned_density",
    "density_from_histogram",
    "TailFit",
    "fit_tail",
    "LineFit",
    "fit_linear",
    "fit_loglog_slope",
    "bootstrap_ci",
    "ExpLawFit",
    "fit_mean_outflow",
    "MEAN_LAWS",
    "MeanLawFit",
    "fit_mean_law",
    "FiniteSizeFit",
    "extrapolate_finite_size",
    "PeakInfo",
    "AngleSummary",
    "contact_angle_summary",
    "rebin",
    "l1_distance",
    "OutflowStats",
    "outflow_stats",
    "batch_correlation",
    "runs_mean_ci",
    "tail_alpha_jackknife",
]


# --------------------------------------------------------------------------
# log-binned densities
# --------------------------------------------------------------------------

def _is_integer_valued(x: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(x)) and np.all(x == np.round(x)))


def log_binned_density(samples, bins_per_decade: int = 10, xmin=None,
                       discrete: bool | None = None):
    """Log-binned probability density of positive samples.

    Parameters
    ----------
    samples : array_like
        1-D samples. Values ``<= 0`` (and non-finite ones) cannot sit on a log
        axis; they are left out of the bins but still count in the total, so
        that ``sum(density * width)`` is the fraction of samples that fall in
        the bins.
    bins_per_decade : int
        Number of logarithmic bins per factor 10.
    xmin : float, optional
        Lower edge of the first bin; default the smallest positive sample.
        Samples below ``xmin`` are left out of the bins (but counted in the
        total, as above).
    discrete : bool, optional
        Integer data (e.g. ``rho``). Default: detected (all samples integers).
        For discrete data the edges are integers and the bin *width* is the
        number of integers the bin holds, so the density is the probability
        mass per integer, ``P(k)``, directly comparable to a pmf. Narrow bins
        that would hold no integer are merged away, and the last bin ends at
        the largest sample.

    Returns
    -------
    centres : ndarray
        Geometric centre of each bin (for discrete bins: the geometric mean of
        the first and last integer in the bin, so a one-integer bin is centred
        on that integer).
    density : ndarray
        ``counts / (n_total * width)``.
    counts : ndarray of int
        Number of samples in each bin. Bins can be empty (density 0).

    Raises
    ------
    ValueError
        ``bins_per_decade <= 0``, no samples, no positive finite sample, or
        ``xmin <= 0``.
    """
    x = np.asarray(samples, dtype=float).ravel()
    if bins_per_decade <= 0:
        raise ValueError("bins_per_decade must be positive")
    n_total = x.size
    if n_total == 0:
        raise ValueError("no samples")
    pos = x[np.isfinite(x) & (x > 0)]
    if pos.size == 0:
        raise ValueError("no positive samples to bin")
    if discrete is None:
        discrete = _is_integer_valued(pos)
    lo = float(pos.min()) if xmin is None else float(xmin)
    if lo <= 0:
        raise ValueError("xmin must be positive")
    hi = float(pos.max())
    if discrete:
        lo = math.ceil(lo)
        hi = math.floor(hi)
        ndec = max(math.log10((hi + 1) / lo), 0.0)
        nb = max(int(math.ceil(ndec * bins_per_decade)), 1)
        edges = np.unique(np.ceil(lo * 10.0 ** (np.arange(nb + 1) / bins_per_decade)))
        # the last bin ends at the largest sample: its width counts only the
        # integers up to the data maximum
        edges = np.append(edges[edges < hi + 1], hi + 1)
        # integer bin [e_i, e_{i+1}) holds e_i ... e_{i+1}-1
        width = np.diff(edges)
        centres = np.sqrt(edges[:-1] * (edges[1:] - 1))
        counts, _ = np.histogram(pos, bins=edges - 0.5)
    else:
        ndec = max(math.log10(hi / lo), 0.0)
        nb = max(int(math.ceil(ndec * bins_per_decade)), 1)
        edges = lo * 10.0 ** (np.arange(nb + 1) / bins_per_decade)
        edges[-1] = max(edges[-1], hi * (1 + 1e-12))
        width = np.diff(edges)
        centres = np.sqrt(edges[:-1] * edges[1:])
        counts, _ = np.histogram(pos, bins=edges)
    density = counts / (n_total * width)
    return centres, density, counts.astype(np.int64)


def density_from_histogram(edges, counts, total=None):
    """Density from pre-accumulated histogram counts.

    Parameters
    ----------
    edges : array_like, shape (nb+1,)
        Bin edges (log-spaced for the engine's displacement histograms).
    counts : array_like, shape (nb,)
        Counts per bin.
    total : int, optional
        Normalisation. Default ``counts.sum()``, so that
        ``sum(density * width) == 1``. Pass ``counts.sum() + zeros`` (e.g. the
        engine's ``disp_zero``) to normalise over all displacements, exact zeros
        included, which then integrate to ``1 - zeros/total``.

    Returns
    -------
    centres, density, counts : ndarray
        Geometric bin centres (arithmetic if an edge is 0), density
        ``counts / (total * width)``, and the counts as int64.

    Raises
    ------
    ValueError
        Shapes that do not match, edges that do not increase strictly,
        negative counts, or a total that is not positive.
    """
    e = np.asarray(edges, dtype=float)
    c = np.asarray(counts)
    if e.ndim != 1 or c.ndim != 1 or e.size != c.size + 1:
        raise ValueError(f"edges ({e.shape}) must have one more entry than counts ({c.shape})")
    if np.any(np.diff(e) <= 0):
        raise ValueError("edges must increase strictly")
    if np.any(c < 0):
        raise ValueError("counts must be non-negative")
    tot = float(c.sum()) if total is None else float(total)
    if tot <= 0:
        raise ValueError("total must be positive (empty histogram?)")
    width = np.diff(e)
    with np.errstate(invalid="ignore"):
        centres = np.where(e[:-1] > 0, np.sqrt(np.abs(e[:-1] * e[1:])), 0.5 * (e[:-1] + e[1:]))
    return centres, c / (tot * width), c.astype(np.int64)


# --------------------------------------------------------------------------
# straight-line fits
# --------------------------------------------------------------------------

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


# --------------------------------------------------------------------------
# tail fits with powerlaw
# --------------------------------------------------------------------------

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

    x = np.asarray(samples, dtype=float).ravel()
    x = np.sort(x[np.isfinite(x) & (x > 0)])
    if xmax is not None:
        x = x[x <= xmax]
    if x.size < 10:
        raise ValueError(f"too few positive samples for a tail fit ({x.size})")
    if discrete and not _is_integer_valued(x):
        raise ValueError("discrete=True but the samples are not integers")
    sink = io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stdout(sink), \
            contextlib.redirect_stderr(sink), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        if xmin is None:
            cands = _xmin_candidates(x, xmin_range, max_candidates, min(min_tail, x.size // 2))
            if cands.size == 0:
                raise ValueError("no candidate xmin leaves enough samples in the tail")
            best, best_D = None, np.inf
            for c in cands:
                d = float(_pl_fit(powerlaw, x, discrete, float(c), xmax).power_law.D)
                if np.isfinite(d) and d < best_D:
                    best, best_D = float(c), d
            if best is None:
                raise ValueError("power-law fit failed for every candidate xmin")
            use_xmin = best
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
    if discrete:
        q = math.exp(-lam)
        lam_err = (1 - q) / math.sqrt(nt * q) if 0 < q < 1 else float("nan")
    else:
        lam_err = lam / math.sqrt(nt)
    return TailFit(alpha=alpha, alpha_err=alpha_err, xmin=float(fit.xmin),
                   xmin_fixed=xmin is not None, n_tail=nt, n=int(x.size),
                   lam=lam, lam_err=lam_err, R=R, p=p, verdict=_verdict(R, p), discrete=bool(discrete), ks_D=D)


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


# --------------------------------------------------------------------------
# bootstrap
# --------------------------------------------------------------------------

def _block_bootstrap_distribution(x, statistic, n_boot, block, rng):
    """Moving-block (Kunsch 1989) bootstrap distribution of ``statistic``.

    One resample at a time, so memory stays O(len(x)).
    """
    n = x.size
    nblocks = int(math.ceil(n / block))
    offs = np.arange(block)
    out = np.empty(n_boot)
    for b in range(n_boot):
        starts = rng.integers(0, n - block + 1, size=nblocks)
        idx = (starts[:, None] + offs[None, :]).ravel()[:n]
        out[b] = statistic(x[idx])
    return out


def bootstrap_ci(samples, statistic=np.mean, n_boot: int = 1000, ci: float = 0.95,
                 seed: int = 0, method: str | None = None, block=None):
    """Bootstrap confidence interval of ``statistic(samples)``.

    Parameters
    ----------
    samples : array_like
        1-D sample.
    statistic : callable
        ``statistic(array) -> float``. If it takes an ``axis`` keyword (like
        ``np.mean``) scipy evaluates it vectorised.
    n_boot : int
        Number of resamples.
    ci : float
        Confidence level of the two-sided interval.
    seed : int
        Seed of the resampling generator (results are reproducible).
    method : {'BCa', 'percentile', 'basic'}, optional
        For independent samples (``block=None``) the interval comes from
        ``scipy.stats.bootstrap`` with this method. Default: ``'BCa'`` up to
        5000 samples, ``'percentile'`` above (BCa needs a jackknife of the
        statistic, which costs O(n) evaluations).
    block : int or 'auto', optional
        Use a moving-block bootstrap (Kunsch 1989) with blocks of this many
        consecutive samples, for correlated series such as successive
        avalanches of one run: each resample glues ``ceil(n/block)`` randomly
        chosen blocks of consecutive samples, which keeps the correlations
        shorter than a block. ``'auto'`` takes ``block = ceil(n**(1/3))``, the
        usual rate for the variance of a mean. The interval is the percentile
        interval of the block-bootstrap distribution. Choose the block longer
        than the correlation time of the series; ``block=1`` is the ordinary
        bootstrap.

    Returns
    -------
    (estimate, lo, hi) : tuple of float
        ``estimate = statistic(samples)`` and the interval bounds.  When
        scipy's interval (``block=None``) is not finite, e.g. a degenerate
        BCa, ``lo = hi = estimate`` for constant data, nan otherwise.

    Raises
    ------
    ValueError
        Fewer than two samples, ``ci`` outside (0, 1), a ``block`` outside
        ``1 .. len(samples)``, or a ``method`` other than ``'percentile'``
        with ``block``.
    """
    x = np.asarray(samples, dtype=float).ravel()
    if x.size < 2:
        raise ValueError("need at least two samples to bootstrap")
    if not 0 < ci < 1:
        raise ValueError("ci must be in (0, 1)")
    est = float(statistic(x))
    if block is None:
        if method is None:
            method = "BCa" if x.size <= 5000 else "percentile"
        from scipy import stats

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # batch: keep the (resamples x n) work array near 16 MB for long series
            res = stats.bootstrap((x,), statistic, n_resamples=n_boot, confidence_level=ci,
                                  method=method, rng=np.random.default_rng(seed),
                                  batch=max(1, int(2_000_000 // x.size)))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if not (np.isfinite(lo) and np.isfinite(hi)):  # degenerate BCa (e.g. constant data)
            lo = hi = est if np.ptp(x) == 0 else float("nan")
        return est, lo, hi
    if block == "auto":
        block = int(math.ceil(x.size ** (1.0 / 3.0)))
    block = int(block)
    if not 1 <= block <= x.size:
        raise ValueError("block must be between 1 and len(samples)")
    if method not in (None, "percentile"):
        raise ValueError("the block bootstrap gives percentile intervals only")
    dist = _block_bootstrap_distribution(x, statistic, n_boot, block, np.random.default_rng(seed))
    a = (1 - ci) / 2
    lo, hi = np.quantile(dist, [a, 1 - a])
    return est, float(lo), float(hi)


# --------------------------------------------------------------------------
# laws in R: <rho>(R/r) and sigma(R/r)
# --------------------------------------------------------------------------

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


# --------------------------------------------------------------------------
# finite-size extrapolation
# --------------------------------------------------------------------------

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


# --------------------------------------------------------------------------
# contact angles
# --------------------------------------------------------------------------

NOMINAL_PEAKS_DEG = (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)


@dataclass(frozen=True)
class PeakInfo:
    """One peak of a contact-angle distribution (:func:`contact_angle_summary`).

    Attributes
    ----------
    nominal_deg : float
        The nominal angle (0, 60, ...).
    at_deg : float
        Centre of the highest bin within the window.
    height : float
        P of that bin (distribution normalised to sum 1).
    fwhm_deg : float
        Full width at half height above the baseline; nan if unresolved.
    contrast : float
        Height over the uniform level ``bin_deg/360``.
    mass : float
        Sum of P over the bins whose centres lie within one bin width.
    """

    nominal_deg: float   # 0, 60, ...
    at_deg: float        # centre of the highest bin within the window
    height: float        # P of that bin (distribution normalised to sum 1)
    fwhm_deg: float      # full width at half height above the baseline; nan if unresolved
    contrast: float      # height / uniform level (bin_deg/360)
    mass: float          # sum of P over the bins whose centres lie within one bin width


@dataclass(frozen=True)
class AngleSummary:
    """Peaks of a contact-angle histogram (:func:`contact_angle_summary`).

    Attributes
    ----------
    bin_deg : float
        Bin width in degrees.
    p : ndarray
        The distribution, normalised to sum 1.
    centres_deg : ndarray
        Bin centres in [0, 360).
    n_contacts : int
        The histogram's total count (as an int).
    baseline : float
        Median of ``p``.
    uniform : float
        Level of a uniform distribution, ``bin_deg/360``.
    peaks : tuple of PeakInfo
        One per nominal angle.
    """

    bin_deg: float
    p: np.ndarray = field(repr=False)   # normalised distribution
    centres_deg: np.ndarray = field(repr=False)
    n_contacts: int
    baseline: float                     # median of p
    uniform: float                      # bin_deg / 360
    peaks: tuple

    def table(self) -> list[dict]:
        """The peaks as a list of plain dicts (one per :class:`PeakInfo`)."""
        return [asdict(pk) for pk in self.peaks]


def rebin(counts, factor: int, offset: int = 0):
    """Sum groups of ``factor`` adjacent bins (e.g. 1 deg -> 5 deg with 5).

    With ``offset`` the groups start ``offset`` bins earlier, periodically:
    group ``k`` sums bins ``k*factor - offset ... k*factor - offset + factor - 1``
    (indices modulo the length). For angle histograms in ``[i b, (i+1) b)``
    bins, ``rebin(c, 5, offset=2)`` gives 5-bin groups ``[5k-2, 5k+3)`` whose
    centres sit half a fine bin from the multiples of 5: a peak at exactly 60 deg
    is then not split between two coarse bins.

    Parameters
    ----------
    counts : array_like
        1-D histogram, its length a multiple of ``factor``.
    factor : int
        Bins per group, >= 1.
    offset : int
        Fine bins by which the groups start earlier (periodic).

    Returns
    -------
    ndarray
        ``len(counts) // factor`` group sums.

    Raises
    ------
    ValueError
        ``factor < 1``, ``counts`` not 1-D, or its length not a multiple of ``factor``.
    """
    c = np.asarray(counts)
    factor = int(factor)
    if factor < 1 or c.ndim != 1 or c.size % factor:
        raise ValueError(f"cannot rebin {c.size} bins by {factor}")
    if offset:
        c = np.roll(c, int(offset))
    return c.reshape(-1, factor).sum(axis=1)


def l1_distance(p, q) -> float:
    """L1 distance ``sum |p - q|`` of two histograms, each normalised to sum 1.

    Parameters
    ----------
    p, q : array_like
        Histograms of the same shape.

    Returns
    -------
    float
        In [0, 2].

    Raises
    ------
    ValueError
        The shapes differ.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if p.shape != q.shape:
        raise ValueError("histograms differ in shape")
    return float(np.abs(p / p.sum() - q / q.sum()).sum())


def _fwhm_periodic(p, i0, level, bin_deg, max_half_bins):
    """Width at ``level`` around bin ``i0`` of a periodic histogram (linear interp.)."""
    n = p.size
    h = p[i0]
    if h <= level:
        return float("nan")

    def walk(sign):
        for k in range(1, max_half_bins + 1):
            v = p[(i0 + sign * k) % n]
            if v <= level:
                prev = p[(i0 + sign * (k - 1)) % n]
                return (k - 1) + (prev - level) / (prev - v)
        return None

    left, right = walk(-1), walk(+1)
    if left is None or right is None:
        return float("nan")
    return float((left + right) * bin_deg)


def contact_angle_summary(counts, bin_deg: float, window_deg: float | None = None,
                          peaks=NOMINAL_PEAKS_DEG, start_deg: float = 0.0) -> AngleSummary:
    """Peak heights and widths of a contact-angle histogram ``P(phi)``.

    ``counts[i]`` counts the angles in ``[start + i bin_deg, start + (i+1)
    bin_deg)`` (``start_deg`` is -bin_deg/2 for the engine's histograms (bins centred on multiples of the width); use it for
    histograms rebinned with an offset, see :func:`rebin`). The
    distribution is normalised to sum 1. For each nominal angle (0, 60, ...,
    300 deg) the peak is the highest bin whose centre lies within
    ``window_deg`` of it (periodically; default ``max(5 deg, 2 bin_deg)``), so
    a peak split over the two bins next to an exact edge is still found. Its
    FWHM is the full width, interpolated linearly, at half height above the
    baseline (the median of ``P``), searched at most 30 deg to each side; it is
    ``nan`` when the peak does not rise above the baseline or is not resolved.
    ``contrast`` is the height over the uniform level ``bin_deg/360``.
    ``mass`` sums ``P`` over the bins whose centres lie within one bin width
    of the nominal angle: contacts at exactly 60 deg fall on a bin edge and are
    split between the two bins beside it by rounding, which halves the
    height of the highest bin but not the mass.

    Parameters
    ----------
    counts : array_like
        Counts per bin, covering 360 deg in bins of ``bin_deg``.
    bin_deg : float
        Bin width in degrees.
    window_deg : float, optional
        Half-width of the window searched around each nominal angle.
    peaks : sequence of float
        Nominal angles in degrees.
    start_deg : float
        Lower edge of bin 0.

    Returns
    -------
    AngleSummary

    Raises
    ------
    ValueError
        The bins do not cover 360 deg, or the histogram is empty.
    """
    c = np.asarray(counts, dtype=float)
    nb = c.size
    if nb == 0 or abs(nb * bin_deg - 360.0) > 1e-6 * 360:
        raise ValueError(f"{nb} bins of {bin_deg} deg do not cover 360 deg")
    tot = c.sum()
    if tot <= 0:
        raise ValueError("empty contact-angle histogram")
    p = c / tot
    centres = (start_deg + (np.arange(nb) + 0.5) * bin_deg) % 360.0
    if window_deg is None:
        window_deg = max(5.0, 2.0 * bin_deg)
    baseline = float(np.median(p))
    uniform = bin_deg / 360.0
    out = []
    for a in peaks:
        d = np.abs((centres - a + 180.0) % 360.0 - 180.0)
        idx = np.flatnonzero(d <= window_deg)
        i0 = int(idx[np.argmax(p[idx])])
        h = float(p[i0])
        level = baseline + 0.5 * (h - baseline)
        w = _fwhm_periodic(p, i0, level, bin_deg, max(1, int(round(30.0 / bin_deg))))
        mass = float(p[d <= bin_deg * (1 + 1e-9)].sum())
        out.append(PeakInfo(float(a), float(centres[i0]), h, w, h / uniform, mass))
    return AngleSummary(bin_deg=float(bin_deg), p=p, centres_deg=centres, n_contacts=int(tot),
                        baseline=baseline, uniform=uniform, peaks=tuple(out))


# --------------------------------------------------------------------------
# per-R outflow summary
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class OutflowStats:
    """Mean outflow and ``P(rho = 1)`` of one hole size (:func:`outflow_stats`).

    Attributes
    ----------
    n : int
        Avalanches.
    mean, mean_lo, mean_hi : float
        Mean outflow and its confidence interval.
    mean_err : float
        Half-width of the CI / z, a 1-sigma equivalent.
    p1, p1_err : float
        ``P(rho = 1)`` and its 1-sigma error, by the same method as the mean.
    method : str
        Which interval was the wider: ``"batch means"`` or ``"between runs"``.
    run_means : tuple of float
        The mean of each independent run.
    batch_r1, batch_r1_limit : float
        Lag-1 correlation of successive batch means and the level above
        which it is significant (:func:`batch_correlation`).
    tau_int : float
        Integrated autocorrelation time of rho, in avalanches
        (:func:`integrated_autocorr_time`).
    batch_len : float
        Mean avalanches per batch of the batch-means interval.
    """

    n: int
    mean: float
    mean_lo: float
    mean_hi: float
    mean_err: float        # half-width of the CI / z, a 1-sigma equivalent
    p1: float              # P(rho = 1)
    p1_err: float          # 1-sigma error of P(1), by the same method as the mean
    method: str = "batch means"   # which interval was the wider: "batch means" or "between runs"
    run_means: tuple = ()  # the mean of each independent run
    batch_r1: float = math.nan         # lag-1 correlation of successive batch means (batch_correlation)
    batch_r1_limit: float = math.nan   # above it the batches are significantly correlated
    tau_int: float = math.nan          # integrated autocorrelation time of rho, in avalanches
    batch_len: float = math.nan        # avalanches per batch of the batch-means interval

    @property
    def ess(self) -> float:
        """Effective sample size: avalanches / tau_int."""
        return self.n / self.tau_int if self.tau_int > 0 else math.nan

    @property
    def batches_short(self) -> bool:
        """Batches shorter than 5 tau_int: the batch-means interval is too narrow."""
        return bool(self.batch_len < 5.0 * self.tau_int)

    @property
    def batches_correlated(self) -> bool:
        """The batch means are not independent: a batch-means interval is too narrow."""
        return bool(self.batch_r1 > self.batch_r1_limit)


def _batches(r, n_batches):
    """Run r cut into n_batches consecutive batches (fewer when it is shorter)."""
    return np.array_split(r, min(n_batches, r.size))


def _means_interval(sizes, means, m, ci):
    """t interval about the pooled mean m from independent part means weighted
    by their sizes: -> (lo, hi)."""
    w = np.asarray(sizes, dtype=float) / float(np.sum(sizes))
    mu = np.asarray(means, dtype=float)
    k = mu.size
    se = math.sqrt(k / (k - 1) * float(np.sum(w * w * (mu - m) ** 2)))
    from scipy.special import stdtrit   # = scipy.stats.t.ppf, without importing scipy.stats

    t = stdtrit(k - 1, 0.5 + ci / 2)
    return m - t * se, m + t * se


def runs_mean_ci(runs, ci: float = 0.95, n_batches: int = 20):
    """Mean of one or more independent series with a CI that survives long
    correlations.

    *Batch means*: each run is cut into ``n_batches`` consecutive batches;
    the batch means are treated as independent (t interval, dof = number of
    batches - 1). This holds when the correlation time is well below a batch
    (n / n_batches samples), far longer than the n**(1/3) blocks of
    ``bootstrap_ci(block='auto')``. *Between runs*: with three or more
    independent runs, the scatter of the run means (weighted by length) gives
    a second interval (dof = runs - 1) that also sees whatever a run keeps for
    its whole length (a slowly evolving pile). The wider of the two is
    returned. The mean is the pooled mean of all samples.

    Parameters
    ----------
    runs : iterable of array_like
        One series per independent run; empty ones are left out.
    ci : float
        Confidence level of the two-sided intervals.
    n_batches : int
        Batches per run (fewer for a run with fewer samples).

    Returns
    -------
    mean, lo, hi, se : float
        Pooled mean, interval bounds and ``se = (hi - lo) / (2 z)``, z the
        normal quantile of ``ci`` (a 1-sigma equivalent).
    method : str
        ``"batch means"`` or ``"between runs"``.

    Raises
    ------
    ValueError
        Fewer than two samples in all.
    """
    per = [np.asarray(r, dtype=float).ravel() for r in runs]
    per = [r for r in per if r.size]
    if not per or sum(r.size for r in per) < 2:
        raise ValueError("need at least two samples")
    m = float(np.concatenate(per).mean())
    from scipy.special import ndtri     # = scipy.stats.norm.ppf

    z = ndtri(0.5 + ci / 2)
    # two or more samples make two or more batches
    batches = [b for r in per for b in _batches(r, n_batches)]
    lo, hi = _means_interval([b.size for b in batches], [b.mean() for b in batches], m, ci)
    method = "batch means"
    if len(per) >= 3:
        rlo, rhi = _means_interval([r.size for r in per], [r.mean() for r in per], m, ci)
        if rhi - rlo > hi - lo:
            lo, hi, method = rlo, rhi, "between runs"
    return m, lo, hi, (hi - lo) / (2 * z), method


def batch_correlation(runs, n_batches: int = 20):
    """Lag-1 correlation of successive batch means within runs, pooled over
    runs, and the level above which it is significant.

    The batch-means interval of :func:`runs_mean_ci` treats the means of
    consecutive batches as independent. When the pile's level drifts over
    several batches (seen at the wide holes), successive batch means are
    correlated and that interval is too narrow; only independent runs (the
    between-runs interval) can then give an honest one. A level that a run
    keeps for its whole length no test within the run can see. For independent
    batch means r1 is about -1/b +- 1/sqrt(k) (b batches per run, k in all),
    so ``limit = -1/b + 2/sqrt(k)``, a one-sided test at about 2.5%. NaN when
    no run has three batches.

    Parameters
    ----------
    runs : iterable of array_like
        One series per run (a list, even for one run); series of fewer than
        three samples are skipped.
    n_batches : int
        Batches per run, as in :func:`runs_mean_ci`.

    Returns
    -------
    r1 : float
        Pooled lag-1 correlation of the batch means (each run's about its
        own mean).
    limit : float
        ``-(runs used)/k + 2/sqrt(k)``, i.e. ``-1/b + 2/sqrt(k)`` for runs of
        b batches each.  Both nan when no run is used or the batch means do
        not vary.
    """
    num = den = 0.0
    k = nruns = 0
    for r in runs:
        r = np.asarray(r, dtype=float).ravel()
        if r.size < 3:
            continue
        b = np.array([x.mean() for x in _batches(r, n_batches)])
        d = b - b.mean()
        num += float(np.sum(d[:-1] * d[1:]))
        den += float(np.sum(d * d))
        k += b.size
        nruns += 1
    if k == 0 or den == 0.0:
        return math.nan, math.nan
    return num / den, -nruns / k + 2.0 / math.sqrt(k)


def _autocorr(x):
    """Normalised autocorrelation function of x (biased estimator, by FFT)."""
    d = np.asarray(x, dtype=float) - np.mean(x)
    n = d.size
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(d, nfft)
    acf = np.fft.irfft(f * np.conj(f), nfft)[:n]
    return acf / acf[0]


def integrated_autocorr_time(runs, c: float = 5.0) -> float:
    """Integrated autocorrelation time ``tau_int = 1 + 2 sum_{t=1}^{W} rho(t)`` of one
    series or of several independent runs of one process, with Sokal's automatic
    window: the smallest ``W >= c tau_int(W)``.

    For several runs the autocorrelation functions are averaged, weighted by
    length, over the lags of the shortest run. NaN for a constant series, where
    there is nothing to correlate. A series much shorter than about 50 tau_int
    underestimates it.

    Parameters
    ----------
    runs : array_like or list of array_like
        One series, or a list of independent series.
    c : float
        Window constant (5 in Sokal's and emcee's estimators).

    Returns
    -------
    float
        ``tau_int`` in samples; nan when no series has two or more samples
        and varies (constant or too short series are left out).
    """
    per = runs if isinstance(runs, (list, tuple)) else [runs]
    per = [np.asarray(r, dtype=float).ravel() for r in per]
    per = [r for r in per if r.size >= 2 and np.ptp(r) > 0]
    if not per:
        return math.nan
    m = min(r.size for r in per)
    w = np.array([r.size for r in per], dtype=float)
    acf = sum(wi * _autocorr(r)[:m] for wi, r in zip(w, per)) / w.sum()
    taus = 2.0 * np.cumsum(acf) - 1.0
    ok = np.arange(m) < c * taus
    W = int(np.argmin(ok)) if not ok.all() else m - 1
    return float(taus[W])


def outflow_stats(rho, ci: float = 0.95, n_batches: int = 20) -> OutflowStats:
    """Mean outflow and ``P(rho=1)`` with CIs from :func:`runs_mean_ci`.

    ``rho`` is one run's series, or a list of independent runs' series.
    Successive avalanches of one run are correlated through the pile, for
    hundreds of avalanches or more at the larger holes, so the intervals use
    batch means (and the scatter between runs when there are three or more),
    not the independent-sample formulas.

    Parameters
    ----------
    rho : array_like, or list or tuple of array_like
        Outflow per avalanche.
    ci : float
        Confidence level.
    n_batches : int
        Batches per run (:func:`runs_mean_ci`).

    Returns
    -------
    OutflowStats
        With the batch correlation test (:func:`batch_correlation`) and
        ``tau_int`` (:func:`integrated_autocorr_time`).

    Raises
    ------
    ValueError
        Fewer than two avalanches in all.
    """
    if isinstance(rho, (list, tuple)):
        per = [np.asarray(r, dtype=float).ravel() for r in rho]
    else:
        per = [np.asarray(rho, dtype=float).ravel()]
    n = sum(r.size for r in per)
    if n < 2:
        raise ValueError("need at least two avalanches")
    m, lo, hi, se, method = runs_mean_ci(per, ci, n_batches)
    p1, _, _, p1_se, _ = runs_mean_ci([r == 1 for r in per], ci, n_batches)
    r1, r1_limit = batch_correlation(per, n_batches)
    sizes = [b.size for r in per if r.size for b in _batches(r, n_batches)]
    return OutflowStats(n=int(n), mean=m, mean_lo=lo, mean_hi=hi, mean_err=se, p1=p1,
                        p1_err=p1_se, method=method,
                        run_means=tuple(float(r.mean()) for r in per if r.size),
                        batch_r1=r1, batch_r1_limit=r1_limit,
                        tau_int=integrated_autocorr_time(per), batch_len=float(np.mean(sizes)))
