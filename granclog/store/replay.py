"""Replay files: the frames and time steps of replayed avalanches, as H5MD.

:func:`write_replay` writes what :func:`granclog.runner.replay.replay` returned
(a :class:`granclog.runner.frames.Replay`); :func:`read_replay_file` reads a
replay file back, checked, as :class:`ReplayFile`, from which
:func:`granclog.runner.replay.read_replay` rebuilds the rest of the replay
(the frames' avalanches and the arches).  :func:`write_replay` describes the
layout.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granclog import MODEL_VERSION
from granclog.errors import FileFormatError, ModelVersionError
from granclog.records import RECORD_FIELDS

from .layout import write_h5md_file

__all__ = ["EVENT_LISTS", "FILE_TYPE", "TABLE", "ReplayFile", "damaged_replay", "is_replay_file",
           "read_replay_file", "write_replay"]

#: the per-time-step event lists of a replay: grains that moved, left, were re-deposited
EVENT_LISTS = ("moved", "left", "redeposited")

#: the root attribute ``file_type`` of a replay file (run files have ``"granclog run"``)
FILE_TYPE = "granclog replay"

#: the columns of a replay file's table of avalanches, ``/replay/avalanches`` (:func:`write_replay`)
TABLE = ("step", "foot_grain", "foot_xy", "first_frame", "last_frame",
         *(f"record/{name}" for name in RECORD_FIELDS))


def write_replay(rep, path, *, author: str | None = None) -> Path:
    """Write the frames and time steps of ``rep`` as H5MD to ``path`` (atomically).

    Layout: ``/h5md``, ``/parameters`` and ``/particles/grains/box`` as in the
    run file; ``/particles/grains/position/{value,step,time}`` the frames
    (``[F, N, 2]``; ``step`` the time step counter, ``time`` the same as
    float64); ``/observables/{avalanche,rho,n_moved,n_left,n_redeposited}``
    one row per time step (sharing one ``step`` and ``time``);
    ``/observables/{moved,left,redeposited}`` one row per grain and time step
    (its ``step`` and ``time``); ``/replay`` attrs ``source``,
    ``first_avalanche``, ``count``, ``start_snapshot`` (-1: the deposit), ``frames_every``,
    ``model_version``, and ``/replay/avalanches`` one row per traced
    avalanche (the columns :data:`TABLE`): ``step``, ``foot_grain`` (the grain deleted at the break),
    ``foot_xy`` (``[A, 2]``, where it was), ``first_frame`` and
    ``last_frame`` (the frames of the pile before its break and at its end),
    and ``record/<name>`` its record (:data:`granclog.records.RECORD_FIELDS`).
    The arches are not stored: :func:`granclog.runner.replay.read_replay` finds
    them on the frames.

    Parameters
    ----------
    rep : granclog.runner.frames.Replay
        What :func:`granclog.runner.replay.replay` returned.
    path : str or Path
        The file to write (replaced).
    author : str, optional
        ``/h5md/author`` (default: the config's ``output.author``, else
        :func:`granclog.store.default_author`).

    Returns
    -------
    Path
        ``path``.
    """
    ev = rep.events
    times = ev.steps.astype(np.float64)

    def fill(f):
        pos = f["particles/grains"].create_group("position")
        pos.create_dataset("value", data=rep.frames, chunks=(1,) + rep.frames.shape[1:])
        pos.create_dataset("step", data=rep.frame_steps)
        pos.create_dataset("time", data=rep.frame_steps.astype(np.float64))
        obs = f.create_group("observables")
        series = {"avalanche": ev.avalanche, "rho": ev.rho,
                  **{f"n_{n}": ev.lists[n][1] for n in EVENT_LISTS}}
        clock = None
        for name, value in series.items():
            el = obs.create_group(name)
            el.create_dataset("value", data=value)
            if clock is None:
                clock = (el.create_dataset("step", data=ev.steps), el.create_dataset("time", data=times))
            else:
                el["step"], el["time"] = clock
        for name in EVENT_LISTS:
            grains, counts = ev.lists[name]
            el = obs.create_group(name)
            el.create_dataset("value", data=grains)
            el.create_dataset("step", data=np.repeat(ev.steps, counts))
            el.create_dataset("time", data=np.repeat(times, counts))
        meta = f.create_group("replay")
        meta.attrs.update(source=str(rep.source), first_avalanche=rep.avalanches[0].step,
                          count=len(rep.avalanches), start_snapshot=rep.start,
                          frames_every=rep.every, model_version=MODEL_VERSION)
        table = meta.create_group("avalanches")
        for name, column in _table(rep.avalanches).items():
            table.create_dataset(name, data=column)

    path = Path(path)
    write_h5md_file(path, rep.cfg, fill, file_type=FILE_TYPE,
                    author=author or rep.cfg.output.author or None)
    return path


def _table(avalanches) -> dict[str, np.ndarray]:
    """The columns :data:`TABLE` of the traced ``avalanches``, one row each."""
    rows = [(a.step, a.foot, a.foot_xy, a.first, a.last, *a.record) for a in avalanches]
    return {name: np.array(column, np.float64 if name == "foot_xy" else np.int64)
            for name, column in zip(TABLE, zip(*rows))}


def _file_type(f) -> str:
    value = f.attrs.get("file_type", "")
    return value.decode() if isinstance(value, bytes) else str(value)


def is_replay_file(path) -> bool:
    """Whether ``path`` is an HDF5 file of :data:`FILE_TYPE` (False for anything else,
    a file that cannot be opened included).  Judges nothing else of it."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return _file_type(f) == FILE_TYPE
    except Exception:  # noqa: BLE001 - not HDF5, not there, unreadable: not a replay file
        return False


