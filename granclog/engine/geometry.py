"""Pure contact geometry of one grain against its neighbours.

Every routine works on a *neighbour buffer*: for grain ``i`` at ``(x, y)``,
``bdx[k]`` is the minimum-image x offset of neighbour ``k`` and ``by[k]`` its
absolute y (absolute, so that a roll that ends on the horizontal through a
grain pivot lands exactly at the pivot's stored height). The floor and the
two hole edges come from the parameters. Nothing here touches the grid, the
schedule or IO; ``tests/reference.py`` has brute-force versions of each. The
bin's coordinates, the floor and the neighbour search that fills the buffer
live in :mod:`granclog.engine.space` and are re-exported here.

Conventions (docs/model.md): contact within ``epsilon`` of ``2r`` (grains) or of
``r`` (hole edges); a support is a contact whose contact point lies strictly
below the centre -- by more than ``eta``, the resolution of moves, so that a
centre left a rounding step above the line of two contacts is not held by
them (docs/model.md); it is a *left* support when the contact point's x is <=
the centre's x. With several supports on a side the grain rolls over the one whose
contact direction is nearest the downward vertical.
"""
import math

import numpy as np

from ._jit import jit, jit_inline
from .kparams import EPS, ETA, LX, RAD, WALLS, WALLS_SMOOTH, XPER
# the bin's coordinates, also read as geometry.* by the neighbour search's users
from .space import (FLOOR_LEAVE, FLOOR_NONE, FLOOR_REST, cell_index, cell_of,  # noqa: F401
                    edge_dx, floor_state, floor_under, gather, has_edges, leaves_after_move,
                    min_image, wrap_x)

KIND_NONE = 0
KIND_GRAIN = 1
KIND_EDGE = 2

# grain_update statuses
ST_REST = 0      # both supports, or the floor
ST_BLOCKED = 1   # a move shorter than eta: not made, counts as at rest
ST_FALL = 2
ST_ROLL = 3
ST_LEAVE = 4     # the grain leaves through the hole (new position given)
#: the name of each status, indexed by it
ST_NAMES = ("rest", "blocked", "fall", "roll", "leave")

LIM_DELTA = 0
LIM_HORIZON = 1
LIM_OBSTACLE = 2

TWO_PI = 2.0 * math.pi
INF = np.inf


@jit_inline
def supports(x, y, bdx, by, cnt, fp, ip):
    """Best left and right support: (lkind, lref, rkind, rref).

    kind is KIND_NONE, KIND_GRAIN (ref = buffer index) or KIND_EDGE (ref = 0
    left edge, 1 right edge). The floor is handled by ``floor_state``.
    Among several supports on one side the one nearest the downward vertical
    wins (largest -dy/d); ties keep the first found.
    """
    r = fp[RAD]
    eps = fp[EPS]
    eta = fp[ETA]
    c2 = (2.0 * r + eps) ** 2
    lkind = KIND_NONE
    rkind = KIND_NONE
    lref = -1
    rref = -1
    lbest = -2.0
    rbest = -2.0
    for k in range(cnt):
        dy = by[k] - y
        if dy >= -eta:
            continue
        dx = bdx[k]
        d2 = dx * dx + dy * dy
        if d2 > c2:
            continue
        score = -dy / math.sqrt(d2)
        if dx <= 0.0:
            if score > lbest:
                lbest = score
                lkind = KIND_GRAIN
                lref = k
        else:
            if score > rbest:
                rbest = score
                rkind = KIND_GRAIN
                rref = k
    if has_edges(fp, ip) and y > eta:
        ce2 = (r + eps) ** 2
        for side in range(2):
            ex = edge_dx(x, side, fp)
            d2 = ex * ex + y * y
            # an edge holds only a grain that overhangs it (|ex| < r), as in
            # fall_target: a grain beside an edge falls past it, so the
            # epsilon tolerance cannot narrow a hole of radius R >= r
            if d2 > ce2 or abs(ex) >= r:
                continue
            score = y / math.sqrt(d2)
            if ex <= 0.0:
                if score > lbest:
                    lbest = score
                    lkind = KIND_EDGE
                    lref = side
            else:
                if score > rbest:
                    rbest = score
                    rkind = KIND_EDGE
                    rref = side
    return lkind, lref, rkind, rref


@jit_inline
def fall_target(x, y, bdx, by, cnt, fp, ip):
    """Height at which a grain falling straight down from (x, y) first touches
    an obstacle among the buffer, the floor and the hole edges; -inf if none.

    Grains count when |dx| < 2r and they lie more than eta below (y_j < y -
    eta, the threshold a support must pass): a grain beside the faller at its
    own height cannot stop a fall, which moves away from it (a roll that ends
    on the horizontal leaves its pivot there with |dx| = 2r only up to
    rounding). Their contact height is y_j + sqrt(4r^2 - dx^2). The floor
    stops the centre at y = r where it exists; an edge at sqrt(r^2 - dx_e^2)
    when |dx_e| < r.
    """
    r = fp[RAD]
    d = 2.0 * r
    ylim = y - fp[ETA]
    h = -INF
    for k in range(cnt):
        dx = bdx[k]
        if abs(dx) >= d or by[k] >= ylim:
            continue
        hc = by[k] + math.sqrt(d * d - dx * dx)
        if hc > h:
            h = hc
    if floor_under(x, fp, ip):
        if r > h:
            h = r
    if has_edges(fp, ip):
        for side in range(2):
            ex = edge_dx(x, side, fp)
            if abs(ex) < r:
                hc = math.sqrt(r * r - ex * ex)
                if hc > h:
                    h = hc
    return h


