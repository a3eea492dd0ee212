"""Observables computed from a configuration: contact angles, surface
profile, packing fraction, and the invariant checks used by the tests.

The per-avalanche records and the displacement histograms are accumulated
inside the avalanche kernel (``engine.avalanche.run_avalanche``), since they need the
positions before and after; everything here reads one configuration.
"""
import math

import numpy as np

from ..engine import geometry as geo
from ..engine._jit import jit_alloc
from ..engine.grid import NBUF
from ..engine.kparams import EPS, RAD


@jit_alloc
def contact_angle_counts(pos, cells, fp, ip, bin_deg):
    """Histogram of contact-vector angles phi in [0, 360) degrees.

    For every grain-grain contact (centre distance <= 2r + epsilon) both
    vectors from the centres to the contact point count, so the histogram is
    symmetric under phi -> phi + 180. Bin b is centred on b * bin_deg, i.e.
    covers [b w - w/2, b w + w/2): a contact at exactly 60 degrees (a grain in
    the pocket of two touching grains at one height) lands in the middle of
    a bin, not on an edge where rounding would split the peak in two.
    """
    nb = int(round(360.0 / bin_deg))
    counts = np.zeros(nb, dtype=np.int64)
    n = pos.shape[0]
    reach = 2.0 * fp[RAD] + fp[EPS]
    m = NBUF
    bj = np.empty(m, dtype=np.int64)
    bdx = np.empty(m)
    by = np.empty(m)
    for i in range(n):
        cnt = geo.gather(i, pos[i, 0], pos[i, 1], cells, fp, ip, reach, bj, bdx, by)
        for k in range(cnt):
            j = bj[k]
            if j <= i:
                continue
            dx = bdx[k]
            dy = by[k] - pos[i, 1]
            phi = math.degrees(math.atan2(dy, dx))
            for a in (phi, phi + 180.0):
                b = int(((a + 0.5 * bin_deg) % 360.0) / bin_deg)
                if b >= nb:
                    b = 0
                counts[b] += 1
    return counts


def surface_profile(pos, Lx, radius, nbins=None):
    """h(x): the top of the highest grain over each of nbins columns of the bin
    (default: columns one grain diameter wide). Returns (x_centres, h)."""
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
