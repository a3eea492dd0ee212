"""The cell grid: one row (x, y, index) per cell, at most one centre per cell.

Each grid row carries two ghost columns on either side
(``geometry.cell_index``), kept equal to the columns they repeat.
"""
import numpy as np

from . import geometry as geo
from ._jit import jit
from .kparams import CELL, N, NCX, NCY, NFIX
from .layout import ERR_COLLISION, ERR_NAN, ERR_OVERFLOW, OK


EMPTY = 1e30
NBUF = 26   # neighbour buffer: the 5 x 5 stencil plus the spare slot of geometry.gather


def new_grid(ncx, ncy):
    g = np.empty((ncy * (ncx + 4), 3))
    g[:, :2] = EMPTY
    g[:, 2] = -1.0
    return g


@jit
def _set_cell(c, cx, x, y, v, cells, ip):
    """Write (x, y, v) to grid row c (logical column cx) and to its ghost."""
    ncx = ip[NCX]
    cells[c, 0] = x
    cells[c, 1] = y
    cells[c, 2] = v
    if cx < 2:
        g = c + ncx
    elif cx >= ncx - 2:
        g = c - ncx
    else:
        return
    cells[g, 0] = x
    cells[g, 1] = y
    cells[g, 2] = v


@jit
def grid_insert(i, x, y, pos, cells, gcell, coltop, fp, ip):
    if not (x == x and y == y):
        return ERR_NAN
    cx, cy = geo.cell_of(x, y, fp, ip)
    if cy >= ip[NCY]:
        return ERR_OVERFLOW
    c = geo.cell_index(cx, cy, ip)
    if cells[c, 2] >= 0.0:
        return ERR_COLLISION
    _set_cell(c, cx, x, y, float(i), cells, ip)
    gcell[i] = c
    pos[i, 0] = x
    pos[i, 1] = y
    if cy > coltop[cx]:
        coltop[cx] = cy
    return OK


@jit
def grid_remove(i, cells, gcell, ip):
    c = gcell[i]
    if c >= 0:
        _set_cell(c, c % (ip[NCX] + 4) - 2, EMPTY, EMPTY, -1.0, cells, ip)
        gcell[i] = -1


@jit
def grid_build(pos, n, cells, gcell, coltop, fp, ip):
    """(Re)build the grid from the first n positions and the fixed grains (rows
    ``ip[N]`` .. ``ip[N] + ip[NFIX] - 1``, inserted first)."""
    cells[:, 0] = EMPTY
    cells[:, 1] = EMPTY
    cells[:, 2] = -1.0
    gcell[:] = -1
    coltop[:] = -1
    for i in range(ip[N], ip[N] + ip[NFIX]):
        st = grid_insert(i, pos[i, 0], pos[i, 1], pos, cells, gcell, coltop, fp, ip)
        if st != OK:
            return st
    for i in range(n):
        st = grid_insert(i, pos[i, 0], pos[i, 1], pos, cells, gcell, coltop, fp, ip)
        if st != OK:
            return st
    return OK

