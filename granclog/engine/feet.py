"""The feet of the arch over the hole: the grains whose deletion breaks it."""
import numpy as np

from . import geometry as geo
from ._jit import jit
from .kparams import CELL, EPS, ETA, LX, N, NCX, NCY, NFIX, RAD, XC
from .space import touches_edge


@jit
def _on_low_fixed(x, y, cells, fp, ip):
    """Does a mobile grain at (x, y) rest on a fixed grain that itself sits on
    the floor: a fixed grain within 2r + epsilon, more than eta below it, with
    its centre at most r + epsilon above the floor? (The 5 x 5 cells around
    (x, y) hold every centre within 2r + epsilon.)"""
    n = ip[N]
    r = fp[RAD]
    reach2 = (2.0 * r + fp[EPS]) ** 2
    cx, cy = geo.cell_of(x, y, fp, ip)
    for dcy in range(-2, 1):
        yy = cy + dcy
        if yy < 0 or yy >= ip[NCY]:
            continue
        for dcx in range(-2, 3):
            c = geo.cell_index((cx + dcx) % ip[NCX], yy, ip)
            j = int(cells[c, 2])
            if j < n:
                continue
            yj = cells[c, 1]
            if yj - r > fp[EPS] or yj >= y - fp[ETA]:
                continue
            dx = geo.min_image(cells[c, 0] - x, fp[LX])
            dy = yj - y
            if dx * dx + dy * dy <= reach2:
                return True
    return False


@jit
def find_feet(pos, cells, fp, ip):
    """The two feet of the arch (docs/model.md), mobile grains only: the left foot
    is the mobile grain with the largest x <= xc that rests on the floor, touches
    the left edge or rests on a fixed grain sitting on the floor; the right foot
    the mobile grain with the smallest x > xc that rests on the floor, touches
    the right edge or rests on such a fixed grain. -1 where a side has none.

    Without fixed grains (``ip[NFIX] == 0``) only the rows within r + epsilon of
    the floor are scanned, as ever; with them the rows up to 3r + epsilon, which
    hold every grain that rests on a fixed grain sitting on the floor."""
    ncx = ip[NCX]
    n = ip[N]
    nfix = ip[NFIX]
    xc = fp[XC]
    top = fp[RAD] + fp[EPS] if nfix == 0 else 3.0 * fp[RAD] + fp[EPS]
    rows = int(top / fp[CELL]) + 1
    left = -1
    right = -1
    xl = -np.inf
    xr = np.inf
    for yy in range(min(rows, ip[NCY])):
        for xx in range(ncx):
            c = geo.cell_index(xx, yy, ip)
            j = int(cells[c, 2])
            if j < 0 or j >= n:
                continue
            x = cells[c, 0]
            y = cells[c, 1]
            on_floor = geo.floor_state(x, y, fp, ip) == geo.FLOOR_REST
            if x <= xc:
                if x > xl or (x == xl and j < left):
                    if on_floor or touches_edge(x, y, 0, fp, ip) or (
                            nfix > 0 and _on_low_fixed(x, y, cells, fp, ip)):
                        xl = x
                        left = j
            else:
                if x < xr or (x == xr and j < right):
                    if on_floor or touches_edge(x, y, 1, fp, ip) or (
                            nfix > 0 and _on_low_fixed(x, y, cells, fp, ip)):
                        xr = x
                        right = j
    return left, right
