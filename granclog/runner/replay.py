"""Replay: recompute avalanches of a run file from a snapshot, bit for bit, time step by time step.

A snapshot at step ``s`` holds the pile at the end of avalanche ``s`` and
(since replay exists) the engine state that avalanche ``s + 1`` depends on
(:class:`granclog.store.SnapshotStates`).  Every random number of the model is
a function of (seed, counters), so an engine restored from it with the run's
own parameters makes exactly the avalanches ``s + 1, s + 2, ...`` that the run
made.  :func:`replay` starts from the last snapshot before the first avalanche
asked for or, where no snapshot with a replay state precedes it (the first
``snapshot_every`` measured avalanches, a file with ``snapshot_every = 0``, one
written before replay), from the run's own beginning: the deposit and the
burn-in, rebuilt from the seed as the run made them.  It runs every avalanche
up to the last one asked for, checks each against the file's record (``rho``,
``duration``, ``moves``, ``foot`` and the time step counter at its end; the
burn-in's where the file kept them) and every snapshot it passes against the
stored positions (and replay state): a difference is a :class:`ReplayMismatchError`.
The avalanches asked for are traced (:class:`granclog.engine.Trace`), and the
pile is rebuilt after every one of their time steps (:mod:`granclog.runner.frames`).
:func:`write_replay` writes those frames, what happened in every time step and
a table of the avalanches as H5MD (:func:`granclog.store.write_h5md_file`
writes the header); :func:`read_replay` rebuilds the :class:`Replay` from such
a file, equal to the one written (the arches recomputed from the frames, which
is exact and takes about a millisecond an arch), so that ``granclog plot``
draws from the file what ``granclog replay --png`` draws.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granclog import MODEL_VERSION
from granclog.errors import ConfigError, EngineError, FileFormatError, GranclogError, ModelVersionError
from granclog.progress import Progress
from granclog.records import RECORD_FIELDS, AvalancheRecord
from granclog.store import load_run, read_snapshot, require_model_version, write_h5md_file

from .frames import (EVENT_LISTS, FrameBuilder, Replay, ReplayedAvalanche, StepEvents, arch_of,
                     frame_columns)

__all__ = ["ReplayMismatchError", "replay", "write_replay", "read_replay", "is_replay_file", "CHECKED",
           "FILE_TYPE", "TABLE"]

#: the series of the run file's records that every replayed avalanche must reproduce
CHECKED = ("rho", "duration", "moves", "foot")

#: the root attribute ``file_type`` of a replay file (run files have ``"granclog run"``)
FILE_TYPE = "granclog replay"

#: the columns of a replay file's table of avalanches, ``/replay/avalanches`` (:func:`write_replay`)
TABLE = ("step", "foot_grain", "foot_xy", "first_frame", "last_frame",
         *(f"record/{name}" for name in RECORD_FIELDS))


class ReplayMismatchError(GranclogError):
    """A replayed avalanche or snapshot differs from what the run file holds."""


class _Records:
    """The run file's records of every avalanche (burn-in and measured), by step."""

    def __init__(self, data):
        self.path = data.path
        self.steps = np.concatenate([data.burnin_steps, data.observable_steps]).astype(np.int64)
        self.times = np.concatenate([data.burnin_times, data.observable_times])
        self.values = {n: np.concatenate([data.burnin.get(n, np.zeros(0, np.int64)),
                                          data.observables[n]]) for n in CHECKED}

    def has(self, step: int) -> bool:
        """Whether the file records avalanche ``step``."""
        return bool((self.steps == step).any())

    def check(self, step: int, rec, time: int) -> None:
        """Raise :class:`ReplayMismatchError` unless avalanche ``step`` replayed as recorded."""
        hit = np.flatnonzero(self.steps == step)
        if not hit.size:
            raise FileFormatError(f"{self.path}: holds no record of avalanche {step} to check its "
                                  "replay against")
        k = int(hit[0])
        got = {**{n: int(getattr(rec, n)) for n in CHECKED}, "time": time}
        want = {**{n: int(self.values[n][k]) for n in CHECKED}, "time": self.times[k]}
        for name in got:
            if got[name] != want[name]:
                raise ReplayMismatchError(
                    f"{self.path}: avalanche {step} replays with {name} = {got[name]:g}, the file "
                    f"records {want[name]:g}: the file does not hold what its own parameters make "
                    "(edited or damaged); nothing written")


