"""Means of correlated series and their confidence intervals.

Successive avalanches of one run are correlated through the pile, so the
independent-sample formulas are too narrow. Here:

- the integrated autocorrelation time ``tau_int`` of one or more runs
  (:func:`integrated_autocorr_time`, Sokal's automatic window);
- batch means: each run cut into consecutive batches whose means are treated
  as independent, the batches made at least :data:`MIN_BATCH_TAU` ``tau_int``
  long when the run allows it (:func:`batch_design`), with a flag,
  ``batches_short``, when it does not or when the run is too short for
  ``tau_int`` itself;
- the scatter between independent runs, which also sees a level that a run
  keeps for its whole length (:func:`runs_mean_ci`);
- the mean outflow and ``P(rho = 1)`` of one hole size (:func:`outflow_stats`).

numpy only, apart from two special functions of scipy (the t and normal
quantiles), imported inside the functions that need them:
:func:`batch_design` and :func:`integrated_autocorr_time` need no scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MIN_BATCH_TAU",
    "MIN_RUN_TAU",
    "integrated_autocorr_time",
    "BatchDesign",
    "batch_design",
    "runs_mean_ci",
    "OutflowStats",
    "outflow_stats",
]

#: Shortest batch, in units of ``tau_int``, for which batch means are treated
#: as independent. For an AR(1) series the batch-means variance is then low by
#: about ``tau_int / (2 * batch)`` = 10%, and a 95% interval covers about 94%.
MIN_BATCH_TAU = 5.0

#: Shortest run, in units of its ``tau_int``, from which ``tau_int`` is trusted
#: (the criterion of emcee's ``integrated_time``). Shorter runs give a
#: ``tau_int`` that is too low (about 20% at 50 tau_int, half at 10 tau_int,
#: from subtracting the run's own mean), so batches of :data:`MIN_BATCH_TAU`
#: estimated ``tau_int`` may be shorter than that many true ones.
MIN_RUN_TAU = 50.0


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
    there is nothing to correlate. A series shorter than about
    :data:`MIN_RUN_TAU` ``tau_int`` underestimates it.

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


@dataclass(frozen=True)
class BatchDesign:
    """How runs are cut into batches for a batch-means interval (:func:`batch_design`).

    Attributes
    ----------
    tau_int : float
        Integrated autocorrelation time the batches were chosen for, in
        samples (nan for constant series).
    counts : tuple of int
        Batches of each run.
    sizes : tuple of int
        Samples of each run.
    """

    tau_int: float
    counts: tuple
    sizes: tuple

    @property
    def n(self) -> int:
        """Samples in all."""
        return int(sum(self.sizes))

    @property
    def n_batches(self) -> int:
        """Batches in all; the t interval has ``n_batches - 1`` degrees of freedom."""
        return int(sum(self.counts))

    @property
    def batch_len(self) -> float:
        """Mean samples per batch."""
        return self.n / self.n_batches

    @property
    def batch_tau(self) -> float:
        """Mean batch length in units of ``tau_int``."""
        return self.batch_len / self.tau_int if self.tau_int > 0 else math.nan

    @property
    def run_tau(self) -> float:
        """Mean run length in units of ``tau_int``."""
        return self.n / len(self.sizes) / self.tau_int if self.tau_int > 0 else math.nan

    @property
    def ess(self) -> float:
        """Effective sample size: samples / ``tau_int``."""
        return self.n / self.tau_int if self.tau_int > 0 else math.nan

    @property
    def batches_short(self) -> bool:
        """The batch-means interval is too narrow, or may be: batches shorter
        than :data:`MIN_BATCH_TAU` ``tau_int``, or runs shorter than
        :data:`MIN_RUN_TAU` ``tau_int`` (whose ``tau_int`` comes out low, so
        that the batches may be shorter than they seem). False when
        ``tau_int`` is nan."""
        return bool(self.batch_tau < MIN_BATCH_TAU or self.run_tau < MIN_RUN_TAU)


def _series(runs):
    """The runs as 1-D float arrays, empty ones left out."""
    per = [np.asarray(r, dtype=float).ravel() for r in runs]
    return [r for r in per if r.size]


def _batch_count(n, n_batches, tau):
    """Batches for a run of n samples: n_batches, fewer (at least 2) when
    batches of n / n_batches would be shorter than MIN_BATCH_TAU tau."""
    k = min(n_batches, n)
    if tau > 0 and n < k * MIN_BATCH_TAU * tau:
        k = max(min(2, n), int(n // (MIN_BATCH_TAU * tau)))
    return k


def batch_design(runs, n_batches: int = 20, tau_int: float | None = None) -> BatchDesign:
    """Batches for the batch-means interval of :func:`runs_mean_ci`.

    Each run is cut into ``n_batches`` consecutive batches, or into fewer and
    longer ones when batches of ``len(run) / n_batches`` would be shorter than
    :data:`MIN_BATCH_TAU` ``tau_int``: ``floor(len(run) / (5 tau_int))``
    batches, so each is at least 5 ``tau_int`` long, but never fewer than two.
    Fewer batches mean fewer degrees of freedom, and the t quantile widens the
    interval to match; batches shorter than a few ``tau_int`` would make it
    too narrow instead (AR(1) runs of 30 ``tau_int``: 20 batches of 1.5
    ``tau_int`` cover 0.90, about 8 batches of 5 estimated ``tau_int`` 0.95).
    A run shorter than ``2 * 5 tau_int`` gets two batches that are still too
    short. ``tau_int`` is one for all the runs (the runs of one process).
    :attr:`BatchDesign.batches_short` flags batches shorter than 5
    ``tau_int`` and runs shorter than :data:`MIN_RUN_TAU` ``tau_int``, whose
    estimated ``tau_int`` is too low for the batches to be trusted.

    Parameters
    ----------
    runs : iterable of array_like
        One series per independent run; empty ones are left out.
    n_batches : int
        Batches per run at most (>= 2; fewer for a run with fewer samples).
    tau_int : float, optional
        Integrated autocorrelation time of the series, in samples. Default:
        estimated from the runs (:func:`integrated_autocorr_time`). With a
        nan or non-positive value every run gets ``n_batches`` batches.

    Returns
    -------
    BatchDesign

    Raises
    ------
    ValueError
        ``n_batches < 2``, or no samples.
    """
    if n_batches < 2:
        raise ValueError("n_batches must be at least 2")
    per = _series(runs)
    if not per:
        raise ValueError("no samples")
    tau = integrated_autocorr_time(per) if tau_int is None else float(tau_int)
    return BatchDesign(tau_int=tau, counts=tuple(_batch_count(r.size, n_batches, tau) for r in per),
                       sizes=tuple(r.size for r in per))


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


def _interval(per, design, ci):
    """runs_mean_ci of the non-empty runs per, cut as design says."""
    m = float(np.concatenate(per).mean())
    from scipy.special import ndtri     # = scipy.stats.norm.ppf

    z = ndtri(0.5 + ci / 2)
    batches = [b for r, k in zip(per, design.counts) for b in np.array_split(r, k)]
    lo, hi = _means_interval([b.size for b in batches], [b.mean() for b in batches], m, ci)
    method = "batch means"
    if len(per) >= 3:
        rlo, rhi = _means_interval([r.size for r in per], [r.mean() for r in per], m, ci)
        if rhi - rlo > hi - lo:
            lo, hi, method = rlo, rhi, "between runs"
    return m, lo, hi, (hi - lo) / (2 * z), method


def runs_mean_ci(runs, ci: float = 0.95, n_batches: int = 20, tau_int: float | None = None):
    """Mean of one or more independent series with a CI that survives long
    correlations.

    *Batch means*: each run is cut into consecutive batches, ``n_batches``
    of them or fewer, so that they are at least 5 ``tau_int`` long
    (:func:`batch_design`); the batch means are treated as independent (t
    interval, dof = number of batches - 1). *Between runs*: with three or more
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
        Batches per run at most (:func:`batch_design`).
    tau_int : float, optional
        Integrated autocorrelation time used to choose the batches; default
        estimated from the runs.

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
        Fewer than two samples in all, or ``n_batches < 2``.
    """
    per = _series(runs)
    if sum(r.size for r in per) < 2:
        raise ValueError("need at least two samples")
    return _interval(per, batch_design(per, n_batches, tau_int), ci)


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
    batches : BatchDesign
        The batches of the mean's batch-means interval, with the ``tau_int``
        of rho they were chosen for. Its ``tau_int``, ``ess``, ``n_batches``,
        ``batch_len``, ``batch_tau`` and ``batches_short`` are also
        properties of the stats.
    """

    n: int
    mean: float
    mean_lo: float
    mean_hi: float
    mean_err: float
    p1: float
    p1_err: float
    method: str
    run_means: tuple
    batches: BatchDesign

    @property
    def tau_int(self) -> float:
        """Integrated autocorrelation time of rho, in avalanches."""
        return self.batches.tau_int

    @property
    def ess(self) -> float:
        """Effective sample size: avalanches / tau_int."""
        return self.batches.ess

    @property
    def n_batches(self) -> int:
        """Batches of the batch-means interval, over all runs."""
        return self.batches.n_batches

    @property
    def batch_len(self) -> float:
        """Mean avalanches per batch."""
        return self.batches.batch_len

    @property
    def batch_tau(self) -> float:
        """Mean batch length in units of tau_int."""
        return self.batches.batch_tau

    @property
    def batches_short(self) -> bool:
        """The batch-means interval is or may be too narrow (:attr:`BatchDesign.batches_short`)."""
        return self.batches.batches_short


