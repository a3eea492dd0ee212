"""The numbers of the arch figure: grains per arch and arch span against R/r."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from granclog import analysis as an

from ..groups import RunGroup, families, family_names

__all__ = ["arch_records", "ArchPoint", "arches", "arch_families", "ARCH_AXIS_KEYS"]

#: The keys that may change between the points of one arch figure (drawn against R/r).
ARCH_AXIS_KEYS = ("R", "radius")


def arch_records(run):
    """The per-arch records (grains, span) of a run, wherever its file keeps them.

    Files of today hold them as the observables ``arch_size`` and
    ``arch_span``; older files kept them in the resume state (the engine
    state). The observables are preferred.

    Parameters
    ----------
    run : RunData

    Returns
    -------
    (ndarray, ndarray) or None
        Grains per arch and span (float) of each arch; None when the run
        holds no records, or the two series differ in length.
    """
    for src in (getattr(run, "observables", None) or {}, getattr(run, "engine_state", None) or {}):
        size, span = src.get("arch_size"), src.get("arch_span")
        if size is not None and span is not None:
            a, b = np.asarray(size), np.asarray(span, dtype=float)
            if a.size and a.size == b.size:
                return a, b
    return None


@dataclass
class ArchPoint:
    """The arches of one group (arches of zero grains left out).

    Attributes
    ----------
    group : RunGroup
    size, span : ndarray
        Grains and span of each arch, over all runs.
    size_values, size_prob : ndarray
        P(grains per arch) at every value from the least to the most grains.
    mean_grains_ci, mean_span_ci : (float, float)
        95% intervals of the means (:func:`granclog.analysis.runs_mean_ci`:
        batch means, or the scatter between runs when there are three or more;
        successive arches of one run are correlated).
    methods : set of str
        How the two intervals were made.
    """

    group: RunGroup
    size: np.ndarray = field(repr=False)
    span: np.ndarray = field(repr=False)
    size_values: np.ndarray = field(repr=False)
    size_prob: np.ndarray = field(repr=False)
    mean_grains_ci: tuple
    mean_span_ci: tuple
    methods: set

    @property
    def R_over_r(self) -> float:
        """R/r of the group."""
        return self.group.R / self.group.r

    def summary(self) -> dict:
        """The summary.json entry: arches, mean grains and span with their intervals."""
        return {"R_over_r": self.R_over_r, "arches": int(self.size.size),
                "mean_grains": float(self.size.mean()), "mean_grains_ci": list(self.mean_grains_ci),
                "mean_span": float(self.span.mean()), "mean_span_ci": list(self.mean_span_ci)}


def _point(g, records):
    size = np.concatenate([a for a, _ in records])
    span = np.concatenate([b for _, b in records])
    k = np.arange(size.min(), size.max() + 1)
    _, lo, hi, _, how = an.runs_mean_ci([a for a, _ in records])
    _, slo, shi, _, span_how = an.runs_mean_ci([b for _, b in records])
    return ArchPoint(g, size, span, k, np.array([(size == v).mean() for v in k]), (lo, hi), (slo, shi),
                     {how, span_how})


def arches(groups) -> list[ArchPoint]:
    """The numbers of the arch figure: one :class:`ArchPoint` per group with at
    least two arches (:func:`arch_records`), sorted by R.

    Parameters
    ----------
    groups : iterable of RunGroup

    Returns
    -------
    list of ArchPoint
        Empty without arch records.
    """
    points = []
    for g in groups:
        recs = [arch_records(r) for r in g.runs]
        recs = [(a[a > 0], b[a > 0]) for a, b in (x for x in recs if x is not None)]
        if sum(a.size for a, _ in recs) >= 2:
            points.append(_point(g, recs))
    points.sort(key=lambda p: p.group.R)
    return points


def arch_families(points) -> list[tuple[str, list[ArchPoint]]]:
    """The points of :func:`arches` split into the families of one figure each:
    points that agree on every model key but R and the grain radius (drawn
    against R/r), with the family's name
    (:func:`granclog.analysis.groups.family_names`), sorted by R within each.
    """
    fams = families([p.group for p in points], ARCH_AXIS_KEYS)
    by_group = {id(p.group): p for p in points}
    return [(name, sorted((by_group[id(g)] for g in fam), key=lambda p: p.group.R))
            for fam, name in zip(fams, family_names(fams))]