def _start_engine(data, cfg, step: int):
    """The engine at the end of avalanche ``step``, from the snapshot and its replay state."""
    from granclog.engine import Engine

    st = data.snapshot_states.at(step)
    try:
        eng = Engine.from_snapshot(cfg.engine_params(), cfg.seed, cfg.measure_spec(),
                                   read_snapshot(data.path, step), st["counters"], st["candidates"],
                                   bool(st["opened"]))
    except (EngineError, ValueError, IndexError) as exc:
        raise FileFormatError(f"{data.path}: damaged run file: the snapshot of avalanche {step} "
                              f"cannot be restored ({type(exc).__name__}: {exc})") from None
    if eng.counters["avalanches"] != step + 1:
        raise FileFormatError(f"{data.path}: damaged run file: the replay state of the snapshot of "
                              f"avalanche {step} counts {eng.counters['avalanches']} avalanches")
    return eng


def _check_range(data, first: int, last: int) -> None:
    """Refuse avalanches ``first .. last`` unless the file measured every one of them
    (ConfigError keyed ``--avalanche``)."""
    measured = data.observable_steps
    if not len(measured):
        raise ConfigError("--avalanche", f"{first}: {data.path} holds no measured avalanche yet (stage "
                          f"{data.stage!r}); `granclog run` measures them")
    lo, hi = int(measured[0]), int(measured[-1])
    if first < lo or last > hi:
        asked = f"{first}" if first == last else f"{first} .. {last}"
        raise ConfigError("--avalanche", f"{asked}: {data.path} measured the avalanches {lo} .. {hi}; "
                          "ask for avalanches among those")


def _start_step(data, first: int) -> int | None:
    """The last snapshot with a replay state before avalanche ``first`` (None: none)."""
    steps = data.snapshot_states.steps
    before = steps[steps < first]
    return int(before[-1]) if before.size else None


def _from_deposit(data, cfg, records: _Records, bar):
    """The engine at the end of the burn-in, rebuilt from the seed: the deposit, the opening
    flow and the burn-in avalanches (each checked against its record where the file kept it)."""
    from granclog.engine import Engine

    from .protocol import burn_in

    eng = Engine(cfg.engine_params(), cfg.seed, cfg.measure_spec())
    eng.deposit(cfg.grains.N)
    p = cfg.protocol
    for rec in burn_in(eng, p.burnin_avalanches, p.burnin_outflow):
        step = eng.counters["avalanches"] - 1
        if records.has(step):
            records.check(step, rec, eng.counters["step"])
        bar.update(1)
    burnin = int(data.counters.get("burnin_avalanches", -1))
    if eng.counters["avalanches"] != burnin + 1:
        raise ReplayMismatchError(f"{data.path}: the burn-in replays with {eng.counters['avalanches'] - 1} "
                                  f"avalanches, the file counts {burnin}: the file does not hold what its "
                                  "own parameters make (edited or damaged); nothing written")
    return eng


def _plan_note(data, cfg, first: int, start: int | None) -> str:
    """One line: where the replay starts and how many avalanches it recomputes before ``first``."""
    if start is None:
        return (f"granclog replay: no snapshot of {data.path} precedes avalanche {first}: starting from "
                f"the deposit of {cfg.grains.N} grains, {first} avalanches (0 .. {first - 1}) to "
                "recompute first")
    n = first - start - 1
    return (f"granclog replay: starting from the snapshot of avalanche {start}, {n} "
            f"avalanche{'s' if n != 1 else ''} to recompute first")