@jit
def mod2pi(v):
    """v reduced to [0, 2 pi)."""
    v = v - TWO_PI * math.floor(v / TWO_PI)
    if v >= TWO_PI:
        v = 0.0
    return v


@jit_inline
def entry_angle(pdx, pdy, a, ox, oy, c, theta0, sigma, eps, eta, tlim):
    """Rotation t >= 0 after which a centre rolling on the circle (pivot P,
    radius a), starting at angle theta0 and turning with sign sigma, first
    comes within distance c of the obstacle centre O. Coordinates are relative
    to the rolling grain's centre. Returns inf when it never does, or when it
    cannot happen before ``tlim`` (the centre moves at most a * tlim).

    An obstacle already touched (|current distance - c| <= eps) blocks at once
    (t = 0) if the roll moves into it, and is ignored if it moves away -- or
    if the path only grazes it: when the path circle comes no more than eta
    inside the contact distance (c - |D - a| < eta, D the pivot-obstacle
    distance), the pass costs an overlap below eta, far inside the tolerance.
    Blocking on such a graze would hold a grain squeezed between two
    neighbours at its own height, nothing below it.
    """
    gap = math.sqrt(ox * ox + oy * oy) - c
    touching = gap <= eps
    if not touching and gap > a * tlim:
        return INF            # out of reach: the centre moves less than the arc a * tlim
    Dx = pdx - ox
    Dy = pdy - oy
    D2 = Dx * Dx + Dy * Dy
    if D2 == 0.0:
        return INF
    D = math.sqrt(D2)
    A = D2 + a * a - c * c
    B = 2.0 * a * D
    cs = -A / B
    # f(theta) = |C(theta) - O|^2 - c^2 = A + B cos(theta - psi); overlap where f < 0.
    # cs <= -1, i.e. |D - a| >= c: the whole path stays outside (a graze at most)
    if cs <= -1.0:
        return INF
    if touching:
        if c - abs(D - a) < eta:
            return INF
        # d|C - O|^2/dt at the start, without trigonometry: C'(0) = sigma (pdy, -pdx)
        dfdt = -2.0 * sigma * (ox * pdy - oy * pdx)
        if dfdt < 0.0:
            return 0.0
        if c * c <= a * a + D2:
            # leaving a contact whose other intersection lies more than half a turn
            # ahead (the angle at P in the triangle P, C, O is acute)
            return INF
    if cs >= 1.0:
        return INF if touching else 0.0
    psi = math.atan2(Dy, Dx)
    phi = mod2pi(theta0 - psi)
    beta = math.acos(cs)
    if sigma > 0.0:
        te = mod2pi(beta - phi)
    else:
        te = mod2pi(phi - (TWO_PI - beta))
    if touching and te > math.pi:
        # the root just behind us (we are leaving the contact)
        return INF
    return te


@jit
def wall_angle(x, pdx, a, theta0, sigma, fp):
    """Rotation t >= 0 after which a centre at x rolling on the circle about its
    pivot (relative x pdx, radius a) from angle theta0, with sign sigma, reaches a
    smooth wall: the line ``x = Lx - r`` for sigma < 0 (the roll moves right),
    ``x = r`` for sigma > 0; inf if it never does.

    A wall the grain touches (within eps) blocks at once: the roll moves into it
    (x moves monotonically along a roll, which never passes the top of its
    circle). A wall contact is horizontal, so it is never a support.
    """
    r = fp[RAD]
    eps = fp[EPS]
    if sigma < 0.0:
        xw = fp[LX] - r
        if x >= xw - eps:
            return 0.0
    else:
        xw = r
        if x <= xw + eps:
            return 0.0
    c = (xw - (x + pdx)) / a
    if c >= 1.0 or c <= -1.0:
        return INF
    tw = sigma * (math.acos(c) - theta0)
    if tw < 0.0:
        return 0.0
    return tw


