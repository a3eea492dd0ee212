"""The bin's coordinates: the periodic x, the cell grid's indexing, the
neighbour search, and the floor and hole edges under a centre.

``gather`` fills the *neighbour buffer* on which the contact geometry of one
move (:mod:`granclog.engine.geometry`, which re-exports these names) works.
Nothing here moves a grain. Every rule here that numpy code needs as well (the
minimum image, the floor and edge tests) has its numpy twin, operation for
operation, in :mod:`granclog.engine.space_np`.
"""
import numpy as np

from ._jit import jit
from .kparams import CELL, EDGE, EDGE_CORNER, EPS, HOLE_R, NCX, NCY, RAD, XC, XPER
from .space_np import FLOOR_LEAVE, FLOOR_NONE, FLOOR_REST  # noqa: F401 (the codes are defined once, there)

U1 = np.uint64(1)

@jit
def min_image(dx, Lx):
    if dx > 0.5 * Lx:
        dx -= Lx
    elif dx < -0.5 * Lx:
        dx += Lx
    return dx


@jit
def wrap_x(x, Lx):
    if x >= Lx:
        x -= Lx
    elif x < 0.0:
        x += Lx
        if x >= Lx:  # -tiny + Lx rounds to Lx
            x = 0.0
    return x


@jit
def cell_of(x, y, fp, ip):
    s = fp[CELL]
    cx = int(x / s)
    if cx >= ip[NCX]:
        cx = ip[NCX] - 1
    elif cx < 0:
        cx = 0
    cy = int(y / s) if y > 0.0 else 0
    return cx, cy


@jit
def cell_index(cx, cy, ip):
    """Row of the compact grid for logical cell (cx, cy). Each grid row has
    ``ncx + 4`` cells: two ghost columns on either side repeat the two
    columns across the periodic seam (same x, unshifted), so a 5 x 5 stencil
    reads five contiguous cells per row with no wrapping."""
    return cy * (ip[NCX] + 4) + cx + 2


@jit
def gather(skip, x, y, cells, fp, ip, reach, bj, bdx, by):
    """Neighbours of the point (x, y) within ``reach`` (grain ``skip`` excluded).

    ``cells`` is the compact grid (see ``cell_index``): row c holds (x, y,
    index) of the centre in that cell, or (EMPTY, EMPTY, -1), so the scan
    reads one contiguous array and an empty cell fails the distance test. A
    ghost column's dx is shifted by -+Lx: (xj - x) - Lx, the same
    floating-point operations as ``min_image`` (by ``XPER``, infinite with
    smooth walls, so that nothing across them is a neighbour). Fills bj (index), bdx
    (min-image dx) and by (absolute y);
    returns the count. Neighbours are listed in stencil order (rows bottom-up,
    columns left-right). The buffers need one spare slot (26 for the 5 x 5
    stencil): every cell is written, and the count advances only for a
    neighbour, without a branch. Indices are unsigned, so numba adds no
    negative-index wraparound.
    """
    ncx = ip[NCX]
    ncy = ip[NCY]
    Lx = fp[XPER]          # infinite with smooth walls: a ghost column is out of reach
    r2 = reach * reach
    cx, cy = cell_of(x, y, fp, ip)
    y0 = cy - 2
    if y0 < 0:
        y0 = 0
    y1 = cy + 3
    if y1 > ncy:
        y1 = ncy
    # the stencil is always the paper's 5 x 5 (kparams.pack checks k == 2);
    # the shifts of its five columns: ghosts left of column 0 and right of ncx - 1
    sh = (-Lx if cx < 2 else 0.0, -Lx if cx < 1 else 0.0, 0.0,
          Lx if cx + 1 >= ncx else 0.0, Lx if cx + 2 >= ncx else 0.0)
    fskip = float(skip)
    cnt = np.uint64(0)
    for yy in range(y0, y1):
        c = np.uint64(yy * (ncx + 4) + cx)   # cell_index(cx - 2, yy)
        for q in range(5):
            yj = cells[c, 1]
            fj = cells[c, 2]
            dx = (cells[c, 0] - x) + sh[q]
            dy = yj - y
            bj[cnt] = int(fj)
            bdx[cnt] = dx
            by[cnt] = yj
            cnt += np.uint64((dx * dx + dy * dy <= r2) & (fj != fskip))
            c += U1
    return np.int64(cnt)


@jit
def edge_dx(x, side, fp):
    """Min-image x offset from x to the left (side 0) or right (side 1) hole edge."""
    if side == 0:
        ex = fp[XC] - fp[HOLE_R]
    else:
        ex = fp[XC] + fp[HOLE_R]
    return min_image(ex - x, fp[XPER])


@jit
def has_edges(fp, ip):
    return ip[EDGE] == EDGE_CORNER and fp[HOLE_R] > 0.0


@jit
def touches_edge(x, y, side, fp, ip):
    """Does a grain at (x, y) touch the left (side 0) or right (side 1) hole
    edge, within r + eps? (False without edges.)"""
    if not has_edges(fp, ip):
        return False
    ex = edge_dx(x, side, fp)
    r = fp[RAD] + fp[EPS]
    return ex * ex + y * y <= r * r


@jit
def floor_under(x, fp, ip):
    """Does the floor exist under a centre at x? (line model: everywhere)."""
    if ip[EDGE] != EDGE_CORNER:
        return True
    return abs(x - fp[XC]) >= fp[HOLE_R]


@jit
def floor_state(x, y, fp, ip):
    """FLOOR_REST when the grain rests on the floor; FLOOR_LEAVE when, in the
    line model, it touches the floor line inside the hole; else FLOOR_NONE."""
    r = fp[RAD]
    if y - r > fp[EPS]:
        return FLOOR_NONE
    if ip[EDGE] == EDGE_CORNER:
        if abs(x - fp[XC]) >= fp[HOLE_R]:
            return FLOOR_REST
        return FLOOR_NONE
    if abs(x - fp[XC]) < fp[HOLE_R]:
        return FLOOR_LEAVE
    return FLOOR_REST


@jit
def leaves_after_move(x, y, fp, ip):
    """Outflow test after a move: corner model, centre at y <= 0; line model,
    touching the floor line with the centre inside the hole."""
    if ip[EDGE] == EDGE_CORNER:
        return y <= 0.0
    return y - fp[RAD] <= fp[EPS] and abs(x - fp[XC]) < fp[HOLE_R]
