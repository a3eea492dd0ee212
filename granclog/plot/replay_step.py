"""One replayed time step as a figure: discs to scale, coloured by displacement or speed.

A :class:`FrameDrawer` draws the frames of a :class:`granclog.runner.frames.Replay`
on one Agg figure, one after the other (:mod:`granclog.plot.movie` animates
them); :func:`fig_replay_step` writes one frame as a PNG (``granclog replay
--png``), :func:`fig_replay_view` as a PNG and a PDF (``granclog plot
REPLAY.h5``, the views of :func:`views`: for every avalanche the frame before
its arch breaks and the one where it clogs again).  Every frame shows
the floor and the hole, the scene's fixed grains in grey and its smooth walls,
if any (:func:`granclog.plot.discs.draw_scene`, from the replay's config), the
grains (with their periodic images at the x boundaries, none across smooth
walls) coloured by their displacement since the frame's avalanche began
(``color="displacement"``) or by their speed over the time steps since the
frame before (``color="speed"``, in units of length per time step, at most
``delta``), with a colour bar; the grains that left in the avalanche so far
and were re-deposited in grey; the foot deleted at the break (outlined where
it was); the arch over the hole before the first break and at the end of
every avalanche (:func:`granclog.engine.arch.find_arch`, a line through the
centres of its grains); and a title with the avalanche, the time step within
it and on the engine's counter, and ``rho`` so far.  The first frame of an
avalanche is also the last of the one before: it is drawn as the one it is
asked for as (``avalanche``), by default as the end of the one before.  Not a
figure of the registry (:data:`granclog.plot.REGISTRY` draws from run files).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.collections import EllipseCollection
from matplotlib.colors import Normalize
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from . import REPLAY_COLORS
from ._style import new_fig, save
from .discs import draw_scene, floor_and_hole, periodic_discs, scene_of_config, view_top

__all__ = ["FrameDrawer", "fig_replay_step", "fig_replay_view", "views"]

_OUT, _FOOT, _ARCH = "#bdbdbd", "#d62828", "#f77f00"


class FrameDrawer:
    """Draws the frames of a replay on one figure, one at a time.

    Parameters
    ----------
    rep : granclog.runner.frames.Replay
        The replay.
    color : {"displacement", "speed"}
        What the colour of a grain shows (:data:`granclog.plot.REPLAY_COLORS`).
    region : tuple of float, optional
        ``(x0, x1, y0, y1)`` to zoom in on; default the whole bin width, from
        just below the floor to above the highest grain of any frame.
    width : float
        Figure width in inches.

    Attributes
    ----------
    fig : matplotlib.figure.Figure
        The figure (Agg canvas).
    scene : granclog.plot.discs.Scene
        The walls and fixed grains of the replay's config, drawn once (they never move).

    Raises
    ------
    ValueError
        An unknown ``color``.
    """

    def __init__(self, rep, *, color: str = "displacement", region=None, width: float = 6.0):
        if color not in REPLAY_COLORS:
            raise ValueError(f"color must be one of {', '.join(REPLAY_COLORS)}, got {color!r}")
        self.rep, self.color = rep, color
        cfg = rep.cfg
        self.r, self.Lx = float(cfg.grains.radius), float(cfg.bin.Lx)
        self.scene = scene_of_config(cfg)
        if region is None:
            top = max(float(rep.frames[:, :, 1].max()) + self.r, view_top(self.scene, self.r, self.Lx))
            region = (0.0, self.Lx, -1.0, top + 2.0 * self.r)
        x0, x1, y0, y1 = region
        self.cmap = colormaps["viridis"].with_extremes(bad=_OUT)
        self.norm = Normalize(0.0, self._vmax())
        self.fig = new_fig(width, min(max(width * (y1 - y0) / (x1 - x0) * 0.85 + 1.3, 3.0), 12.0))
        ax = self.ax = self.fig.add_subplot()
        floor_and_hole(ax, self.Lx, float(cfg.hole.R), cfg.hole.edge)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        self.fig.colorbar(ScalarMappable(self.norm, self.cmap), ax=ax, label=REPLAY_COLORS[color],
                          shrink=0.8, extend="max" if color == "displacement" else "neither")
        handles, _ = ax.get_legend_handles_labels()
        fixed = draw_scene(ax, self.scene, self.r, self.Lx, y0, y1, linewidths=0.2)
        handles += [Patch(fc=_OUT, ec="k", lw=0.3, label="left, re-deposited"),
                    Line2D([], [], color=_FOOT, ls="--", label="broken foot"),
                    Line2D([], [], color=_ARCH, marker="o", ms=3, label="arch")] + fixed
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4,
                  fontsize=7, frameon=False)
        self.title = ax.set_title("", fontsize=8)
        self._artists: list = []
        # the constrained layout settles over two draws (the equal aspect shrinks the axes after
        # the first, and the colour bar and legend follow them): draw once here, so that the
        # first frame saved is laid out as every later one (a movie's frame 0 does not jump)
        self.fig.canvas.draw()

    def _vmax(self) -> float:
        """The top of the colour scale: the largest displacement of the replay, or delta."""
        if self.color == "speed":
            return float(self.rep.cfg.dynamics.delta)
        top = max((np.nanmax(d, initial=0.0) for d in map(self.rep.displacement,
                                                         range(len(self.rep.frames)))), default=0.0)
        return top if top > 0 else 2.0 * self.r

    def draw(self, frame: int, avalanche=None) -> None:
        """Draw frame ``frame`` (replacing the one drawn before) as a frame of ``avalanche``
        (a :class:`granclog.runner.frames.ReplayedAvalanche`; default the one it belongs
        to), which it belongs to or is the first frame of: the pile before its break."""
        for a in self._artists:
            a.remove()
        rep, ax = self.rep, self.ax
        aval = rep.avalanche_of(frame) if avalanche is None else avalanche
        before = frame == aval.first
        values = (rep.displacement if self.color == "displacement" else rep.speed)(frame, aval)
        xy, grain = periodic_discs(rep.frames[frame], self.r, self.Lx, self.scene.walls)
        d = np.full(len(grain), 2.0 * self.r)
        discs = EllipseCollection(d, d, np.zeros(len(grain)), units="xy", offsets=xy,
                                  offset_transform=ax.transData,
                                  facecolors=self.cmap(self.norm(values[grain])),
                                  edgecolors="k", linewidths=0.2)
        ax.add_collection(discs)
        self._artists = [discs, ax.add_patch(Circle(aval.foot_xy, self.r, fill=False, ec=_FOOT, lw=1.2,
                                                    ls="-" if before else "--"))]
        arch = aval.arch_after if frame == aval.last else aval.arch_before if before else None
        if arch is not None:
            pts = rep.frames[frame][arch]
            self._artists += ax.plot(pts[:, 0], pts[:, 1], "-o", color=_ARCH, lw=1.5, ms=3)
        t0 = int(rep.frame_steps[aval.first])
        j, n = int(rep.frame_steps[frame]) - t0, int(rep.frame_steps[aval.last]) - t0
        when = ("before the arch breaks" if before else "clogged again" if frame == aval.last
                else f"time step {j}/{n}")
        self.title.set_text(f"avalanche {aval.step}: {when}  (t = {int(rep.frame_steps[frame])}), "
                            f"rho = {0 if before else int(rep.frame_rho[frame])}")


def _drawn(rep, frame: int, avalanche, color: str, region) -> FrameDrawer:
    drawer = FrameDrawer(rep, color=color, region=region)
    drawer.draw(frame, avalanche)
    return drawer


def fig_replay_step(rep, frame: int, path: Path, *, avalanche=None, color: str = "displacement",
                    region=None, dpi: int = 150) -> Path:
    """Draw frame ``frame`` of the replay ``rep`` as the PNG ``path`` (written to a temporary
    name beside it and renamed, so a failure leaves no partial PNG).

    Parameters
    ----------
    rep : granclog.runner.frames.Replay
        The replay.
    frame : int
        The frame (0: the pile before the first break).
    path : Path
        The PNG to write (its folder is created).
    avalanche : granclog.runner.frames.ReplayedAvalanche, optional
        As for :meth:`FrameDrawer.draw`.
    color, region
        As for :class:`FrameDrawer`.
    dpi : int
        Resolution.

    Returns
    -------
    Path
        ``path``.
    """
    drawer = _drawn(rep, frame, avalanche, color, region)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    try:
        drawer.fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def views(rep, frame: int | None = None) -> list[tuple]:
    """What ``granclog plot`` draws of the replay ``rep``: ``(name, frame, avalanche)``.

    Without ``frame``, for every traced avalanche ``K`` its first frame as
    ``replay_before_a<K>`` (the pile before its arch breaks) and its last as
    ``replay_clog_a<K>`` (where it clogs again); with ``frame``, that frame as
    ``replay_t<T>`` (``T`` its time step), drawn as the frame of the avalanche
    it belongs to.
    """
    if frame is not None:
        return [(f"replay_t{int(rep.frame_steps[frame])}", frame, None)]
    return [(f"replay_{what}_a{a.step}", f, a) for a in rep.avalanches
            for what, f in (("before", a.first), ("clog", a.last))]


def fig_replay_view(rep, figdir: Path, *, name: str, frame: int, avalanche=None,
                    color: str = "displacement", region=None) -> list[Path]:
    """Draw frame ``frame`` of ``rep`` (as for :func:`fig_replay_step`) as
    ``figdir/name.png`` (150 dpi, the pixels of :func:`fig_replay_step`) and ``.pdf``.

    Returns
    -------
    list of Path
        The PNG and the PDF.
    """
    return save(_drawn(rep, frame, avalanche, color, region).fig, Path(figdir), name)
