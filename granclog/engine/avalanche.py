"""The avalanche loop with its two schedulers, and the waking of candidates.

All functions are numba kernels on arrays and scalars. They report trouble by
returning a status code (``state.OK`` or one of the ``state.ERR_*``); none
raises, prints or does IO.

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

With ``tracing``, every move, exit and re-deposit (the deleted foot's too)
is appended to the trace buffers as (time step index within the avalanche:
0 for the arch break, 1, 2, ... for the time steps; grain; kind
``TR_MOVE``/``TR_LEAVE``/``TR_REDEPOSIT``; x, y): the new centre of a move or
re-deposit, the last centre in the bin of an exit (NaN for a re-deposited
grain that fell straight through the hole again). A full buffer stops the
avalanche with ``ERR_TRACE_FULL``, leaving the arrays mid-avalanche: the
caller restores them and reruns it with a larger buffer. Without tracing the
kernel does exactly what it does untraced.

The *sweep* scheduler visits every grain in every step (candidates = all);
the *active* scheduler visits only woken grains. A stationary grain stays so
until a grain within ``wake_radius`` of it moves, so both produce the same
trajectory from the same keys.
"""
import numpy as np

from . import geometry as geo
from ._jit import jit, jit_alloc
from .deposit import redeposit
from .displacements import accumulate_displacements
from .feet import find_feet
from .grid import NBUF, grid_insert, grid_remove, stencil_reach
from .kparams import DELTA, EPS, ETA, LX, MAX_STEPS, N, RAD, REACH
from .queue import bq_pop, bq_push, bq_shift, less
from .rng import STREAM_FOOT, STREAM_ORDER, mix, stream_base, uniform
from .layout import (C_AVALANCHES, C_MOVES, C_NEXT, C_OUTFLOW, C_STEP, C_VISITS, ERR_NO_FOOT,
                    ERR_TRACE_FULL, M_DISP, M_MOVED_SINCE, NREC, OK, R_FOOT, R_MOVED, R_MOVES,
                    R_DURATION, R_RHO, R_TRUNC, TR_GRAIN, TR_KIND, TR_LEAVE, TR_MOVE, TR_REDEPOSIT,
                    TR_STEP, W_INNEXT, W_INQ, W_LEFT, W_MOVED, W_NEXT, W_QNEXT, W_STAMP)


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
    reach never change a move (see params.reach_of), so a wider buffer
    leaves every result unchanged. Where the stencil cannot cover that
    radius: the reach, not fused."""
    reach_g = max(fp[REACH], (wake_radius(fp) + fp[DELTA]) * (1.0 + 1e-9))
    if reach_g <= stencil_reach(fp, ip):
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
        if less(cur_key, mover, kj, j):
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
def _trace(step, g, kind, x, y, trace, txy, tn):
    """Append (step, g, kind, x, y) to the trace; False when the buffer is full."""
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
def _leave_and_redeposit(g, av, seed, pos, cells, gcell, coltop, fp, ip, counters, work, rec,
                         moved_since, mflags, bj, bdx, by, tracing, tstep, trace, txy, tn):
    """Grain g leaves (already out of the grid): count it, deposit it again; with
    ``tracing``, trace the exit (and each fall straight through) and the re-deposit
    as of time step index ``tstep``."""
    rec[R_RHO] += 1
    counters[C_OUTFLOW] += 1
    work[W_LEFT, g] = av
    if mflags[M_MOVED_SINCE]:
        moved_since[g] = 1
    if tracing and not _trace(tstep, g, TR_LEAVE, pos[g, 0], pos[g, 1], trace, txy, tn):
        return ERR_TRACE_FULL
    st, extra = redeposit(g, seed, pos, cells, gcell, coltop, fp, ip, counters, bj, bdx, by)
    rec[R_RHO] += extra
    if tracing and st == OK:
        for _ in range(extra):
            if not _trace(tstep, g, TR_LEAVE, np.nan, np.nan, trace, txy, tn):
                return ERR_TRACE_FULL
        if not _trace(tstep, g, TR_REDEPOSIT, pos[g, 0], pos[g, 1], trace, txy, tn):
            return ERR_TRACE_FULL
    return st


@jit_alloc
def run_avalanche(pos, cells, gcell, coltop, fp, ip, seed, counters, work, qkey, bq, bits, orig,
                  moved_since, mflags, hist, hzero, rec, break_arch, all_candidates, active,
                  tracing, trace, txy, tn):
    """One avalanche, from the arch break (or the hole opening) to rest.

    Fills rec (rho, duration, moves, moved_grains, foot, truncated) and
    returns a status code. ``all_candidates`` makes every grain a candidate of
    the first step (the opening of the hole). ``active`` picks the scheduler.
    With ``tracing``, the trace (module docstring) fills ``trace`` (int64,
    (capacity, NTRACE)) and ``txy`` (float64, (capacity, 2)) from row 0, and
    ``tn[0]`` counts its rows.
    """
    n = ip[N]
    av = counters[C_AVALANCHES]
    counters[C_AVALANCHES] += 1
    for q in range(NREC):
        rec[q] = 0
    rec[R_FOOT] = -1
    if tracing:
        tn[0] = 0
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
                                  work, rec, moved_since, mflags, bj, bdx, by, tracing, 0, trace,
                                  txy, tn)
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
                                           counters, work, rec, moved_since, mflags, bj, bdx, by,
                                           tracing, steps, trace, txy, tn)
                if st2 != OK:
                    return st2
                if active:
                    _wake(pos[g, 0], pos[g, 1], g, True, base, kg, bq, bits, shift, cells, fp, ip,
                          work, qkey, counters, bj, bdx, by)
            else:
                st2 = grid_insert(g, nx, ny, pos, cells, gcell, coltop, fp, ip)
                if st2 != OK:
                    return st2
                if tracing and not _trace(steps, g, TR_MOVE, nx, ny, trace, txy, tn):
                    return ERR_TRACE_FULL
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
        accumulate_displacements(av, pos, orig, work, rec, hist, hzero, fp, ip)
    return OK
