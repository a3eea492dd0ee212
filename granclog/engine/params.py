"""The engine's parameters and every physical limit on them, in one place.

Numba-free: the config module imports it to check a config before any kernel
is compiled. Errors name the parameter (a field of :class:`EngineParams` or
:class:`MeasureSpec`), never a config key; ``granclog.config`` maps the one to
the other (:data:`granclog.config.PARAM_KEYS`).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace

from ..errors import ParamError
from .scene import WALLS, fixed_grains, scene_error
from .space_np import x_period

#: Half-width k of the paper's 5 x 5 cell stencil: the largest the kernels serve.
MAX_STENCIL = 2
#: Largest cell grid (float64 rows of three: 1.2 GB at this bound).
MAX_CELLS = 50_000_000
#: Packing fraction assumed for "the pile fits in Ly": densest packing 0.9069,
#: random deposits ~0.8; a bin too low for a pile this loose is refused.
PACKING_BOUND = 0.80
#: Largest contact tolerance, as a fraction of the grain radius.
MAX_EPSILON_FRACTION = 0.1
#: Smallest contact tolerance: the floor of eta (:func:`eta_of`). Below it the
#: shortest move made would exceed the tolerance, and a grain blocked by a fall
#: shorter than eta could rest in a gap wider than epsilon, touching nothing
#: (measured: hanging grains at epsilon = 1e-13 and 3e-14, docs/model.md).
MIN_EPSILON = 1e-12
#: Relative margin on a distance that must stay covered by the stencil (rounding):
#: the reach, the wake radius and the fused gather radius are taken this much
#: larger, and the deposition step is the stencil's cover shrunk by it
#: (``kparams.pack`` computes them all).
STENCIL_MARGIN = 1e-9
#: Relative margin by which the stencil's cover, ``k`` cells, is taken short of
#: them (rounding). Smaller than :data:`STENCIL_MARGIN` and kept apart from it
#: on purpose: the deposition step derives from the cover, so another value
#: would change the trajectories.
COVER_MARGIN = 1e-12
#: Relative tolerance of "the angle bin divides 360".
ANGLE_BIN_TOLERANCE = 1e-9
EDGES = ("corner", "line")
SCHEDULES = ("active", "sweep")



#: ``EngineParams.eta`` of a scene whose eta is derived from epsilon (:func:`eta_of`).
ETA_DERIVED = 0.0


def eta_of(epsilon: float, eta: float = ETA_DERIVED) -> float:
    """The shortest move made: moves shorter than it are not made (the grain
    counts as blocked).

    Parameters
    ----------
    epsilon : float
        The contact tolerance.
    eta : float
        The scene's ``EngineParams.eta``: :data:`ETA_DERIVED` (0) derives it
        from epsilon, any other value is taken as it is.

    Returns
    -------
    float
        ``eta`` if it is not 0, else ``max(1e-3 epsilon, MIN_EPSILON)``, which
        is never above epsilon for an allowed epsilon.
    """
    return float(eta) if eta != ETA_DERIVED else max(1e-3 * epsilon, MIN_EPSILON)


def wake_of(radius: float, epsilon: float, eta: float) -> float:
    """Distance within which a move can set a stationary grain moving:
    ``2r + 2 epsilon + eta`` (docs/model.md, the active scheduler), with the
    relative margin of the reach.

    A grain that is not a candidate is stationary: at rest (two supports or the
    floor) or blocked. Only a grain within ``2r + eps + eta`` of it can be one of
    its supports, its pivot, or what blocks it; a move farther away can only add
    an obstacle, which keeps it stationary. So a move wakes the grains within
    ``2r + 2 eps + eta`` of the old or the new position."""
    return (2.0 * radius + 2.0 * epsilon + eta) * (1.0 + STENCIL_MARGIN)


def cover_of(k: int, cell: float) -> float:
    """Largest distance the (2k+1)^2 stencil covers: grains m cells apart are more
    than (m-1) cells apart, so k cells cover k * cell (less :data:`COVER_MARGIN`)."""
    return k * cell * (1.0 - COVER_MARGIN)


def largest_step_of(cover: float, radius: float, epsilon: float) -> float:
    """The largest step (a delta) whose reach (:func:`reach_of`) is within ``cover``:
    of the 5 x 5 stencil, the largest delta (:meth:`EngineParams.max_delta`) and,
    with the stencil's cover (:func:`cover_of`), the deposition's roll chunk."""
    return cover / (1.0 + STENCIL_MARGIN) - 2.0 * radius - epsilon


def gather_of(reach: float, wake: float, delta: float, cover: float):
    """The radius of a visited grain's neighbour search, and whether it is fused
    with waking. With a radius of wake radius + delta (at least the reach) the
    mover's own neighbour buffer holds every grain to wake around its old *and*
    new position, so waking needs no grid scan. Grains beyond reach never change
    a move (:func:`reach_of`), so a wider buffer leaves every result unchanged.
    Where the stencil cannot cover that radius: the reach, not fused."""
    fused = max(reach, (wake + delta) * (1.0 + STENCIL_MARGIN))
    return (fused, True) if fused <= cover else (reach, False)


def grid_shape(Lx: float, Ly: float, radius: float, epsilon: float):
    """Cell side strictly below (2r - eps)/sqrt(2): at most one centre per cell.

    Returns
    -------
    ncx, ncy : int
        Cell columns ``floor(Lx sqrt2 / (2r - eps)) + 1`` and rows
        ``floor(Ly / cell) + 1``.
    cell : float
        The side ``Lx / ncx``.
    """
    ncx = int(math.floor(Lx * math.sqrt(2.0) / (2.0 * radius - epsilon))) + 1
    cell = Lx / ncx
    ncy = int(math.floor(Ly / cell)) + 1
    return ncx, ncy, cell


def reach_of(radius: float, delta: float, epsilon: float) -> float:
    """Distance within which another grain can influence a grain's move.

    A fall or roll moves the centre by at most ``delta`` (a chord is shorter
    than its arc), and contacts count within ``epsilon``: any grain farther
    than ``2r + delta + epsilon`` can neither support nor stop the grain.
    A relative margin covers rounding.
    """
    return (2.0 * radius + delta + epsilon) * (1.0 + STENCIL_MARGIN)


def stencil_of(reach: float, cell: float) -> int:
    """Half-width k of the (2k+1)^2 cell stencil: grains m cells apart are more
    than (m-1)*cell apart, so k = ceil(reach / cell) covers the reach."""
    return int(math.ceil(reach / cell))


def _finite(name, v):
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise ParamError(name, f"must be a finite number, got {v!r}")


def _count(n: float, log10_n: float) -> str:
    """A count ``n``, short; from its logarithm when it overflowed to inf."""
    if math.isfinite(n):
        return f"{n:,.0f}" if n < 1e9 else f"{n:.2g}"
    e = math.floor(log10_n)
    m = f"{10 ** (log10_n - e):.2g}"
    if m == "10":
        m, e = "1", e + 1
    return f"{m}e+{e:02d}"


def _round_up(x: float, ok) -> str:
    """``x`` rounded up to 6 significant digits (more if needed) so that ``ok`` holds for it."""
    for digits in range(6, 18):
        step = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
        text = f"{math.ceil(x / step) * step:.{digits}g}"
        if float(text) >= x and ok(float(text)):
            return text
    return repr(x)


@dataclass(frozen=True)
class EngineParams:
    """The scene and the dynamics of one engine (immutable; one hole size).

    The defaults are those of the built-in default scene (the paper's Fig. 1).

    Attributes
    ----------
    Lx : float
        Width of the bin, periodic in x.
    Ly : float
        Height of the bin; a pile that grows past it is an error.
    N : int
        Number of grains.
    radius : float
        Grain radius r, default ``sqrt(1/2)`` (0.7071067811865476).
    R : float
        Half-width of the hole, centred at ``Lx/2``; one float.
    edge : {"corner", "line"}
        Model of the hole's edges.
    delta : float
        Length of one move.
    epsilon : float
        Contact tolerance.
    eta : float
        Shortest move made: a move shorter than eta is not made, and a support
        must lie more than eta below the centre. 0 (:data:`ETA_DERIVED`, the
        default) derives it from epsilon, ``max(1e-3 epsilon, 1e-12)``
        (:func:`eta_of`); any other value must lie in ``[MIN_EPSILON, epsilon]``.
    max_steps : int
        Time steps after which an avalanche is cut.
    schedule : {"active", "sweep"}
        Scheduler: visit only woken grains, or every grain in every step;
        both give the same trajectory.
    walls : {"periodic", "rough", "smooth"}
        The bin's side: the paper's periodic bin, a zigzag column of touching
        fixed grains on the seam (:mod:`granclog.engine.scene`), or smooth
        walls: frictionless vertical lines at ``x = 0`` and ``x = Lx``.
    fixed : tuple of (float, float)
        Centres of fixed grains listed one by one.
    obstacle_height, obstacle_diameter : float
        A ring of touching fixed grains of that outer diameter above the hole,
        its lowest point that high above the floor (diameter 0: none).
    hopper_angle_deg : float
        Two rows of touching fixed grains rising from the hole's edges at this
        angle to the horizontal (0: none).

    Notes
    -----
    Nothing is checked on construction; call :meth:`validate` (the
    :class:`~granclog.engine.Engine` does).
    """

    Lx: float = 50.0
    Ly: float = 120.0
    N: int = 2000
    radius: float = math.sqrt(0.5)
    R: float = 1.5
    edge: str = "corner"
    delta: float = 0.1
    epsilon: float = 1e-6
    eta: float = ETA_DERIVED
    max_steps: int = 1_000_000
    schedule: str = "active"
    walls: str = "periodic"
    fixed: tuple = ()
    obstacle_height: float = 0.0
    obstacle_diameter: float = 0.0
    hopper_angle_deg: float = 0.0

    @property
    def x_period(self) -> float:
        """The period of x for the minimum image: ``Lx``, or ``inf`` with smooth
        walls, where a grain has no periodic image (``kparams.XPER``)."""
        return x_period(self.Lx, self.walls)

    def fixed_grains(self):
        """The centres of the scene's fixed grains, ``(F, 2)`` float64
        (:func:`granclog.engine.scene.fixed_grains`; ``(0, 2)`` for the paper's bin)."""
        return fixed_grains(self)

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
        ncx, ncy, cell = grid_shape(self.Lx, self.Ly, self.radius, self.epsilon)
        k = stencil_of(reach_of(self.radius, self.delta, self.epsilon), cell)
        return ncx, ncy, cell, k

    def shortest_move(self) -> float:
        """The eta the engine uses: :attr:`eta`, or the one derived from epsilon (:func:`eta_of`)."""
        return eta_of(self.epsilon, self.eta)

    def max_delta(self) -> float:
        """Largest ``delta`` whose reach ``2r + delta + eps`` the 5 x 5 stencil covers.

        Returns
        -------
        float
            The bound on ``delta`` for this grid (it depends on ``Lx``,
            ``radius`` and ``epsilon``, not on ``delta``).
        """
        _, _, cell, _ = self.grid()
        return largest_step_of(MAX_STENCIL * cell, self.radius, self.epsilon)

    def validate(self) -> "EngineParams":
        """Check that the engine can run these parameters.

        Returns
        -------
        EngineParams
            ``self``, unchanged.

        Raises
        ------
        ParamError
            Naming the parameter to blame: a value that is not a finite number
            or not an integer >= 1 (``N``, ``max_steps``); ``radius <= 0``;
            ``epsilon`` outside ``[MIN_EPSILON, 0.1 r]``; an ``eta`` other than
            0 outside ``[MIN_EPSILON, epsilon]`` (a grain blocked by a fall
            shorter than eta could rest in a gap wider than epsilon and hang);
            ``delta <= 0``; an unknown
            ``edge`` or ``schedule``; ``Lx`` or ``Ly <= 0``; a cell grid of
            more than :data:`MAX_CELLS` cells (blamed on whichever of
            ``radius``, ``Lx``, ``Ly`` grew it most against the defaults); a
            ``delta`` too large for the 5 x 5 stencil (see
            :meth:`max_delta`; the message names a bin that takes it); a bin
            too narrow for the stencil at any delta (``Lx``, naming the
            narrowest that takes this delta, :meth:`narrowest_Lx`);
            ``R`` outside ``[0, Lx/2)``; a bin too low for a loose pile of N
            grains (packing fraction :data:`PACKING_BOUND`, ``Ly``); a wake
            radius ``2r + 2 epsilon + eta`` beyond the stencil (``eta`` when it
            is given, else ``epsilon``).
        """
        for name in ("Lx", "Ly", "radius", "R", "delta", "epsilon", "eta"):
            _finite(name, getattr(self, name))
        for name in ("N", "max_steps"):
            v = getattr(self, name)
            if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v < 1:
                raise ParamError(name, f"must be an integer >= 1, got {v!r}")
        r, eps = self.radius, self.epsilon
        if r <= 0:
            raise ParamError("radius", f"must be > 0, got {r}")
        if not MIN_EPSILON <= eps <= MAX_EPSILON_FRACTION * r:
            raise ParamError("epsilon", f"must be in [{MIN_EPSILON:g}, {MAX_EPSILON_FRACTION:g} r] = "
                             f"[{MIN_EPSILON:g}, {MAX_EPSILON_FRACTION * r:.4g}], got {eps:g}")
        if self.eta != ETA_DERIVED and not MIN_EPSILON <= self.eta <= eps:
            raise ParamError("eta", f"must be 0 (derived from epsilon) or in [{MIN_EPSILON:g}, epsilon] = "
                             f"[{MIN_EPSILON:g}, {eps:g}], got {self.eta:g}")
        if self.delta <= 0:
            raise ParamError("delta", f"must be > 0, got {self.delta}")
        if self.edge not in EDGES:
            raise ParamError("edge", f"must be one of {', '.join(map(repr, EDGES))}, got {self.edge!r}")
        if self.schedule not in SCHEDULES:
            raise ParamError("schedule", f"must be one of {', '.join(map(repr, SCHEDULES))}, "
                             f"got {self.schedule!r}")
        for name in ("Lx", "Ly"):
            if getattr(self, name) <= 0:
                raise ParamError(name, f"must be > 0, got {getattr(self, name)}")
        self._check_grid_size()
        ncx, ncy, cell, k = self.grid()
        if not self._holds_stencil(self.Lx):
            self._stencil_error()
        wake = wake_of(r, eps, self.shortest_move())
        if wake > MAX_STENCIL * cell:
            raise ParamError("eta" if self.eta != ETA_DERIVED else "epsilon",
                             f"the wake radius 2r + 2 epsilon + eta = {wake:.6g} exceeds the 5 x 5 "
                             f"neighbour stencil ({MAX_STENCIL * cell:.6g}) of a bin {self.Lx:g} wide")
        if not 0 <= self.R < self.Lx / 2:
            raise ParamError("R", f"must satisfy 0 <= R < Lx/2 = {self.Lx / 2:g}, got {self.R:g}")
        height = self.N * math.pi * r * r / (PACKING_BOUND * self.Lx) + 2 * r
        if height > self.Ly:
            raise ParamError("Ly", f"{self.Ly:g} is too low for N = {self.N} grains "
                             f"(the pile needs about {height:.4g})")
        bad = scene_error(self, PACKING_BOUND)
        if bad is not None:
            raise ParamError(*bad)
        return self

    def _holds_stencil(self, Lx: float) -> bool:
        """Does a bin ``Lx`` wide hold the 5 x 5 stencil of this delta? Its cells are at
        least half the reach wide (k <= 2), it has 5 cell columns or more (2k + 1),
        and it is wider than twice the reach (each neighbour seen once across the seam)."""
        ncx, _, cell = grid_shape(Lx, self.Ly, self.radius, self.epsilon)
        reach = reach_of(self.radius, self.delta, self.epsilon)
        k = stencil_of(reach, cell)
        return k <= MAX_STENCIL and ncx >= 2 * k + 1 and Lx > 2 * reach

    def narrowest_Lx(self, at_least: float = 0.0) -> float:
        """The narrowest bin, at least ``at_least`` wide, that holds the 5 x 5 stencil
        of this delta (:meth:`_holds_stencil`; inf when none does).

        A bin of n + 1 cell columns is ``n c`` to ``(n + 1) c`` wide, ``c = (2r -
        eps) / sqrt(2)`` (:func:`grid_shape`), and its cells ``Lx / (n + 1)``
        must be half the reach wide: the narrowest is found per n, then float
        by float up to where the check agrees.
        """
        col = (2.0 * self.radius - self.epsilon) / math.sqrt(2.0)
        reach = reach_of(self.radius, self.delta, self.epsilon)
        if reach >= MAX_STENCIL * col:
            return math.inf
        n0 = max(2 * MAX_STENCIL, int(at_least / col))      # cell columns - 1
        for n in range(n0, n0 + 100):
            L = max(at_least, n * col, (n + 1) * reach / MAX_STENCIL, 2.0 * reach)
            for _ in range(64):
                if self._holds_stencil(L):
                    return L
                L = math.nextafter(L, math.inf)
        return math.inf  # pragma: no cover - the bound above is never off by 64 floats

    def _stencil_error(self) -> None:
        """Refuse a scene whose bin does not hold the stencil: blame the bin width when no
        delta > 0 would fit it, else delta (with the bound, and a bin that takes it)."""
        narrowest = self.narrowest_Lx()
        if narrowest == math.inf:
            col = (2.0 * self.radius - self.epsilon) / math.sqrt(2.0)
            limit = largest_step_of(MAX_STENCIL * col, self.radius, self.epsilon)
            here = (f", and < {self.max_delta():.6g} in a bin {self.Lx:g} wide"
                    if replace(self, delta=0.0)._holds_stencil(self.Lx) else "")
            raise ParamError("delta", f"{self.delta:g} is too large for the 5 x 5 neighbour stencil of "
                             f"any bin: must be < {limit:.6g}{here}")
        if not replace(self, delta=0.0)._holds_stencil(self.Lx):
            raise ParamError("Lx", f"{self.Lx:g} is too narrow for the 5 x 5 neighbour stencil at any "
                             f"delta: the narrowest bin it allows at delta = {self.delta:g} is "
                             f"{_round_up(narrowest, self._holds_stencil)} wide")
        wider = self.narrowest_Lx(at_least=self.Lx)
        hint = f"; a bin {_round_up(wider, self._holds_stencil)} wide takes it" if wider < math.inf else ""
        raise ParamError("delta", f"{self.delta:g} is too large for the 5 x 5 neighbour stencil of a bin "
                         f"{self.Lx:g} wide: must be < {self.max_delta():.6g}{hint}")

    def _check_grid_size(self) -> None:
        """Refuse a grid of more than MAX_CELLS cells, sized in floats first so
        that a huge bin (Ly = 1e308) costs no huge integers."""
        d = 2 * self.radius - self.epsilon
        approx = 2.0 * (self.Lx / d) * (self.Ly / d)   # ncx * ncy within a few per cent (or inf)
        if approx <= 2 * MAX_CELLS:
            ncx, ncy, _, _ = self.grid()
            if ncx * ncy <= MAX_CELLS:
                return
            approx = float(ncx * ncy)
        count = _count(approx, math.log10(2.0) + math.log10(self.Lx / d) + math.log10(self.Ly / d))
        d0 = EngineParams()
        growth = {"radius": 2 * math.log(d0.radius / self.radius),
                  "Lx": math.log(self.Lx / d0.Lx), "Ly": math.log(self.Ly / d0.Ly)}
        name = max(growth, key=growth.get)
        why = {"radius": f"radius {self.radius:g} is too small for the cell grid",
               "Lx": f"a bin {self.Lx:g} wide is too wide for the cell grid at radius {self.radius:g}",
               "Ly": f"a bin {self.Ly:g} high is too high for the cell grid at radius {self.radius:g}"}
        raise ParamError(name, f"{why[name]}: about {count} cells exceed {MAX_CELLS:,}")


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
        (:func:`granclog.engine.arch.arch_stats`) before each measured avalanche.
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
        ParamError
            ``angle_bin_deg`` not finite, outside (0, 90] or not dividing
            360; ``contact_angles_every`` below 1.
        """
        b = self.angle_bin_deg
        _finite("angle_bin_deg", b)
        if not 0 < b <= 90:
            raise ParamError("angle_bin_deg", f"must be in (0, 90], got {b:g}")
        if abs(360.0 / b - round(360.0 / b)) > ANGLE_BIN_TOLERANCE * (360.0 / b):
            raise ParamError("angle_bin_deg", f"must divide 360 into whole bins, got {b:g}")
        if self.contact_angles_every < 1:
            raise ParamError("contact_angles_every", f"must be >= 1, got {self.contact_angles_every}")
        return self