@dataclass
class ReplayFile:
    """What a replay file holds (:func:`write_replay`), read and checked by :func:`read_replay_file`.

    Attributes
    ----------
    source : Path
        The run file replayed (``/replay@source``).
    cfg : granclog.config.Config
        Its config (``/parameters``).
    start : int
        The snapshot the replay started from, -1 for the deposit.
    every : int
        The frames kept (every ``every``-th time step and each avalanche's last).
    frames : ndarray
        ``(F, N, 2)`` the pile of every frame.
    frame_steps : ndarray
        ``(F,)`` int64: the time step counter of each frame.
    steps, avalanche, rho : ndarray
        ``(T,)`` int64 each: every time step's counter, avalanche and grains
        out so far (:class:`granclog.runner.frames.StepEvents`).
    lists : dict
        :data:`EVENT_LISTS` name -> ``(grains, counts)`` of every time step.
    table : dict
        :data:`TABLE` name -> column: one row per traced avalanche.
    """

    source: Path
    cfg: object
    start: int
    every: int
    frames: np.ndarray
    frame_steps: np.ndarray
    steps: np.ndarray
    avalanche: np.ndarray
    rho: np.ndarray
    lists: dict
    table: dict


@contextmanager
def damaged_replay(path: Path):
    """Any error inside but a :class:`FileFormatError` (a missing element, a bad shape or
    index) becomes one: a damaged replay file ``path``, in one line naming it."""
    try:
        yield
    except FileFormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - a missing element, a bad shape or index
        raise FileFormatError(f"{path}: damaged granclog replay file: {type(exc).__name__}: "
                              f"{exc}") from None


def read_replay_file(path) -> ReplayFile:
    """What the replay file ``path`` holds (:func:`write_replay`), checked.

    Parameters
    ----------
    path : str or Path
        A replay file of this model version.

    Returns
    -------
    ReplayFile

    Raises
    ------
    FileFormatError
        Not a replay file, or a damaged one (one line naming the file);
        :class:`granclog.errors.ModelVersionError` for a replay of another
        model version.
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except Exception as exc:  # noqa: BLE001 - truncated or not HDF5
        raise FileFormatError(f"{path}: cannot open as HDF5 (truncated or corrupt file?): {exc}") \
            from None
    with f:
        if _file_type(f) != FILE_TYPE:
            raise FileFormatError(f"{path}: not a granclog replay file (`granclog replay` writes them)")
        with damaged_replay(path):
            return _read(f, path)


def _read(f, path: Path) -> ReplayFile:
    """The replay file ``f``, open (:func:`read_replay_file`)."""
    from granclog.config import parse_config

    meta = f["replay"]
    version = int(meta.attrs["model_version"])
    if version != MODEL_VERSION:
        raise ModelVersionError(f"{path}: a replay made by model version {version}, this granclog runs "
                                f"model version {MODEL_VERSION}; cannot draw it")
    if "avalanches" not in meta:
        raise FileFormatError(f"{path}: a replay file without its table of avalanches (written before "
                              "granclog plot drew replays); run the same granclog replay again")
    par = f["parameters"]
    cfg = parse_config(par.attrs["toml"], origin=f"{path}:/parameters")
    object.__setattr__(cfg, "source_toml", par.attrs.get("source_toml", par.attrs["toml"]))
    pos, obs = f["particles/grains/position"], f["observables"]
    stored = ReplayFile(source=Path(meta.attrs["source"]), cfg=cfg, start=int(meta.attrs["start_snapshot"]),
                        every=int(meta.attrs["frames_every"]), frames=pos["value"][()],
                        frame_steps=pos["step"][()], steps=obs["rho/step"][()],
                        avalanche=obs["avalanche/value"][()], rho=obs["rho/value"][()],
                        lists={n: (obs[f"{n}/value"][()], obs[f"n_{n}/value"][()]) for n in EVENT_LISTS},
                        table={name: meta["avalanches"][name][()] for name in TABLE})
    _check(path, stored)
    return stored


def _check(path: Path, r: ReplayFile) -> None:
    """Refuse a replay file whose parts do not fit together (FileFormatError naming the file)."""
    def damaged(what: str) -> FileFormatError:
        return FileFormatError(f"{path}: damaged granclog replay file: {what}")

    frames, frame_steps, tab, N = r.frames, r.frame_steps, r.table, int(r.cfg.grains.N)
    if frames.ndim != 3 or frames.shape[1:] != (N, 2) or len(frame_steps) != len(frames):
        raise damaged(f"frames of shape {frames.shape} with {len(frame_steps)} steps, "
                      f"for N = {r.cfg.grains.N}")
    n = len(tab["step"])
    if not n or any(len(v) != n for v in tab.values()) or tab["foot_xy"].shape != (n, 2):
        raise damaged("its table of avalanches is empty or has columns of different lengths")
    first, last = tab["first_frame"], tab["last_frame"]
    if not (first[0] == 0 and last[-1] == len(frames) - 1 and (first < last).all()
            and np.array_equal(first[1:], last[:-1])):
        raise damaged("the frames of its avalanches do not follow one another")
    T = len(r.steps)
    if (len(r.avalanche) != T or len(r.rho) != T
            or any(len(c) != T or c.sum() != len(g) for g, c in r.lists.values())):
        raise damaged("the event lists of its time steps do not fit their counts")
    if (not (np.diff(frame_steps) > 0).all() or not (np.diff(r.steps) > 0).all()
            or not (np.diff(r.avalanche) >= 0).all()
            or not np.array_equal(np.unique(r.avalanche), tab["step"])):
        raise damaged("its frames, time steps and avalanches are out of order")
    grains = (tab["foot_grain"], *(g for g, _ in r.lists.values()))
    if any(((g < 0) | (g >= N)).any() for g in grains):
        raise damaged(f"a grain index outside 0 .. {N - 1}")
