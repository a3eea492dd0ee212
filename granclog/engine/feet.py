"""The feet of the arch over the hole: the grains whose deletion breaks it."""
import numpy as np

from . import geometry as geo
from ._jit import jit
from .kparams import CELL, EPS, NCX, NCY, RAD, XC
from .space import touches_edge


@jit
def find_feet(pos, cells, fp, ip):
    """The two feet of the arch (docs/model.md): the left foot is the grain with the
    largest x <= xc that rests on the floor or touches the left edge, the
    right foot the grain with the smallest x > xc resting on the floor or
    touching the right edge. -1 where a side has none."""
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