def replay(path, first: int, count: int = 1, *, every: int = 1, quiet: bool = True, say=None) -> Replay:
    """Replay avalanches ``first .. first + count - 1`` of the run file ``path``.

    Parameters
    ----------
    path : str or Path
        A run file of this model version.
    first : int
        The first avalanche to trace (the run file's step clock).
    count : int
        How many avalanches to trace.
    every : int
        Keep every ``every``-th time step as a frame (and each avalanche's last).
    quiet : bool
        No progress bar.
    say : callable, optional
        Called with one line, before the work: where the replay starts (a
        snapshot, or the deposit) and how many avalanches it recomputes
        before ``first``.

    Returns
    -------
    Replay
        Its ``start`` is the snapshot it started from, -1 for the deposit.

    Raises
    ------
    FileFormatError
        Not a run file, or a damaged one;
        :class:`granclog.errors.ModelVersionError` for another model version.
    ConfigError
        ``first``, ``count`` or ``every`` out of range (keyed by the CLI's
        options ``--avalanche``, ``--count``, ``--frames``): the avalanches
        asked for must be measured ones.
    ReplayMismatchError
        A replayed avalanche or snapshot differs from the file.
    """
    if count < 1:
        raise ConfigError("--count", f"must be at least 1, got {count}")
    if every < 1:
        raise ConfigError("--frames", f"every must be at least 1, got {every}")
    data = load_run(path, arrays=False)
    require_model_version(data, "replay")
    cfg = data.config_obj()
    last = first + count - 1
    _check_range(data, first, last)
    start = _start_step(data, first)
    if say is not None:
        say(_plan_note(data, cfg, first, start))
    records = _Records(data)
    begin = -1 if start is None else start
    snaps = {int(s) for s in data.snapshot_steps if begin < s <= last}
    from granclog.engine import Trace

    trace = Trace()
    with Progress("replay", last - begin, unit="aval", quiet=quiet) as bar:
        eng = _start_engine(data, cfg, start) if start is not None else _from_deposit(data, cfg, records, bar)
        for step in range(eng.counters["avalanches"], last + 1):
            if step == first:
                rebuild = FrameBuilder(eng.positions, every)
            t0 = eng.counters["step"]
            rec = eng.avalanche(trace=trace if step >= first else None)
            records.check(step, rec, eng.counters["step"])
            if step >= first:
                rebuild.avalanche(step, rec, trace, t0, eng.counters["step"] - t0, cfg)
            if step in snaps:
                _check_snapshot(data, step, eng)
            bar.update(1)
    return rebuild.result(data.path, cfg, begin)


def _check_snapshot(data, step: int, eng) -> None:
    """The replayed pile and engine state at the end of avalanche ``step`` equal the snapshot's."""
    if not np.array_equal(read_snapshot(data.path, step), eng.positions):
        raise ReplayMismatchError(f"{data.path}: the replayed pile at the end of avalanche {step} "
                                  "differs from its snapshot: the file does not hold what its own "
                                  "parameters make (edited or damaged); nothing written")
    if step in data.snapshot_states.steps:
        st, now = data.snapshot_states.at(step), eng.state_dict()
        if not (np.array_equal(st["counters"], now["counters"])
                and np.array_equal(st["candidates"], now["candidates"])):
            raise ReplayMismatchError(f"{data.path}: the replayed engine state at the end of "
                                      f"avalanche {step} differs from its snapshot's; nothing written")


def write_replay(rep: Replay, path, *, author: str | None = None) -> Path:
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
    The arches are not stored: :func:`read_replay` finds them on the frames.

    Parameters
    ----------
    rep : Replay
        What :func:`replay` returned.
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


