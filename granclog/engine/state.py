"""An engine's state: everything to resume it bit for bit.

``EngineState`` is a base of :class:`granclog.engine.Engine`, on whose arrays
it reads and writes. The work tally is no part of the state.
"""
from __future__ import annotations

import numpy as np

from . import grid, layout
from . import kparams as kp
from ..errors import EngineError
from .params import EngineParams, MeasureSpec


class EngineState:
    """:meth:`state_dict` and :meth:`from_state` of :class:`~granclog.engine.Engine`."""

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
            eng._measure_flags()
        eng._check(grid.grid_build(eng._pos, eng.n_deposited, eng._cells, eng._gcell, eng._coltop,
                                  eng.fp, eng.ip))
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
