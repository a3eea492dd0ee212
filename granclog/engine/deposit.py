"""BDRM deposition: a grain dropped at x falls and rolls, event to event, with
everything else frozen, until it rests or leaves through the hole."""
import math

import numpy as np

from . import geometry as geo
from ._jit import jit, jit_alloc
from .grid import NBUF, grid_insert
from .kparams import CELL, COVER, DEP_STEP, DEP_W, DEP_X0, EPS, ETA, LY, NCX, RAD, XPER
from .rng import STREAM_DEPOSIT, uniform
from .layout import C_DEPOSITS, C_OUTFLOW, DEP_LEFT, DEP_OK, ERR_DEPOSIT, ERR_OVERFLOW, OK

MAX_DEPOSIT_EVENTS = 100000
MAX_REDEPOSITS = 1000000


@jit
def drop_height(x, ytop, pos, cells, coltop, fp, ip):
    """First contact height of a grain falling straight down at x from ytop,
    against every grain more than eta below ytop (as in geometry.fall_target),
    the floor and the edges (-inf: none).

    Scans the columns within 2r from the highest occupied row down and stops
    as soon as no lower row can give a higher contact.
    """
    r = fp[RAD]
    d = 2.0 * r
    s = fp[CELL]
    ncx = ip[NCX]
    Lx = fp[XPER]
    kc = int(math.ceil(d / s))
    cx, cy = geo.cell_of(x, min(ytop, fp[LY]), fp, ip)
    h = -np.inf
    if geo.floor_under(x, fp, ip):
        h = r
    if geo.has_edges(fp, ip):
        for side in range(2):
            ex = geo.edge_dx(x, side, fp)
            if abs(ex) < r:
                hc = math.sqrt(r * r - ex * ex)
                if hc > h:
                    h = hc
    ylim = ytop - fp[ETA]
    top = -1
    for dcx in range(-kc, kc + 1):
        xx = (cx + dcx) % ncx
        # tighten the upper bound of this column lazily
        while coltop[xx] >= 0 and cells[geo.cell_index(xx, coltop[xx], ip), 2] < 0.0:
            coltop[xx] -= 1
        if coltop[xx] > top:
            top = coltop[xx]
    start = min(top, cy)
    for yy in range(start, -1, -1):
        if (yy + 1) * s + d <= h:
            break
        for dcx in range(-kc, kc + 1):
            c = geo.cell_index((cx + dcx) % ncx, yy, ip)
            if cells[c, 2] < 0.0:
                continue
            yj = cells[c, 1]
            if yj >= ylim:
                continue
            dx = geo.min_image(cells[c, 0] - x, Lx)
            if abs(dx) >= d:
                continue
            hc = yj + math.sqrt(d * d - dx * dx)
            if hc > h:
                h = hc
    return h


@jit
def deposit_grain(g, x0, pos, cells, gcell, coltop, fp, ip, bj, bdx, by):
    """BDRM: drop grain g (not in the grid) at x0 and let it fall and roll,
    event to event, with everything else frozen, until it rests.

    Returns (status, left): left is 1 when it fell through the hole (it is
    then not in the grid), 0 when it came to rest and was inserted.
    """
    reach = fp[COVER]
    step = fp[DEP_STEP]
    x = x0
    y = drop_height(x, np.inf, pos, cells, coltop, fp, ip)
    if y == -np.inf:
        return OK, DEP_LEFT
    if y + fp[RAD] > fp[LY]:
        return ERR_OVERFLOW, 0
    if geo.leaves_after_move(x, y, fp, ip):
        return OK, DEP_LEFT
    for _ in range(MAX_DEPOSIT_EVENTS):
        cnt = geo.gather(g, x, y, cells, fp, ip, reach, bj, bdx, by)
        st, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, step)
        if st == geo.ST_REST or st == geo.ST_BLOCKED:
            return grid_insert(g, x, y, pos, cells, gcell, coltop, fp, ip), 0
        if st == geo.ST_LEAVE:
            return OK, DEP_LEFT
        if st == geo.ST_FALL:
            ny = drop_height(x, y, pos, cells, coltop, fp, ip)
            if ny == -np.inf:
                return OK, DEP_LEFT
            if geo.leaves_after_move(nx, ny, fp, ip):
                return OK, DEP_LEFT
        x = nx
        y = ny
    return ERR_DEPOSIT, 0


@jit
def redeposit(g, seed, pos, cells, gcell, coltop, fp, ip, counters, bj, bdx, by):
    """Deposit grain g again and again until it stays in the bin.

    Returns (status, extra_outflow): how many times it fell straight through.
    """
    extra = 0
    for _ in range(MAX_REDEPOSITS):
        x0 = fp[DEP_X0] + uniform(seed, STREAM_DEPOSIT, counters[C_DEPOSITS], 0) * fp[DEP_W]
        counters[C_DEPOSITS] += 1
        st, left = deposit_grain(g, x0, pos, cells, gcell, coltop, fp, ip, bj, bdx, by)
        if st != OK:
            return st, extra
        if left == DEP_OK:
            return OK, extra
        extra += 1
        counters[C_OUTFLOW] += 1
    return ERR_DEPOSIT, extra


@jit_alloc
def deposit_many(n_from, n_to, seed, pos, cells, gcell, coltop, fp, ip, counters):
    """Initial filling: BDRM-deposit grains n_from .. n_to-1."""
    bj = np.empty(NBUF, dtype=np.int64)
    bdx = np.empty(bj.size)
    by = np.empty(bj.size)
    for g in range(n_from, n_to):
        st, _ = redeposit(g, seed, pos, cells, gcell, coltop, fp, ip, counters, bj, bdx, by)
        if st != OK:
            return st, g
    return OK, n_to
