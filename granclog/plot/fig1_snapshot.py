"""Fig. 1: the discs to scale, the hole marked, never-disturbed grains shaded, h(x); the
scene's fixed grains in grey and its smooth walls, if any (:func:`granclog.plot.discs.draw_scene`)."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.collections import EllipseCollection
from matplotlib.patches import Patch

from granclog.analysis.summary import Snapshot, snapshot

from ._style import new_fig, save, setting_note
from .discs import Scene, draw_scene, floor_and_hole, periodic_discs, scene_of_run, view_top

_STILL, _MOVED = "#264653", "#e9c46a"


def steps(numbers) -> list:
    """One drawing step (a callable of the figure folder that writes one
    figure) per group of ``numbers`` (:class:`granclog.analysis.summary.Summary`)
    that holds positions: its first run, ``fig1_snapshot_<tag>``."""
    snaps = [(g, snapshot(g.first)) for g in numbers.groups]
    return [partial(draw, s, name=f"fig1_snapshot_{g.tag}", scene=scene_of_run(g.first))
            for g, s in snaps if s is not None]


def fig_snapshot(run, figdir: Path, name: str | None = None, profile: bool = True) -> list[Path]:
    """Fig. 1: the discs to scale, the hole marked, never-disturbed grains shaded, the
    scene's fixed grains in grey and its smooth walls (:func:`granclog.plot.discs.scene_of_run`).

    Parameters
    ----------
    run : RunData
        The run drawn (its current positions).
    figdir : Path
        Folder of the figure (created).
    name : str, optional
        File stem; default ``fig1_snapshot_N<n>_Lx<Lx>_R<R>``.
    profile : bool
        Also draw the surface profile h(x).

    Returns
    -------
    list of Path
        The PNG and PDF written; empty when the run holds no positions.

    Notes
    -----
    Grains are shaded by ``moved_since`` only once the run has measured
    avalanches (stage ``"measure"`` or ``"done"``).
    """
    s = snapshot(run, profile)
    if s is None:
        return []
    return draw(s, figdir, name or f"fig1_snapshot_N{len(s.positions)}_Lx{s.Lx:g}_R{s.R:g}",
                scene=scene_of_run(run))


def draw(s: Snapshot, figdir: Path, name: str, scene: Scene | None = None) -> list[Path]:
    """Draw the numbers of :func:`granclog.analysis.summary.snapshot` as ``figdir/name``
    (the title adds the keys of its ``_<key>=<value>`` parts), in the bin of ``scene``
    (default the paper's: periodic, no fixed grains)."""
    return save(_figure(s, setting_note(name), scene), figdir, name)


def _figure(s: Snapshot, note: str = "", scene: Scene | None = None):
    scene = scene or Scene()
    pos, r, Lx = s.positions, s.radius, s.Lx
    ymax = max(float(pos[:, 1].max() + r), view_top(scene, r, Lx)) + 2 * r
    w = float(np.clip(Lx / 8.0, 6.0, 14.0))      # keep discs a few pixels wide in wide bins
    h = min(max(w * ymax / Lx * 0.92 + 0.8, 3.0), 14.0)
    fig = new_fig(w, h)
    ax = fig.add_subplot()
    xy, grain = periodic_discs(pos, r, Lx, scene.walls)
    colors = np.where(s.moved[grain], _MOVED, _STILL) if s.measured else np.full(len(grain), _MOVED)
    d = np.full(len(grain), 2 * r)
    ax.add_collection(EllipseCollection(d, d, np.zeros(len(grain)), units="xy", offsets=xy,
                                        offset_transform=ax.transData, facecolors=colors,
                                        edgecolors="k", linewidths=0.25))
    floor_and_hole(ax, Lx, s.R, s.edge)
    if s.profile is not None:
        ax.step(*s.profile, where="mid", color="#2a9d8f", lw=1.0, label="surface h(x)")
    handles, _ = ax.get_legend_handles_labels()
    ax.set_xlim(0, Lx)
    fixed = draw_scene(ax, scene, r, Lx, -1.0, ymax)
    if s.measured:
        handles = [Patch(fc=_STILL, ec="k", lw=0.3, label=f"never moved ({s.n_still})"),
                   Patch(fc=_MOVED, ec="k", lw=0.3, label="moved since measuring")] + handles
    handles += fixed
    # below the x axis, so that it never hides grains
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.5 / h - 0.02), ncol=2,
              fontsize=7, frameon=False)
    ax.set_ylim(-1.0, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"N = {len(pos)}, $L_x$ = {Lx:g}, R = {s.R:g}, r = {r:.4g}{note}; "
                 f"{s.n_avalanches} avalanches measured ({s.stage})", fontsize=8)
    return fig
