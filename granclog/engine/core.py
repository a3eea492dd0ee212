"""The engine: the model of docs/model.md behind a small Python API.

``Engine`` holds the arrays of one bin and calls the numba kernels of the
``granclog.engine`` modules; it does no IO and prints nothing. Its whole future is
determined by ``state_dict()`` (positions, counters, candidates, histograms),
since every random number is a function of (seed, stream, counters). Its
arrays are one :class:`~.arrays.EngineArrays` (``Engine.arrays``), against which
its read-only views (:mod:`.views`) and its state (:mod:`.state`) are written; the
trace of an avalanche is in :mod:`.trace`.
"""
from __future__ import annotations

import warnings

import numpy as np

from . import avalanche, deposit, grid, layout
from . import kparams as kp
from . import state as engine_state
from . import views
from ..errors import EngineError, ParamError
from ..records import RECORD_FIELDS, AvalancheRecord
from .arch import arch_stats
from .configuration import surface_profile
from .contacts import contact_angle_counts
from .arrays import EngineArrays
from .params import EngineParams, MeasureSpec
from .tally import truncation_text
from .trace import NO_TRACE, Trace

__all__ = ["RECORD_FIELDS", "AvalancheRecord", "Engine", "Trace"]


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
    arrays : EngineArrays
        Every array of the bin and its dynamics, written in place only.
    fp, ip : ndarray
        The packed parameters the kernels read (``kparams.pack``).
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
        fixed = p.fixed_grains()
        self.fp, self.ip = kp.pack(p.Lx, p.Ly, p.N, p.radius, 0.0, p.edge, p.delta, p.epsilon,
                                   p.max_steps, eta=p.eta, n_fixed=len(fixed), walls=p.walls)
        nang = int(round(360.0 / self.measure.angle_bin_deg))
        self.arrays = EngineArrays.new(p.N, int(self.ip[kp.NCX]), int(self.ip[kp.NCY]), nang,
                                       n_fixed=len(fixed))
        self._fixed = fixed            # what the fixed grains must stay (the invariants compare)
        self._fixed.setflags(write=False)
        if len(fixed):
            a = self.arrays
            a.pos[p.N:] = fixed
            self._check(grid.grid_build(a.pos, 0, a.cells, a.gcell, a.coltop, self.fp, self.ip))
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
        a = self.arrays
        st, done = deposit.deposit_many(self.n_deposited, hi, np.uint64(self.seed), a.pos, a.cells,
                                        a.gcell, a.coltop, self.fp, self.ip, a.counters)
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
                self.arrays.angles[:] += self.contact_angle_counts()
                self.angles_samples += 1
        return rec

    def _record_arch(self):
        p = self.params
        size, span = arch_stats(self.positions, p.Lx, p.radius, p.R, p.epsilon, p.edge,   # mobile grains only
                                self.fixed_positions, p.shortest_move(), p.walls)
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
        a = self.arrays
        a.moved_since[:] = 0
        a.hist[:] = 0
        a.hzero[:] = 0
        a.angles[:] = 0
        self.last_arch = None
        self._measure_flags()

    def _measure_flags(self):
        """Tell the kernel to keep the moved-since flags and, with
        ``measure.displacements``, the displacement histograms."""
        self.arrays.mflags[layout.M_MOVED_SINCE] = 1
        self.arrays.mflags[layout.M_DISP] = int(self.measure.displacements)

    def _run(self, break_arch, all_candidates, trace: Trace | None = None) -> AvalancheRecord:
        arrays = self.arrays
        saved = None if trace is None else [a.copy() for a in arrays.kernel_arrays()]
        if trace is not None:
            trace.reruns = 0
        while True:
            tbuf = NO_TRACE if trace is None else trace._buffers()
            st = avalanche.run_avalanche(arrays.grid, self.fp, self.ip, np.uint64(self.seed),
                                         arrays.queue, arrays.meas, tbuf, break_arch,
                                         all_candidates, self.params.schedule == "active")
            if st != layout.ERR_TRACE_FULL:
                break
            for a, copy in zip(arrays.kernel_arrays(), saved):   # rerun from the state before it
                a[...] = copy
            trace._alloc(2 * trace.capacity)
            trace.reruns += 1
        self._check(st)
        rec = AvalancheRecord(*(int(v) for v in arrays.rec[:len(RECORD_FIELDS)]))
        if rec.truncated:
            warnings.warn(f"avalanche {int(arrays.counters[layout.C_AVALANCHES]) - 1} cut at "
                          f"max_steps = {self.params.max_steps}: "
                          + truncation_text(rec.moves, rec.rho, arrays.tally, arrays.tallyx),
                          RuntimeWarning, stacklevel=3)
        return rec

    def _check(self, st):
        if st != layout.OK:
            raise EngineError(layout.ERROR_TEXT.get(int(st), f"kernel status {st}"))

    # ------------------------------------------------------------ views of the bin (engine.views)
    @property
    def positions(self) -> np.ndarray:
        """Centres of the deposited grains, ``(n_deposited, 2)`` float64.

        A view of the engine's own array (copy it to keep it); x in
        ``[0, Lx)``, y > 0.
        """
        return self.arrays.pos[:self.n_deposited]

    @property
    def fixed_positions(self) -> np.ndarray:
        """Centres of the fixed grains, ``(F, 2)`` float64, a read-only view of the
        engine's array (rows ``N`` .. ``N + F - 1``); ``(0, 2)`` in the paper's bin."""
        v = self.arrays.pos[self.params.N:]
        v = v.view()
        v.setflags(write=False)
        return v

    @property
    def moved_since(self) -> np.ndarray:
        """``(N,)`` bool (a copy): the grains that moved, left or were deleted
        since :meth:`begin_measurement` (all False before it)."""
        return self.arrays.moved_since.astype(bool)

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
        return views.counters(self.arrays)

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
        return views.histograms(self.arrays, self.angles_samples)

    def feet(self):
        """The feet of the current arch, as ``feet.find_feet`` finds them.

        Returns
        -------
        (int, int)
            Indices of the left and right foot, -1 where a side has none.
        """
        return views.feet(self.arrays, self.fp, self.ip)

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
        return views.violation(self.arrays, self.fp, self.ip, self.params, self.n_deposited, brute_force,
                               self._fixed)

    def grid_info(self) -> dict:
        """The engine's cell grid and tolerances.

        Returns
        -------
        dict
            ``ncx``, ``ncy`` (cell columns and rows), ``cell`` (cell side),
            ``stencil`` (stencil half-width k), ``reach`` and ``eta`` (the
            shortest move made).
        """
        return views.grid_info(self.fp, self.ip)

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
        return views.left_grains(self.arrays)

    def tally(self) -> dict:
        """Where the work went: the kernel's visits by outcome and moves by length.

        Counted since the engine was built or since :meth:`reset_tally` (an
        engine made by :meth:`from_state` starts at zero); kept by the kernel
        at the cost of an increment per visit and a length per fall or roll,
        never stored in a state or a run file.

        Returns
        -------
        dict
            ``visits``: dict from outcome to count, the result of each visited
            grain's move rule (``geometry.ST_*``): ``rest``, ``blocked``,
            ``fall``, ``roll``, ``leave``. Over the same avalanches they sum to
            the growth of ``counters["visits"]``, and ``fall + roll + leave`` to
            that of ``counters["moves"]``. ``moves_by_length``: list of 5 ints,
            the falls and rolls (not the exits) by the length of the move (the
            distance from the old to the new centre, minimum image in x, in
            grid units) in the bins ``< 1e-9``, ``[1e-9, 1e-6)``, ``[1e-6,
            1e-4)``, ``[1e-4, 1e-2)``, ``>= 1e-2``; they sum to ``fall +
            roll``. ``length_edges``: the four bin edges.
        """
        return views.tally(self.arrays)

    def reset_tally(self) -> None:
        """Zero the work tally (:meth:`tally`)."""
        self.arrays.tally[:] = 0

    # ------------------------------------------------------------ state (engine.state)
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
        return engine_state.state_dict(self.arrays, [self.n_deposited, int(self.opened), int(self.measuring),
                                              self.measured, self.angles_samples])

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
        engine_state.load_state(eng.arrays, state)
        if eng.opened:
            eng.fp[kp.HOLE_R] = params.R
        if eng.measuring:
            eng._measure_flags()
        a = eng.arrays
        eng._check(grid.grid_build(a.pos, eng.n_deposited, a.cells, a.gcell, a.coltop, eng.fp, eng.ip))
        return eng

    @classmethod
    def from_snapshot(cls, params: EngineParams, seed: int, measure: MeasureSpec | None, positions,
                      counters, candidates, opened: bool) -> "Engine":
        """An engine that continues from a stored pile of all N grains and the engine's
        counters and candidates at that moment (what a run file's snapshot holds for
        replay), measuring nothing: the avalanches that follow are those the saved
        engine made, bit for bit, while its histograms start empty.

        Raises
        ------
        As :meth:`from_state`.
        """
        state = cls(params, seed, measure).state_dict()
        state.update(positions=positions, counters=counters, candidates=candidates)
        state["scalars"][:2] = (params.N, int(opened))   # n_deposited, opened
        return cls.from_state(params, seed, measure, state)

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
        return contact_angle_counts(self.positions, self.arrays.cells, self.fp, self.ip,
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
