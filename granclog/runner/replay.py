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
:func:`granclog.store.replay.write_replay` writes those frames, what happened
in every time step and a table of the avalanches as H5MD (the replay file's
format is :mod:`granclog.store.replay`); :func:`read_replay` rebuilds the
:class:`Replay` from such a file, equal to the one written (the arches
recomputed from the frames, which is exact and takes about a millisecond an
arch), so that ``granclog plot`` draws from the file what ``granclog replay
--png`` draws.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granclog.errors import ConfigError, EngineError, FileFormatError, GranclogError
from granclog.progress import Progress
from granclog.records import AvalancheRecord
from granclog.store import load_run, read_snapshot, require_model_version
from granclog.store.replay import ReplayFile, damaged_replay, read_replay_file

from .frames import FrameBuilder, Replay, ReplayedAvalanche, StepEvents, arch_of, frame_columns

__all__ = ["ReplayMismatchError", "replay", "read_replay", "CHECKED"]

#: the series of the run file's records that every replayed avalanche must reproduce
CHECKED = ("rho", "duration", "moves", "foot")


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


def read_replay(path) -> Replay:
    """The :class:`Replay` a replay file holds (:func:`granclog.store.replay.write_replay`), rebuilt.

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
    stored = read_replay_file(path)
    with damaged_replay(Path(path)):
        return _rebuild(stored, Path(path))


def _rebuild(stored: ReplayFile, path: Path) -> Replay:
    """The replay of the replay file ``stored`` (:func:`read_replay`)."""
    cfg, frames, tab = stored.cfg, stored.frames, stored.table
    events = StepEvents(stored.steps, stored.avalanche, stored.rho, stored.lists)
    owner, rho, out = frame_columns(stored.frame_steps, events, int(cfg.grains.N))
    if not np.array_equal(owner[tab["last_frame"]], tab["step"]):
        raise FileFormatError(f"{path}: damaged granclog replay file: the last frames of its avalanches "
                              "belong to other avalanches")
    avalanches = []
    for step, foot, xy, a, b, *record in zip(*tab.values()):
        avalanches.append(ReplayedAvalanche(int(step), AvalancheRecord(*map(int, record)), int(foot),
                                            xy.copy(), int(a), int(b), arch_of(frames[a], cfg),
                                            arch_of(frames[b], cfg)))
    return Replay(source=stored.source, cfg=cfg, start=stored.start, every=stored.every,
                  avalanches=avalanches, frames=frames, frame_steps=stored.frame_steps,
                  frame_avalanche=owner, frame_rho=rho, frame_out=out, events=events)
