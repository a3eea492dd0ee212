"""The engine: the model of docs/model.md behind a small Python API.

``Engine`` holds the arrays of one bin and calls the numba kernels of the
``granclog.engine`` modules; it does no IO and prints nothing. Its whole future is
determined by ``state_dict()`` (positions, counters, candidates, histograms),
since every random number is a function of (seed, stream, counters).
"""
from __future__ import annotations

import warnings

import numpy as np

from . import avalanche, deposit, displacements, feet, grid, layout, queue
from . import kparams as kp
from ..errors import EngineError, ParamError
from ..records import RECORD_FIELDS, AvalancheRecord
from .params import EngineParams, MeasureSpec


class Trace:
    """The moves of one avalanche, in the order the kernel made them.

    Pass one to :meth:`Engine.avalanche`, which fills it: entry ``k`` is
    ``(step[k], grain[k], kind[k], xy[k])``, where ``step`` is the time step
    index within the avalanche (0: the arch break, when the foot is deleted and
    re-deposited; 1, 2, ...: the time steps), ``kind`` one of :attr:`MOVE`
    (``xy`` the new centre), :attr:`LEAVE` (the grain left the bin: ``xy`` its
    last centre in it, NaN when it fell straight through the hole while being
    re-deposited) or :attr:`REDEPOSIT` (``xy`` where it came to rest; it
    follows the grain's exits at once).  The grain's state after the
    avalanche is therefore its last MOVE or REDEPOSIT.

    Parameters
    ----------
    capacity : int, optional
        Entries of the first buffer (default 4096).  A buffer that fills
        up is replaced by one twice as large and the avalanche is rerun from
        the engine's state before it (the same avalanche: the model is
        deterministic); :attr:`reruns` counts how often that happened.

    Attributes
    ----------
    MOVE, LEAVE, REDEPOSIT : int
        The kinds of entry.
    capacity : int
        Entries the buffer holds.
    reruns : int
        Reruns of the last traced avalanche on a full buffer.

    Raises
    ------
    ValueError
        ``capacity < 1``.
    """

    MOVE, LEAVE, REDEPOSIT = layout.TR_MOVE, layout.TR_LEAVE, layout.TR_REDEPOSIT

    def __init__(self, capacity: int = 4096):
        if int(capacity) < 1:
            raise ValueError(f"a trace needs a capacity of at least 1, got {capacity}")
        self.reruns = 0
        self._alloc(int(capacity))

    def _alloc(self, capacity: int) -> None:
        self._int = np.zeros((capacity, layout.NTRACE), dtype=np.int64)
        self._xy = np.zeros((capacity, 2))
        self._n = np.zeros(1, dtype=np.int64)

    @property
    def capacity(self) -> int:
        """Entries the buffer holds."""
        return len(self._int)

    def __len__(self) -> int:
        return int(self._n[0])

    @property
    def step(self) -> np.ndarray:
        """``(n,)`` int64: the time step index within the avalanche of each entry."""
        return self._int[:len(self), layout.TR_STEP]

    @property
    def grain(self) -> np.ndarray:
        """``(n,)`` int64: the grain of each entry."""
        return self._int[:len(self), layout.TR_GRAIN]

    @property
    def kind(self) -> np.ndarray:
        """``(n,)`` int64: :attr:`MOVE`, :attr:`LEAVE` or :attr:`REDEPOSIT`."""
        return self._int[:len(self), layout.TR_KIND]

    @property
    def xy(self) -> np.ndarray:
        """``(n, 2)`` float64: the centre of each entry (see the class docstring)."""
        return self._xy[:len(self)]


#: the trace buffers of an untraced avalanche
_NO_TRACE = (np.zeros((0, layout.NTRACE), dtype=np.int64), np.zeros((0, 2)), np.zeros(1, dtype=np.int64))


