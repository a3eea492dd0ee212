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
from . import space_np
from ._jit import jit
from .kparams import DELTA, EDGE, EDGE_CORNER, EPS, ETA, HOLE_R, LY, N, RAD, REACH, X_HI, X_LO, XC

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
    """Does anything below hold a grain at (x, y)? Distances only, no rule.

    Independent on purpose: do not replace by the engine's rule. Its floor and
    edge tests are written out here, apart from ``space.floor_state`` and
    ``space.touches_edge``, so that the invariant check and the dynamics cannot
    share a blind spot."""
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
        ``OK``; ``BAD_POSITION`` (not finite, or outside ``0 <= x < Lx``
        -- with smooth walls ``r - eps <= x < Lx - r + eps`` --,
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
        if not (math.isfinite(x) and math.isfinite(y) and fp[X_LO] <= x < fp[X_HI]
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


def brute_force(pos, Lx, r, R, edge, eps, eta, fixed=None, period=None):
    """(status, grain) over all pairs, without the grid: overlaps and hanging grains.

    Plain numpy, independent of the cell grid and of the rule; positions and
    rest are not checked (see :func:`check_grains`).

    Parameters
    ----------
    pos : array_like
        (n, 2) grain centres.
    Lx : float
        Bin width (the hole is centred at ``Lx/2``).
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
    fixed : array_like, optional
        (F, 2) centres of fixed grains: a mobile grain must not overlap them
        and they hold it like any grain; they themselves are not checked.
    period : float, optional
        The period of x for the minimum image: ``Lx`` (the default), or ``inf``
        between smooth walls (``EngineParams.x_period``).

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
    n = len(pos)
    if fixed is not None and len(fixed):
        pos = np.concatenate([pos, np.asarray(fixed, dtype=np.float64).reshape(-1, 2)])
    per = Lx if period is None else period
    pair = space_np.first_overlap(pos, per, 2 * r - eps)
    if pair is not None:
        return OVERLAP, pair[0]
    bad = hanging_grains(pos, Lx, r, R, edge, eps, eta, period=per)
    bad = bad[bad < n]
    return (HANGS, int(bad[0])) if bad.size else (OK, -1)


def hanging_grains(pos, Lx, r, R, edge, eps, eta, period=None) -> np.ndarray:
    """The grains that nothing holds from below, by brute force over all pairs (numpy).

    Held is a grain on the floor (``space_np.floor_state`` is not ``FLOOR_NONE``),
    one with a grain more than ``eta`` below it within ``2r + eps``, or one that
    overhangs a hole edge it touches (``|dx| < r``, the edge within ``r + eps``,
    ``y > eta``). Parameters as for :func:`brute_force`.

    Returns
    -------
    ndarray of int
        Their indices, ascending.
    """
    pos = np.asarray(pos, dtype=np.float64)
    per = Lx if period is None else period
    x, y = pos[:, 0], pos[:, 1]
    held = space_np.floor_state(x, y, Lx, r, R, edge, eps) != space_np.FLOOR_NONE
    for i0 in range(0, len(pos), 256):
        dx = space_np.min_image(x[None, :] - x[i0:i0 + 256, None], per)
        dy = y[None, :] - y[i0:i0 + 256, None]
        # the grain itself has dy = 0, so it never holds itself
        held[i0:i0 + 256] |= ((dy < -eta) & (dx * dx + dy * dy <= (2 * r + eps) ** 2)).any(axis=1)
    if space_np.has_edges(R, edge):
        for side in (0, 1):
            d = space_np.edge_dx(x, side, Lx, R)
            held |= (y > eta) & (np.abs(d) < r) & (np.hypot(d, y) <= r + eps)
    return np.flatnonzero(~held)
