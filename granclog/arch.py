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
grain). The arch feet that the dynamics deletes (dynamics.find_feet) need not
belong to the chain.

This runs in Python on a window around the hole (grains within 12 diameters
of the hole centre), once per avalanche when ``measure.arches`` is on. The
bin is cut open at the seam opposite the hole (x - xc in [-Lx/2, Lx/2), and
contacts are not taken across the cut), so a chain must bridge the hole: in a
bin narrower than the window, two floor grains that touch across the periodic
seam are not an arch.
"""
from __future__ import annotations

from collections import deque

import numpy as np

WINDOW_DIAMETERS = 12.0


def _min_image(dx, Lx):
    return (dx + 0.5 * Lx) % Lx - 0.5 * Lx


def find_arch(pos, Lx, r, R, eps, edge="corner"):
    """Indices (into pos) of the arch chain from left base to right base, or
    None when no chain spans the hole."""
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
    dx = x[:, None] - x[None, :]        # no minimum image: the bin is cut at the seam
    dy = y[:, None] - y[None, :]
    adj = dx * dx + dy * dy <= (d + eps) ** 2
    np.fill_diagonal(adj, False)
    nbrs = [np.flatnonzero(row) for row in adj]

    def bfs(limit):
        """Fewest-grain chain from a left base to a right base using grains with y <= limit."""
        ok = y <= limit
        prev = np.full(win.size, -2)
        q = deque()
        for s in np.flatnonzero(left & ok):
            prev[s] = -1
            q.append(s)
        while q:
            u = q.popleft()
            if right[u]:
                path = [u]
                while prev[path[-1]] >= 0:
                    path.append(prev[path[-1]])
                return path[::-1]
            for v in nbrs[u]:
                if ok[v] and prev[v] == -2:
                    prev[v] = u
                    q.append(v)
        return None

    heights = np.unique(y)
    if bfs(heights[-1]) is None:
        return None
    lo, hi = 0, len(heights) - 1          # smallest height limit that still connects
    while lo < hi:
        mid = (lo + hi) // 2
        if bfs(heights[mid]) is None:
            lo = mid + 1
        else:
            hi = mid
    path = bfs(heights[lo])
    return win[np.array(path)]


def arch_stats(pos, Lx, r, R, eps, edge="corner"):
    """(size, span) of the arch, or (0, nan) when no chain spans the hole."""
    chain = find_arch(pos, Lx, r, R, eps, edge)
    if chain is None:
        return 0, float("nan")
    if len(chain) == 1:
        return 1, 0.0
    ends = _min_image(pos[[chain[0], chain[-1]], 0] - 0.5 * Lx, Lx)   # across the hole, not the seam
    span = abs(float(ends[1] - ends[0]))
    return len(chain), span