class Engine:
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
        measured avalanche broke (:func:`granclog.measure.arch.arch_stats`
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
    stream, counters): :meth:`from_state` continues bit for bit.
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
            The flow was cut at ``max_steps`` (``truncated = 1``).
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
            The avalanche was cut at ``max_steps`` (``truncated = 1``).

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
        from ..measure.arch import arch_stats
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
        self._mflags[layout.M_MOVED_SINCE] = 1
        self._mflags[layout.M_DISP] = int(self.measure.displacements)

    def _kernel_arrays(self) -> tuple:
        """Every array the avalanche kernel writes."""
        return (self._pos, self._cells, self._gcell, self._coltop, self._counters, self._work,
                self._qkey, self._bq, self._bqbits, self._orig, self._moved_since, self._hist,
                self._hzero, self._rec)

    def _run(self, break_arch, all_candidates, trace: Trace | None = None) -> AvalancheRecord:
        saved = None if trace is None else [a.copy() for a in self._kernel_arrays()]
        if trace is not None:
            trace.reruns = 0
        while True:
            buffers = _NO_TRACE if trace is None else (trace._int, trace._xy, trace._n)
            st = avalanche.run_avalanche(self._pos, self._cells, self._gcell, self._coltop, self.fp,
                                         self.ip, np.uint64(self.seed), self._counters, self._work,
                                         self._qkey, self._bq, self._bqbits, self._orig,
                                         self._moved_since, self._mflags, self._hist, self._hzero,
                                         self._rec, break_arch, all_candidates,
                                         self.params.schedule == "active", trace is not None,
                                         *buffers)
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
                          f"max_steps = {self.params.max_steps}", RuntimeWarning, stacklevel=3)
        return rec

    def _check(self, st):
        if st != layout.OK:
            raise EngineError(layout.ERROR_TEXT.get(int(st), f"kernel status {st}"))

    # ------------------------------------------------------------ views
    @property
    def positions(self) -> np.ndarray:
        """Centres of the deposited grains, ``(n_deposited, 2)`` float64.

        A view of the engine's own array (copy it to keep it); x in
        ``[0, Lx)``, y > 0.
        """
        return self._pos[:self.n_deposited]

    @property
    def moved_since(self) -> np.ndarray:
        """``(N,)`` bool (a copy): the grains that moved, left or were deleted
        since :meth:`begin_measurement` (all False before it)."""
        return self._moved_since.astype(bool)

    @property
    def counters(self) -> dict:
        """The engine's global counters, as a new dict of ints.

        Returns
        -------
        dict
            ``step`` (time steps run, over all avalanches), ``deposits``
            (BDRM deposits, re-deposits included), ``avalanches`` (the
            opening flow included), ``outflow`` (grains that left, in all),
            ``visits`` (grain updates evaluated) and ``moves`` (moves made).
        """
        c = self._counters
        return {"step": int(c[layout.C_STEP]), "deposits": int(c[layout.C_DEPOSITS]),
                "avalanches": int(c[layout.C_AVALANCHES]), "outflow": int(c[layout.C_OUTFLOW]),
                "visits": int(c[layout.C_VISITS]), "moves": int(c[layout.C_MOVES])}

    def histograms(self) -> dict:
        """The measurement histograms accumulated since :meth:`begin_measurement`.

        Returns
        -------
        dict of str to ndarray
            Copies: ``disp_edges`` (float64, the log-spaced bin edges from
            1e-15 to 1e3, 10 per decade); ``disp_s``, ``disp_x``, ``disp_y``
            (int64 counts of ``|Delta s|``, ``|Delta x|``, ``|Delta y|`` of
            the grains that moved and stayed in the bin, one entry per grain
            and avalanche, out-of-range values in the end bins); ``disp_zero``
            (int64 (3,), the zero displacements of each kind, grains that did
            not move included); ``angles`` (int64, the summed steady-state
            contact-angle counts) and ``angles_samples`` (int64, how many
            samples that sum holds).
        """
        return {"disp_edges": displacements.disp_edges(), "disp_s": self._hist[0].copy(),
                "disp_x": self._hist[1].copy(), "disp_y": self._hist[2].copy(),
                "disp_zero": self._hzero.copy(), "angles": self._angles.copy(),
                "angles_samples": np.int64(self.angles_samples)}

    def contact_angle_counts(self) -> np.ndarray:
        """Histogram of the contact angles of the current pile.

        Returns
        -------
        ndarray of int64
            ``360 / angle_bin_deg`` bins; bin b is centred on
            ``b * angle_bin_deg``. Every grain-grain contact (centre distance
            <= ``2r + epsilon``) counts both directions, phi and phi + 180.
        """
        from ..measure.kernels import contact_angle_counts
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
        from ..measure.configuration import surface_profile
        return surface_profile(self.positions, self.params.Lx, self.params.radius, nbins)

    def feet(self):
        """The feet of the current arch, as ``feet.find_feet`` finds them.

        Returns
        -------
        (int, int)
            Indices of the left and right foot, -1 where a side has none.
        """
        return tuple(int(v) for v in feet.find_feet(self._pos, self._cells, self.fp, self.ip))

    def violation(self, brute_force: bool = False) -> str | None:
        """The first broken invariant of the resting pile (:mod:`granclog.engine.invariants`).

        Parameters
        ----------
        brute_force : bool
            When the grid check passes, also run the all-pairs check
            (:func:`granclog.engine.invariants.brute_force`).

        Returns
        -------
        str or None
            A sentence naming the avalanche, the grain and its position and
            what is wrong; None when every invariant holds.
        """
        from . import invariants as inv

        p = self.params
        bj = np.empty(grid.NBUF, dtype=np.int64)
        st, i = inv.check_grains(self._pos, self._cells, self.fp, self.ip, bj, np.empty(bj.size),
                                 np.empty(bj.size))
        if st == inv.OK and brute_force:
            st, i = inv.brute_force(self.positions, p.Lx, p.radius, float(self.fp[kp.HOLE_R]), p.edge,
                                    p.epsilon, float(self.fp[kp.ETA]))
        if st == inv.OK:
            return None
        x, y = (float(v) for v in self._pos[i])
        return (f"after avalanche {int(self._counters[layout.C_AVALANCHES]) - 1}: grain {i} at "
                f"({x!r}, {y!r}) {inv.TEXT[st]}")

    def grid_info(self) -> dict:
        """The engine's cell grid and tolerances.

        Returns
        -------
        dict
            ``ncx``, ``ncy`` (cell columns and rows), ``cell`` (cell side),
            ``stencil`` (stencil half-width k), ``reach`` and ``eta`` (the
            shortest move made).
        """
        return {"ncx": int(self.ip[kp.NCX]), "ncy": int(self.ip[kp.NCY]),
                "cell": float(self.fp[kp.CELL]), "stencil": int(self.ip[kp.K]),
                "reach": float(self.fp[kp.REACH]), "eta": float(self.fp[kp.ETA])}

    # ------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything needed to resume this engine bit for bit.

        Returns
        -------
        dict of str to ndarray
            Copies: ``positions`` (all N), ``counters``, ``candidates`` (the
            grains of the next step), ``moved_since``, ``disp_hist``,
            ``disp_zero``, ``angles`` and ``scalars`` (n_deposited, opened,
            measuring, measured, angles_samples). Pass it to :meth:`from_state` with the same
            parameters, seed and measurement options.
        """
        c = int(self._counters[layout.C_NEXT])
        return {
            "positions": self._pos.copy(),
            "counters": self._counters.copy(),
            "candidates": self._work[layout.W_NEXT, :c].copy(),
            "moved_since": self._moved_since.copy(),
            "disp_hist": self._hist.copy(),
            "disp_zero": self._hzero.copy(),
            "angles": self._angles.copy(),
            "scalars": np.array([self.n_deposited, int(self.opened), int(self.measuring),
                                 self.measured, self.angles_samples], dtype=np.int64),
        }

    @classmethod
    def from_state(cls, params: EngineParams, seed: int, measure: MeasureSpec | None,
                   state: dict) -> "Engine":
        """An engine that continues exactly where the one of ``state`` stood.

        Parameters
        ----------
        params : EngineParams
            The parameters of the saved engine.
        seed : int
            Its seed.
        measure : MeasureSpec or None
            Its measurement options (None: the default).
        state : dict
            :meth:`state_dict` of that engine (other keys, such as the
            ``arch_size`` and ``arch_span`` of older states, are ignored).

        Returns
        -------
        Engine

        Raises
        ------
        ParamError
            Bad ``params``, ``measure`` or ``seed``, as for :class:`Engine`.
        EngineError
            ``state`` holds another number of grains than ``params.N``, or
            its positions cannot be put into the cell grid (two centres in
            one cell).
        KeyError, ValueError, IndexError
            A missing key, or arrays of the wrong shape or content.
        """
        eng = cls(params, seed, measure)
        sc = np.asarray(state["scalars"])
        eng.n_deposited, opened, measuring, eng.measured, eng.angles_samples = (int(v) for v in sc)
        eng.opened, eng.measuring = bool(opened), bool(measuring)
        pos = np.asarray(state["positions"], dtype=np.float64)
        if pos.shape != eng._pos.shape:
            raise EngineError(f"state holds {pos.shape[0]} grains, the parameters say {params.N}")
        eng._pos[:] = pos
        eng._counters[:] = state["counters"]
        cand = np.asarray(state["candidates"], dtype=np.int64)
        eng._work[layout.W_NEXT, :cand.size] = cand
        eng._work[layout.W_INNEXT, cand] = 1
        eng._counters[layout.C_NEXT] = cand.size
        eng._moved_since[:] = state["moved_since"]
        eng._hist[:] = state["disp_hist"]
        eng._hzero[:] = state["disp_zero"]
        eng._angles[:] = state["angles"]
        if eng.opened:
            eng.fp[kp.HOLE_R] = params.R
        if eng.measuring:
            eng._mflags[layout.M_MOVED_SINCE] = 1
            eng._mflags[layout.M_DISP] = int(eng.measure.displacements)
        eng._check(grid.grid_build(eng._pos, eng.n_deposited, eng._cells, eng._gcell, eng._coltop,
                                  eng.fp, eng.ip))
        return eng

    def left_grains(self) -> np.ndarray:
        """The grains that left in the last avalanche (or the opening flow) and were re-deposited.

        Returns
        -------
        ndarray of int64
            Their indices, sorted, each once (a grain keeps its index when it
            is re-deposited; the deleted foot is one of them).  Empty before
            this object ran an avalanche (also after :meth:`from_state`).

        Notes
        -----
        Read from the kernel's work rows, no kernel call: a grain ``g`` among
        the avalanche's touched grains ``W_MOVED[:rec[R_MOVED]]`` left in it
        when ``W_LEFT[g]`` holds the avalanche's index.
        """
        av = int(self._counters[layout.C_AVALANCHES]) - 1
        touched = self._work[layout.W_MOVED, :int(self._rec[layout.R_MOVED])]
        return np.sort(touched[self._work[layout.W_LEFT, touched] == av])
