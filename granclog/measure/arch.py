"""The arch over the hole, as a separate observable (the model leaves its
definition to us; docs/model.md).

Definition (docs/model.md): at rest, the *arch* is the lowest chain of
mutually touching grains that connects a *left base* grain to a *right base*
grain, where

* a left base grain rests on the floor left of the hole (floor under its
  centre, x <= xc) or touches the left edge;
* a right base grain rests on the floor right of the hole (x > xc) or
  touches the right edge;
* "touching" is a centre distance <= 2r + epsilon;
* "lowest" minimises the height of the highest grain of the chain; among the
  lowest chains the one with the fewest grains is taken.

A grain that touches both edges (possible for R < r) is an arch of one grain.
``size`` counts every grain of the chain, both bases included; ``span`` is the
horizontal distance between the centres of its two end grains (0 for one
grain). The arch feet that the dynamics deletes (engine.feet.find_feet) need not
belong to the chain.

The search runs on a window around the hole (grains within 12 diameters of
the hole centre), once per avalanche when ``measure.arches`` is on, with
scipy (imported inside :func:`find_arch`, so importing this module stays
cheap): the contacts come from a k-d tree (``scipy.spatial.cKDTree``); the
lowest height limit is the bottleneck of a minimum spanning tree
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

WINDOW_DIAMETERS = 12.0


def _min_image(dx, Lx):
    return (dx + 0.5 * Lx) % Lx - 0.5 * Lx


def find_arch(pos, Lx, r, R, eps, edge="corner"):
    """The arch over the hole: the lowest chain of touching grains from a left
    base grain to a right base grain (module docstring).

    Parameters
    ----------
    pos : ndarray
        (N, 2) grain centres of a pile at rest.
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

    Returns
    -------
    ndarray of int or None
        Indices into ``pos`` of the chain's grains in order, from the left
        base to the right base (one index for a grain that touches both
        edges); None when no chain spans the hole.

    Notes
    -----
    Only grains with ``|x - Lx/2| <= R + 12 * 2r`` (minimum image) and
    ``y <= 12 * 2r`` are searched, and no contact is taken across the
    periodic seam opposite the hole. Needs scipy.
    """
    xc = 0.5 * Lx
    d = 2.0 * r
    rel = _min_image(pos[:, 0] - xc, Lx)
    win = np.flatnonzero((np.abs(rel) <= R + WINDOW_DIAMETERS * d) & (pos[:, 1] <= WINDOW_DIAMETERS * d))
    if win.size == 0:
        return None
    x = rel[win]
    y = pos[win, 1]
    on_floor = (y - r <= eps) & ((edge != "corner") | (np.abs(x) >= R))
    if edge == "corner" and R > 0:
        touch_l = np.hypot(x + R, y) <= r + eps
        touch_r = np.hypot(x - R, y) <= r + eps
    else:
        touch_l = touch_r = np.zeros(win.size, bool)
    left = (on_floor & (x <= 0)) | touch_l
    right = (on_floor & (x > 0)) | touch_r
    if not left.any() or not right.any():
        return None
    from scipy.sparse import coo_matrix, csr_matrix
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree
    from scipy.spatial import cKDTree

    n = win.size
    # contacts: a k-d tree without periodic box (the bin is cut at the seam), with a
    # radius a hair above 2r + eps; then the exact test |dx|^2 + |dy|^2 <= (2r + eps)^2
    tree = cKDTree(np.column_stack([x, y]))
    pairs = tree.query_pairs((d + eps) * (1.0 + 1e-9), output_type="ndarray")
    pi, pj = pairs[:, 0], pairs[:, 1]
    dx = x[pi] - x[pj]
    dy = y[pi] - y[pj]
    keep = dx * dx + dy * dy <= (d + eps) ** 2
    pi, pj = pi[keep], pj[keep]

    # the lowest height limit: the bottleneck (minimax) path from a source S = n,
    # joined to every left base, to a sink T = n + 1, joined to every right base, where
    # an edge weighs the height rank of its higher grain. A minimum spanning tree holds
    # a bottleneck path between any two of its nodes, so the limit is the highest grain
    # on the tree path from S to T (the smallest limit that still connects, exactly).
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
        return None                                   # no chain at any height
    u, top = int(prev[T]), 0
    while u != S:
        top = max(top, int(rank[u]))
        u = int(prev[u])
    limit = heights[top]

    # fewest-grain chain at that limit: breadth-first from all left bases at once
    # (source node n, its edges and every grain's in index order, as in a plain
    # breadth-first search over the grains; the first right base reached ends it)
    ok = y <= limit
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
    return win[np.array(path[::-1])]


def arch_stats(pos, Lx, r, R, eps, edge="corner"):
    """Size and span of the arch over the hole (:func:`find_arch`).

    Parameters
    ----------
    pos, Lx, r, R, eps, edge
        As for :func:`find_arch`.

    Returns
    -------
    size : int
        Grains in the chain, both bases included; 0 when no chain spans the hole.
    span : float
        Horizontal distance between the centres of the two end grains,
        measured across the hole; 0.0 for a one-grain arch, nan without an arch.
    """
    chain = find_arch(pos, Lx, r, R, eps, edge)
    if chain is None:
        return 0, float("nan")
    if len(chain) == 1:
        return 1, 0.0
    ends = _min_image(pos[[chain[0], chain[-1]], 0] - 0.5 * Lx, Lx)   # across the hole, not the seam
    span = abs(float(ends[1] - ends[0]))
    return len(chain), span