def read_replay(path) -> Replay:
    """The :class:`Replay` a replay file holds (:func:`write_replay`), rebuilt.

    Equal to the replay written: the same frames, time steps, events, traced
    avalanches and their arches (found again with :func:`granclog.runner.frames.arch_of`
    on the stored frames, which are the replayed piles bit for bit).

    Parameters
    ----------
    path : str or Path
        A replay file of this model version.

    Returns
    -------
    Replay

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
        try:
            return _read_replay(f, path)
        except FileFormatError:
            raise
        except Exception as exc:  # noqa: BLE001 - a missing element, a bad shape or index
            raise FileFormatError(f"{path}: damaged granclog replay file: {type(exc).__name__}: "
                                  f"{exc}") from None


def _read_replay(f, path: Path) -> Replay:
    """The replay of the open replay file ``f`` (:func:`read_replay`)."""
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
    frames, frame_steps = pos["value"][()], pos["step"][()]
    events = StepEvents(obs["rho/step"][()], obs["avalanche/value"][()], obs["rho/value"][()],
                        {n: (obs[f"{n}/value"][()], obs[f"n_{n}/value"][()]) for n in EVENT_LISTS})
    tab = {name: meta["avalanches"][name][()] for name in TABLE}
    _check_replay(path, cfg, frames, frame_steps, events, tab)
    owner, rho, out = frame_columns(frame_steps, events, int(cfg.grains.N))
    if not np.array_equal(owner[tab["last_frame"]], tab["step"]):
        raise FileFormatError(f"{path}: damaged granclog replay file: the last frames of its avalanches "
                              "belong to other avalanches")
    avalanches = []
    for step, foot, xy, a, b, *record in zip(*tab.values()):
        avalanches.append(ReplayedAvalanche(int(step), AvalancheRecord(*map(int, record)), int(foot),
                                            xy.copy(), int(a), int(b), arch_of(frames[a], cfg),
                                            arch_of(frames[b], cfg)))
    return Replay(source=Path(meta.attrs["source"]), cfg=cfg, start=int(meta.attrs["start_snapshot"]),
                  every=int(meta.attrs["frames_every"]), avalanches=avalanches, frames=frames,
                  frame_steps=frame_steps, frame_avalanche=owner, frame_rho=rho, frame_out=out,
                  events=events)


def _check_replay(path: Path, cfg, frames, frame_steps, events: StepEvents, tab: dict) -> None:
    """Refuse a replay file whose parts do not fit together (FileFormatError naming the file)."""
    def damaged(what: str) -> FileFormatError:
        return FileFormatError(f"{path}: damaged granclog replay file: {what}")

    if frames.ndim != 3 or frames.shape[1:] != (int(cfg.grains.N), 2) or len(frame_steps) != len(frames):
        raise damaged(f"frames of shape {frames.shape} with {len(frame_steps)} steps, "
                      f"for N = {cfg.grains.N}")
    n = len(tab["step"])
    if not n or any(len(v) != n for v in tab.values()) or tab["foot_xy"].shape != (n, 2):
        raise damaged("its table of avalanches is empty or has columns of different lengths")
    first, last = tab["first_frame"], tab["last_frame"]
    if not (first[0] == 0 and last[-1] == len(frames) - 1 and (first < last).all()
            and np.array_equal(first[1:], last[:-1])):
        raise damaged("the frames of its avalanches do not follow one another")
    T = len(events.steps)
    if (len(events.avalanche) != T or len(events.rho) != T
            or any(len(c) != T or c.sum() != len(g) for g, c in events.lists.values())):
        raise damaged("the event lists of its time steps do not fit their counts")
    if (not (np.diff(frame_steps) > 0).all() or not (np.diff(events.steps) > 0).all()
            or not (np.diff(events.avalanche) >= 0).all()
            or not np.array_equal(np.unique(events.avalanche), tab["step"])):
        raise damaged("its frames, time steps and avalanches are out of order")
    N = int(cfg.grains.N)
    grains = (tab["foot_grain"], *(g for g, _ in events.lists.values()))
    if any(((g < 0) | (g >= N)).any() for g in grains):
        raise damaged(f"a grain index outside 0 .. {N - 1}")
