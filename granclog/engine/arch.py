"""The arch over the hole, as a separate observable (the model leaves its
definition to us; docs/model.md).

Definition (docs/model.md): at rest, the *arch* is the lowest chain of
mutually touching mobile grains that connects a *left base* grain to a
*right base* grain, where

* a left base grain is a mobile grain that rests on the floor left of the
  hole (x <= xc), touches the left edge, or (in a scene with fixed grains)
  rests on a fixed grain and lies left of the hole (x <= xc);
* a right base grain is the same right of the hole (x > xc), with the right
  edge;
* "touching" is a centre distance <= 2r + epsilon;
* "rests on a fixed grain" is the feet's test (``engine.feet``): a fixed grain
  within 2r + epsilon whose centre lies more than eta below the grain's own
  (minimum image in x; every fixed grain is tested, in the window or not);
* "lowest" minimises the height of the highest grain of the chain; among the
  lowest chains the one with the fewest grains is taken.

A grain that touches both edges (possible for R < r) is an arch of one grain.
``size`` counts every grain of the chain, both bases included; ``span`` is the
horizontal distance between the centres of its two end grains (0 for one
grain).

The chain's links are contacts between mobile grains only: a fixed grain may
touch the arch's grains (it holds a base, or the chain passes beside it), but
it is never a link of the chain nor a base, and it is not counted in ``size``.
In the paper's bin (no fixed grains) nothing of this applies and the search is
the one it always was, bit for bit.

"Rests on the floor" and "touches an edge" are the engine's own tests
(``engine.space.floor_state`` is ``FLOOR_REST``; ``engine.space.touches_edge``;
their numpy twins in ``engine.space_np``), and "rests on a fixed grain" is the
numpy twin of ``engine.feet._on_fixed``: the very tests from which the dynamics
picks the arch's two *feet*, the grains it may delete (``engine.feet.find_feet``).
A base of a side is a candidate foot of that side, and the foot is one of them
(in the paper's bin the one nearest the hole in x, with fixed grains the one
nearest the hole's centre).  Bases and feet differ in one point only, and on
purpose: a foot's side is the side of its centre, so that no grain is a foot on
both sides (one foot per side is deleted), while a grain that touches both
edges (only possible for ``R < r + eps``) is a base on both sides, the one-grain
arch.  The feet need not belong to the chain.

The search runs on a window around the hole (grains within ``R`` + 12 diameters
of the hole centre in x and at most 12 diameters above the floor; with fixed
grains, at most 12 diameters above the top of the highest fixed grain in that x
range, so that it reaches the bases on a hopper's rows or on top of an
obstacle), once per avalanche when ``measure.arches`` is on, with
scipy (imported by the search's steps: importing this module stays cheap, and
it loads no numba): the contacts come from
a k-d tree (``scipy.spatial.cKDTree``); the lowest height limit is the bottleneck of a minimum spanning tree
(``scipy.sparse.csgraph``), which equals the smallest grain height at which
the grains below it join a left base to a right base; the chain is a
breadth-first search at that limit from every left base at once, neighbours
in index order (ties between chains of equal length are broken as by a plain
breadth-first search over the grains in index order). The bin is cut open at
the seam opposite the hole (x - xc in [-Lx/2, Lx/2), and contacts are not
taken across the cut: the k-d tree has no periodic box), so a chain must
bridge the hole: in a bin narrower than the window, two floor grains that
touch across the periodic seam are not an arch.
"""
from __future__ import annotations

import numpy as np

from . import space_np
from .space_np import min_image

WINDOW_DIAMETERS = 12.0


