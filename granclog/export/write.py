"""The export itself: check everything, then stream the frames into a temporary file
beside the output and rename it onto the output."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from granclog.errors import ConfigError
from granclog.progress import Progress
from granclog.store.atomic import fsync_dir, unlink_quietly

from .formats import WRITERS, written_by_export
from .frames import Frames, open_frames, pick

__all__ = ["Exported", "export", "check_output"]


@dataclass(frozen=True)
class Exported:
    """What :func:`export` wrote: the file, its format, and the steps of its frames."""

    path: Path
    format: str
    steps: tuple


def check_output(out) -> Path:
    """``out`` as a Path, if an export may write it: absent, or a file an export wrote.

    Raises
    ------
    ConfigError
        (``-o``) a folder, or a file that ``granclog export`` did not write.
    """
    out = Path(out)
    if out.is_dir():
        raise ConfigError("-o", f"{out} is a folder")
    if out.exists() and not written_by_export(out):
        raise ConfigError("-o", f"{out} exists and was not written by `granclog export`; "
                          "move it away or choose another name")
    return out


def export(path, out, fmt: str, *, frames: str = "all", avalanche: int | None = None,
           quiet: bool = True) -> Exported:
    """Write the frames of a run file or replay file in ``fmt`` to ``out``.

    Every check comes before anything is written; the frames go to
    ``OUT.tmp<pid>`` beside ``out``, which is fsynced and renamed onto ``out``
    (so ``out`` is either what it was or the whole export).

    Parameters
    ----------
    path : str or Path
        A run file (its snapshots) or a replay file (its frames).
    out : str or Path
        The file to write: absent, or written by an earlier export (replaced).
    fmt : str
        A name of :data:`granclog.export.FORMATS`.
    frames : str
        ``all``, ``last``, ``S`` or ``S0:S1`` (:func:`granclog.export.frames.pick`).
    avalanche : int, optional
        A replay file only: the frames of this avalanche.
    quiet : bool
        No progress bar.

    Returns
    -------
    Exported

    Raises
    ------
    ConfigError
        A bad format, frame choice, avalanche or output; FileFormatError: a
        file that is neither a run file nor a replay file, or a damaged one.
    """
    if fmt not in WRITERS:
        raise ConfigError("--format", f"{fmt!r} is not a format; choose one of {', '.join(WRITERS)}")
    src = open_frames(path, avalanche)
    what = f"{'replay ' if src.scene.file_type.endswith('replay') else ''}{path}"
    picked = pick(src.steps, frames, what)
    out = check_output(out)
    if fmt == "gsd":
        from .gsdfile import require_gsd

        require_gsd()
    out.parent.mkdir(parents=True, exist_ok=True)
    _stream(src, picked, out, fmt, quiet)
    return Exported(out, fmt, tuple(int(s) for s in src.steps[picked]))


def _stream(src: Frames, picked, out: Path, fmt: str, quiet: bool) -> None:
    """Write the picked frames to ``OUT.tmp<pid>``, fsync it, rename it onto ``out``."""
    tmp = out.with_name(f"{out.name}.tmp{os.getpid()}")
    try:
        writer = WRITERS[fmt](tmp, src.scene)
        try:
            with Progress("export", src.work(picked), unit="frame", quiet=quiet) as bar:
                for frame in src.iterate(picked, lambda: bar.update(1)):
                    writer.write(frame)
        finally:
            writer.close()
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, out)
    except BaseException:       # an error, a full disk, Ctrl-C: no half-written file stays
        unlink_quietly(tmp)
        raise
    fsync_dir(out)
