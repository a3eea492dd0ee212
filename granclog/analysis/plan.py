"""How many seeds and avalanches a target interval needs: the numbers of ``granclog plan``.

Each pile keeps a level of its own for its whole run, so the mean of a seed of
``A`` measured avalanches scatters about the grand mean with

    Var(mean_seed) = sigma_b^2 + g / A,        g = sigma_w^2 * tau_int,

``sigma_b^2`` the between-seed (pile-level) variance, ``sigma_w^2`` the
per-avalanche variance within a run and ``tau_int = 1 + 2 sum_t rho(t)`` the
integrated autocorrelation time (:func:`~.intervals.integrated_autocorr_time`;
in this convention the variance of a long run's mean is ``sigma_w^2 tau_int /
A``).  The grand mean of ``K`` seeds has variance ``Var / K`` and the 95%
half-width ``t_{0.975, K-1} sqrt(Var / K)``: the between-seed interval.

- :func:`decompose`: ``sigma_b^2`` and ``g`` from a pilot's per-seed series by a
  one-way random-effects (method of moments) decomposition: ``g`` from the
  batch means of each run (:func:`~.intervals.batch_design`: batches at least 5
  ``tau_int`` long where the runs allow it), pooled over the runs, and
  ``sigma_b^2 = S^2 - mean_i(g / A_i)`` clipped at 0, ``S^2`` the sample
  variance of the seed means; and the one-sided upper bound plans use
  (:func:`upper_variance`): ``Var_U = (K - 1) S^2 / chi2_{1-c, K-1}`` bounds
  ``Var(mean_seed)`` at the pilot's length with confidence ``c`` (normal seed
  means), and ``sigma_b^2_U = Var_U - mean_i(g / A_i)`` (clipped at 0) bounds
  ``sigma_b^2`` alike (``g``, from many batches, taken as known), so a small
  pilot that happened to scatter little does not plan with ``sigma_b^2 = 0``;
- :func:`seed_costs`: the CPU seconds of a seed, ``c_setup + A c_aval``, from the
  run files' counters (only the wall time ``elapsed_s`` is stored; it is split
  between set-up and measurement in proportion to grain moves);
- :func:`cheapest`: the ``(K, A)`` of least ``K (c_setup + A c_aval)`` whose
  predicted half-widths reach every target.

Numbers only: the runs are read by the caller.  scipy (the t and chi-square
quantiles) is imported inside the functions that need it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .groups import RunGroup, observable
from .intervals import MIN_BATCH_TAU, batch_design

__all__ = ["CONFIDENCE", "upper_variance", "MIN_SEEDS", "MIN_PLAN_SEEDS", "MAX_PLAN_SEEDS", "PER_AVALANCHE",
           "per_avalanche", "Components",
           "decompose", "min_avalanches", "SeedCost", "seed_costs", "COST_SOURCE", "Plan", "cheapest", "half_width",
           "t975"]

#: default confidence of the upper bound on sigma_b^2 that plans use.  With the
#: bound a plan reaches its target about this often where sigma_b^2 dominates
#: (the bound's own coverage); 0.8 rather than 0.9 because a 4-seed pilot's 90%
#: bound is 4.1 times the true variance at its median (0.8: 2.3 times), so every
#: plan would cost about 5 (0.8: 3) times what the true variance needs, while a
#: plan that falls short costs only a second, smaller round (plan again on the
#: extended folder; its runs resume)
CONFIDENCE = 0.8

#: fewest pilot seeds from which sigma_b^2 is estimated
MIN_SEEDS = 3

#: fewest seeds a plan has: below 4 the t quantile (3.18 at 3 seeds) and the
#: scatter of the seeds' own variance make the interval itself unreliable
MIN_PLAN_SEEDS = 4

#: most seeds a plan considers
MAX_PLAN_SEEDS = 100_000

#: the observables that are means over avalanches, and the per-avalanche series of
#: each in one run: as ``granclog tradeoff`` computes them (rho and P(1) over the
#: complete avalanches, duration and moves over all measured ones)
PER_AVALANCHE = {
    "rho": lambda run: RunGroup([run], ()).rho().astype(float),
    "p1": lambda run: (RunGroup([run], ()).rho() == 1).astype(float),
    "duration": lambda run: observable(run, "duration").astype(float),
    "moves": lambda run: observable(run, "moves").astype(float),
}


def per_avalanche(runs, name: str) -> list[np.ndarray]:
    """The per-avalanche series of observable ``name`` (:data:`PER_AVALANCHE`), one per run."""
    return [PER_AVALANCHE[name](r) for r in runs]


def t975(dof):
    """The 0.975 quantile of Student's t with ``dof`` degrees of freedom (array-aware)."""
    from scipy.special import stdtrit  # = scipy.stats.t.ppf, without importing scipy.stats

    return stdtrit(dof, 0.975)


