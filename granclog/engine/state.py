"""An engine's state: everything to resume it bit for bit, read from and written
to its :class:`~granclog.engine.arrays.EngineArrays`.

``Engine.state_dict`` and ``Engine.from_state`` call these and document the
format; the work tally is no part of the state.
"""
from __future__ import annotations

import numpy as np

from . import layout
from ..errors import EngineError
from .arrays import EngineArrays


def state_dict(a: EngineArrays, scalars) -> dict:
    """Copies of the arrays of the state (the positions of the mobile grains only:
    the fixed ones follow from the parameters), and ``scalars`` (n_deposited, opened,
    measuring, measured, angles_samples) as int64 (``Engine.state_dict``)."""
    c = int(a.counters[layout.C_NEXT])
    n = a.moved_since.size
    return {
        "positions": a.pos[:n].copy(),
        "counters": a.counters.copy(),
        "candidates": a.work[layout.W_NEXT, :c].copy(),
        "moved_since": a.moved_since.copy(),
        "disp_hist": a.hist.copy(),
        "disp_zero": a.hzero.copy(),
        "angles": a.angles.copy(),
        "scalars": np.array(scalars, dtype=np.int64),
    }


def load_state(a: EngineArrays, state: dict) -> None:
    """Write the arrays of ``state`` (:func:`state_dict`) into the fresh arrays ``a``
    (the cell grid is not built here).

    Raises
    ------
    EngineError
        ``state`` holds another number of grains than ``a``.
    KeyError, ValueError, IndexError
        A missing key, or arrays of the wrong shape or content.
    """
    pos = np.asarray(state["positions"], dtype=np.float64)
    n = a.moved_since.size     # the mobile grains; the fixed ones come from the parameters
    if pos.shape != (n, 2):
        raise EngineError(f"state holds {pos.shape[0]} grains, the parameters say {n}")
    a.pos[:n] = pos
    a.counters[:] = state["counters"]
    cand = np.asarray(state["candidates"], dtype=np.int64)
    a.work[layout.W_NEXT, :cand.size] = cand
    a.work[layout.W_INNEXT, cand] = 1
    a.counters[layout.C_NEXT] = cand.size
    a.moved_since[:] = state["moved_since"]
    a.hist[:] = state["disp_hist"]
    a.hzero[:] = state["disp_zero"]
    a.angles[:] = state["angles"]
