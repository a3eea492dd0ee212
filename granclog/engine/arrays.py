"""The arrays of one engine: every array the kernels read and write, in one object.

:class:`EngineArrays` owns them and builds, once, the tuples in which the
avalanche kernel takes them (``grid``, ``queue``, ``meas``: the names
``engine.avalanche`` unpacks). The engine (:mod:`.core`), its views
(:mod:`.views`) and its state (:mod:`.state`) are written against it. No field
is ever rebound: the arrays are written in place only, so the tuples stay
valid.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import displacements, grid, layout, queue
from .tally import new_tally


@dataclass(frozen=True, eq=False)
class EngineArrays:
    """Every array of one engine (frozen: fields are not rebound, arrays change in place).

    Attributes
    ----------
    pos, cells, gcell, coltop : ndarray
        The grain centres ``(N + F, 2)`` (the F fixed grains after the N mobile
        ones), the cell grid (``grid.new_grid``), each
        grain's cell and each column's top row.
    counters, work, qkey, bq, bqbits : ndarray
        The global counters (``layout.C_*``), the work rows (``layout.W_*``),
        the queue keys and the bucket queue (``engine.queue``).
    orig, moved_since, mflags, hist, hzero, rec, tally, tallyx : ndarray
        The positions before the avalanche, the moved-since flags, the
        measurement flags (``layout.M_*``), the displacement histograms and
        their zero counts, the avalanche record (``layout.R_*``) and the work
        tally (``engine.tally``).
    angles : ndarray
        The steady-state contact-angle sum (no kernel writes it).
    grid, queue, meas : tuple
        The kernel's tuples of the arrays above, built once.
    """

    pos: np.ndarray
    cells: np.ndarray
    gcell: np.ndarray
    coltop: np.ndarray
    counters: np.ndarray
    work: np.ndarray
    qkey: np.ndarray
    bq: np.ndarray
    bqbits: np.ndarray
    orig: np.ndarray
    moved_since: np.ndarray
    mflags: np.ndarray
    hist: np.ndarray
    hzero: np.ndarray
    rec: np.ndarray
    tally: np.ndarray
    tallyx: np.ndarray
    angles: np.ndarray
    grid: tuple = field(init=False, repr=False)
    queue: tuple = field(init=False, repr=False)
    meas: tuple = field(init=False, repr=False)

    def __post_init__(self):
        set_ = object.__setattr__     # the tuples are derived once, here
        set_(self, "grid", (self.pos, self.cells, self.gcell, self.coltop))
        set_(self, "queue", (self.counters, self.work, self.qkey, self.bq, self.bqbits))
        set_(self, "meas", (self.orig, self.moved_since, self.mflags, self.hist, self.hzero,
                            self.rec, self.tally, self.tallyx))

    @classmethod
    def new(cls, n: int, ncx: int, ncy: int, n_angles: int, n_fixed: int = 0) -> "EngineArrays":
        """The arrays of an empty bin of ``n`` grains on a grid of ``ncx`` x ``ncy``
        cells, with ``n_angles`` contact-angle bins, and room for ``n_fixed`` fixed
        grains after the mobile ones (indices ``n`` .. ``n + n_fixed - 1`` of
        ``pos``, ``gcell`` and ``work``).

        A fixed grain is marked queued in this step and candidate of the next
        (``W_INQ = W_INNEXT = 1``) for good, without being in either list, so
        the waking of ``engine.avalanche`` passes it over: it is never visited,
        and the kernels' loops over the ``n`` mobile grains never reach it.
        """
        m = n + n_fixed
        work = np.zeros((layout.NWORK, m), dtype=np.int64)
        work[layout.W_STAMP] = -1
        work[layout.W_LEFT] = -1
        work[layout.W_INQ, n:] = 1
        work[layout.W_INNEXT, n:] = 1
        bq = queue.new_bucket_queue(n)
        tally, tallyx = new_tally()
        return cls(pos=np.zeros((m, 2)), cells=grid.new_grid(ncx, ncy),
                   gcell=np.full(m, -1, dtype=np.int64), coltop=np.full(ncx, -1, dtype=np.int64),
                   counters=np.zeros(layout.NCOUNTERS, dtype=np.int64), work=work,
                   qkey=np.zeros(n, dtype=np.uint64), bq=bq, bqbits=queue.new_bucket_bits(bq.size),
                   orig=np.zeros((n, 2)), moved_since=np.zeros(n, dtype=np.uint8),
                   mflags=np.zeros(layout.NMFLAGS, dtype=np.int64),
                   hist=np.zeros((3, displacements.DISP_NB), dtype=np.int64),
                   hzero=np.zeros(3, dtype=np.int64), rec=np.zeros(layout.NREC, dtype=np.int64),
                   tally=tally, tallyx=tallyx, angles=np.zeros(n_angles, dtype=np.int64))

    def kernel_arrays(self) -> tuple:
        """Every array the avalanche kernel writes."""
        return self.grid + self.queue + self.meas