def upper_variance(s2, seeds: int, confidence: float = CONFIDENCE):
    """One-sided upper confidence bound on a variance: ``(K - 1) s2 / chi2_{1-c, K-1}``.

    Parameters
    ----------
    s2 : float or array_like
        Sample variance (``ddof=1``) of ``seeds`` independent normal values.
    seeds : int
        Their number ``K`` (2 or more).
    confidence : float
        ``c`` in (0, 1): the bound is >= the true variance with probability ``c``.
    """
    from scipy.special import chdtri  # chdtri(v, p): the x with P(chi2_v > x) = p

    return (seeds - 1) * np.asarray(s2, dtype=float) / chdtri(seeds - 1, confidence)


@dataclass(frozen=True)
class Components:
    """The variance of a seed's mean, decomposed (:func:`decompose`).

    Attributes
    ----------
    mean : float
        Grand mean: the mean of the seed means.
    seeds : int
        Seeds (runs with two or more samples).
    avalanches : tuple of int
        Samples of each seed.
    sigma_b2 : float
        Between-seed variance, clipped at 0; NaN with fewer than
        :data:`MIN_SEEDS` seeds (not estimated).
    sigma_b2_raw : float
        The same before clipping (NaN with fewer than two seeds).
    sigma_b2_upper : float
        Its one-sided upper bound at ``confidence`` (:func:`upper_variance` of
        the seed means less their within-run part, clipped at 0): what plans
        use; NaN when not estimated.
    confidence : float
        The bound's confidence.
    g : float
        ``sigma_w^2 tau_int``: ``A`` times the within-run variance of the mean
        of ``A`` samples, from the batch means pooled over the runs.
    sigma_w2 : float
        Per-sample variance within a run, pooled over the runs.
    tau_int : float
        Integrated autocorrelation time of the runs (NaN for constant series).
    batches : int
        Batches in all; ``g`` has ``batches - seeds`` degrees of freedom.
    batches_short : bool
        The batches are shorter than 5 ``tau_int``, or the runs than 50
        (:attr:`~.intervals.BatchDesign.batches_short`): ``g`` may come out low.
    """

    mean: float
    seeds: int
    avalanches: tuple
    sigma_b2: float
    sigma_b2_raw: float
    sigma_b2_upper: float
    confidence: float
    g: float
    sigma_w2: float
    tau_int: float
    batches: int
    batches_short: bool

    @property
    def estimated(self) -> bool:
        """Whether sigma_b^2 was estimated (:data:`MIN_SEEDS` seeds or more)."""
        return self.seeds >= MIN_SEEDS

    @property
    def tau_batch(self) -> float:
        """``g / sigma_w^2``: the autocorrelation time the batch means imply."""
        return self.g / self.sigma_w2 if self.sigma_w2 > 0 else math.nan

    def b2(self, upper: bool = True) -> float:
        """sigma_b^2 as plans use it: its upper bound (``upper``) or the point estimate;
        0 when not estimated."""
        return (self.sigma_b2_upper if upper else self.sigma_b2) if self.estimated else 0.0

    def var_seed(self, A, upper: bool = True):
        """Var(mean_seed) at ``A`` samples a seed: ``b2(upper) + g / A``."""
        return self.b2(upper) + self.g / np.asarray(A, dtype=float)


