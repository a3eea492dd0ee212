"""The numbers of Fig. 3: P(Delta s) of the family of sizes, the fitted slopes
(with the scatter between seeds), and their finite-size extrapolation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granclog import analysis as an

from ..groups import RunGroup, family_names, size_families

__all__ = ["DISP_FIT_DECADES", "DISP_FLOOR", "DispDensity", "DispCurve", "DispFamily",
           "disp_density", "displacements", "displacement_section"]

#: Default fit window of P(Delta s), in units of epsilon (lower end) and of the
#: grain diameter (upper end): from 100 epsilon to 0.1 d. Below, the lower
#: cut-off set by epsilon bends the distribution; above, the upper cut-off of
#: order one grain diameter.
DISP_FIT_DECADES = (100.0, 0.1)

#: Displacements below ``DISP_FLOOR * epsilon`` are rounding noise (the engine
#: makes no move shorter than eta = max(1e-3 epsilon, 1e-12)); they are not
#: drawn, and their number is reported in summary.json as ``below_floor``.
DISP_FLOOR = 1e-3

#: The histogram of each displacement and its index in ``disp_zero``.
_COMPONENTS = {"s": ("disp_s", 0), "x": ("disp_x", 1), "y": ("disp_y", 2)}


@dataclass
class DispDensity:
    """A displacement density above the rounding floor.

    Attributes
    ----------
    centres, density : ndarray
        Bin centres and probability density (normalised over all moves,
        zero-length ones included).
    counts : ndarray
        Moves per bin.
    zeros : int
        Moves of length zero.
    below_floor : int
        Moves below ``DISP_FLOOR * epsilon`` (left out of the arrays).
    """

    centres: np.ndarray
    density: np.ndarray
    counts: np.ndarray
    zeros: int
    below_floor: int


def disp_density(group: RunGroup, component: str = "s") -> DispDensity | None:
    """The density of ``|Delta s|`` (``component="s"``), ``|Delta x|`` or ``|Delta y|``.

    Returns
    -------
    DispDensity or None
        None when the group holds no such histogram, or it is empty.
    """
    name, zero_index = _COMPONENTS[component]
    edges = group.disp_edges()
    counts = group.hist_sum(name)
    if edges is None or counts is None or counts.sum() == 0:
        return None
    zeros = group.hist_sum("disp_zero")
    nz = int(zeros[zero_index]) if zeros is not None and len(zeros) > zero_index else 0
    c, d, n = an.density_from_histogram(edges, counts, total=counts.sum() + nz)
    keep = c >= DISP_FLOOR * group.epsilon
    return DispDensity(c[keep], d[keep], n[keep], nz, int(n[~keep].sum()))


def _fit_range(group: RunGroup, disp_range):
    if disp_range is not None:
        return tuple(disp_range)
    return (DISP_FIT_DECADES[0] * group.epsilon, DISP_FIT_DECADES[1] * 2 * group.r)


def _slope_with_seed_scatter(group, xr, base_fit):
    """Error of the slope: the least-squares error of the pooled fit (from the
    scatter of the bins about the line, so it includes curvature; Poisson
    weights would ignore that displacements within an avalanche are
    correlated), or the standard error of the per-seed slopes when there are
    at least three seeds, whichever is larger."""
    err = base_fit.slope_err
    if len(group.runs) >= 3:
        slopes = []
        for r in group.runs:
            dd = disp_density(RunGroup([r], group.key))
            if dd is None:
                continue
            try:
                slopes.append(an.fit_loglog_slope(dd.centres, dd.density, xr).slope)
            except ValueError:
                continue
        if len(slopes) >= 3:
            err = max(err, float(np.std(slopes, ddof=1) / math.sqrt(len(slopes))))
    return err


def _loglog_fit(dd, xr):
    try:
        return an.fit_loglog_slope(dd.centres, dd.density, xr)
    except ValueError:
        return None


@dataclass
class DispCurve:
    """P(Delta s) of one group and its fits.

    Attributes
    ----------
    group : RunGroup
    density : DispDensity
        Of ``|Delta s|``.
    fit_range : (float, float)
        Range of the least-squares fits.
    fit : LineFit or None
        Slope of log P against log Delta s (None when it cannot be fitted).
    slope_err : float
        The error of ``fit.slope``: the larger of the least-squares error of
        the pooled fit and, with three seeds or more, the standard error of
        the per-seed slopes; nan without a fit.
    components : dict
        ``"x"``, ``"y"``: (DispDensity or None, LineFit or None) of ``|Delta x|``, ``|Delta y|``.
    """

    group: RunGroup
    density: DispDensity
    fit_range: tuple
    fit: object
    slope_err: float
    components: dict

    @property
    def has_components(self) -> bool:
        """The group holds a |Delta x| or |Delta y| density."""
        return any(d is not None for d, _ in self.components.values())

    def summary(self) -> dict:
        """The summary.json entry of the group."""
        g, dd = self.group, self.density
        entry = {"N": g.N, "Lx": g.Lx, "R": g.R, "runs": len(g.runs), "avalanches": g.n_avalanches,
                 "displacements": int(dd.counts.sum()), "zeros": dd.zeros,
                 "below_floor": dd.below_floor, "fit_range": list(self.fit_range)}
        if self.fit is not None:
            entry.update(slope=self.fit.slope, slope_err=self.slope_err, chi2=self.fit.chi2,
                         dof=self.fit.dof)
        for lab, (_, f) in self.components.items():
            if f is not None:
                entry[f"slope_{lab}"] = f.slope
                entry[f"slope_{lab}_err"] = f.slope_err
        return entry


@dataclass
class DispFamily:
    """The displacement densities of a family of sizes (:func:`granclog.analysis.groups.size_families`).

    Attributes
    ----------
    curves : list of DispCurve
        Sorted by (Lx, N).
    power : float
        Exponent of the finite-size correction.
    extrapolation : FiniteSizeFit or None
        -slope against ``Lx**power``, extrapolated to Lx -> infinity (needs
        two distinct Lx with fitted slopes).
    name : str
        ``[_N<N>][_Lx<Lx>]_R<R>`` and the keys that tell the family apart from
        the others (:func:`granclog.analysis.groups.family_names`): the end of
        its figures' file names, and its key in summary.json beside others.
    """

    curves: list
    power: float
    extrapolation: object = None
    name: str = ""

    @property
    def fitted(self) -> list:
        """The curves whose slope could be fitted."""
        return [c for c in self.curves if c.fit is not None]

    @property
    def groups(self) -> list:
        """The groups of the family."""
        return [c.group for c in self.curves]

    @property
    def has_components(self) -> bool:
        """Some group holds |Delta x| or |Delta y| densities."""
        return any(c.has_components for c in self.curves)

    def summary(self) -> dict:
        """Per group tag its entry, and ``"extrapolation"`` when there is one."""
        out = {c.group.tag: c.summary() for c in self.curves}
        ext = self.extrapolation
        if ext is not None:
            out["extrapolation"] = {"power": self.power, "value": ext.value, "value_err": ext.value_err,
                                    "slope": ext.fit.slope, "slope_err": ext.fit.slope_err,
                                    "chi2": ext.fit.chi2, "dof": ext.fit.dof}
        return out


def _curve(g, dd, disp_range):
    xr = _fit_range(g, disp_range)
    f = _loglog_fit(dd, xr)
    err = _slope_with_seed_scatter(g, xr, f) if f is not None else float("nan")
    comps = {}
    for lab in ("x", "y"):
        cd = disp_density(g, lab)
        comps[lab] = (cd, _loglog_fit(cd, xr) if cd is not None else None)
    return DispCurve(g, dd, xr, f, err, comps)


def _extrapolation(curves, power):
    Ls = [c.group.Lx for c in curves]
    if len(set(Ls)) < 2:
        return None
    errs = [c.slope_err for c in curves]
    try:
        return an.extrapolate_finite_size(Ls, [-c.fit.slope for c in curves],
                                          errs if all(e > 0 and np.isfinite(e) for e in errs) else None,
                                          power=power)
    except ValueError:
        return None


def displacements(groups, disp_range=None, power: float = -0.5) -> list[DispFamily]:
    """The numbers of Fig. 3: one :class:`DispFamily` per family of sizes.

    Parameters
    ----------
    groups : iterable of RunGroup
        Groups without a displacement histogram are left out.
    disp_range : (float, float), optional
        Fit range of the slopes; default :data:`DISP_FIT_DECADES`, from
        ``100 epsilon`` to ``0.1`` grain diameter.
    power : float
        Exponent of the finite-size correction (``L**power``).

    Returns
    -------
    list of DispFamily
        In the order of :func:`granclog.analysis.groups.size_families`.
    """
    dens = {id(g): (g, disp_density(g)) for g in groups}
    fams = []
    sized = size_families([g for g, dd in dens.values() if dd is not None])
    for fam, name in zip(sized, family_names(sized)):
        df = DispFamily([_curve(g, dens[id(g)][1], disp_range) for g in fam], power, name=name)
        df.extrapolation = _extrapolation(df.fitted, power)
        fams.append(df)
    return fams


def displacement_section(families) -> dict:
    """The ``displacements`` section of summary.json: the entries of the one
    family, or of each family under its name (``"R<R>"``, and the keys that
    tell it apart, :attr:`DispFamily.name`)."""
    out: dict = {}
    for fam in families:
        s = fam.summary()
        out.update(s if len(families) == 1 else {fam.name[1:]: s})
    return out
