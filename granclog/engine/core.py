"""The engine: the model of docs/model.md behind a small Python API.

``Engine`` holds the arrays of one bin and calls the numba kernels of the
``granclog.engine`` modules; it does no IO and prints nothing. Its whole future is
determined by ``state_dict()`` (positions, counters, candidates, histograms),
since every random number is a function of (seed, stream, counters). Its
read-only views are in :mod:`.views`, its state in :mod:`.state`, the trace of
an avalanche in :mod:`.trace`.
"""
from __future__ import annotations

import warnings

import numpy as np

from . import avalanche, deposit, displacements, grid, layout, queue
from . import kparams as kp
from ..errors import EngineError, ParamError
from ..records import RECORD_FIELDS, AvalancheRecord
from .arch import arch_stats
from .configuration import surface_profile
from .contacts import contact_angle_counts
from .params import EngineParams, MeasureSpec
from .state import EngineState
from .tally import new_tally, truncation_text
from .trace import NO_TRACE, Trace
from .views import EngineViews

__all__ = ["RECORD_FIELDS", "AvalancheRecord", "Engine", "Trace"]


class Engine(EngineViews, EngineState):
    """One bin of grains and its dynamics.

    Call order: ``deposit(n)`` until ``n_deposited == N``, ``open_hole()``,
    then ``avalanche()`` as often as wanted; ``begin_measurement()`` zeroes
    the measured histograms and the moved-since flags.

    Parameters
    ----------
    params : EngineParams
        The scene; validated here.
    seed : int
        Root of every random number, in ``[0, 2**63)``.
    measure : MeasureSpec, optional
        What to measure (default ``MeasureSpec()``); validated here.

    Attributes
    ----------
    params : EngineParams
    measure : MeasureSpec
    seed : int
    n_deposited : int
        Grains deposited so far (``params.N`` once the fill is complete).
    opened : bool
        The hole is open.
    measuring : bool
        :meth:`begin_measurement` was called.
    measured : int
        Avalanches since :meth:`begin_measurement`.
    angles_samples : int
        Contact-angle samples in the steady-state sum since
        :meth:`begin_measurement`.
    last_arch : (int, float) or None
        With ``measure.arches``: the size and span of the arch that the last
        measured avalanche broke (:func:`granclog.engine.arch.arch_stats`
        of the pile before it); None before the first measured avalanche
        (of this object: also after :meth:`from_state`) and without arches.

    Raises
    ------
    ParamError
        Bad parameters (:meth:`EngineParams.validate`), measurement options
        (:meth:`MeasureSpec.validate`) or ``seed``.

    Notes
    -----
    The engine does no IO and prints nothing. Its whole future is determined
    by :meth:`state_dict`, since every random number is a function of (seed,
    stream, counters): :meth:`from_state` continues bit for bit. Where the
    kernel's work goes (visits by outcome, moves by length) is counted by
    :meth:`tally`, which is no part of that state.
    """

    def __init__(self, params: EngineParams, seed: int, measure: MeasureSpec | None = None):
        self.params = params.validate()
        self.measure = (measure or MeasureSpec()).validate()
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or not 0 <= seed < 2**63:
            raise ParamError("seed", f"must be an integer in [0, 2^63), got {seed!r}")
        self.seed = int(seed)
        p = params
        self.fp, self.ip = kp.pack(p.Lx, p.Ly, p.N, p.radius, 0.0, p.edge, p.delta, p.epsilon,
                                   p.max_steps, eta=p.eta)
        n = p.N
        ncx, ncy = int(self.ip[kp.NCX]), int(self.ip[kp.NCY])
        self._pos = np.zeros((n, 2))
        self._cells = grid.new_grid(ncx, ncy)
        self._gcell = np.full(n, -1, dtype=np.int64)
        self._coltop = np.full(ncx, -1, dtype=np.int64)
        self._counters = np.zeros(layout.NCOUNTERS, dtype=np.int64)
        self._work = np.zeros((layout.NWORK, n), dtype=np.int64)
        self._work[layout.W_STAMP] = -1
        self._work[layout.W_LEFT] = -1
        self._qkey = np.zeros(n, dtype=np.uint64)
        self._bq = queue.new_bucket_queue(n)
        self._bqbits = queue.new_bucket_bits(self._bq.size)
        self._orig = np.zeros((n, 2))
        self._moved_since = np.zeros(n, dtype=np.uint8)
        self._mflags = np.zeros(layout.NMFLAGS, dtype=np.int64)
        self._hist = np.zeros((3, displacements.DISP_NB), dtype=np.int64)
        self._hzero = np.zeros(3, dtype=np.int64)
        self._rec = np.zeros(layout.NREC, dtype=np.int64)
        nang = int(round(360.0 / self.measure.angle_bin_deg))
        self._angles = np.zeros(nang, dtype=np.int64)
        self._tally, self._tallyx = new_tally()
        # the kernels' tuples of these arrays (engine.avalanche), which are only written in place
        self._grid = (self._pos, self._cells, self._gcell, self._coltop)
        self._queue = (self._counters, self._work, self._qkey, self._bq, self._bqbits)
        self._meas = (self._orig, self._moved_since, self._mflags, self._hist, self._hzero,
                      self._rec, self._tally, self._tallyx)
        self.last_arch = None
        self.n_deposited = 0
        self.opened = False
        self.measuring = False
        self.measured = 0          # avalanches since begin_measurement
        self.angles_samples = 0

    # ------------------------------------------------------------ stages
    def deposit(self, n: int) -> int:
        """BDRM-deposit up to ``n`` more grains into the closed bin.

        Parameters
        ----------
        n : int
            Grains to add; fewer are added when ``N`` would be exceeded.

        Returns
        -------
        int
            How many grains were added.

        Raises
        ------
        EngineError
            The hole is already open, or the kernel failed (e.g. the pile
            grows past ``Ly``, a deposited grain found no resting place).
        """
        if self.opened:
            raise EngineError("the hole is open: the initial filling is over")
        hi = min(self.params.N, self.n_deposited + int(n))
        st, done = deposit.deposit_many(self.n_deposited, hi, np.uint64(self.seed), self._pos,
                                    self._cells, self._gcell, self._coltop, self.fp, self.ip,
                                    self._counters)
        added = done - self.n_deposited
        self.n_deposited = int(done)
        self._check(st)
        return added

    def open_hole(self) -> AvalancheRecord:
        """Open the hole and let the grains without floor flow until the first clog.

        Every grain is a candidate of the first time step; no foot is deleted.

        Returns
        -------
        AvalancheRecord
            The opening flow (``foot = -1``).

        Raises
        ------
        EngineError
            Not all ``N`` grains are deposited, the hole is already open, or
            the kernel failed.

        Warns
        -----
        RuntimeWarning
            The flow was cut at ``max_steps`` (``truncated = 1``); the message
            says why, as for :meth:`avalanche`.
        """
        if self.n_deposited < self.params.N:
            raise EngineError(f"only {self.n_deposited} of {self.params.N} grains deposited")
        if self.opened:
            raise EngineError("the hole is already open")
        self.opened = True
        self.fp[kp.HOLE_R] = self.params.R
        return self._run(break_arch=False, all_candidates=True)

    def avalanche(self, trace: Trace | None = None) -> AvalancheRecord:
        """Break the arch over the hole and run the avalanche to the next clog.

        One foot of the arch (``feet.find_feet``; left or right at random
        when both exist) is deleted and re-deposited, then the grains move
        until none does (or ``max_steps`` time steps ran).

        Parameters
        ----------
        trace : Trace, optional
            Filled with every move, exit and re-deposit of the avalanche (its
            earlier content is replaced).  Tracing changes nothing else.

        Returns
        -------
        AvalancheRecord

        Raises
        ------
        EngineError
            The hole is not open, or the kernel failed (e.g. no grain rests
            beside the hole on either side, the pile grows past ``Ly``).

        Warns
        -----
        RuntimeWarning
            The avalanche was cut at ``max_steps`` (``truncated = 1``). The
            message says why: the moves of its last time step, the longest
            fall or roll among them, and how many grains left during the
            avalanche (its ``rho``).

        Notes
        -----
        While measuring, the arch is recorded before the break in
        :attr:`last_arch` (with ``measure.arches``), ``measured`` is incremented and, with
        ``measure.contact_angles``, every ``contact_angles_every``-th
        measured avalanche adds :meth:`contact_angle_counts` to the
        steady-state sum.
        """
        if not self.opened:
            raise EngineError("open the hole first")
        if self.measuring and self.measure.arches:
            self._record_arch()
        rec = self._run(break_arch=True, all_candidates=False, trace=trace)
        if self.measuring:
            self.measured += 1
            m = self.measure
            if m.contact_angles and self.measured % m.contact_angles_every == 0:
                self._angles += self.contact_angle_counts()
                self.angles_samples += 1
        return rec

    def _record_arch(self):
        p = self.params
        size, span = arch_stats(self.positions, p.Lx, p.radius, p.R, p.epsilon, p.edge)
        self.last_arch = (int(size), float(span))

    def begin_measurement(self):
        """Start (or restart) the measurement.

        Zeroes the moved-since flags, the displacement histograms and their
        zero counts, the steady-state contact-angle sum, :attr:`last_arch` and
        the ``measured`` and ``angles_samples`` counts; from now on the
        moved-since flags are kept and, with ``measure.displacements``, the
        displacements are accumulated.
        """
        self.measuring = True
        self.measured = 0
        self.angles_samples = 0
        self._moved_since[:] = 0
        self._hist[:] = 0
        self._hzero[:] = 0
        self._angles[:] = 0
        self.last_arch = None
        self._measure_flags()

    def _measure_flags(self):
        """Tell the kernel to keep the moved-since flags and, with
        ``measure.displacements``, the displacement histograms."""
        self._mflags[layout.M_MOVED_SINCE] = 1
        self._mflags[layout.M_DISP] = int(self.measure.displacements)

    def _kernel_arrays(self) -> tuple:
        """Every array the avalanche kernel writes."""
        return self._grid + self._queue + self._meas

    def _run(self, break_arch, all_candidates, trace: Trace | None = None) -> AvalancheRecord:
        saved = None if trace is None else [a.copy() for a in self._kernel_arrays()]
        if trace is not None:
            trace.reruns = 0
        while True:
            tbuf = NO_TRACE if trace is None else trace._buffers()
            st = avalanche.run_avalanche(self._grid, self.fp, self.ip, np.uint64(self.seed),
                                         self._queue, self._meas, tbuf, break_arch,
                                         all_candidates, self.params.schedule == "active")
            if st != layout.ERR_TRACE_FULL:
                break
            for a, copy in zip(self._kernel_arrays(), saved):   # rerun from the state before it
                a[...] = copy
            trace._alloc(2 * trace.capacity)
            trace.reruns += 1
        self._check(st)
        rec = AvalancheRecord(*(int(v) for v in self._rec[:len(RECORD_FIELDS)]))
        if rec.truncated:
            warnings.warn(f"avalanche {int(self._counters[layout.C_AVALANCHES]) - 1} cut at "
                          f"max_steps = {self.params.max_steps}: "
                          + truncation_text(rec.moves, rec.rho, self._tally, self._tallyx),
                          RuntimeWarning, stacklevel=3)
        return rec

    def _check(self, st):
        if st != layout.OK:
            raise EngineError(layout.ERROR_TEXT.get(int(st), f"kernel status {st}"))

    # ------------------------------------------------------------ measurements of the pile
    def contact_angle_counts(self) -> np.ndarray:
        """Histogram of the contact angles of the current pile.

        Returns
        -------
        ndarray of int64
            ``360 / angle_bin_deg`` bins; bin b is centred on
            ``b * angle_bin_deg``. Every grain-grain contact (centre distance
            <= ``2r + epsilon``) counts both directions, phi and phi + 180.
        """
        return contact_angle_counts(self.positions, self._cells, self.fp, self.ip,
                                    float(self.measure.angle_bin_deg))

    def surface_profile(self, nbins=None):
        """The surface h(x) of the pile: the top of the highest grain over each column.

        Parameters
        ----------
        nbins : int, optional
            Number of columns across ``Lx``; default columns one grain
            diameter wide.

        Returns
        -------
        x_centres, h : ndarray
            Column centres and heights (0 where a column holds no grain).
        """
        return surface_profile(self.positions, self.params.Lx, self.params.radius, nbins)
