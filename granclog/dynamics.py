"""Kernels of the pseudo-dynamics: the cell grid, BDRM deposition, the arch
feet, and the avalanche loop with its two schedulers.

All functions are numba kernels on arrays and scalars. They report trouble by
returning a status code (``OK`` or one of the ``ERR_*``); none raises, prints
or does IO.

One avalanche (``run_avalanche``)::

    if breaking an arch: delete a foot, re-deposit it (BDRM), wake its neighbours
    repeat (at most max_steps times):
        t = global step counter; t += 1
        visit the candidate grains in increasing key(seed, t, i):
            move = grain_update(i)           # geometry.grain_update, delta
            if it moved: apply it; wake the grains within wake_radius of the
                         old and new position (this step if their key is larger
                         than i's, else the next); i stays a candidate
            if it left:  rho += 1; re-deposit it at once (BDRM); wake likewise
        if no grain moved in this step: the avalanche is over
    accumulate the per-avalanche observables

The *sweep* scheduler visits every grain in every step (candidates = all);
the *active* scheduler visits only woken grains. A stationary grain stays so
until a grain within ``wake_radius`` of it moves, so both produce the same
trajectory from the same keys.
"""
import math

import numpy as np
from numba.cpython.unsafe.numbers import trailing_zeros

from . import geometry as geo
from ._jit import jit, jit_alloc
from .kparams import CELL, DELTA, EPS, ETA, K, LX, LY, MAX_STEPS, N, NCX, NCY, RAD, REACH, XC
from .rng import STREAM_DEPOSIT, STREAM_FOOT, STREAM_ORDER, mix, stream_base, uniform

OK = 0
ERR_COLLISION = 1     # two centres in one grid cell: an overlap beyond epsilon
ERR_OVERFLOW = 2      # the pile grows past Ly
ERR_NO_FOOT = 3       # no grain to delete on either side of the hole
ERR_DEPOSIT = 4       # a deposited grain did not come to rest / never stayed in the bin
ERR_NAN = 5

ERROR_TEXT = {
    ERR_COLLISION: "two grain centres in one grid cell (overlap beyond epsilon)",
    ERR_OVERFLOW: "the pile grows past the top of the bin (bin.Ly too small)",
    ERR_NO_FOOT: "no grain rests beside the hole on either side: cannot break an arch",
    ERR_DEPOSIT: "a deposited grain found no resting place",
    ERR_NAN: "a grain position became NaN",
}

DEP_OK = 0
DEP_LEFT = 1

# counters
C_STEP, C_DEPOSITS, C_AVALANCHES, C_OUTFLOW, C_NEXT, C_VISITS, C_MOVES, NCOUNTERS = range(8)
# rows of the int work array
W_QNEXT, W_INQ, W_NEXT, W_INNEXT, W_STAMP, W_MOVED, W_LEFT, NWORK = range(8)
# per-avalanche record
R_RHO, R_DURATION, R_MOVES, R_MOVED, R_FOOT, R_TRUNC, NREC = range(7)
# measurement flags
M_DISP, M_MOVED_SINCE, NMFLAGS = range(3)

# displacement histograms: log10-spaced bins from 1e-15 to 1e3
DISP_LOG10_MIN = -15.0
DISP_LOG10_MAX = 3.0
DISP_BPD = 10
DISP_NB = int(round((DISP_LOG10_MAX - DISP_LOG10_MIN) * DISP_BPD))

MAX_DEPOSIT_EVENTS = 100000
MAX_REDEPOSITS = 1000000


def disp_edges():
    return 10.0 ** (DISP_LOG10_MIN + np.arange(DISP_NB + 1) / DISP_BPD)


@jit
def deposit_reach(fp, ip):
    """Largest reach the stencil covers: grains m cells apart are more than
    (m-1) cells apart, so k cells cover k * cell."""
    return ip[K] * fp[CELL] * (1.0 - 1e-12)


@jit
def deposit_step(fp, ip):
    """Longest roll chunk in deposition that the stencil still covers."""
    return deposit_reach(fp, ip) / (1.0 + 1e-9) - 2.0 * fp[RAD] - fp[EPS]