def outflow_stats(rho, ci: float = 0.95, n_batches: int = 20) -> OutflowStats:
    """Mean outflow and ``P(rho=1)`` with CIs from :func:`runs_mean_ci`.

    ``rho`` is one run's series, or a list of independent runs' series.
    Successive avalanches of one run are correlated through the pile, for
    hundreds of avalanches or more at the larger holes, so the intervals use
    batch means at least 5 ``tau_int`` long where the runs allow it (and the
    scatter between runs when there are three or more), not the
    independent-sample formulas. The batches of ``P(1)`` are chosen for the
    ``tau_int`` of the indicator ``rho == 1``.

    Parameters
    ----------
    rho : array_like, or list or tuple of array_like
        Outflow per avalanche.
    ci : float
        Confidence level.
    n_batches : int
        Batches per run at most (:func:`batch_design`).

    Returns
    -------
    OutflowStats
        With the batches of the mean and ``tau_int``
        (:func:`integrated_autocorr_time`).

    Raises
    ------
    ValueError
        Fewer than two avalanches in all, or ``n_batches < 2``.
    """
    per = _series(rho if isinstance(rho, (list, tuple)) else [rho])
    n = sum(r.size for r in per)
    if n < 2:
        raise ValueError("need at least two avalanches")
    design = batch_design(per, n_batches)
    m, lo, hi, se, method = _interval(per, design, ci)
    p1, _, _, p1_se, _ = runs_mean_ci([r == 1 for r in per], ci, n_batches)
    return OutflowStats(n=int(n), mean=m, mean_lo=lo, mean_hi=hi, mean_err=se, p1=p1,
                        p1_err=p1_se, method=method, run_means=tuple(float(r.mean()) for r in per),
                        batches=design)
