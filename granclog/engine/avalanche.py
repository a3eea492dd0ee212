"""The avalanche loop with its two schedulers, and the waking of candidates.

All functions are numba kernels on arrays and scalars. They report trouble by
returning a status code (``layout.OK`` or one of the ``layout.ERR_*``); none
raises, prints or does IO.

One avalanche (``run_avalanche``), with the kernel of each part::

    if breaking an arch: delete a foot, re-deposit it (BDRM),            _break_arch
                         wake its neighbours                             _leave
    repeat (at most max_steps times):
        t = global step counter; t += 1; order the candidates     _active_begin/_sweep_begin
        visit them in increasing key(seed, t, i):          _time_step, _active_next/_sweep_next
            move = grain_update(i)           # geometry.grain_update, delta   _visit
            if it moved: apply it; wake the grains within the wake radius of the _move
                         old and new position (this step if their key is larger
                         than i's, else the next); i stays a candidate
            if it left:  rho += 1; re-deposit it at once (BDRM); wake likewise  _leave
        if no grain moved in this step: the avalanche is over
    accumulate the per-avalanche observables

The *sweep* scheduler visits every grain in every step (``_sweep_begin``,
``_sweep_next``: all grains sorted by key); the *active* scheduler visits
only woken grains (``_active_begin``, ``_active_next``: the bucket queue of
``queue.py``, and ``_active_wake``). A stationary grain stays so until a
grain within the wake radius (``kparams.WAKE``) of it moves, so both produce the same trajectory
from the same keys.

The arrays travel in tuples, which every kernel unpacks under these names::

    grid  = (pos, cells, gcell, coltop)        the centres and the cell grid
    queue = (counters, work, qkey, bq, bits)   the counters, the candidates, the bucket queue
    meas  = (orig, moved_since, mflags, hist, hzero, rec, tally, tallyx)
                                               what the avalanche measures (tally.py)
    tbuf  = (trace, txy, tn)                   the trace; capacity 0: untraced
    nbuf  = (bj, bdx, by)                      the neighbour buffer (geometry.gather)

With a trace of capacity > 0, every move, exit and re-deposit (the deleted
foot's too) is appended to it as (time step index within the avalanche: 0 for
the arch break, 1, 2, ... for the time steps; grain; kind
``TR_MOVE``/``TR_LEAVE``/``TR_REDEPOSIT``; x, y): the new centre of a move or
re-deposit, the last centre in the bin of an exit (NaN for a re-deposited
grain that fell straight through the hole again). A full buffer stops the
avalanche with ``ERR_TRACE_FULL``, leaving the arrays mid-avalanche: the
caller restores them and reruns it with a larger buffer. Tracing changes
nothing else.
"""
import numpy as np

from . import geometry as geo
from ._jit import jit, jit_alloc, jit_inline
from .deposit import redeposit
from .displacements import accumulate_displacements
from .feet import find_feet
from .grid import NBUF, grid_insert, grid_remove
from .kparams import DELTA, FUSED, GATHER, MAX_STEPS, N, WAKE, XPER
from .queue import bq_pop, bq_push, bq_shift, less
from .rng import STREAM_FOOT, STREAM_ORDER, mix, stream_base, uniform
from .tally import tally_move, tally_step
from .layout import (C_AVALANCHES, C_MOVES, C_NEXT, C_OUTFLOW, C_STEP, C_VISITS, ERR_NO_FOOT,
                     ERR_TRACE_FULL, M_DISP, M_MOVED_SINCE, OK, R_DURATION, R_FOOT, R_MOVED,
                     R_MOVES, R_RHO, R_TRUNC, T_VISITS, TR_GRAIN, TR_KIND, TR_LEAVE, TR_MOVE,
                     TR_REDEPOSIT, TR_STEP, W_INNEXT, W_INQ, W_LEFT, W_MOVED, W_NEXT, W_QNEXT,
                     W_STAMP)


# ------------------------------------------------------------ candidates and waking
@jit
def _add_next(j, queue):
    """Grain j becomes a candidate of the next step (once)."""
    counters, work, qkey, bq, bits = queue
    if work[W_INNEXT, j] == 0:
        work[W_INNEXT, j] = 1
        work[W_NEXT, counters[C_NEXT]] = j
        counters[C_NEXT] += 1


@jit
def _clear_next(queue):
    """Forget the candidates of the next step."""
    counters, work, qkey, bq, bits = queue
    for m in range(counters[C_NEXT]):
        work[W_INNEXT, work[W_NEXT, m]] = 0
    counters[C_NEXT] = 0