# ---------------------------------------------------------------- grid
# The compact grid: one row (x, y, index) per cell; at most one centre per
# cell; each grid row carries two ghost columns on either side
# (geometry.cell_index), kept equal to the columns they repeat.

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
    """(Re)build the grid from the first n positions."""
    cells[:, 0] = EMPTY
    cells[:, 1] = EMPTY
    cells[:, 2] = -1.0
    gcell[:] = -1
    coltop[:] = -1
    for i in range(n):
        st = grid_insert(i, pos[i, 0], pos[i, 1], pos, cells, gcell, coltop, fp, ip)
        if st != OK:
            return st
    return OK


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
    Lx = fp[LX]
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
    reach = deposit_reach(fp, ip)
    step = deposit_step(fp, ip)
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
        x0 = uniform(seed, STREAM_DEPOSIT, counters[C_DEPOSITS], 0) * fp[LX]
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


# ---------------------------------------------------------------- feet


@jit
def touches_edge(x, y, side, fp, ip):
    if not geo.has_edges(fp, ip):
        return False
    ex = geo.edge_dx(x, side, fp)
    r = fp[RAD] + fp[EPS]
    return ex * ex + y * y <= r * r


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


# ---------------------------------------------------------------- bucket queue of (key, index)
# The candidates of one step in increasing (key, index). The order keys are
# uniform 64-bit hashes, so a step's candidates are spread over ``nb`` buckets
# by their top bits (about two buckets per candidate): bucket b holds the keys
# in [b, b + 1) * 2^shift as a linked list (``bhead[b]``, ``bnext[j]``), and a
# pop takes the smallest (key, index) of the lowest non-empty bucket, found
# with a bit scan of the occupancy mask ``bits`` (bit b of word b / 64 is set
# while bucket b is non-empty), so that skipping empty buckets costs no
# mispredicted branches. A grain woken during the step has a key above the
# current one, so it lands in the current bucket or a later one, and the
# order stays exact. Buckets are emptied as they are passed, so the queue is
# empty at the end of every step.

U1 = np.uint64(1)
U6 = np.uint64(6)
U63 = np.uint64(63)


@jit
def _less(ka, ia, kb, ib):
    return ka < kb or (ka == kb and ia < ib)


def new_bucket_queue(n):
    """Bucket heads for up to n candidates (empty; a power of two >= 2n)."""
    nb = 16
    while nb < 2 * n:
        nb *= 2
    return np.full(nb, -1, dtype=np.int64)