def find_arch(pos, Lx, r, R, eps, edge="corner", fixed=None, eta=None, walls="periodic"):
    """The arch over the hole: the lowest chain of touching mobile grains from a
    left base grain to a right base grain (module docstring).

    Parameters
    ----------
    pos : ndarray
        (N, 2) centres of the mobile grains of a pile at rest, x in ``[0, Lx)``.
    Lx : float
        Bin width; the hole is centred at ``Lx/2``.
    r : float
        Grain radius.
    R : float
        Hole half-width.
    eps : float
        Contact tolerance: grains touch within ``2r + eps``, a base grain
        lies within ``eps`` of the floor or of an edge.
    edge : {"corner", "line"}
        Edge model; only the ``corner`` model has edges that hold grains.
    fixed : ndarray, optional
        (F, 2) centres of the scene's fixed grains (``Engine.fixed_positions``,
        ``EngineParams.fixed_grains()``), x in ``[0, Lx)``. A mobile grain
        resting on one is a base of its side. None or (0, 2): the paper's bin.
    eta : float, optional
        The engine's shortest move (``EngineParams.shortest_move()``): a fixed
        grain holds a base whose centre lies more than ``eta`` above its own.
        None: derived from ``eps`` (``params.eta_of``). Unused without fixed grains.
    walls : str
        ``EngineParams.walls``: between ``"smooth"`` walls no fixed grain holds a base
        across them (``space_np.x_period``), as for the feet. Unused without fixed grains.

    Returns
    -------
    ndarray of int or None
        Indices into ``pos`` of the chain's grains in order, from the left
        base to the right base (one index for a grain that touches both
        edges); None when no chain spans the hole.  Every link of the chain is
        a contact of two mobile grains; fixed grains are never in it.

    Notes
    -----
    Only grains with ``|x - Lx/2| <= R + 12 * 2r`` (minimum image) and
    ``y <= 12 * 2r`` are searched (with fixed grains, ``y <= top + 12 * 2r``,
    ``top`` the highest ``y + r`` of the fixed grains within that x range), and
    no contact is taken across the periodic seam opposite the hole. Needs scipy.
    """
    d = 2.0 * r
    fixed = _fixed_array(fixed)
    rel = min_image(pos[:, 0] - 0.5 * Lx, Lx)
    near = np.abs(rel) <= R + WINDOW_DIAMETERS * d
    if len(fixed):
        win = np.flatnonzero(near & (pos[:, 1] <= WINDOW_DIAMETERS * d + _fixed_top(fixed, Lx, r, R)))
    else:
        win = np.flatnonzero(near & (pos[:, 1] <= WINDOW_DIAMETERS * d))
    if win.size == 0:
        return None
    x = rel[win]
    y = pos[win, 1]
    left, right = _bases(pos[win, 0], y, x, Lx, r, R, eps, edge)
    if len(fixed):
        held = _on_fixed(pos[win, 0], y, fixed, space_np.x_period(Lx, walls), r, eps, _eta(eps, eta))
        left = left | (held & (x <= 0.0))
        right = right | (held & (x > 0.0))
    if not left.any() or not right.any():
        return None
    pi, pj = _contacts(x, y, d + eps)
    limit = _height_limit(pi, pj, y, left, right)
    if limit is None:
        return None                                   # no chain at any height
    return win[_fewest_grain_chain(pi, pj, y <= limit, left, right)]


def _fixed_array(fixed):
    """``fixed`` as an (F, 2) float64 array; (0, 2) for None."""
    if fixed is None:
        return np.zeros((0, 2))
    return np.asarray(fixed, dtype=np.float64).reshape(-1, 2)


def _eta(eps, eta):
    if eta is not None:
        return float(eta)
    from .params import eta_of

    return eta_of(eps)


def _fixed_top(fixed, Lx, r, R):
    """How far the window reaches up beyond ``12 * 2r``: the top (``y + r``) of the
    highest fixed grain within the window's x range, 0 without one."""
    rel = min_image(fixed[:, 0] - 0.5 * Lx, Lx)
    inside = np.abs(rel) <= R + WINDOW_DIAMETERS * 2.0 * r
    return float(fixed[inside, 1].max()) + r if inside.any() else 0.0


def _bases(x, y, rel, Lx, r, R, eps, edge):
    """The left and the right base grains (masks) among grains at ``(x, y)``, ``rel``
    their offset from the hole centre: the engine's floor and edge tests (their numpy
    twins), sides by ``rel``."""
    on_floor = space_np.floor_state(x, y, Lx, r, R, edge, eps) == space_np.FLOOR_REST
    left = (on_floor & (rel <= 0.0)) | space_np.touches_edge(x, y, 0, Lx, r, R, edge, eps)
    right = (on_floor & (rel > 0.0)) | space_np.touches_edge(x, y, 1, Lx, r, R, edge, eps)
    return left, right


def _on_fixed(x, y, fixed, period, r, eps, eta):
    """Which grains at ``(x, y)`` rest on a fixed grain of ``fixed``: one within
    ``2r + eps`` (minimum image in x, of period ``period``: the bin width, or ``inf``
    between smooth walls) whose centre lies more than ``eta`` below the grain's, as
    ``engine.feet._on_fixed`` tests it (mask)."""
    from scipy.spatial import cKDTree

    F = len(fixed)
    reach = 2.0 * r + eps
    # the fixed grains and their images one bin to either side (none between smooth walls): a
    # plain k-d tree then finds every minimum-image neighbour; the exact test is the kernel's
    fx = fixed[:, 0]
    shifts = (-period, 0.0, period) if np.isfinite(period) else (0.0,)
    images = np.column_stack([np.concatenate([fx + s for s in shifts]), np.tile(fixed[:, 1], len(shifts))])
    near = cKDTree(np.column_stack([x, y])).sparse_distance_matrix(
        cKDTree(images), reach * (1.0 + 1e-9), output_type="ndarray")
    i = near["i"].astype(np.int64)
    j = near["j"].astype(np.int64) % F
    dx = min_image(fixed[j, 0] - x[i], period)
    dy = fixed[j, 1] - y[i]
    hit = (dy < -eta) & (dx * dx + dy * dy <= reach * reach)
    held = np.zeros(x.size, dtype=bool)
    held[i[hit]] = True
    return held


