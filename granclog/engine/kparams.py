"""Packing of the scene parameters into two small arrays for the kernels.

Kernels take ``fp`` (float64) and ``ip`` (int64) instead of long argument
lists; the index names below are the only way to read them.
"""
import math

import numpy as np

# float parameters
LX, LY, RAD, HOLE_R, XC, DELTA, EPS, ETA, CELL, REACH, NFP = range(11)
# int parameters
N, NCX, NCY, K, EDGE, MAX_STEPS, NIP = range(7)

EDGE_CORNER = 0
EDGE_LINE = 1

#: Moves shorter than ``eta(epsilon)`` are not made (the grain counts as blocked).
def eta_of(epsilon: float) -> float:
    return max(1e-3 * epsilon, 1e-12)


def grid_shape(Lx: float, Ly: float, radius: float, epsilon: float):
    """Cell side strictly below (2r - eps)/sqrt(2): at most one centre per cell."""
    ncx = int(math.floor(Lx * math.sqrt(2.0) / (2.0 * radius - epsilon))) + 1
    cell = Lx / ncx
    ncy = int(math.floor(Ly / cell)) + 1
    return ncx, ncy, cell


def reach_of(radius: float, delta: float, epsilon: float) -> float:
    """Distance within which another grain can influence a grain's move.

    A fall or roll moves the centre by at most ``delta`` (a chord is shorter
    than its arc), and contacts count within ``epsilon``: any grain farther
    than ``2r + delta + epsilon`` can neither support nor stop the grain.
    A relative margin covers rounding.
    """
    return (2.0 * radius + delta + epsilon) * (1.0 + 1e-9)


def stencil_of(reach: float, cell: float) -> int:
    """Half-width k of the (2k+1)^2 cell stencil: grains m cells apart are more
    than (m-1)*cell apart, so k = ceil(reach / cell) covers the reach."""
    return int(math.ceil(reach / cell))


def pack(Lx, Ly, n_grains, radius, R, edge, delta, epsilon, max_steps):
    ncx, ncy, cell = grid_shape(Lx, Ly, radius, epsilon)
    reach = reach_of(radius, delta, epsilon)
    fp = np.zeros(NFP)
    fp[LX], fp[LY], fp[RAD], fp[HOLE_R] = Lx, Ly, radius, R
    fp[XC] = 0.5 * Lx
    fp[DELTA], fp[EPS], fp[ETA] = delta, epsilon, eta_of(epsilon)
    fp[CELL], fp[REACH] = cell, reach
    ip = np.zeros(NIP, dtype=np.int64)
    ip[N], ip[NCX], ip[NCY] = n_grains, ncx, ncy
    ip[K] = stencil_of(reach, cell)
    if ip[K] != 2:
        # reach > 2r > sqrt(2) * cell gives k >= 2; EngineParams.validate refuses k > 2
        raise ValueError(f"the neighbour stencil must be 5 x 5 (k = 2), got k = {ip[K]}")
    ip[EDGE] = EDGE_CORNER if edge == "corner" else EDGE_LINE
    ip[MAX_STEPS] = max_steps
    return fp, ip
