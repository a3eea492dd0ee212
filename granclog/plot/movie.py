"""The movie of a replay: every frame of a :class:`granclog.runner.frames.Replay`
drawn by :class:`granclog.plot.replay_step.FrameDrawer` (the scene's fixed grains in
grey and its smooth walls in every frame, drawn once), written with
:mod:`matplotlib.animation`: an MP4 (``FFMpegWriter``) when ffmpeg is on the
PATH, else a GIF (``PillowWriter``; Pillow comes with matplotlib).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from matplotlib.animation import FFMpegWriter, PillowWriter

from granclog.progress import Progress

from .replay_step import FrameDrawer

__all__ = ["movie_suffix", "write_movie"]


def movie_suffix() -> str:
    """``".mp4"`` when ffmpeg is on the PATH, else ``".gif"``."""
    return ".mp4" if shutil.which("ffmpeg") and FFMpegWriter.isAvailable() else ".gif"


def write_movie(rep, stem, *, color: str = "displacement", region=None, fps: int = 10,
                dpi: int = 80, quiet: bool = True) -> Path:
    """Write the movie of ``rep`` to ``stem`` + :func:`movie_suffix`, one frame per frame.

    The movie is written to a temporary name beside it and renamed when
    complete, so a failure leaves no partial movie.

    Parameters
    ----------
    rep : granclog.runner.frames.Replay
        The replay.
    stem : str or Path
        The movie's path without its suffix (its folder is created).
    color, region
        As for :class:`granclog.plot.replay_step.FrameDrawer`.
    fps : int
        Frames per second.
    dpi : int
        Resolution (the figure is 6 inches wide).
    quiet : bool
        No progress bar (otherwise one on stderr while rendering).

    Returns
    -------
    Path
        The movie written.
    """
    suffix = movie_suffix()
    out = Path(f"{stem}{suffix}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{os.getpid()}{suffix}")
    drawer = FrameDrawer(rep, color=color, region=region)
    writer = FFMpegWriter(fps=fps) if suffix == ".mp4" else PillowWriter(fps=fps)
    try:
        with Progress("rendering", len(rep.frames), unit="frame", quiet=quiet) as bar:
            with writer.saving(drawer.fig, tmp, dpi):
                for frame in range(len(rep.frames)):
                    drawer.draw(frame)
                    writer.grab_frame()
                    bar.update(1)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out
