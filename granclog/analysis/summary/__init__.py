"""Every number that a figure or ``summary.json`` shows, computed without drawing.

One function per figure returns the numbers it shows (:mod:`granclog.plot`
only draws them):

- :func:`snapshot` (Fig. 1): positions, never-moved grains, surface profile;
- :func:`angles` (Fig. 2): P(phi) per bin width, peak tables, L1 distance;
- :func:`displacements` (Fig. 3): P(Delta s) of each family of sizes, slopes
  with the scatter between seeds, the finite-size extrapolation;
- :func:`outflow` (Fig. 4): P(rho) of each family of hole sizes with the ML
  tail fits;
- :func:`laws`: <rho> with its intervals, sigma and P(1) against R/r, and the
  fitted laws, from the tail fits of :func:`outflow`;
- :func:`arches`: grains per arch and span against R/r (:func:`arch_families`:
  the points of one figure each).

Groups of one setting (runs that agree on every key of
:data:`granclog.analysis.groups.MODEL_KEYS`,
:func:`granclog.analysis.groups.group_runs`) are keyed by their tag, families
by their name: both carry N, Lx and R, and, where those do not tell them apart,
the keys that do (``N150_Lx20_R1_edge=line``).

:class:`Summary` computes them once for a list of groups, on first use, and
:meth:`Summary.as_dict` (or :func:`summarize`) builds the content of
``summary.json`` from them. Numpy and scipy only: no matplotlib, no numba.

Examples
--------
>>> from granclog.analysis.groups import collect_runs, group_runs
>>> from granclog.analysis.summary import summarize
>>> numbers = summarize(group_runs(collect_runs(["sweep/"])))   # doctest: +SKIP
>>> numbers["laws"]["N2000_Lx50"]["exp_fit"]["alpha"]            # doctest: +SKIP
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from ._angles import AnglePanel, Angles, angles
from ._arches import ArchPoint, arch_families, arch_records, arches
from ._displacements import (DISP_FIT_DECADES, DISP_FLOOR, DispCurve, DispDensity, DispFamily,
                             disp_density, displacement_section, displacements)
from ._outflow import LawsFamily, OutflowCurve, OutflowFamily, laws, outflow, tail_fit
from ._snapshot import Snapshot, snapshot

__all__ = ["SECTIONS", "Summary", "summarize", "jsonable",
           "snapshot", "Snapshot",
           "angles", "Angles", "AnglePanel",
           "displacements", "disp_density", "DispFamily", "DispCurve", "DispDensity",
           "DISP_FIT_DECADES", "DISP_FLOOR",
           "outflow", "tail_fit", "OutflowFamily", "OutflowCurve",
           "laws", "LawsFamily",
           "arches", "arch_families", "arch_records", "ArchPoint"]

#: The sections of summary.json besides ``groups``, in their order.
SECTIONS = ("angles", "displacements", "outflow", "laws", "arches")


def jsonable(o):
    """``o`` with numpy scalars and arrays as Python numbers and lists, tuples
    as lists, dict keys as text, and non-finite floats as None (JSON null)."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, np.bool_):
        return bool(o)
    return o


class Summary:
    """The numbers of every figure for a list of groups, each computed once, on first use.

    Parameters
    ----------
    groups : iterable of RunGroup
        From :func:`granclog.analysis.groups.group_runs`.
    disp_range : (float, float), optional
        Fit range of the displacement slopes (:func:`displacements`).
    power : float
        Exponent of the finite-size correction of the slopes.

    Attributes
    ----------
    groups : list of RunGroup
    """

    def __init__(self, groups, disp_range=None, power: float = -0.5):
        self.groups = list(groups)
        self._disp = (disp_range, power)
        self._angles: dict = {}

    def angles(self, group) -> Angles | None:
        """:func:`angles` of one of :attr:`groups`."""
        if group.key not in self._angles:
            self._angles[group.key] = angles(group)
        return self._angles[group.key]

    @cached_property
    def displacements(self) -> list:
        """:func:`displacements` of the groups."""
        return displacements(self.groups, *self._disp)

    @cached_property
    def outflow(self) -> list:
        """:func:`outflow` of the groups."""
        return outflow(self.groups)

    @cached_property
    def laws(self) -> list:
        """:func:`laws` of the groups, from the tail fits of :attr:`outflow`."""
        return laws(self.groups, self.outflow)

    @cached_property
    def arches(self) -> list:
        """:func:`arches` of the groups."""
        return arches(self.groups)

    def section(self, name: str) -> dict:
        """One section of summary.json (a name of :data:`SECTIONS`); empty when
        the data allow none of its numbers.

        Raises
        ------
        ValueError
            ``name`` is not one of :data:`SECTIONS`.
        """
        if name == "angles":
            return {g.tag: a.summary() for g in self.groups if (a := self.angles(g)) is not None}
        if name == "displacements":
            return displacement_section(self.displacements)
        if name == "outflow":
            return {tag: e for fam in self.outflow for tag, e in fam.summary().items()}
        if name == "laws":
            return {lf.family_tag: lf.summary() for lf in self.laws}
        if name == "arches":
            return {p.group.tag: p.summary() for p in self.arches}
        raise ValueError(f"unknown summary section {name!r}; choose from {', '.join(SECTIONS)}")

    def groups_section(self) -> dict:
        """The ``groups`` section: per group tag its setting (the keys of
        :data:`granclog.analysis.groups.MODEL_KEYS`), its run files (every file
        read is under its group), avalanches and truncated ones."""
        return {g.tag: {"setting": g.setting, "runs": [str(getattr(r, "path", "")) for r in g.runs],
                        "avalanches": g.n_avalanches, "truncated": g.n_truncated}
                for g in self.groups}

    def as_dict(self, sections=SECTIONS) -> dict:
        """The content of summary.json: ``groups`` and the non-empty ``sections``,
        as JSON values (:func:`jsonable`)."""
        out = {"groups": self.groups_section()}
        for name in sections:
            s = self.section(name)
            if s:
                out[name] = s
        return jsonable(out)


def summarize(groups, sections=SECTIONS, disp_range=None, power: float = -0.5) -> dict:
    """The content of ``summary.json`` for ``groups``, without drawing anything.

    Parameters
    ----------
    groups : iterable of RunGroup
        From :func:`granclog.analysis.groups.group_runs`.
    sections : iterable of str
        Names of :data:`SECTIONS` to include (``groups`` always is).
    disp_range : (float, float), optional
        Fit range of the displacement slopes.
    power : float
        Exponent of the finite-size correction of the slopes.

    Returns
    -------
    dict
        JSON values only: what ``granclog plot`` writes to ``summary.json``
        when it draws every figure of these sections.
    """
    return Summary(groups, disp_range, power).as_dict(sections)