def new_bucket_bits(nb_max):
    """The occupancy mask of a bucket queue with nb_max buckets (all empty)."""
    return np.zeros(nb_max // 64 + 1, dtype=np.uint64)


@jit
def bq_shift(n_cand, nb_max):
    """Shift (64 - log2 nb) for about two buckets per candidate, nb <= nb_max."""
    lg = 4
    while (1 << lg) < 2 * n_cand and (1 << lg) < nb_max:
        lg += 1
    return np.uint64(64 - lg), 1 << lg


@jit
def bq_push(bhead, bnext, keys, bits, shift, key, j):
    b = key >> shift
    keys[j] = key
    bnext[j] = bhead[b]
    bhead[b] = j
    bits[b >> U6] |= U1 << (b & U63)


@jit
def bq_pop(bhead, bnext, keys, bits, nb, p):
    """Smallest (key, index) from bucket p on: (index or -1 when empty, bucket)."""
    if p >= nb:
        return -1, p
    w = np.uint64(p) >> U6
    m = bits[w] & (~np.uint64(0) << (np.uint64(p) & U63))
    nw = np.uint64((nb + 63) >> 6)
    while m == 0:
        w += U1
        if w >= nw:
            return -1, nb
        m = bits[w]
    p = np.int64((w << U6) + np.uint64(trailing_zeros(m)))
    h = bhead[p]
    best = h
    kb = keys[h]
    before = -1
    prev = h
    q = bnext[h]
    while q >= 0:
        kq = keys[q]
        if _less(kq, q, kb, best):
            best = q
            kb = kq
            before = prev
        prev = q
        q = bnext[q]
    if before < 0:
        bhead[p] = bnext[best]
        if bhead[p] < 0:
            bits[w] &= ~(U1 << (np.uint64(p) & U63))
    else:
        bnext[before] = bnext[best]
    return best, p


# ---------------------------------------------------------------- avalanche


@jit
def _add_next(j, work, counters):
    if work[W_INNEXT, j] == 0:
        work[W_INNEXT, j] = 1
        work[W_NEXT, counters[C_NEXT]] = j
        counters[C_NEXT] += 1


@jit
def wake_radius(fp):
    """A grain that is not a candidate is stationary: at rest (two supports or
    the floor) or blocked. Only a grain within 2r + eps + eta of it can be one
    of its supports, its pivot, or what blocks it; a move farther away can
    only add an obstacle, which keeps it stationary. So a move wakes the
    grains within 2r + 2 eps + eta of the old or the new position
    (docs/model.md), with a relative margin far above rounding."""
    return (2.0 * fp[RAD] + 2.0 * fp[EPS] + fp[ETA]) * (1.0 + 1e-9)


@jit
def gather_radius(fp, ip):
    """The radius of a visited grain's neighbour search, and whether it is
    fused with waking. With a radius of wake radius + delta (at least the
    reach) the mover's own neighbour buffer holds every grain to wake around
    its old *and* new position, so waking needs no grid scan. Grains beyond
    reach never change a move (see kparams.reach_of), so a wider buffer
    leaves every result unchanged. Where the stencil cannot cover that
    radius: the reach, not fused."""
    reach_g = max(fp[REACH], (wake_radius(fp) + fp[DELTA]) * (1.0 + 1e-9))
    if reach_g <= ip[K] * fp[CELL] * (1.0 - 1e-12):
        return reach_g, True
    return fp[REACH], False


@jit
def _wake(px, py, mover, in_step, base, cur_key, bq, bits, shift, cells, fp, ip, work, keys,
          counters, bj, bdx, by):
    """Make every grain within wake_radius of (px, py) a candidate (see _wake_one).
    Uses the neighbour buffers bj, bdx, by as scratch."""
    cnt = geo.gather(mover, px, py, cells, fp, ip, wake_radius(fp), bj, bdx, by)
    for q in range(cnt):
        _wake_one(bj[q], mover, in_step, base, cur_key, bq, bits, shift, work, keys, counters)


@jit
def _wake_one(j, mover, in_step, base, cur_key, bq, bits, shift, work, keys, counters):
    """Grain j becomes a candidate: in this step if its key is larger than the
    mover's (it has not been visited yet), else in the next step."""
    if in_step:
        if work[W_INQ, j] | work[W_INNEXT, j] != 0:
            # queued in this step, so its key is larger than the mover's, or
            # already a candidate of the next step: put there during this
            # step, when its key was below that of a grain visited before
            return
        kj = mix(base ^ np.uint64(j))
        if _less(cur_key, mover, kj, j):
            work[W_INQ, j] = 1
            bq_push(bq, work[W_QNEXT], keys, bits, shift, kj, j)
            return
    _add_next(j, work, counters)


@jit
def _first_touch(g, av, pos, orig, work, rec):
    if work[W_STAMP, g] != av:
        work[W_STAMP, g] = av
        orig[g, 0] = pos[g, 0]
        orig[g, 1] = pos[g, 1]
        work[W_MOVED, rec[R_MOVED]] = g
        rec[R_MOVED] += 1


@jit
def _leave_and_redeposit(g, av, seed, pos, cells, gcell, coltop, fp, ip, counters, work, rec,
                         moved_since, mflags, bj, bdx, by):
    """Grain g leaves (already out of the grid): count it, deposit it again."""
    rec[R_RHO] += 1
    counters[C_OUTFLOW] += 1
    work[W_LEFT, g] = av
    if mflags[M_MOVED_SINCE]:
        moved_since[g] = 1
    st, extra = redeposit(g, seed, pos, cells, gcell, coltop, fp, ip, counters, bj, bdx, by)
    rec[R_RHO] += extra
    return st


@jit
def _bin(v):
    b = int(math.floor((math.log10(v) - DISP_LOG10_MIN) * DISP_BPD))
    if b < 0:
        return 0
    if b >= DISP_NB:
        return DISP_NB - 1
    return b


@jit
def _accumulate_displacements(av, pos, orig, work, rec, hist, hzero, fp, ip):
    Lx = fp[LX]
    n_left = 0
    nz0 = 0
    nz1 = 0
    nz2 = 0
    n_moved_kept = 0
    for m in range(rec[R_MOVED]):
        g = work[W_MOVED, m]
        if work[W_LEFT, g] == av:
            n_left += 1
            continue
        n_moved_kept += 1
        dx = geo.min_image(pos[g, 0] - orig[g, 0], Lx)
        dy = pos[g, 1] - orig[g, 1]
        ds = math.sqrt(dx * dx + dy * dy)
        if ds == 0.0:
            nz0 += 1
        else:
            hist[0, _bin(ds)] += 1
        if dx == 0.0:
            nz1 += 1
        else:
            hist[1, _bin(abs(dx))] += 1
        if dy == 0.0:
            nz2 += 1
        else:
            hist[2, _bin(abs(dy))] += 1
    untouched = ip[N] - n_left - n_moved_kept
    hzero[0] += untouched + nz0
    hzero[1] += untouched + nz1
    hzero[2] += untouched + nz2


@jit_alloc
def run_avalanche(pos, cells, gcell, coltop, fp, ip, seed, counters, work, qkey, bq, bits, orig,
                  moved_since, mflags, hist, hzero, rec, break_arch, all_candidates, active):
    """One avalanche, from the arch break (or the hole opening) to rest.

    Fills rec (rho, duration, moves, moved_grains, foot, truncated) and
    returns a status code. ``all_candidates`` makes every grain a candidate of
    the first step (the opening of the hole). ``active`` picks the scheduler.
    """
    n = ip[N]
    av = counters[C_AVALANCHES]
    counters[C_AVALANCHES] += 1
    for q in range(NREC):
        rec[q] = 0
    rec[R_FOOT] = -1
    bj = np.empty(NBUF, dtype=np.int64)
    bdx = np.empty(bj.size)
    by = np.empty(bj.size)
    delta = fp[DELTA]
    reach_w = wake_radius(fp)
    reach_g, fused = gather_radius(fp, ip)
    # the step's bucket queue (see bq_pop): bucket heads bq, occupancy bits, keys qkey
    nb_max = bq.size
    shift = np.uint64(60)
    nb = 16
    p = 0
    if all_candidates:
        for j in range(n):
            _add_next(j, work, counters)
    if break_arch:
        left, right = find_feet(pos, cells, fp, ip)
        if left < 0 and right < 0:
            return ERR_NO_FOOT
        u = uniform(seed, STREAM_FOOT, av, 0)
        if left >= 0 and (right < 0 or u < 0.5):
            foot = left
            rec[R_FOOT] = 0
        else:
            foot = right
            rec[R_FOOT] = 1
        ox = pos[foot, 0]
        oy = pos[foot, 1]
        _first_touch(foot, av, pos, orig, work, rec)
        grid_remove(foot, cells, gcell, ip)
        _wake(ox, oy, foot, False, np.uint64(0), np.uint64(0), bq, bits, shift, cells, fp, ip, work,
              qkey, counters, bj, bdx, by)
        st = _leave_and_redeposit(foot, av, seed, pos, cells, gcell, coltop, fp, ip, counters,
                                  work, rec, moved_since, mflags, bj, bdx, by)
        if st != OK:
            return st
        _add_next(foot, work, counters)
        _wake(pos[foot, 0], pos[foot, 1], foot, False, np.uint64(0), np.uint64(0), bq, bits, shift,
              cells, fp, ip, work, qkey, counters, bj, bdx, by)
    order = np.empty(0, dtype=np.int64)
    keys = np.empty(0 if active else n, dtype=np.uint64)
    steps = 0
    while True:
        if steps >= ip[MAX_STEPS]:
            rec[R_TRUNC] = 1
            break
        steps += 1
        t = counters[C_STEP]
        counters[C_STEP] += 1
        base = stream_base(seed, STREAM_ORDER, t)
        if active:
            shift, nb = bq_shift(counters[C_NEXT], nb_max)
            for m in range(counters[C_NEXT]):
                j = work[W_NEXT, m]
                work[W_INNEXT, j] = 0
                work[W_INQ, j] = 1
                bq_push(bq, work[W_QNEXT], qkey, bits, shift, mix(base ^ np.uint64(j)), j)
            p = 0
            counters[C_NEXT] = 0
            nvisit = 0
        else:
            for j in range(n):
                keys[j] = mix(base ^ np.uint64(j))
            order = np.argsort(keys, kind="mergesort")
            nvisit = n
            for m in range(counters[C_NEXT]):
                work[W_INNEXT, work[W_NEXT, m]] = 0
            counters[C_NEXT] = 0
        moved_any = False
        m = 0
        while True:
            if active:
                g, p = bq_pop(bq, work[W_QNEXT], qkey, bits, nb, p)
                if g < 0:
                    break
                kg = qkey[g]
                work[W_INQ, g] = 0
            else:
                if m >= nvisit:
                    break
                g = order[m]
                m += 1
                kg = keys[g]
            counters[C_VISITS] += 1
            x = pos[g, 0]
            y = pos[g, 1]
            cnt = geo.gather(g, x, y, cells, fp, ip, reach_g, bj, bdx, by)
            st, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, delta)
            if st == geo.ST_REST or st == geo.ST_BLOCKED:
                continue
            moved_any = True
            rec[R_MOVES] += 1
            counters[C_MOVES] += 1
            _first_touch(g, av, pos, orig, work, rec)
            if mflags[M_MOVED_SINCE]:
                moved_since[g] = 1
            grid_remove(g, cells, gcell, ip)
            if st == geo.ST_LEAVE:
                if active:
                    _wake(x, y, g, True, base, kg, bq, bits, shift, cells, fp, ip, work, qkey,
                          counters, bj, bdx, by)
                st2 = _leave_and_redeposit(g, av, seed, pos, cells, gcell, coltop, fp, ip,
                                           counters, work, rec, moved_since, mflags, bj, bdx, by)
                if st2 != OK:
                    return st2
                if active:
                    _wake(pos[g, 0], pos[g, 1], g, True, base, kg, bq, bits, shift, cells, fp, ip,
                          work, qkey, counters, bj, bdx, by)
            else:
                st2 = grid_insert(g, nx, ny, pos, cells, gcell, coltop, fp, ip)
                if st2 != OK:
                    return st2
                if active:
                    if fused:
                        r2 = reach_w * reach_w
                        for q in range(cnt):
                            j = bj[q]
                            dy = by[q] - y
                            if bdx[q] * bdx[q] + dy * dy > r2:
                                dxn = geo.min_image(bdx[q] + x - nx, fp[LX])
                                dyn = by[q] - ny
                                if dxn * dxn + dyn * dyn > r2:
                                    continue
                            _wake_one(j, g, True, base, kg, bq, bits, shift, work, qkey, counters)
                    else:
                        _wake(x, y, g, True, base, kg, bq, bits, shift, cells, fp, ip, work, qkey,
                              counters, bj, bdx, by)
                        _wake(nx, ny, g, True, base, kg, bq, bits, shift, cells, fp, ip, work, qkey,
                              counters, bj, bdx, by)
            if active:
                _add_next(g, work, counters)
        if not moved_any:
            break
        rec[R_DURATION] += 1
    if not active:
        # the sweep keeps no candidates; after a truncation the active
        # scheduler would carry every grain over, which the sweep does anyway
        for m in range(counters[C_NEXT]):
            work[W_INNEXT, work[W_NEXT, m]] = 0
        counters[C_NEXT] = 0
    if mflags[M_DISP]:
        _accumulate_displacements(av, pos, orig, work, rec, hist, hzero, fp, ip)
    return OK