def decompose(series, n_batches: int = 20, confidence: float = CONFIDENCE) -> Components:
    """One-way random-effects decomposition of independent runs' series.

    Parameters
    ----------
    series : sequence of array_like
        One series per seed (independent runs of one setting); runs with fewer
        than two samples are left out.
    n_batches : int
        Batches per run at most (:func:`~.intervals.batch_design`).
    confidence : float
        Of the upper bound on sigma_b^2, in (0, 1).

    Returns
    -------
    Components

    Raises
    ------
    ValueError
        No run with two or more samples, or a confidence outside (0, 1).
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    per = [np.asarray(x, dtype=float).ravel() for x in series]
    per = [x for x in per if x.size >= 2]
    if not per:
        raise ValueError("no run with two or more samples")
    design = batch_design(per, n_batches)
    dof, gsum = 0, 0.0
    for x, b in zip(per, design.counts):
        means = np.array([c.mean() for c in np.array_split(x, b)])
        gsum += (b - 1) * (x.size / b) * float(np.var(means, ddof=1))
        dof += b - 1
    g = gsum / dof
    sizes = np.array([x.size for x in per], dtype=float)
    m = np.array([x.mean() for x in per])
    sw2 = float(sum(((x - x.mean()) ** 2).sum() for x in per) / (sizes - 1).sum())
    within = float(np.mean(g / sizes))
    s2 = float(np.var(m, ddof=1)) if len(per) >= 2 else math.nan
    raw = s2 - within
    estimated = len(per) >= MIN_SEEDS
    b2 = max(raw, 0.0) if estimated else math.nan
    up = max(float(upper_variance(s2, len(per), confidence)) - within, 0.0) if estimated else math.nan
    return Components(mean=float(m.mean()), seeds=len(per), avalanches=tuple(int(s) for s in sizes),
                      sigma_b2=b2, sigma_b2_raw=raw, sigma_b2_upper=up, confidence=float(confidence),
                      g=float(g), sigma_w2=sw2, tau_int=design.tau_int,
                      batches=design.n_batches, batches_short=design.batches_short)


def min_avalanches(comps) -> int:
    """Fewest avalanches a planned seed gets: one batch of :data:`~.intervals.MIN_BATCH_TAU`
    ``tau_int`` (the largest of ``comps``), and at least 2; below that ``g / A`` is no
    longer the variance of a seed's mean."""
    taus = [c.tau_int for c in comps if math.isfinite(c.tau_int)]
    return max(2, math.ceil(MIN_BATCH_TAU * max(taus))) if taus else 2


def half_width(comp: Components, K, A, upper: bool = True):
    """Predicted 95% half-width of the grand mean of ``K`` seeds of ``A`` samples each
    (with the upper bound on sigma_b^2, or its point estimate)."""
    K = np.asarray(K, dtype=float)
    return t975(K - 1) * np.sqrt(comp.var_seed(A, upper) / K)


@dataclass(frozen=True)
class SeedCost:
    """CPU seconds of one seed: ``setup + A * aval`` (:func:`seed_costs`).

    Attributes
    ----------
    setup : float
        Deposit and burn-in, seconds (median over the runs).
    aval : float
        One measured avalanche, seconds (median over the runs).
    runs : int
        Runs it was measured on.
    """

    setup: float
    aval: float
    runs: int

    def seconds(self, K, A):
        """CPU seconds of ``K`` seeds of ``A`` measured avalanches."""
        return np.asarray(K, dtype=float) * (self.setup + np.asarray(A, dtype=float) * self.aval)


#: how :func:`seed_costs` measures, for the output
COST_SOURCE = ("wall time (run files record only the wall time elapsed_s, not CPU time per stage), split "
               "between set-up and measured avalanches in proportion to grain moves (the deposit's time is "
               "shared alike); median over the runs")