@jit
def _wake_one(j, mover, in_step, base, cur_key, shift, queue):
    """Grain j becomes a candidate: in this step if its key is larger than the
    mover's (it has not been visited yet), else in the next step."""
    counters, work, qkey, bq, bits = queue
    if in_step:
        if work[W_INQ, j] | work[W_INNEXT, j] != 0:
            # queued in this step, so its key is larger than the mover's, or
            # already a candidate of the next step: put there during this
            # step, when its key was below that of a grain visited before
            return
        kj = mix(base ^ np.uint64(j))
        if less(cur_key, mover, kj, j):
            work[W_INQ, j] = 1
            bq_push(bq, work[W_QNEXT], qkey, bits, shift, kj, j)
            return
    _add_next(j, queue)


@jit
def _wake(px, py, mover, in_step, base, cur_key, shift, queue, cells, fp, ip, nbuf):
    """Make every grain within the wake radius of (px, py) a candidate (see _wake_one).
    Uses the neighbour buffer as scratch."""
    bj, bdx, by = nbuf
    cnt = geo.gather(mover, px, py, cells, fp, ip, fp[WAKE], bj, bdx, by)
    for q in range(cnt):
        _wake_one(bj[q], mover, in_step, base, cur_key, shift, queue)


@jit_inline
def _active_wake(g, x, y, nx, ny, cnt, kg, base, shift, fused, queue, cells, fp, ip, nbuf):
    """Grain g (key kg) moved from (x, y) to (nx, ny) in this step: wake the
    grains within the wake radius of either centre, and g stays a candidate.
    Fused (``kparams.FUSED``, ``params.gather_of``): they are all in g's own buffer of cnt neighbours."""
    if fused:
        bj, bdx, by = nbuf
        rw = fp[WAKE]
        r2 = rw * rw
        for q in range(cnt):
            dy = by[q] - y
            if bdx[q] * bdx[q] + dy * dy > r2:
                dxn = geo.min_image(bdx[q] + x - nx, fp[XPER])
                dyn = by[q] - ny
                if dxn * dxn + dyn * dyn > r2:
                    continue
            _wake_one(bj[q], g, True, base, kg, shift, queue)
    else:
        _wake(x, y, g, True, base, kg, shift, queue, cells, fp, ip, nbuf)
        _wake(nx, ny, g, True, base, kg, shift, queue, cells, fp, ip, nbuf)
    _add_next(g, queue)


# ------------------------------------------------------------ the two schedulers
@jit
def _active_begin(queue, base):
    """A step of the active scheduler begins: its candidates go into the bucket
    queue. Returns the queue's shift and number of buckets."""
    counters, work, qkey, bq, bits = queue
    shift, nb = bq_shift(counters[C_NEXT], bq.size)
    for m in range(counters[C_NEXT]):
        j = work[W_NEXT, m]
        work[W_INNEXT, j] = 0
        work[W_INQ, j] = 1
        bq_push(bq, work[W_QNEXT], qkey, bits, shift, mix(base ^ np.uint64(j)), j)
    counters[C_NEXT] = 0
    return shift, nb


@jit
def _active_next(queue, nb, p):
    """The smallest (key, index) from bucket p on: (grain, its key, bucket);
    grain -1 when the step is over."""
    counters, work, qkey, bq, bits = queue
    g, p = bq_pop(bq, work[W_QNEXT], qkey, bits, nb, p)
    if g < 0:
        return g, np.uint64(0), p
    work[W_INQ, g] = 0
    return g, qkey[g], p


@jit_alloc
def _sweep_begin(queue, base, sweep):
    """A step of the sweep begins: every grain, sorted by key into ``sweep =
    (keys, order)``. The sweep keeps no candidates (a state may bring some)."""
    keys, order = sweep
    for j in range(keys.size):
        keys[j] = mix(base ^ np.uint64(j))
    order[:] = np.argsort(keys, kind="mergesort")
    _clear_next(queue)


@jit
def _sweep_next(sweep, m):
    """The m-th grain of the step: (grain, its key, m + 1); grain -1 when the step is over."""
    keys, order = sweep
    if m >= order.size:
        return -1, np.uint64(0), m
    g = order[m]
    return g, keys[g], m + 1


# ------------------------------------------------------------ one visit
@jit
def _first_touch(g, av, pos, orig, work, rec):
    if work[W_STAMP, g] != av:
        work[W_STAMP, g] = av
        orig[g, 0] = pos[g, 0]
        orig[g, 1] = pos[g, 1]
        work[W_MOVED, rec[R_MOVED]] = g
        rec[R_MOVED] += 1


@jit
def _tracing(tbuf):
    return tbuf[0].shape[0] > 0


