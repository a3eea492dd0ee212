"""The feet of the arch over the hole: the grains whose deletion breaks it."""
import numpy as np

from . import geometry as geo
from ._jit import jit
from .kparams import CELL, EPS, ETA, N, NCX, NCY, NFIX, RAD, XC, XPER
from .space import touches_edge


@jit
def _on_fixed(x, y, cells, fp, ip):
    """Does a mobile grain at (x, y) rest on a fixed grain: one within 2r + epsilon
    whose centre lies more than eta below its own? (The 5 x 5 cells around (x, y)
    hold every centre within 2r + epsilon.)"""
    n = ip[N]
    reach2 = (2.0 * fp[RAD] + fp[EPS]) ** 2
    cx, cy = geo.cell_of(x, y, fp, ip)
    for dcy in range(-2, 1):
        yy = cy + dcy
        if yy < 0 or yy >= ip[NCY]:
            continue
        for dcx in range(-2, 3):
            c = geo.cell_index((cx + dcx) % ip[NCX], yy, ip)
            if int(cells[c, 2]) < n:
                continue
            dy = cells[c, 1] - y
            if dy >= -fp[ETA]:
                continue
            dx = geo.min_image(cells[c, 0] - x, fp[XPER])
            if dx * dx + dy * dy <= reach2:
                return True
    return False


@jit
def _find_feet_fixed(cells, fp, ip):
    """find_feet in a scene with fixed grains: every row is scanned, a mobile grain
    resting on a fixed grain is a candidate too, and the candidate nearest the hole
    is the one nearest its centre (xc, 0)."""
    ncx = ip[NCX]
    n = ip[N]
    xc = fp[XC]
    s = fp[CELL]
    left = -1
    right = -1
    dl = np.inf
    dr = np.inf
    for yy in range(ip[NCY]):
        # no grain of this row or above is nearer than yy * s: stop once both sides are found
        lo = yy * s
        if left >= 0 and right >= 0 and lo * lo > max(dl, dr):
            break
        for xx in range(ncx):
            c = geo.cell_index(xx, yy, ip)
            j = int(cells[c, 2])
            if j < 0 or j >= n:
                continue
            x = cells[c, 0]
            y = cells[c, 1]
            dx = x - xc
            d2 = dx * dx + y * y
            side = 0 if x <= xc else 1
            if side == 0 and (d2 > dl or (d2 == dl and j > left)):
                continue
            if side == 1 and (d2 > dr or (d2 == dr and j > right)):
                continue
            if not (geo.floor_state(x, y, fp, ip) == geo.FLOOR_REST or touches_edge(x, y, side, fp, ip)
                    or _on_fixed(x, y, cells, fp, ip)):
                continue
            if side == 0:
                dl = d2
                left = j
            else:
                dr = d2
                right = j
    return left, right


@jit
def find_feet(pos, cells, fp, ip):
    """The two feet of the arch (docs/model.md), mobile grains only.

    In the paper's bin (no fixed grains): the left foot is the grain with the
    largest x <= xc that rests on the floor or touches the left edge, the right
    foot the grain with the smallest x > xc resting on the floor or touching the
    right edge (only the rows within r + epsilon of the floor hold such grains).
    With fixed grains (``ip[NFIX] > 0``): a mobile grain resting on a fixed grain
    is a candidate too, and the foot of a side is its candidate nearest the
    hole's centre (xc, 0) (:func:`_find_feet_fixed`). -1 where a side has none."""
    if ip[NFIX] > 0:
        return _find_feet_fixed(cells, fp, ip)
    ncx = ip[NCX]
    xc = fp[XC]
    rows = int((fp[RAD] + fp[EPS]) / fp[CELL]) + 1
    left = -1
    right = -1
    xl = -np.inf
    xr = np.inf
    for yy in range(min(rows, ip[NCY])):
        for xx in range(ncx):
            c = geo.cell_index(xx, yy, ip)
            j = int(cells[c, 2])
            if j < 0:
                continue
            x = cells[c, 0]
            y = cells[c, 1]
            on_floor = geo.floor_state(x, y, fp, ip) == geo.FLOOR_REST
            if x <= xc:
                if (on_floor or touches_edge(x, y, 0, fp, ip)) and (x > xl or (x == xl and j < left)):
                    xl = x
                    left = j
            else:
                if (on_floor or touches_edge(x, y, 1, fp, ip)) and (x < xr or (x == xr and j < right)):
                    xr = x
                    right = j
    return left, right
