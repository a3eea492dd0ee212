"""The numpy twins of the engine's periodic x and its floor and edge tests.

Each function here repeats one numba rule of :mod:`granclog.engine.space`
operation for operation (and :func:`x_period` and :func:`centre_range` are the
one home of the walls' bounds, which ``kparams.pack`` packs for the kernels), elementwise over arrays, for the numpy code that must
decide as the kernels do (the arch search, the all-pairs invariant check, the
run-file check, the replay's distances); ``tests/test_space_np.py`` checks
every twin against its rule on random inputs. Importing this module loads no
numba (the ``FLOOR_*`` codes are defined here, and ``space`` takes them from
here).

The scene is given by plain numbers instead of the packed parameters: ``Lx``
(the bin width; the hole is centred at ``xc = 0.5 Lx``), ``r`` (the grain
radius), ``R`` (the hole half-width in effect: 0 while the hole is closed),
``edge`` (``"corner"`` or ``"line"``) and ``eps`` (the contact tolerance).
"""
from __future__ import annotations

import numpy as np

#: ``floor_state``: the grain does not touch the floor (or there is none under it)
FLOOR_NONE = 0
#: ``floor_state``: the grain rests on the floor
FLOOR_REST = 1
#: ``floor_state``: in the line model, it touches the floor line inside the hole: it leaves
FLOOR_LEAVE = 2

#: rows of the all-pairs overlap test per numpy block
_PAIR_CHUNK = 128


def min_image(dx, Lx):
    """``space.min_image``: ``dx`` with one ``Lx`` added or subtracted when it lies
    beyond ``-+Lx/2`` (so for ``|dx| < 1.5 Lx``, e.g. a difference of two x in ``[0, Lx)``);
    ``Lx = inf`` (smooth walls, ``EngineParams.x_period``) leaves ``dx`` as it is."""
    dx = np.asarray(dx, dtype=np.float64)
    if Lx == np.inf:
        return dx
    return np.where(dx > 0.5 * Lx, dx - Lx, np.where(dx < -0.5 * Lx, dx + Lx, dx))


def x_period(Lx, walls) -> float:
    """The period of x (``kparams.XPER``): the bin width ``Lx``, or ``inf`` between
    smooth walls (``walls = "smooth"``), where a grain has no periodic image."""
    return np.inf if walls == "smooth" else Lx


def centre_range(Lx, r, eps, walls) -> tuple[float, float]:
    """``(lo, hi)``: where a grain's centre may lie, ``lo <= x < hi`` (``kparams.X_LO``,
    ``X_HI``): ``[0, Lx)`` in the periodic bin, ``[r - eps, Lx - r + eps)`` between
    smooth walls (no closer to a wall than ``r - eps``)."""
    if walls == "smooth":
        return r - eps, Lx - r + eps
    return 0.0, Lx


def has_edges(R, edge) -> bool:
    """``space.has_edges``: the hole has edges that hold grains (corner model, open hole)."""
    return edge == "corner" and R > 0.0


def floor_under(x, Lx, R, edge):
    """``space.floor_under``: is there floor under a centre at ``x``? (line model: everywhere)."""
    x = np.asarray(x, dtype=np.float64)
    if edge != "corner":
        return np.ones(x.shape, dtype=bool)
    return np.abs(x - 0.5 * Lx) >= R


def floor_state(x, y, Lx, r, R, edge, eps):
    """``space.floor_state``: ``FLOOR_REST`` where the grain rests on the floor,
    ``FLOOR_LEAVE`` where, in the line model, it touches the floor line inside the
    hole, else ``FLOOR_NONE`` (int64 array)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    touch = ~(y - r > eps)
    off = np.abs(x - 0.5 * Lx)
    if edge == "corner":
        rest, leave = touch & (off >= R), np.zeros(touch.shape, dtype=bool)
    else:
        inside = off < R
        rest, leave = touch & ~inside, touch & inside
    return np.where(rest, FLOOR_REST, np.where(leave, FLOOR_LEAVE, FLOOR_NONE)).astype(np.int64)


def edge_dx(x, side, Lx, R):
    """``space.edge_dx``: min-image x offset from ``x`` to the left (side 0) or right
    (side 1) hole edge."""
    xc = 0.5 * Lx
    ex = xc - R if side == 0 else xc + R
    return min_image(ex - np.asarray(x, dtype=np.float64), Lx)


def touches_edge(x, y, side, Lx, r, R, edge, eps):
    """``space.touches_edge``: does a grain at ``(x, y)`` touch the left (side 0) or
    right (side 1) hole edge, within ``r + eps``? (False without edges)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if not has_edges(R, edge):
        return np.zeros(np.broadcast(x, y).shape, dtype=bool)
    ex = edge_dx(x, side, Lx, R)
    rr = r + eps
    return ex * ex + y * y <= rr * rr


def first_overlap(pos: np.ndarray, Lx: float, dmin: float):
    """(i, j, distance) of the overlapping pair with the lowest (i, j), i < j; or None.

    All pairs closer than ``dmin``, :func:`min_image` in x (x in ``[0, Lx)``); grains
    sorted by height so that each block of rows is compared only with the grains less
    than ``dmin`` above it."""
    pos = np.asarray(pos, dtype=np.float64)
    n = len(pos)
    order = np.argsort(pos[:, 1], kind="stable")
    xs, ys = pos[order, 0], pos[order, 1]
    lo2 = dmin * dmin
    best = None
    for a in range(0, n, _PAIR_CHUNK):
        b = min(n, a + _PAIR_CHUNK)
        hi = int(np.searchsorted(ys, ys[b - 1] + dmin, side="right"))
        dx = min_image(xs[None, a:hi] - xs[a:b, None], Lx)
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
