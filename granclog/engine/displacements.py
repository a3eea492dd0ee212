"""The per-avalanche displacement histograms: log10-spaced bins from 1e-15 to 1e3."""
import math

import numpy as np

from . import geometry as geo
from ._jit import jit
from .kparams import N, XPER
from .layout import R_MOVED, W_LEFT, W_MOVED

# displacement histograms: log10-spaced bins from 1e-15 to 1e3
DISP_LOG10_MIN = -15.0
DISP_LOG10_MAX = 3.0
DISP_BPD = 10
DISP_NB = int(round((DISP_LOG10_MAX - DISP_LOG10_MIN) * DISP_BPD))


def disp_edges():
    return 10.0 ** (DISP_LOG10_MIN + np.arange(DISP_NB + 1) / DISP_BPD)


@jit
def _bin(v):
    b = int(math.floor((math.log10(v) - DISP_LOG10_MIN) * DISP_BPD))
    if b < 0:
        return 0
    if b >= DISP_NB:
        return DISP_NB - 1
    return b


@jit
def accumulate_displacements(av, pos, orig, work, rec, hist, hzero, fp, ip):
    Lx = fp[XPER]
    n_left = 0
    nz0 = 0
    nz1 = 0
    nz2 = 0
    n_moved_kept = 0
    for m in range(rec[R_MOVED]):
        g = work[W_MOVED, m]
        if work[W_LEFT, g] == av:
            n_left += 1
            continue
        n_moved_kept += 1
        dx = geo.min_image(pos[g, 0] - orig[g, 0], Lx)
        dy = pos[g, 1] - orig[g, 1]
        ds = math.sqrt(dx * dx + dy * dy)
        if ds == 0.0:
            nz0 += 1
        else:
            hist[0, _bin(ds)] += 1
        if dx == 0.0:
            nz1 += 1
        else:
            hist[1, _bin(abs(dx))] += 1
        if dy == 0.0:
            nz2 += 1
        else:
            hist[2, _bin(abs(dy))] += 1
    untouched = ip[N] - n_left - n_moved_kept
    hzero[0] += untouched + nz0
    hzero[1] += untouched + nz1
    hzero[2] += untouched + nz2
