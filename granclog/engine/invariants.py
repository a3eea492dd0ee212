"""The invariants of the model at the end of an avalanche, checked on a live engine.

After every avalanche (docs/model.md):

* ``N`` grains, every one finite and inside the bin;
* no two centres closer than ``2r - epsilon``;
* every grain at rest by the rules: ``geometry.grain_update`` makes no move
  (both supports, the floor, or a move shorter than ``eta``);
* no grain hangs: every grain off the floor touches a grain more than ``eta``
  below it, or a hole edge it overhangs. This second predicate does not use
  the rule at all, so the two cannot share a blind spot.

``check_grains`` is the kernel (the cell grid's neighbours of every grain, a
status code and the first bad grain out); ``brute_force`` checks overlaps and
hanging grains over all pairs in numpy, without the grid. The runner calls
:func:`violation` after every avalanche when ``dynamics.check`` is on.
"""
import math

import numpy as np

from . import geometry as geo
from ._jit import jit
from .kparams import DELTA, EDGE, EDGE_CORNER, EPS, ETA, HOLE_R, LX, LY, N, RAD, REACH, XC

OK = 0
BAD_POSITION = 1    # NaN, or outside the bin
OVERLAP = 2         # two centres closer than 2r - epsilon
NOT_AT_REST = 3     # the rule moves it
HANGS = 4           # nothing below holds it

TEXT = {
    BAD_POSITION: "is not a finite position inside the bin",
    OVERLAP: "overlaps a neighbour beyond epsilon",
    NOT_AT_REST: "is not at rest: the rule moves it",
    HANGS: "hangs in the air: no grain more than eta below it, no floor and no edge holds it",
}


@jit
def _held_from_below(x, y, bdx, by, cnt, fp, ip):
    """Does anything below hold a grain at (x, y)? Distances only, no rule."""
    r = fp[RAD]
    eps = fp[EPS]
    eta = fp[ETA]
    if y - r <= eps and (ip[EDGE] != EDGE_CORNER or abs(x - fp[XC]) >= fp[HOLE_R]):
        return True
    reach2 = (2.0 * r + eps) * (2.0 * r + eps)
    for k in range(cnt):
        dy = by[k] - y
        if dy < -eta and bdx[k] * bdx[k] + dy * dy <= reach2:
            return True
    if ip[EDGE] == EDGE_CORNER and fp[HOLE_R] > 0.0 and y > eta:
        for side in range(2):
            ex = geo.edge_dx(x, side, fp)
            if abs(ex) < r and math.hypot(ex, y) <= r + eps:
                return True
    return False


@jit
def check_grains(pos, cells, fp, ip, bj, bdx, by):
    """(status, grain): the first grain that breaks an invariant, or (OK, -1).

    Numba kernel. Grains are checked in index order, each against its
    neighbours in the cell grid; the first failing test of the first bad
    grain is reported.

    Parameters
    ----------
    pos : ndarray
        (N, 2) float64 grain centres.
    cells : ndarray
        The engine's cell grid (``grid.new_grid``), consistent with ``pos``.
    fp, ip : ndarray
        The packed float and int parameters (``kparams.pack``).
    bj, bdx, by : ndarray
        Scratch neighbour buffers of ``grid.NBUF`` entries (int64,
        float64, float64).

    Returns
    -------
    status : int
        ``OK``; ``BAD_POSITION`` (not finite, or outside ``0 <= x < Lx``,
        ``y > 0``, ``y + r <= Ly``); ``OVERLAP`` (a neighbour closer than
        ``2r - epsilon``); ``NOT_AT_REST`` (``geometry.grain_update`` would
        move it); ``HANGS`` (no floor, grain more than ``eta`` below within
        ``2r + epsilon``, or overhung hole edge holds it).
    grain : int
        Index of that grain, -1 for ``OK``.
    """
    n = ip[N]
    r = fp[RAD]
    lo2 = (2.0 * r - fp[EPS]) ** 2
    reach = fp[REACH]
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        if not (math.isfinite(x) and math.isfinite(y) and 0.0 <= x < fp[LX]
                and y > 0.0 and y + r <= fp[LY]):
            return BAD_POSITION, i
        cnt = geo.gather(i, x, y, cells, fp, ip, reach, bj, bdx, by)
        for k in range(cnt):
            dy = by[k] - y
            if bdx[k] * bdx[k] + dy * dy < lo2:
                return OVERLAP, i
        st, _, _ = geo.grain_update(x, y, bdx, by, cnt, fp, ip, fp[DELTA])
        if st != geo.ST_REST and st != geo.ST_BLOCKED:
            return NOT_AT_REST, i
        if not _held_from_below(x, y, bdx, by, cnt, fp, ip):
            return HANGS, i
    return OK, -1