@jit_inline
def roll_limit(x, y, pdx, py, a, sigma, pkind, pref, bdx, by, cnt, fp, ip, tmax):
    """How far a grain at (x, y) rolls on its pivot (relative x pdx, absolute
    y py, radius a) in direction sigma (-1: over a left support, turning
    clockwise towards the horizontal on the right; +1: the mirror image).

    Returns (t, lim, theta0): the rotation angle, what limited it (LIM_DELTA: the
    step tmax = delta / a; LIM_HORIZON: the centre reaches the horizontal
    through the pivot; LIM_OBSTACLE: first contact with a grain, an edge,
    the floor or a smooth wall), and the starting angle of the centre about the pivot. The
    pivot itself (pkind, pref) is not an obstacle.
    """
    r = fp[RAD]
    eps = fp[EPS]
    eta = fp[ETA]
    pdy = py - y
    theta0 = math.atan2(-pdy, -pdx)
    if sigma < 0.0:
        th = theta0
    else:
        th = math.pi - theta0
    if th < 0.0:
        th = 0.0
    t = tmax
    lim = LIM_DELTA
    if th <= t:
        t = th
        lim = LIM_HORIZON
    d = 2.0 * r
    for k in range(cnt):
        if pkind == KIND_GRAIN and k == pref:
            continue
        ox = bdx[k]
        oy = by[k] - y
        # entry_angle's own out-of-reach test (gap > max(a t, eps) gives inf),
        # done first on squares with a margin far above rounding
        far = d + max(a * t, eps)
        if ox * ox + oy * oy > far * far * (1.0 + 1e-12):
            continue
        te = entry_angle(pdx, pdy, a, ox, oy, d, theta0, sigma, eps, eta, t)
        if te < t:
            t = te
            lim = LIM_OBSTACLE
    if has_edges(fp, ip):
        for side in range(2):
            if pkind == KIND_EDGE and side == pref:
                continue
            ex = edge_dx(x, side, fp)
            te = entry_angle(pdx, pdy, a, ex, -y, r, theta0, sigma, eps, eta, t)
            if te < t:
                t = te
                lim = LIM_OBSTACLE
    if ip[WALLS] == WALLS_SMOOTH:
        tw = wall_angle(x, pdx, a, theta0, sigma, fp)
        if tw < t:
            t = tw
            lim = LIM_OBSTACLE
    # a roll about an edge away from the hole would go under the floor at once
    if pkind == KIND_EDGE and ((pref == 1 and sigma < 0.0) or (pref == 0 and sigma > 0.0)):
        return 0.0, LIM_OBSTACLE, theta0
    # the floor line y = r, where it exists, when the pivot lies below it
    if py < r:
        s = (r - py) / a
        if s < 1.0:
            ts = math.asin(s)
            if sigma < 0.0:
                tf = theta0 - ts
                thf = ts
            else:
                tf = (math.pi - ts) - theta0
                thf = math.pi - ts
            if tf >= 0.0 and tf < t:
                xf = x + pdx + a * math.cos(thf)
                if floor_under(wrap_x(xf, fp[XPER]), fp, ip):
                    t = tf
                    lim = LIM_OBSTACLE
    return t, lim, theta0


@jit
def grain_update(x, y, bdx, by, cnt, fp, ip, delta):
    """One grain's move by the paper's rule. Returns (status, new_x, new_y).

    ST_REST: both supports or the floor. ST_BLOCKED: the move would be
    shorter than eta. ST_FALL / ST_ROLL: the new position. ST_LEAVE: the grain
    leaves through the hole (the new position is where it left).
    """
    r = fp[RAD]
    eta = fp[ETA]
    Lx = fp[XPER]
    fs = floor_state(x, y, fp, ip)
    if fs == FLOOR_REST:
        return ST_REST, x, y
    if fs == FLOOR_LEAVE:
        return ST_LEAVE, x, y
    lkind, lref, rkind, rref = supports(x, y, bdx, by, cnt, fp, ip)
    if lkind != KIND_NONE and rkind != KIND_NONE:
        return ST_REST, x, y
    if lkind == KIND_NONE and rkind == KIND_NONE:
        h = fall_target(x, y, bdx, by, cnt, fp, ip)
        gap = y - h
        if gap < 0.0:
            gap = 0.0
        if gap <= delta:
            if gap < eta:
                return ST_BLOCKED, x, y
            ny = h
        else:
            ny = y - delta
        if leaves_after_move(x, ny, fp, ip):
            return ST_LEAVE, x, ny
        return ST_FALL, x, ny
    # roll over the single-sided support
    if lkind != KIND_NONE:
        kind = lkind
        ref = lref
        sigma = -1.0
    else:
        kind = rkind
        ref = rref
        sigma = 1.0
    if kind == KIND_GRAIN:
        pdx = bdx[ref]
        py = by[ref]
        a = 2.0 * r
    else:
        pdx = edge_dx(x, ref, fp)
        py = 0.0
        a = r
    t, lim, theta0 = roll_limit(x, y, pdx, py, a, sigma, kind, ref, bdx, by, cnt, fp, ip, delta / a)
    if lim == LIM_HORIZON:
        # always made, however short: the centre lands exactly at pivot height
        nx = wrap_x(x + pdx - sigma * a, Lx)
        ny = py
    else:
        if a * t < eta:
            return ST_BLOCKED, x, y
        theta = theta0 + sigma * t
        nx = wrap_x(x + pdx + a * math.cos(theta), Lx)
        ny = py + a * math.sin(theta)
    if leaves_after_move(nx, ny, fp, ip):
        return ST_LEAVE, nx, ny
    return ST_ROLL, nx, ny