@jit
def _trace(step, g, kind, x, y, tbuf):
    """Append (step, g, kind, x, y) to the trace; False when the buffer is full."""
    trace, txy, tn = tbuf
    k = tn[0]
    if k >= trace.shape[0]:
        return False
    trace[k, TR_STEP] = step
    trace[k, TR_GRAIN] = g
    trace[k, TR_KIND] = kind
    txy[k, 0] = x
    txy[k, 1] = y
    tn[0] = k + 1
    return True


@jit
def _leave(g, in_step, base, kg, shift, active, av, tstep, seed, grid, queue, meas, tbuf, fp, ip,
           nbuf):
    """Grain g (key kg), out of the grid at its last centre in the bin, leaves:
    count it and deposit it again; under the active scheduler, wake the grains
    around both centres (in this step: ``in_step``) and g stays a candidate.
    Traces the exit (and each fall straight through) and the re-deposit as of
    time step index ``tstep``."""
    pos, cells, gcell, coltop = grid
    counters, work, qkey, bq, bits = queue
    orig, moved_since, mflags, hist, hzero, rec, tally, tallyx = meas
    bj, bdx, by = nbuf
    tracing = _tracing(tbuf)
    rec[R_RHO] += 1
    counters[C_OUTFLOW] += 1
    work[W_LEFT, g] = av
    if mflags[M_MOVED_SINCE]:
        moved_since[g] = 1
    if active:
        _wake(pos[g, 0], pos[g, 1], g, in_step, base, kg, shift, queue, cells, fp, ip, nbuf)
    if tracing and not _trace(tstep, g, TR_LEAVE, pos[g, 0], pos[g, 1], tbuf):
        return ERR_TRACE_FULL
    st, extra = redeposit(g, seed, pos, cells, gcell, coltop, fp, ip, counters, bj, bdx, by)
    rec[R_RHO] += extra
    if st != OK:
        return st
    if tracing:
        for _ in range(extra):
            if not _trace(tstep, g, TR_LEAVE, np.nan, np.nan, tbuf):
                return ERR_TRACE_FULL
        if not _trace(tstep, g, TR_REDEPOSIT, pos[g, 0], pos[g, 1], tbuf):
            return ERR_TRACE_FULL
    if active:
        _wake(pos[g, 0], pos[g, 1], g, in_step, base, kg, shift, queue, cells, fp, ip, nbuf)
        _add_next(g, queue)
    return OK


@jit_inline
def _move(g, x, y, nx, ny, cnt, kg, base, shift, active, fused, tstep, grid, queue, meas, tbuf,
          fp, ip, nbuf):
    """Grain g (key kg), out of the grid, falls or rolls from (x, y) to (nx, ny):
    put it there, tally and trace the move and, under the active scheduler,
    wake its neighbours (cnt of them in the buffer)."""
    pos, cells, gcell, coltop = grid
    orig, moved_since, mflags, hist, hzero, rec, tally, tallyx = meas
    st = grid_insert(g, nx, ny, pos, cells, gcell, coltop, fp, ip)
    if st != OK:
        return st
    tally_move(x, y, nx, ny, fp[XPER], tally, tallyx)
    if _tracing(tbuf) and not _trace(tstep, g, TR_MOVE, nx, ny, tbuf):
        return ERR_TRACE_FULL
    if active:
        _active_wake(g, x, y, nx, ny, cnt, kg, base, shift, fused, queue, cells, fp, ip, nbuf)
    return OK


@jit_inline
def _visit(g, kg, base, shift, active, fused, reach_g, av, tstep, seed, grid, queue, meas, tbuf,
           fp, ip, nbuf):
    """Visit grain g (key kg) in time step index tstep of avalanche av: its move by
    the rule, made at once. Returns (status, whether it moved)."""
    pos, cells, gcell, coltop = grid
    counters, work, qkey, bq, bits = queue
    orig, moved_since, mflags, hist, hzero, rec, tally, tallyx = meas
    bj, bdx, by = nbuf
    counters[C_VISITS] += 1
    x = pos[g, 0]
    y = pos[g, 1]
    cnt = geo.gather(g, x, y, cells, fp, ip, reach_g, bj, bdx, by)
    st, nx, ny = geo.grain_update(x, y, bdx, by, cnt, fp, ip, fp[DELTA])
    tally[T_VISITS + st] += 1
    if st == geo.ST_REST or st == geo.ST_BLOCKED:
        return OK, False
    rec[R_MOVES] += 1
    counters[C_MOVES] += 1
    _first_touch(g, av, pos, orig, work, rec)
    if mflags[M_MOVED_SINCE]:
        moved_since[g] = 1
    grid_remove(g, cells, gcell, ip)
    if st == geo.ST_LEAVE:
        return _leave(g, True, base, kg, shift, active, av, tstep, seed, grid, queue, meas, tbuf,
                      fp, ip, nbuf), True
    return _move(g, x, y, nx, ny, cnt, kg, base, shift, active, fused, tstep, grid, queue, meas,
                 tbuf, fp, ip, nbuf), True