#: rows of the all-pairs overlap test per numpy block
_PAIR_CHUNK = 128


def first_overlap(pos: np.ndarray, Lx: float, dmin: float):
    """(i, j, distance) of the overlapping pair with the lowest (i, j), i < j; or None.

    All pairs, minimum image in x; grains sorted by height so that each block
    of rows is compared only with the grains less than ``dmin`` above it."""
    n = len(pos)
    order = np.argsort(pos[:, 1], kind="stable")
    xs, ys = pos[order, 0], pos[order, 1]
    lo2 = dmin * dmin
    best = None
    for a in range(0, n, _PAIR_CHUNK):
        b = min(n, a + _PAIR_CHUNK)
        hi = int(np.searchsorted(ys, ys[b - 1] + dmin, side="right"))
        dx = xs[None, a:hi] - xs[a:b, None]
        dx -= Lx * np.round(dx / Lx)
        dy = ys[None, a:hi] - ys[a:b, None]
        close = dx * dx + dy * dy < lo2
        close &= np.arange(a, hi)[None, :] > np.arange(a, b)[:, None]  # each pair once, no self
        if not close.any():
            continue
        rows, cols = np.nonzero(close)
        gi, gj = order[a + rows], order[a + cols]
        lo, hi_ = np.minimum(gi, gj), np.maximum(gi, gj)
        k = int(np.lexsort((hi_, lo))[0])
        cand = (int(lo[k]), int(hi_[k]), float(np.hypot(dx[rows[k], cols[k]], dy[rows[k], cols[k]])))
        if best is None or cand[:2] < best[:2]:
            best = cand
    return best


def brute_force(pos, Lx, r, R, edge, eps, eta):
    """(status, grain) over all pairs, without the grid: overlaps and hanging grains.

    Plain numpy, independent of the cell grid and of the rule; positions and
    rest are not checked (see :func:`check_grains`).

    Parameters
    ----------
    pos : array_like
        (n, 2) grain centres.
    Lx : float
        Bin width (minimum image in x).
    r : float
        Grain radius.
    R : float
        Hole half-width (the engine passes 0 while the hole is closed).
    edge : {"corner", "line"}
        Edge model.
    eps : float
        Contact tolerance epsilon.
    eta : float
        Shortest move (``params.eta_of(eps)``).

    Returns
    -------
    status : int
        ``OVERLAP`` when two centres are closer than ``2r - eps``; else
        ``HANGS`` when a grain is held neither by the floor, nor by a grain
        more than ``eta`` below it within ``2r + eps``, nor by a hole edge it
        overhangs; else ``OK``.
    grain : int
        The lowest index of a grain that fails that test, -1 for ``OK``.
    """
    pos = np.asarray(pos, dtype=np.float64)
    pair = first_overlap(pos, Lx, 2 * r - eps)
    if pair is not None:
        return OVERLAP, pair[0]
    x, y = pos[:, 0], pos[:, 1]
    on_floor = (y - r <= eps) & ((edge != "corner") | (np.abs(x - Lx / 2) >= R))
    held = on_floor.copy()
    for i0 in range(0, len(pos), 256):
        dx = x[None, :] - x[i0:i0 + 256, None]
        dx -= Lx * np.round(dx / Lx)
        dy = y[None, :] - y[i0:i0 + 256, None]
        # the grain itself has dy = 0, so it never holds itself
        held[i0:i0 + 256] |= ((dy < -eta) & (dx * dx + dy * dy <= (2 * r + eps) ** 2)).any(axis=1)
    if edge == "corner" and R > 0:
        for ex in (Lx / 2 - R, Lx / 2 + R):
            d = ex - x
            held |= (y > eta) & (np.abs(d) < r) & (np.hypot(d, y) <= r + eps)
    bad = np.flatnonzero(~held)
    return (HANGS, int(bad[0])) if bad.size else (OK, -1)
