"""The numbers of a trade-off study, read from its run files.

Every (setting, seed) run gives one value of each observable; a setting's
value is the mean over its seeds, with the t interval of the seed values
(:func:`seed_interval`: the seeds are independent runs, each with its own
deposit and full burn-in).  The limit is estimated by the reference
(:func:`~.axes.reference_of`) with its own interval.  A setting's deviation
from it is, when both have the same scene (only delta, epsilon, eta differ),
the t interval of the differences seed by seed (*paired*: seed index k has the
same seed in every setting, so the differences pair runs that started from the
same random numbers; the paired interval is valid whether or not that
correlates them); between scenes, whose deposits differ, the Welch interval of
the difference of the two means over independent seeds (*unpaired*,
:func:`welch_interval`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granclog import analysis as an
from granclog.analysis.groups import RunGroup, observable

__all__ = ["Observable", "OBSERVABLES", "OUTFLOW", "observables_of", "Context", "run_numbers", "seed_interval",
           "welch_interval", "Estimate", "setting_row", "PAIRED", "UNPAIRED"]

#: the kinds of deviation (``deviation`` in the rows and the CSV)
PAIRED, UNPAIRED = "paired", "unpaired"


@dataclass(frozen=True)
class Observable:
    """One observable of the study.

    Attributes
    ----------
    name : str
        Its name in ``--tolerance`` and the stem of its CSV columns.
    label : str
        Its name in the table and the figure.
    relative : bool
        Its deviation (and tolerance) is a fraction of the limit's value;
        otherwise in the observable's own units.
    needs : str or None
        The ``measure.*`` key that must be on for a run to measure it.
    """

    name: str
    label: str
    relative: bool
    needs: str | None = None


OBSERVABLES = (
    Observable("rho", "<rho>", True),
    Observable("p1", "P(1)", False),
    Observable("alpha", "tail alpha", False),
    Observable("duration", "duration", True),
    Observable("moves", "moves/aval", True),
    Observable("slope", "P(ds) slope", False, "displacements"),
    Observable("cutoff", "ds 1% quantile", True, "displacements"),
    Observable("peak60", "P(60deg)", True, "contact_angles"),
    Observable("peak120", "P(120deg)", True, "contact_angles"),
    Observable("background", "P(phi) bkg", True, "contact_angles"),
    Observable("phi", "packing", False, "contact_angles"),
)


#: the observables of the outflow, which a hole no grain can pass does not have
#: (every avalanche there has rho = 1: the deleted foot)
OUTFLOW = ("rho", "p1", "alpha")


def observables_of(cfg) -> tuple[Observable, ...]:
    """The observables the config's ``measure.*`` keys turn on (without those of the
    outflow when no grain can pass the hole: :meth:`granclog.config.Config.blocked_R`)."""
    blocked = bool(cfg.blocked_R())
    return tuple(o for o in OBSERVABLES if (o.needs is None or getattr(cfg.measure, o.needs))
                 and not (blocked and o.name in OUTFLOW))


def study_observables(cfg, settings=()) -> tuple[Observable, ...]:
    """The observables every setting's config measures (:func:`observables_of`; the config's own
    without settings)."""
    names = set.intersection(*({o.name for o in observables_of(s.cfg)} for s in settings)) if settings else None
    return tuple(o for o in observables_of(cfg) if names is None or o.name in names)


@dataclass(frozen=True)
class Context:
    """What every run of a study is measured with, so that their values compare.

    Attributes
    ----------
    observables : tuple of Observable
        :func:`observables_of` the study's config.
    xmin : float
        Lower end of the tail fit of ``rho``, common to every run (estimated on
        the reference's runs pooled); NaN when that fit failed.
    disp_window : (float, float)
        Fit range of the slope of ``P(Delta s)``, common to every run: from 100
        times the largest epsilon of the study to a tenth of the grain diameter
        (:data:`granclog.analysis.summary.DISP_FIT_DECADES`).
    """

    observables: tuple
    xmin: float
    disp_window: tuple

    @classmethod
    def of(cls, cfg, settings, reference_rho) -> "Context":
        """The context of a study from its config, settings and the reference's pooled ``rho``
        (the displacement window ends at a tenth of the smallest grain diameter)."""
        from granclog.analysis.summary import DISP_FIT_DECADES

        try:
            xmin = an.fit_tail(reference_rho, discrete=True).xmin
        except ValueError:
            xmin = float("nan")
        lo = DISP_FIT_DECADES[0] * max(s.epsilon for s in settings)
        hi = DISP_FIT_DECADES[1] * 2 * min(s.cfg.grains.radius for s in settings)
        return cls(study_observables(cfg, settings), float(xmin), (lo, hi))


def _mean(x) -> float:
    """Mean of the finite values (NaN when there are none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def _alpha(rho, xmin) -> float:
    if not np.isfinite(xmin):
        return float("nan")
    try:
        return float(an.fit_tail(rho, discrete=True, xmin=xmin).alpha)
    except ValueError:
        return float("nan")


def _slope(group, window) -> float:
    from granclog.analysis.summary import disp_density

    dd = disp_density(group, "s")
    if dd is None:
        return float("nan")
    try:
        return float(an.fit_loglog_slope(dd.centres, dd.density, window).slope)
    except ValueError:
        return float("nan")


#: The quantile of the displacements above the rounding floor that stands for
#: the lower cut-off of P(Delta s): with a slope of -0.7 to -0.8 about 2% of
#: the displacements lie within a decade above the cut-off, so the 1% quantile
#: sits inside that decade and moves with it.
CUTOFF_QUANTILE = 0.01


def _cutoff(group) -> float:
    """The :data:`CUTOFF_QUANTILE` quantile of ``|Delta s|`` above the rounding floor."""
    from granclog.analysis.summary import DISP_FLOOR

    edges, counts = group.disp_edges(), group.hist_sum("disp_s")
    if edges is None or counts is None:
        return float("nan")
    k = int(np.searchsorted(edges[1:], DISP_FLOOR * group.epsilon, side="right"))  # first bin above
    return an.histogram_quantile(edges[k:], counts[k:], CUTOFF_QUANTILE)


def _structure(group, run) -> dict:
    """Fig. 2's steady-state peak heights at 60 and 120 deg and its background (the
    median of P(phi)), at 5 deg where the bin width allows it, and the mean packing
    fraction of the run's stored piles."""
    from granclog.analysis.summary import angles
    from granclog.engine.configuration import packing_fraction

    nan = float("nan")
    out = {"peak60": nan, "peak120": nan, "background": nan}
    a = angles(group)
    steady = a.panels[-1].entry.get("steady") if a is not None else None
    if steady is not None:
        peaks = {p["nominal_deg"]: p["height"] for p in steady["peaks"]}
        out.update(peak60=peaks[60.0], peak120=peaks[120.0], background=steady["baseline"])
    frames = run.snapshots
    out["phi"] = _mean([packing_fraction(f, group.Lx, group.r) for f in frames])
    return out


def run_numbers(run, ctx: Context) -> dict:
    """The value of every observable of ``ctx`` in one run.

    Parameters
    ----------
    run : granclog.store.RunData
        A finished run file, read with its arrays.
    ctx : Context
        The study's common fit ranges.

    Returns
    -------
    dict of str to float
        By observable name: ``rho`` (mean outflow of the complete avalanches),
        ``p1`` (their fraction with ``rho = 1``), ``alpha`` (the ML power-law
        exponent above ``ctx.xmin``), ``duration`` and ``moves`` (per measured
        avalanche), ``slope`` (least squares of ``log P(Delta s)`` in
        ``ctx.disp_window``), ``cutoff`` (the :data:`CUTOFF_QUANTILE` quantile
        of ``|Delta s|``, the lower cut-off of ``P(Delta s)``), ``peak60``, ``peak120``, ``background``, ``phi``;
        NaN where a fit fails.  Only the names of ``ctx.observables``.
    """
    group = RunGroup([run], ())
    rho = group.rho()
    out = {"rho": _mean(rho), "p1": _mean(rho == 1), "alpha": _alpha(rho, ctx.xmin),
           "duration": _mean(observable(run, "duration")), "moves": _mean(observable(run, "moves"))}
    names = {o.name for o in ctx.observables}
    if "slope" in names:
        out["slope"] = _slope(group, ctx.disp_window)
        out["cutoff"] = _cutoff(group)
    if "phi" in names:
        out.update(_structure(group, run))
    return {k: v for k, v in out.items() if k in names}


def seed_interval(values, ci: float = 0.95) -> tuple[float, float, float]:
    """Mean of independent per-seed values with its t interval (dof = seeds - 1).

    ``analysis.runs_mean_ci`` with every seed a run of one sample: its batch
    means are then the seed values, equally weighted.

    Parameters
    ----------
    values : sequence of float
        One value per seed; NaN ones are left out.
    ci : float
        Confidence level.

    Returns
    -------
    mean, lo, hi : float
        NaN bounds with fewer than two values, NaN throughout with none.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return _mean(v), float("nan"), float("nan")
    m, lo, hi, _, _ = an.runs_mean_ci([np.array([x]) for x in v], ci=ci, tau_int=1.0)
    return float(m), float(lo), float(hi)


def welch_interval(a, b, ci: float = 0.95) -> tuple[float, float, float]:
    """Difference of the means of two independent samples, ``mean(a) - mean(b)``, with its
    Welch t interval (unequal variances, Welch-Satterthwaite dof).

    Parameters
    ----------
    a, b : sequence of float
        Per-seed values of two settings; NaN ones are left out.
    ci : float
        Confidence level.

    Returns
    -------
    diff, lo, hi : float
        NaN bounds unless each holds two values or more, NaN throughout when one holds none;
        ``[diff, diff]`` when both are constant.
    """
    from scipy.stats import t as student_t

    a, b = (np.asarray(x, dtype=float) for x in (a, b))
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    nan = float("nan")
    if not (a.size and b.size):
        return nan, nan, nan
    d = float(a.mean() - b.mean())
    if a.size < 2 or b.size < 2:
        return d, nan, nan
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se == 0:
        return d, d, d
    dof = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    h = float(student_t.ppf(0.5 + ci / 2, dof)) * se
    return d, d - h, d + h


@dataclass(frozen=True)
class Estimate:
    """One observable of one setting: its value over the seeds and its deviation from the reference.

    Attributes
    ----------
    mean, lo, hi : float
        The mean over the seeds and its t interval (:func:`seed_interval`).
    dev, dev_lo, dev_hi : float
        The mean difference to the reference and its t interval, divided by
        the reference's mean for a relative observable.
    """

    mean: float
    lo: float
    hi: float
    dev: float
    dev_lo: float
    dev_hi: float

    #: the suffixes of the CSV columns of an observable NAME (``NAME``, ``NAME_lo`` ...), in field order
    SUFFIXES = ("", "_lo", "_hi", "_dev", "_dev_lo", "_dev_hi")

    def columns(self, name: str) -> dict:
        """The values by their CSV column names (``rho``, ``rho_lo``, ... ``rho_dev_hi``)."""
        return {f"{name}{s}": v for s, v in zip(self.SUFFIXES, (self.mean, self.lo, self.hi, self.dev,
                                                                self.dev_lo, self.dev_hi))}


def _paired(mine: dict, ref: dict) -> list[float]:
    """Differences seed by seed (the seed indices both hold)."""
    return [mine[k] - ref[k] for k in sorted(set(mine) & set(ref))]


def setting_row(values: dict, ref_values: dict, observables, paired: bool = True) -> dict:
    """One setting's estimates: each observable's mean and interval over the seeds,
    and its deviation from the reference (in the units of ``--tolerance``).

    Parameters
    ----------
    values, ref_values : dict
        Observable name -> {seed index: value}, of the setting and of the reference.
    observables : sequence of Observable
        The study's observables.
    paired : bool
        The same scene as the reference: the deviation pairs the seeds; else it is
        :func:`welch_interval` between the independent seeds of the two.

    Returns
    -------
    dict of str to Estimate
        By observable name.  The reference's own deviation is 0 with the
        interval [0, 0].
    """
    row = {}
    for o in observables:
        mine, ref = values[o.name], ref_values[o.name]
        dev = np.array(seed_interval(_paired(mine, ref)) if paired
                       else welch_interval(list(mine.values()), list(ref.values())))
        if o.relative:
            scale = abs(_mean(list(ref.values())))
            dev = dev / scale if scale > 0 else dev * float("nan")
        row[o.name] = Estimate(*seed_interval(list(mine.values())), *(float(x) for x in dev))
    return row