# ------------------------------------------------------------ one time step, one avalanche
@jit
def _time_step(tstep, base, shift, nb, av, seed, active, fused, reach_g, grid, queue, meas, tbuf,
               sweep, fp, ip, nbuf):
    """The visits of time step index tstep of avalanche av, begun by
    _active_begin or _sweep_begin: every candidate in increasing (key, index),
    each moved at once. Returns (status, whether a grain moved)."""
    moved_any = False
    cur = 0
    while True:
        # the next grain; the scheduler's other branch is the waking after a move
        if active:
            g, kg, cur = _active_next(queue, nb, cur)
        else:
            g, kg, cur = _sweep_next(sweep, cur)
        if g < 0:
            return OK, moved_any
        st, moved = _visit(g, kg, base, shift, active, fused, reach_g, av, tstep, seed, grid,
                           queue, meas, tbuf, fp, ip, nbuf)
        if st != OK:
            return st, moved_any
        if moved:
            moved_any = True


@jit
def _break_arch(av, seed, active, grid, queue, meas, tbuf, fp, ip, nbuf):
    """Delete one foot of the arch (left or right by the stream FOOT), re-deposit
    it and wake the grains around it for the first time step."""
    pos, cells, gcell, coltop = grid
    counters, work, qkey, bq, bits = queue
    orig, moved_since, mflags, hist, hzero, rec, tally, tallyx = meas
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
    _first_touch(foot, av, pos, orig, work, rec)
    grid_remove(foot, cells, gcell, ip)
    zero = np.uint64(0)
    return _leave(foot, False, zero, zero, zero, active, av, 0, seed, grid, queue, meas, tbuf, fp,
                  ip, nbuf)


@jit_alloc
def run_avalanche(grid, fp, ip, seed, queue, meas, tbuf, break_arch, all_candidates, active):
    """One avalanche, from the arch break (or the hole opening) to rest.

    Fills rec (rho, duration, moves, moved_grains, foot, truncated) and the
    tally, and returns a status code. ``all_candidates`` makes every grain a
    candidate of the first step (the opening of the hole). ``active`` picks
    the scheduler. A trace of capacity > 0 (module docstring) is filled from
    row 0, ``tn[0]`` counting its rows.
    """
    pos, cells, gcell, coltop = grid
    counters, work, qkey, bq, bits = queue
    orig, moved_since, mflags, hist, hzero, rec, tally, tallyx = meas
    trace, txy, tn = tbuf
    n = ip[N]
    av = counters[C_AVALANCHES]
    counters[C_AVALANCHES] += 1
    rec[:] = 0
    rec[R_FOOT] = -1
    tn[0] = 0
    nbuf = (np.empty(NBUF, dtype=np.int64), np.empty(NBUF), np.empty(NBUF))
    ns = 0 if active else n
    sweep = (np.empty(ns, dtype=np.uint64), np.empty(ns, dtype=np.int64))
    reach_g, fused = fp[GATHER], ip[FUSED] != 0
    if all_candidates:
        for j in range(n):
            _add_next(j, queue)
    if break_arch:
        st = _break_arch(av, seed, active, grid, queue, meas, tbuf, fp, ip, nbuf)
        if st != OK:
            return st
    steps = 0
    while True:
        if steps >= ip[MAX_STEPS]:
            rec[R_TRUNC] = 1
            break
        steps += 1
        base = stream_base(seed, STREAM_ORDER, counters[C_STEP])
        counters[C_STEP] += 1
        tally_step(rec[R_MOVES], tally, tallyx)
        shift, nb = np.uint64(0), 0
        if active:
            shift, nb = _active_begin(queue, base)
        else:
            _sweep_begin(queue, base, sweep)
        # the visits run in a kernel of their own, compiled without reference
        # counting (_jit.py); the sweep's sort, which allocates, cannot be in it
        st, moved_any = _time_step(steps, base, shift, nb, av, seed, active, fused, reach_g, grid,
                                   queue, meas, tbuf, sweep, fp, ip, nbuf)
        if st != OK:
            return st
        if not moved_any:
            break
        rec[R_DURATION] += 1
    if mflags[M_DISP]:
        accumulate_displacements(av, pos, orig, work, rec, hist, hzero, fp, ip)
    return OK
