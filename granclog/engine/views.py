"""What an engine shows of its bin, read-only, computed from its
:class:`~granclog.engine.arrays.EngineArrays`: the pile, the counters, the
histograms, the feet, the invariants, the grid and the work tally.

``Engine``'s methods of the same names call these and document what they
return; the measured views (contact angles, the surface profile: the engine's
:mod:`.contacts` and :mod:`.configuration`) are called by ``core`` itself.
"""
from __future__ import annotations

import numpy as np

from . import displacements, feet as feet_, grid, layout
from . import kparams as kp
from .arrays import EngineArrays
from .tally import tally_dict


def counters(a: EngineArrays) -> dict:
    """The global counters, as a new dict of ints (``Engine.counters``)."""
    c = a.counters
    return {"step": int(c[layout.C_STEP]), "deposits": int(c[layout.C_DEPOSITS]),
            "avalanches": int(c[layout.C_AVALANCHES]), "outflow": int(c[layout.C_OUTFLOW]),
            "visits": int(c[layout.C_VISITS]), "moves": int(c[layout.C_MOVES])}


def histograms(a: EngineArrays, angles_samples: int) -> dict:
    """Copies of the measurement histograms (``Engine.histograms``)."""
    return {"disp_edges": displacements.disp_edges(), "disp_s": a.hist[0].copy(),
            "disp_x": a.hist[1].copy(), "disp_y": a.hist[2].copy(),
            "disp_zero": a.hzero.copy(), "angles": a.angles.copy(),
            "angles_samples": np.int64(angles_samples)}


def feet(a: EngineArrays, fp, ip) -> tuple[int, int]:
    """The feet of the current arch (``Engine.feet``)."""
    return tuple(int(v) for v in feet_.find_feet(a.pos, a.cells, fp, ip))


def violation(a: EngineArrays, fp, ip, params, n_deposited: int, brute_force: bool,
              fixed=None) -> str | None:
    """The first broken invariant of the resting pile, as a sentence (``Engine.violation``);
    ``fixed``: where the fixed grains must be (they never move)."""
    from . import invariants as inv

    p = params
    n = int(ip[kp.N])
    if fixed is not None and len(fixed):
        moved = np.flatnonzero(np.any(a.pos[n:] != fixed, axis=1))
        if moved.size:
            k = int(moved[0])
            return (f"after avalanche {int(a.counters[layout.C_AVALANCHES]) - 1}: fixed grain {k} "
                    f"moved from {tuple(float(v) for v in fixed[k])} to "
                    f"{tuple(float(v) for v in a.pos[n + k])}")
    bj = np.empty(grid.NBUF, dtype=np.int64)
    st, i = inv.check_grains(a.pos, a.cells, fp, ip, bj, np.empty(bj.size), np.empty(bj.size))
    if st == inv.OK and brute_force:
        st, i = inv.brute_force(a.pos[:n_deposited], p.Lx, p.radius, float(fp[kp.HOLE_R]), p.edge,
                                p.epsilon, float(fp[kp.ETA]), fixed=a.pos[n:], period=p.x_period)
    if st == inv.OK:
        return None
    x, y = (float(v) for v in a.pos[i])
    return (f"after avalanche {int(a.counters[layout.C_AVALANCHES]) - 1}: grain {i} at "
            f"({x!r}, {y!r}) {inv.TEXT[st]}")


def grid_info(fp, ip) -> dict:
    """The cell grid and tolerances (``Engine.grid_info``)."""
    return {"ncx": int(ip[kp.NCX]), "ncy": int(ip[kp.NCY]), "cell": float(fp[kp.CELL]),
            "stencil": int(ip[kp.K]), "reach": float(fp[kp.REACH]), "eta": float(fp[kp.ETA])}


def left_grains(a: EngineArrays) -> np.ndarray:
    """The grains that left in the last avalanche, sorted (``Engine.left_grains``): a grain
    ``g`` among its touched grains ``W_MOVED[:rec[R_MOVED]]`` left in it when
    ``W_LEFT[g]`` holds the avalanche's index."""
    av = int(a.counters[layout.C_AVALANCHES]) - 1
    touched = a.work[layout.W_MOVED, :int(a.rec[layout.R_MOVED])]
    return np.sort(touched[a.work[layout.W_LEFT, touched] == av])


def tally(a: EngineArrays) -> dict:
    """The work tally as a dict (``Engine.tally``)."""
    return tally_dict(a.tally)
