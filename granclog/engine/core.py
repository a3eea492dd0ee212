"""The engine: the model of docs/model.md behind a small Python API.

``Engine`` holds the arrays of one bin and calls the numba kernels of
the ``granclog.engine`` kernel modules; it does no IO and prints nothing. Its whole future is
determined by ``state_dict()`` (positions, counters, candidates, histograms),
since every random number is a function of (seed, stream, counters).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import avalanche, deposit, displacements, feet, grid, layout, queue
from . import kparams as kp
from ..errors import ConfigError, EngineError

RECORD_FIELDS = ("rho", "duration", "moves", "moved_grains", "foot", "truncated")
MAX_STENCIL = 2          # the paper's 5 x 5 cell stencil
MAX_CELLS = 50_000_000   # grid memory bound (int32 cells: 200 MB)


class AvalancheRecord(NamedTuple):
    """What one avalanche (or the opening flow) did, as plain ints.

    The fields are those of ``RECORD_FIELDS``, in that order.

    Attributes
    ----------
    rho : int
        Outflow: grains that left through the hole, the deleted foot
        included (a re-deposited grain that falls straight through again
        counts once more).
    duration : int
        Time steps in which at least one grain moved.
    moves : int
        Grain moves made.
    moved_grains : int
        Distinct grains that moved, left or were deleted.
    foot : int
        The deleted foot: 0 left, 1 right, -1 none (the opening flow).
    truncated : int
        1 if the avalanche was cut at ``max_steps`` time steps, else 0.
    """

    rho: int
    duration: int
    moves: int
    moved_grains: int
    foot: int
    truncated: int


def _finite(key, v):
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise ConfigError(key, f"must be a finite number, got {v!r}")


@dataclass(frozen=True)
class EngineParams:
    """The scene and the dynamics of one engine (immutable; one hole size).

    Attributes
    ----------
    Lx : float
        Width of the bin, periodic in x (config ``bin.Lx``).
    Ly : float
        Height of the bin; a pile that grows past it is an error (``bin.Ly``).
    N : int
        Number of grains (``grains.N``).
    radius : float
        Grain radius r (``grains.radius``), default ``1/sqrt(2)``.
    R : float
        Half-width of the hole, centred at ``Lx/2`` (``hole.R``); one float.
    edge : {"corner", "line"}
        Model of the hole's edges (``hole.edge``).
    delta : float
        Length of one move (``dynamics.delta``).
    epsilon : float
        Contact tolerance (``dynamics.epsilon``).
    max_steps : int
        Time steps after which an avalanche is cut (``dynamics.max_steps``).
    schedule : {"active", "sweep"}
        Scheduler: visit only woken grains, or every grain in every step
        (``dynamics.schedule``); both give the same trajectory.

    Notes
    -----
    Nothing is checked on construction; call :meth:`validate` (the
    :class:`Engine` does).
    """

    Lx: float = 50.0
    Ly: float = 200.0
    N: int = 2000
    radius: float = 1.0 / math.sqrt(2.0)
    R: float = 1.5
    edge: str = "corner"
    delta: float = 0.1
    epsilon: float = 1e-6
    max_steps: int = 1_000_000
    schedule: str = "active"

    def grid(self):
        """The cell grid of these parameters (no validation).

        Returns
        -------
        ncx, ncy : int
            Number of cell columns and rows.
        cell : float
            Side of the square cells.
        k : int
            Half-width of the neighbour stencil, ``ceil(reach / cell)``.
        """
        ncx, ncy, cell = kp.grid_shape(self.Lx, self.Ly, self.radius, self.epsilon)
        k = kp.stencil_of(kp.reach_of(self.radius, self.delta, self.epsilon), cell)
        return ncx, ncy, cell, k

    def max_delta(self) -> float:
        """Largest ``delta`` whose reach ``2r + delta + eps`` the 5 x 5 stencil covers.

        Returns
        -------
        float
            The bound on ``delta`` for this grid (it depends on ``Lx``,
            ``radius`` and ``epsilon``, not on ``delta``).
        """
        _, _, cell, _ = self.grid()
        return MAX_STENCIL * cell / (1 + 1e-9) - 2 * self.radius - self.epsilon

    def validate(self) -> "EngineParams":
        """Check that the engine can run these parameters.

        Returns
        -------
        EngineParams
            ``self``, unchanged.

        Raises
        ------
        ConfigError
            Keyed by the config key to blame: a value that is not a finite
            number (``bin.Lx``, ``bin.Ly``, ``grains.radius``, ``hole.R``,
            ``dynamics.delta``, ``dynamics.epsilon``) or not an integer >= 1
            (``grains.N``, ``dynamics.max_steps``); ``radius <= 0``;
            ``epsilon`` outside ``(0, 0.1 r]``; ``delta <= 0``; an unknown
            ``edge`` or ``schedule``; ``Lx`` or ``Ly <= 0``; a cell grid of
            more than ``MAX_CELLS`` cells (``grains.radius``); a ``delta``
            too large for the 5 x 5 stencil (see :meth:`max_delta`); a bin
            too narrow for the stencil (``bin.Lx``); ``R`` outside
            ``[0, Lx/2)``; a bin too low for a loose pile of N grains
            (packing fraction 0.80, ``bin.Ly``).
        """
        for key, v in (("bin.Lx", self.Lx), ("bin.Ly", self.Ly), ("grains.radius", self.radius),
                       ("hole.R", self.R), ("dynamics.delta", self.delta),
                       ("dynamics.epsilon", self.epsilon)):
            _finite(key, v)
        for key, v in (("grains.N", self.N), ("dynamics.max_steps", self.max_steps)):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise ConfigError(key, f"must be an integer >= 1, got {v!r}")
        r = self.radius
        if r <= 0:
            raise ConfigError("grains.radius", "must be > 0")
        if not 0 < self.epsilon <= 0.1 * r:
            raise ConfigError("dynamics.epsilon", f"must be in (0, 0.1 r] = (0, {0.1 * r:.4g}]")
        if self.delta <= 0:
            raise ConfigError("dynamics.delta", "must be > 0")
        if self.edge not in ("corner", "line"):
            raise ConfigError("hole.edge", f"must be 'corner' or 'line', got {self.edge!r}")
        if self.schedule not in ("active", "sweep"):
            raise ConfigError("dynamics.schedule", f"must be 'active' or 'sweep', got {self.schedule!r}")
        if self.Lx <= 0 or self.Ly <= 0:
            raise ConfigError("bin.Lx" if self.Lx <= 0 else "bin.Ly", "must be > 0")
        ncx, ncy, cell, k = self.grid()
        if ncx * ncy > MAX_CELLS:
            raise ConfigError("grains.radius", f"too small for the cell grid: {ncx} x {ncy} cells "
                              f"exceed {MAX_CELLS}")
        if k > MAX_STENCIL:
            raise ConfigError("dynamics.delta", f"{self.delta} too large for the 5 x 5 neighbour "
                              f"stencil: must be < {self.max_delta():.6g}")
        if ncx < 2 * k + 1 or self.Lx <= 2 * kp.reach_of(r, self.delta, self.epsilon):
            raise ConfigError("bin.Lx", f"{self.Lx} too narrow for the neighbour stencil "
                              f"(need > {2 * kp.reach_of(r, self.delta, self.epsilon):.4g})")
        if not 0 <= self.R < self.Lx / 2:
            raise ConfigError("hole.R", f"must satisfy 0 <= R < Lx/2 = {self.Lx / 2:g}, got {self.R}")
        # a loose pile: densest packing 0.9069, random deposits ~0.8; refuse what cannot fit
        height = self.N * math.pi * r * r / (0.80 * self.Lx) + 2 * r
        if height > self.Ly:
            raise ConfigError("bin.Ly", f"{self.Ly} too low for N = {self.N} grains "
                              f"(the pile needs about {height:.4g})")
        return self


@dataclass(frozen=True)
class MeasureSpec:
    """What the engine measures once :meth:`Engine.begin_measurement` was called.

    Attributes
    ----------
    displacements : bool
        Accumulate the histograms of the displacements ``|Delta s|``,
        ``|Delta x|``, ``|Delta y|`` of the grains in each avalanche.
    contact_angles : bool
        Add the contact-angle counts of the pile to the steady-state sum
        every ``contact_angles_every`` measured avalanches.
    angle_bin_deg : float
        Width of the contact-angle bins in degrees, in (0, 90], dividing 360.
    contact_angles_every : int
        Measured avalanches between two contact-angle samples (>= 1).
    arches : bool
        Record the size and span of the arch over the hole
        (:func:`granclog.measure.arch.arch_stats`) before each measured avalanche.
    """

    displacements: bool = False
    contact_angles: bool = True
    angle_bin_deg: float = 1.0
    contact_angles_every: int = 100
    arches: bool = False

    def validate(self) -> "MeasureSpec":
        """Check the measurement options.

        Returns
        -------
        MeasureSpec
            ``self``, unchanged.

        Raises
        ------
        ConfigError
            ``measure.angle_bin_deg`` not finite, outside (0, 90] or not
            dividing 360; ``measure.contact_angles_every`` below 1.
        """
        b = self.angle_bin_deg
        _finite("measure.angle_bin_deg", b)
        if not 0 < b <= 90 or abs(360.0 / b - round(360.0 / b)) > 1e-9:
            raise ConfigError("measure.angle_bin_deg", f"must divide 360 and be in (0, 90], got {b}")
        if self.contact_angles_every < 1:
            raise ConfigError("measure.contact_angles_every", "must be >= 1")
        return self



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

    Raises
    ------
    ConfigError
        Bad parameters (:meth:`EngineParams.validate`), measurement options
        (:meth:`MeasureSpec.validate`) or ``seed`` (key ``"seed"``).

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
            raise ConfigError("seed", f"must be an integer in [0, 2^63), got {seed!r}")
        self.seed = int(seed)
        p = params
        self.fp, self.ip = kp.pack(p.Lx, p.Ly, p.N, p.radius, 0.0, p.edge, p.delta, p.epsilon,
                                   p.max_steps)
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
        self._arch_size = np.zeros(0, dtype=np.int64)
        self._arch_span = np.zeros(0)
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

    def avalanche(self) -> AvalancheRecord:
        """Break the arch over the hole and run the avalanche to the next clog.

        One foot of the arch (``feet.find_feet``; left or right at random
        when both exist) is deleted and re-deposited, then the grains move
        until none does (or ``max_steps`` time steps ran).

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
        While measuring, the arch is recorded before the break (with
        ``measure.arches``), ``measured`` is incremented and, with
        ``measure.contact_angles``, every ``contact_angles_every``-th
        measured avalanche adds :meth:`contact_angle_counts` to the
        steady-state sum.
        """
        if not self.opened:
            raise EngineError("open the hole first")
        if self.measuring and self.measure.arches:
            self._record_arch()
        rec = self._run(break_arch=True, all_candidates=False)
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
        self._arch_size = np.append(self._arch_size, size)
        self._arch_span = np.append(self._arch_span, span)

    def begin_measurement(self):
        """Start (or restart) the measurement.

        Zeroes the moved-since flags, the displacement histograms and their
        zero counts, the steady-state contact-angle sum, the arch records and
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
        self._arch_size = np.zeros(0, dtype=np.int64)
        self._arch_span = np.zeros(0)
        self._mflags[layout.M_MOVED_SINCE] = 1
        self._mflags[layout.M_DISP] = int(self.measure.displacements)

    def _run(self, break_arch, all_candidates) -> AvalancheRecord:
        st = avalanche.run_avalanche(self._pos, self._cells, self._gcell, self._coltop, self.fp, self.ip,
                               np.uint64(self.seed), self._counters, self._work, self._qkey,
                               self._bq, self._bqbits, self._orig, self._moved_since,
                               self._mflags, self._hist, self._hzero, self._rec, break_arch,
                               all_candidates,
                               self.params.schedule == "active")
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
        from ..measure.kernels import surface_profile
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
            ``disp_zero``, ``angles``, ``arch_size``, ``arch_span`` and
            ``scalars`` (n_deposited, opened, measuring, measured,
            angles_samples). Pass it to :meth:`from_state` with the same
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
            "arch_size": self._arch_size.copy(),
            "arch_span": self._arch_span.copy(),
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
            :meth:`state_dict` of that engine (``arch_size`` and
            ``arch_span`` may be missing).

        Returns
        -------
        Engine

        Raises
        ------
        ConfigError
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
        eng._arch_size = np.asarray(state.get("arch_size", np.zeros(0)), dtype=np.int64)
        eng._arch_span = np.asarray(state.get("arch_span", np.zeros(0)), dtype=np.float64)
        if eng.opened:
            eng.fp[kp.HOLE_R] = params.R
        if eng.measuring:
            eng._mflags[layout.M_MOVED_SINCE] = 1
            eng._mflags[layout.M_DISP] = int(eng.measure.displacements)
        eng._check(grid.grid_build(eng._pos, eng.n_deposited, eng._cells, eng._gcell, eng._coltop,
                                  eng.fp, eng.ip))
        return eng