def seed_costs(runs) -> SeedCost | None:
    """The CPU cost of a seed from the run files' counters (:data:`COST_SOURCE`).

    Each run's wall time ``elapsed_s`` is split by the fraction ``f`` of the
    engine's grain moves made in the measured avalanches (by the fraction of
    avalanches when no grain moved): ``aval = f elapsed / A``, ``setup = (1 - f)
    elapsed``.  The median over the runs keeps out a run that also paid for
    compiling the kernels.

    Parameters
    ----------
    runs : iterable
        Run files (:class:`granclog.store.RunData`) of one setting.

    Returns
    -------
    SeedCost or None
        None when no run has measured avalanches and a wall time.
    """
    setup, aval = [], []
    for r in runs:
        c = r.counters
        n, T = r.n_measured, float(c.get("elapsed_s", 0.0))
        if n == 0 or not T > 0:
            continue
        total = float(c.get("engine_moves", 0))
        mine = float(observable(r, "moves").sum())
        if not total > 0:
            total, mine = float(c.get("engine_avalanches", n)), float(n)
        f = min(mine / total, 1.0) if total > 0 else 1.0
        aval.append(f * T / n)
        setup.append((1 - f) * T)
    if not aval:
        return None
    return SeedCost(float(np.median(setup)), float(np.median(aval)), len(aval))


@dataclass(frozen=True)
class Plan:
    """The cheapest ``(seeds, avalanches)`` that reaches the targets (:func:`cheapest`).

    Attributes
    ----------
    seeds, avalanches : int
        K seeds of A measured avalanches each.
    seconds : float
        Their CPU seconds, ``K (setup + A aval)``.
    half_widths : tuple of float
        The predicted 95% half-width of each target, in the target's units.
    """

    seeds: int
    avalanches: int
    seconds: float
    half_widths: tuple


def _required_A(comp, h, K, a_min):
    """Per K, the fewest samples a seed needs for half-width <= h (inf where none does)."""
    q = K * h * h / t975(K - 1) ** 2 - comp.b2()
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(q > 0, np.ceil(comp.g / np.where(q > 0, q, 1.0) * (1 - 1e-12)), np.inf)
    return np.maximum(need, a_min)


def cheapest(targets, cost: SeedCost, k_min: int = MIN_PLAN_SEEDS, k_max: int = MAX_PLAN_SEEDS,
             a_min: int = 2, a_max: int = 10**9) -> Plan | None:
    """The ``(K, A)`` of least CPU time whose half-widths reach every target.

    For each K in ``[k_min, k_max]`` the fewest A (at least ``a_min``) with
    ``t_{0.975,K-1} sqrt((sigma_b^2_U + g / A) / K) <= h`` for every target
    (``sigma_b^2_U`` the upper bound, :meth:`Components.b2`); of
    those, the least ``K (setup + A aval)`` (the fewest seeds on a tie).

    Parameters
    ----------
    targets : sequence of (Components, float)
        Each observable's decomposition and its half-width target ``h`` (in its
        units: the caller turns a relative target into ``h = tol |mean|``).
    cost : SeedCost
        The cost of a seed.
    k_min, k_max : int
        Seeds to consider.
    a_min, a_max : int
        Avalanches per seed to consider.

    Returns
    -------
    Plan or None
        None when no ``(K, A)`` in range reaches every target.
    """
    K = np.arange(int(k_min), int(k_max) + 1, dtype=float)
    A = np.full(K.shape, float(a_min))
    for comp, h in targets:
        A = np.maximum(A, _required_A(comp, float(h), K, a_min))
    ok = A <= a_max
    if not ok.any():
        return None
    secs = np.where(ok, cost.seconds(K, np.where(ok, A, 0)), np.inf)
    i = int(np.argmin(secs))
    k, a = int(K[i]), int(A[i])
    return Plan(k, a, float(secs[i]), tuple(float(half_width(c, k, a)) for c, _ in targets))
