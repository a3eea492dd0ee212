"""The pile drawn to scale: the discs with their periodic images, the floor and the hole
(:mod:`granclog.plot.fig1_snapshot`, :mod:`granclog.plot.replay_step`)."""

from __future__ import annotations

import numpy as np

__all__ = ["HOLE_COLOR", "floor_and_hole", "periodic_discs"]

#: the colour of the hole in the floor
HOLE_COLOR = "#d62828"


def periodic_discs(positions: np.ndarray, r: float, Lx: float):
    """Centres of the discs drawn and the grain of each: every grain of ``positions``
    (radius ``r``, a bin of width ``Lx``), and the periodic images of those cut by
    the x boundaries."""
    lo, hi = positions[:, 0] < r, positions[:, 0] > Lx - r
    xy = np.concatenate([positions, positions[lo] + (Lx, 0.0), positions[hi] - (Lx, 0.0)])
    return xy, np.concatenate([np.arange(len(positions)), np.flatnonzero(lo), np.flatnonzero(hi)])


def floor_and_hole(ax, Lx: float, R: float, edge: str) -> None:
    """Draw the floor of a bin of width ``Lx`` on ``ax`` and its hole of half-width ``R``
    (``edge``: ``"corner"`` or ``"line"``), labelled for the legend."""
    xc = Lx / 2
    ax.plot([0, xc - R], [0, 0], color="k", lw=2, solid_capstyle="butt")
    ax.plot([xc + R, Lx], [0, 0], color="k", lw=2, solid_capstyle="butt")
    if edge == "line":
        ax.plot([xc - R, xc + R], [0, 0], color=HOLE_COLOR, lw=3, ls=":",
                label=f"hole (2R = {2 * R:g}, line)")
    else:
        ax.plot([xc - R, xc + R], [0, 0], color=HOLE_COLOR, lw=3, solid_capstyle="butt",
                label=f"hole (2R = {2 * R:g})")
        ax.plot([xc - R, xc + R], [0, 0], "o", color=HOLE_COLOR, ms=3)