def _contacts(x, y, reach):
    """Every pair (pi, pj), pi < pj, of grains within ``reach`` of each other, without a
    periodic image (the bin is cut at the seam)."""
    from scipy.spatial import cKDTree

    # a k-d tree radius a hair above the reach, then the exact test |dx|^2 + |dy|^2 <= reach^2
    tree = cKDTree(np.column_stack([x, y]))
    pairs = tree.query_pairs(reach * (1.0 + 1e-9), output_type="ndarray")
    pi, pj = pairs[:, 0], pairs[:, 1]
    dx = x[pi] - x[pj]
    dy = y[pi] - y[pj]
    keep = dx * dx + dy * dy <= reach ** 2
    return pi[keep], pj[keep]


def _height_limit(pi, pj, y, left, right):
    """The lowest height limit at which the grains up to it join a left base to a right
    base (the contacts ``pi``-``pj``), or None when no height does."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

    # the bottleneck (minimax) path from a source S = n, joined to every left base, to a
    # sink T = n + 1, joined to every right base, where an edge weighs the height rank of
    # its higher grain. A minimum spanning tree holds a bottleneck path between any two of
    # its nodes, so the limit is the highest grain on the tree path from S to T (the
    # smallest limit that still connects, exactly).
    n = y.size
    heights = np.unique(y)
    rank = np.searchsorted(heights, y)
    w = rank + 1.0                                    # > 0: a zero weight is no edge
    ls, rs = np.flatnonzero(left), np.flatnonzero(right)
    S, T = n, n + 1
    rows = np.concatenate([pi, np.full(ls.size, S), rs])
    cols = np.concatenate([pj, ls, np.full(rs.size, T)])
    wts = np.concatenate([np.maximum(w[pi], w[pj]), w[ls], w[rs]])
    mst = minimum_spanning_tree(coo_matrix((wts, (rows, cols)), shape=(n + 2, n + 2)))
    _, prev = breadth_first_order(mst, S, directed=False, return_predecessors=True)
    if prev[T] < 0:
        return None
    u, top = int(prev[T]), 0
    while u != S:
        top = max(top, int(rank[u]))
        u = int(prev[u])
    return heights[top]


def _fewest_grain_chain(pi, pj, ok, left, right):
    """The chain with the fewest grains from a left base to a right base through the
    grains ``ok`` (which must connect them), from the left base on, as grain indices."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    # breadth-first from all left bases at once (source node n, its edges and every
    # grain's in index order, as in a plain breadth-first search over the grains; the
    # first right base reached ends it)
    n = ok.size
    m = ok[pi] & ok[pj]
    s = np.flatnonzero(left & ok)
    rows = np.concatenate([pi[m], pj[m], np.full(s.size, n)])
    cols = np.concatenate([pj[m], pi[m], s])
    o = np.lexsort((cols, rows))
    rows, cols = rows[o], cols[o]
    indptr = np.zeros(n + 2, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n + 1), out=indptr[1:])
    g = csr_matrix((np.ones(rows.size), cols, indptr), shape=(n + 1, n + 1))
    order, prev = breadth_first_order(g, n, directed=True, return_predecessors=True)
    hit = order[1:][right[order[1:]]]
    path = [int(hit[0])]
    while prev[path[-1]] != n:
        path.append(int(prev[path[-1]]))
    return np.array(path[::-1])


def arch_stats(pos, Lx, r, R, eps, edge="corner", fixed=None, eta=None, walls="periodic"):
    """Size and span of the arch over the hole (:func:`find_arch`).

    Parameters
    ----------
    pos, Lx, r, R, eps, edge, fixed, eta, walls
        As for :func:`find_arch`.

    Returns
    -------
    size : int
        Mobile grains in the chain, both bases included; 0 when no chain spans the hole.
    span : float
        Horizontal distance between the centres of the two end grains,
        measured across the hole; 0.0 for a one-grain arch, nan without an arch.
    """
    chain = find_arch(pos, Lx, r, R, eps, edge, fixed, eta, walls)
    if chain is None:
        return 0, float("nan")
    if len(chain) == 1:
        return 1, 0.0
    ends = min_image(pos[[chain[0], chain[-1]], 0] - 0.5 * Lx, Lx)   # across the hole, not the seam
    span = abs(float(ends[1] - ends[0]))
    return len(chain), span
