"""The engine: the model of docs/model.md behind a small Python API.

``Engine`` holds the arrays of one bin and calls the numba kernels of
``granclog.dynamics``; it does no IO and prints nothing. Its whole future is
determined by ``state_dict()`` (positions, counters, candidates, histograms),
since every random number is a function of (seed, stream, counters).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import dynamics as dyn
from . import kparams as kp
from .errors import ConfigError, EngineError

RECORD_FIELDS = ("rho", "duration", "moves", "moved_grains", "foot", "truncated")
MAX_STENCIL = 2          # the paper's 5 x 5 cell stencil
MAX_CELLS = 50_000_000   # grid memory bound (int32 cells: 200 MB)


class AvalancheRecord(NamedTuple):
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
        """(ncx, ncy, cell side, stencil half-width k)."""
        ncx, ncy, cell = kp.grid_shape(self.Lx, self.Ly, self.radius, self.epsilon)
        k = kp.stencil_of(kp.reach_of(self.radius, self.delta, self.epsilon), cell)
        return ncx, ncy, cell, k

    def max_delta(self) -> float:
        """Largest delta whose reach 2r + delta + eps the 5 x 5 stencil covers."""
        _, _, cell, _ = self.grid()
        return MAX_STENCIL * cell / (1 + 1e-9) - 2 * self.radius - self.epsilon

    def validate(self) -> "EngineParams":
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
    displacements: bool = False
    contact_angles: bool = True
    angle_bin_deg: float = 1.0
    contact_angles_every: int = 100
    arches: bool = False

    def validate(self) -> "MeasureSpec":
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
        self._cells = dyn.new_grid(ncx, ncy)
        self._gcell = np.full(n, -1, dtype=np.int64)
        self._coltop = np.full(ncx, -1, dtype=np.int64)
        self._counters = np.zeros(dyn.NCOUNTERS, dtype=np.int64)
        self._work = np.zeros((dyn.NWORK, n), dtype=np.int64)
        self._work[dyn.W_STAMP] = -1
        self._work[dyn.W_LEFT] = -1
        self._qkey = np.zeros(n, dtype=np.uint64)
        self._bq = dyn.new_bucket_queue(n)
        self._bqbits = dyn.new_bucket_bits(self._bq.size)
        self._orig = np.zeros((n, 2))
        self._moved_since = np.zeros(n, dtype=np.uint8)
        self._mflags = np.zeros(dyn.NMFLAGS, dtype=np.int64)
        self._hist = np.zeros((3, dyn.DISP_NB), dtype=np.int64)
        self._hzero = np.zeros(3, dtype=np.int64)
        self._rec = np.zeros(dyn.NREC, dtype=np.int64)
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
        """BDRM-deposit up to n more grains into the closed bin; returns how many."""
        if self.opened:
            raise EngineError("the hole is open: the initial filling is over")
        hi = min(self.params.N, self.n_deposited + int(n))
        st, done = dyn.deposit_many(self.n_deposited, hi, np.uint64(self.seed), self._pos,
                                    self._cells, self._gcell, self._coltop, self.fp, self.ip,
                                    self._counters)
        added = done - self.n_deposited
        self.n_deposited = int(done)
        self._check(st)
        return added

    def open_hole(self) -> AvalancheRecord:
        """Open the hole and let the grains without floor flow until the first clog."""
        if self.n_deposited < self.params.N:
            raise EngineError(f"only {self.n_deposited} of {self.params.N} grains deposited")
        if self.opened:
            raise EngineError("the hole is already open")
        self.opened = True
        self.fp[kp.HOLE_R] = self.params.R
        return self._run(break_arch=False, all_candidates=True)

    def avalanche(self) -> AvalancheRecord:
        """Break the arch over the hole and run the avalanche to the next clog."""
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
        from .arch import arch_stats
        p = self.params
        size, span = arch_stats(self.positions, p.Lx, p.radius, p.R, p.epsilon, p.edge)
        self._arch_size = np.append(self._arch_size, size)
        self._arch_span = np.append(self._arch_span, span)

    def begin_measurement(self):
        self.measuring = True
        self.measured = 0
        self.angles_samples = 0
        self._moved_since[:] = 0
        self._hist[:] = 0
        self._hzero[:] = 0
        self._angles[:] = 0
        self._arch_size = np.zeros(0, dtype=np.int64)
        self._arch_span = np.zeros(0)
        self._mflags[dyn.M_MOVED_SINCE] = 1
        self._mflags[dyn.M_DISP] = int(self.measure.displacements)

    def _run(self, break_arch, all_candidates) -> AvalancheRecord:
        st = dyn.run_avalanche(self._pos, self._cells, self._gcell, self._coltop, self.fp, self.ip,
                               np.uint64(self.seed), self._counters, self._work, self._qkey,
                               self._bq, self._bqbits, self._orig, self._moved_since,
                               self._mflags, self._hist, self._hzero, self._rec, break_arch,
                               all_candidates,
                               self.params.schedule == "active")
        self._check(st)
        rec = AvalancheRecord(*(int(v) for v in self._rec[:len(RECORD_FIELDS)]))
        if rec.truncated:
            warnings.warn(f"avalanche {int(self._counters[dyn.C_AVALANCHES]) - 1} cut at "
                          f"max_steps = {self.params.max_steps}", RuntimeWarning, stacklevel=3)
        return rec

    def _check(self, st):
        if st != dyn.OK:
            raise EngineError(dyn.ERROR_TEXT.get(int(st), f"kernel status {st}"))

    # ------------------------------------------------------------ views
    @property
    def positions(self) -> np.ndarray:
        return self._pos[:self.n_deposited]

    @property
    def moved_since(self) -> np.ndarray:
        return self._moved_since.astype(bool)

    @property
    def counters(self) -> dict:
        c = self._counters
        return {"step": int(c[dyn.C_STEP]), "deposits": int(c[dyn.C_DEPOSITS]),
                "avalanches": int(c[dyn.C_AVALANCHES]), "outflow": int(c[dyn.C_OUTFLOW]),
                "visits": int(c[dyn.C_VISITS]), "moves": int(c[dyn.C_MOVES])}

    def histograms(self) -> dict:
        return {"disp_edges": dyn.disp_edges(), "disp_s": self._hist[0].copy(),
                "disp_x": self._hist[1].copy(), "disp_y": self._hist[2].copy(),
                "disp_zero": self._hzero.copy(), "angles": self._angles.copy(),
                "angles_samples": np.int64(self.angles_samples)}

    def contact_angle_counts(self) -> np.ndarray:
        from .observables import contact_angle_counts
        return contact_angle_counts(self.positions, self._cells, self.fp, self.ip,
                                    float(self.measure.angle_bin_deg))

    def surface_profile(self, nbins=None):
        from .observables import surface_profile
        return surface_profile(self.positions, self.params.Lx, self.params.radius, nbins)

    def feet(self):
        """(left, right) foot indices of the current arch, -1 where none."""
        return tuple(int(v) for v in dyn.find_feet(self._pos, self._cells, self.fp, self.ip))

    def violation(self, brute_force: bool = False) -> str | None:
        """The first broken invariant of the resting pile (granclog.invariants), as a
        sentence naming the grain, or None. ``brute_force`` adds the all-pairs check."""
        from . import invariants as inv

        p = self.params
        bj = np.empty(dyn.NBUF, dtype=np.int64)
        st, i = inv.check_grains(self._pos, self._cells, self.fp, self.ip, bj, np.empty(bj.size),
                                 np.empty(bj.size))
        if st == inv.OK and brute_force:
            st, i = inv.brute_force(self.positions, p.Lx, p.radius, float(self.fp[kp.HOLE_R]), p.edge,
                                    p.epsilon, float(self.fp[kp.ETA]))
        if st == inv.OK:
            return None
        x, y = (float(v) for v in self._pos[i])
        return (f"after avalanche {int(self._counters[dyn.C_AVALANCHES]) - 1}: grain {i} at "
                f"({x!r}, {y!r}) {inv.TEXT[st]}")

    def grid_info(self) -> dict:
        return {"ncx": int(self.ip[kp.NCX]), "ncy": int(self.ip[kp.NCY]),
                "cell": float(self.fp[kp.CELL]), "stencil": int(self.ip[kp.K]),
                "reach": float(self.fp[kp.REACH]), "eta": float(self.fp[kp.ETA])}

    # ------------------------------------------------------------ state
    def state_dict(self) -> dict:
        c = int(self._counters[dyn.C_NEXT])
        return {
            "positions": self._pos.copy(),
            "counters": self._counters.copy(),
            "candidates": self._work[dyn.W_NEXT, :c].copy(),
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
        eng._work[dyn.W_NEXT, :cand.size] = cand
        eng._work[dyn.W_INNEXT, cand] = 1
        eng._counters[dyn.C_NEXT] = cand.size
        eng._moved_since[:] = state["moved_since"]
        eng._hist[:] = state["disp_hist"]
        eng._hzero[:] = state["disp_zero"]
        eng._angles[:] = state["angles"]
        eng._arch_size = np.asarray(state.get("arch_size", np.zeros(0)), dtype=np.int64)
        eng._arch_span = np.asarray(state.get("arch_span", np.zeros(0)), dtype=np.float64)
        if eng.opened:
            eng.fp[kp.HOLE_R] = params.R
        if eng.measuring:
            eng._mflags[dyn.M_MOVED_SINCE] = 1
            eng._mflags[dyn.M_DISP] = int(eng.measure.displacements)
        eng._check(dyn.grid_build(eng._pos, eng.n_deposited, eng._cells, eng._gcell, eng._coltop,
                                  eng.fp, eng.ip))
        return eng
