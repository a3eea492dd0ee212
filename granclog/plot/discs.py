"""The pile drawn to scale: the discs with their periodic images, the floor and the hole,
the scene's fixed grains and its walls (:mod:`granclog.plot.fig1_snapshot`,
:mod:`granclog.plot.replay_step`, and so :mod:`granclog.plot.movie`).

A :class:`Scene` is what a figure needs to know of the bin's sides and of its
fixed grains (docs/model.md, "Fixed grains"): :func:`scene_of_config` reads it
from a config (a replay's), :func:`scene_of_run` from a run file (its
``/particles/fixed``, else its config). :func:`draw_scene` draws it: the fixed
grains as grey discs of radius ``r`` (one colour, :data:`FIXED_COLOR`, never
coloured by what the mobile grains show), with their periodic images cut by
the x boundaries as :func:`periodic_discs` gives the mobile grains', and, with
``walls = "smooth"``, the two walls at ``x = 0`` and ``x = Lx`` as black
vertical lines (and no periodic image of any disc: there is none across a
smooth wall). A rough wall is fixed grains, drawn as such. The paper's bin
(``walls = "periodic"``, no fixed grains) draws nothing and adds no legend
entry.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["HOLE_COLOR", "FIXED_COLOR", "Scene", "scene_of_config", "scene_of_run", "draw_scene",
           "floor_and_hole", "periodic_discs", "view_top"]

#: the colour of the hole in the floor
HOLE_COLOR = "#d62828"

#: the colour of the fixed grains
FIXED_COLOR = "#9a9a9a"

#: the walls without periodic images: a disc never straddles them
_CLOSED = ("smooth",)


@dataclass(frozen=True)
class Scene:
    """The bin's sides and fixed grains, as a figure draws them.

    Attributes
    ----------
    walls : str
        The config's ``scene.walls``: ``"periodic"`` (the paper's bin),
        ``"rough"`` (a column of fixed grains on the seam) or ``"smooth"``
        (frictionless walls at ``x = 0`` and ``x = Lx``).
    fixed : ndarray
        ``(F, 2)`` the fixed grains' centres; ``(0, 2)`` without any.
    """

    walls: str = "periodic"
    fixed: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def scene_of_config(cfg) -> Scene:
    """The scene of ``cfg`` (a :class:`granclog.config.Config`): its ``scene.walls`` and
    the fixed grains of its engine parameters."""
    fixed = np.asarray(cfg.engine_params().fixed_grains(), dtype=np.float64).reshape(-1, 2)
    return Scene(walls=str(cfg.scene.walls), fixed=fixed)


def scene_of_run(run) -> Scene:
    """The scene of a run (a :class:`granclog.store.RunData`, or anything with its
    ``config`` dict): the walls of its config's ``scene.walls`` (``"periodic"``
    without one), and the fixed grains of its ``/particles/fixed`` (``run.fixed``;
    the store's check holds them equal to the config's), or, for an object without
    them, those of its ``config_obj()`` (:func:`scene_of_config`), or none."""
    cfg = getattr(run, "config", None)
    scene = (cfg.get("scene") if isinstance(cfg, dict) else None) or {}
    if hasattr(run, "fixed"):
        fixed = np.asarray(run.fixed, dtype=np.float64).reshape(-1, 2)
    elif hasattr(run, "config_obj"):
        fixed = scene_of_config(run.config_obj()).fixed
    else:
        fixed = np.zeros((0, 2))
    return Scene(walls=str(scene.get("walls", "periodic")), fixed=fixed)


def periodic_discs(positions: np.ndarray, r: float, Lx: float, walls: str = "periodic"):
    """Centres of the discs drawn and the grain of each: every grain of ``positions``
    (radius ``r``, a bin of width ``Lx``), and the periodic images of those cut by
    the x boundaries; none with ``walls = "smooth"`` (no periodic image there)."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if walls in _CLOSED:
        return positions.copy(), np.arange(len(positions))
    lo, hi = positions[:, 0] < r, positions[:, 0] > Lx - r
    xy = np.concatenate([positions, positions[lo] + (Lx, 0.0), positions[hi] - (Lx, 0.0)])
    return xy, np.concatenate([np.arange(len(positions)), np.flatnonzero(lo), np.flatnonzero(hi)])


def view_top(scene: Scene, r: float, Lx: float) -> float:
    """The top of the highest fixed grain that a view of the pile should hold: those off the
    seam (an obstacle, a hopper, listed grains); a rough wall's column (on the seam) rises
    to near the bin's top and is left to run out of the view. ``-inf`` without any."""
    x, y = scene.fixed[:, 0], scene.fixed[:, 1]
    off = (x >= r) & (x <= Lx - r)
    return float(y[off].max() + r) if off.any() else -np.inf


#: vertices of a fixed grain's outline (a regular polygon, to scale at any size drawn here)
_OUTLINE = 72


def draw_scene(ax, scene: Scene, r: float, Lx: float, y0: float, y1: float, *,
               linewidths: float = 0.25) -> list:
    """Draw the fixed grains and the walls of ``scene`` (grains of radius ``r``, a bin of
    width ``Lx``) on ``ax``, whose view spans ``y0 .. y1`` (the walls' lines run from the
    floor, or ``y0`` above it, to ``y1``; call it after setting the x limits, and take the
    legend's handles from here, not from ``ax.get_legend_handles_labels()`` after it).

    The fixed grains are drawn through the axes' own API (``ax.fill``: one polygon of
    :data:`_OUTLINE` vertices per disc, gid ``"fixed grains"``), as :func:`floor_and_hole`
    draws through ``ax.plot``, so that this module imports no matplotlib of its own
    (``tests/test_plot.py`` names the modules that may); the walls are lines of gid
    ``"smooth wall"``.

    Returns
    -------
    list
        The legend's handles of what was drawn, labelled: ``"fixed grains (F)"`` (the first
        grey disc), ``"smooth walls"`` (the first wall line in view). Empty for the paper's
        bin, which draws nothing.
    """
    handles = []
    if len(scene.fixed):
        xy, _ = periodic_discs(scene.fixed, r, Lx, scene.walls)
        t = 2.0 * np.pi * np.arange(_OUTLINE) / _OUTLINE
        ring = r * np.column_stack([np.cos(t), np.sin(t)])
        outlines = [a for c in xy for a in (c[0] + ring[:, 0], c[1] + ring[:, 1])]
        discs = ax.fill(*outlines, facecolor=FIXED_COLOR, edgecolor="k", linewidth=linewidths,
                        gid="fixed grains")
        discs[0].set_label(f"fixed grains ({len(scene.fixed)})")
        handles.append(discs[0])
    if scene.walls == "smooth":
        lo, hi = sorted(ax.get_xlim())
        walls = [ax.plot([x, x], [max(0.0, y0), y1], color="k", lw=2.0, solid_capstyle="butt",
                         zorder=3, clip_on=False, gid="smooth wall")[0]
                 # on the axes' edge in a view of the whole bin: not clipped, so that the line
                 # shows whole over the spine (its y extent stays within the view)
                 for x in (0.0, Lx) if lo <= x <= hi]
        if walls:
            walls[0].set_label("smooth walls")
            handles.append(walls[0])
    return handles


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
