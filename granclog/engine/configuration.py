"""Numbers read off one configuration of grains (numpy only).

:func:`surface_profile` serves Fig. 1 (:mod:`granclog.analysis.summary`) and the
engine (``Engine.surface_profile``); :func:`packing_fraction` the trade-off study.
Importing this module loads no numba (nor does ``granclog.engine``), so analysis
may use it: the one module of the engine that analysis imports.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["surface_profile", "packing_fraction"]


def surface_profile(pos, Lx, radius, nbins=None):
    """h(x): the top of the highest grain over each column of the bin.

    Parameters
    ----------
    pos : ndarray
        ``(n, 2)`` grain centres, x in ``[0, Lx)``.
    Lx : float
        Bin width.
    radius : float
        Grain radius.
    nbins : int, optional
        Number of columns; default columns one grain diameter wide.

    Returns
    -------
    x : ndarray
        Centres of the columns.
    h : ndarray
        Height of the highest grain top in each column (0 in empty columns).
    """
    if nbins is None:
        nbins = max(1, int(Lx / (2 * radius)))
    edges = np.linspace(0.0, Lx, nbins + 1)
    h = np.zeros(nbins)
    idx = np.minimum((pos[:, 0] / Lx * nbins).astype(int), nbins - 1)
    np.maximum.at(h, idx, pos[:, 1] + radius)
    return 0.5 * (edges[1:] + edges[:-1]), h


def packing_fraction(pos, Lx, radius, window=None):
    """Area fraction of discs whose centres lie in a horizontal band.

    The band (y0, y1) defaults to the bulk: from 2r above the floor to 4r
    below the lowest point of the surface, so that the surface roughness and
    the floor layer do not bias it. Discs are counted whole by centre.
    """
    if window is None:
        _, h = surface_profile(pos, Lx, radius)
        y0, y1 = 2 * radius, h.min() - 4 * radius
    else:
        y0, y1 = window
    if y1 <= y0:
        return float("nan")
    inside = (pos[:, 1] >= y0) & (pos[:, 1] < y1)
    return float(inside.sum() * math.pi * radius**2 / (Lx * (y1 - y0)))
