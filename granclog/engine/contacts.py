"""The measurement kernel (numba): the contact angles of a configuration.
The numpy measurements (surface profile, packing fraction) are in
:mod:`granclog.engine.configuration`, the arch in :mod:`granclog.engine.arch`.

The per-avalanche records and the displacement histograms are accumulated
inside the avalanche kernel (``engine.avalanche.run_avalanche``), since they need the
positions before and after; everything here reads one configuration.
"""
import math

import numpy as np

from . import geometry as geo
from ._jit import jit_alloc
from .grid import NBUF
from .kparams import EPS, RAD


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
