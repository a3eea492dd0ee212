"""The frames an export writes, read from a run file or a replay file, one at a time.

:func:`open_frames` reads a file's header (its config, the steps of its
frames, the records) and returns a :class:`Frames`: the :class:`Scene` and,
for the steps picked (:func:`pick`), an iterator of :class:`Frame`.  A run
file's snapshots are read one by one (:func:`granclog.store.read_snapshot`),
so that at most two piles are in memory; a replay file is read whole by
:func:`granclog.runner.replay.read_replay` (`granclog replay` built all its
frames in memory to write it, so reading it back needs no more).

What every grain gets (:mod:`granclog.export` says how each format writes it):

- ``dr``: its displacement since the stored frame before (minimum image in x;
  for a grain that left and was re-deposited, the jump); NaN in the file's
  first frame.
- ``moved``: 1 if it has moved since the measurement began, 0 if not, -1 if
  the file cannot tell.  A run file stores the flags at its current state
  only; for an earlier snapshot a grain counts as moved if it moved between
  two stored frames up to it, or if the flags say it moved and it stayed put
  from this snapshot to the state; it counts as not moved if the flags say it
  never moved; what is left (it moved later, and maybe before the first
  snapshot too) is -1.  A replay file knows the moves of its own time steps
  only (all of them measured avalanches: replays start from a snapshot, and
  snapshots are taken while measuring): 1 for the grains that moved in the
  replay so far, -1 for the others.
- ``redeposited``: 1 if it left through the hole and was re-deposited since
  the frame before, 0 if not, -1 where the file does not know (the file's
  first frame; a run file of schema 1, which kept no re-deposits).

A scene with fixed grains (docs/model.md, "Fixed grains") has them in every
frame as a second particle type, ``fixed`` (:data:`TYPES`), after the ``N``
mobile grains: rows ``N .. N + F - 1``, the index the engine gives them, at
the same place in every frame (:attr:`Scene.fixed`: a run file's
``/particles/fixed``, a replay's rebuilt from its config), with ``dr = 0``,
``moved = 0`` and ``redeposited = 0`` in every frame (they never move, leave or
are re-deposited, which every frame knows). :func:`particles` joins them to a
frame's grains; in the paper's bin it returns the frame's own arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from granclog.errors import ConfigError, FileFormatError
from granclog.runner.frames import periodic_distance

__all__ = ["TYPES", "Scene", "Frame", "Frames", "Particles", "open_frames", "particles", "pick"]

#: the particle types of an export, by type id: the mobile grains (0), the fixed grains (1)
TYPES = ("grain", "fixed")


@dataclass(frozen=True)
class Scene:
    """What every frame of an export shares: the bin, the grains, the hole.

    Attributes
    ----------
    source : Path
        The file exported.
    file_type : str
        ``"granclog run"`` or ``"granclog replay"``.
    clock : str
        What a frame's step counts: ``"avalanche"`` (run files: the pile at the
        end of avalanche ``step``) or ``"time step"`` (replay files: the
        engine's time step counter).
    N : int
        Grains.
    radius : float
        Their radius.
    Lx, Ly : float
        The bin: ``0 <= x < Lx``, the floor at ``y = 0``, ``Ly`` the top.
    hole : tuple of float
        ``(x0, x1)``: the hole in the floor, ``Lx/2 -+ R``.
    edge : str
        ``hole.edge`` (``"corner"`` or ``"line"``).
    fixed : ndarray
        ``(F, 2)`` float64: the centres of the fixed grains, written after the
        ``N`` grains in every frame; ``(0, 2)`` in the paper's bin.
    periodic_x : bool
        x is periodic (the paper's bin, a rough wall); False between smooth walls
        (``scene.walls = "smooth"``), where the box is closed at ``x = 0`` and ``Lx``.
    """

    source: Path
    file_type: str
    clock: str
    N: int
    radius: float
    Lx: float
    Ly: float
    hole: tuple
    edge: str
    fixed: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), compare=False)
    periodic_x: bool = True

    @classmethod
    def of(cls, source, file_type: str, clock: str, cfg, fixed=None) -> "Scene":
        """The scene of a file of ``file_type`` made with the config ``cfg``; ``fixed``: its
        fixed grains (``(F, 2)``), by default the config's (``EngineParams.fixed_grains``)."""
        Lx, R = float(cfg.bin.Lx), float(cfg.hole.R)
        if fixed is None:
            fixed = cfg.engine_params().fixed_grains()
        fixed = np.ascontiguousarray(np.asarray(fixed, dtype=np.float64).reshape(-1, 2))
        return cls(Path(source), file_type, clock, int(cfg.grains.N), float(cfg.grains.radius), Lx,
                   float(cfg.bin.Ly), (0.5 * Lx - R, 0.5 * Lx + R), str(cfg.hole.edge), fixed,
                   cfg.engine_params().walls != "smooth")

    @property
    def F(self) -> int:
        """Fixed grains."""
        return len(self.fixed)

    @property
    def count(self) -> int:
        """Particles of every frame: the ``N`` grains and the ``F`` fixed grains."""
        return self.N + self.F


@dataclass(frozen=True)
class Frame:
    """One frame: the pile and what each grain did (the module docstring).

    Attributes
    ----------
    step : int
        The file's step of the frame (:attr:`Scene.clock`).
    time : float
        The engine's time step counter at the frame.
    positions : ndarray
        ``(N, 2)`` float64, grain ``i`` in row ``i``.
    dr : ndarray
        ``(N,)`` float64.
    moved, redeposited : ndarray
        ``(N,)`` int8: 1, 0 or -1 (not known).
    """

    step: int
    time: float
    positions: np.ndarray
    dr: np.ndarray
    moved: np.ndarray
    redeposited: np.ndarray


@dataclass
class Frames:
    """A file's frames: :attr:`scene`, :attr:`steps`, and :meth:`iterate` over those picked.

    Attributes
    ----------
    scene : Scene
    steps : ndarray
        The steps of the frames that can be picked (all the file's, or those of
        one replayed avalanche).
    work : callable
        ``work(picked)``: how many frames :meth:`iterate` reads for ``picked``
        (for a progress bar).
    iterate : callable
        ``iterate(picked, tick)``: the :class:`Frame` of each index of
        ``picked`` (into :attr:`steps`, increasing), calling ``tick()`` after
        every frame read.
    """

    scene: Scene
    steps: np.ndarray
    work: Callable[[np.ndarray], int]
    iterate: Callable[[np.ndarray, Callable[[], None]], Iterator[Frame]]


@dataclass(frozen=True)
class Particles:
    """The particles a format writes for one frame: the ``N`` grains, then the ``F`` fixed grains.

    Attributes
    ----------
    positions : ndarray
        ``(N + F, 2)`` float64.
    dr : ndarray
        ``(N + F,)`` float64 (0 for a fixed grain).
    moved, redeposited : ndarray
        ``(N + F,)`` int8 (0 for a fixed grain).
    typeid : ndarray
        ``(N + F,)`` int64: 0 for a grain, 1 for a fixed grain (:data:`TYPES`).
    """

    positions: np.ndarray
    dr: np.ndarray
    moved: np.ndarray
    redeposited: np.ndarray
    typeid: np.ndarray


def particles(scene: Scene, frame: Frame) -> Particles:
    """The frame's grains and the scene's fixed grains after them (the module docstring);
    without fixed grains, the frame's own arrays."""
    F = scene.F
    if not F:
        return Particles(frame.positions, frame.dr, frame.moved, frame.redeposited,
                         np.zeros(len(frame.positions), np.int64))
    zeros = np.zeros(F, np.int8)
    return Particles(np.concatenate([frame.positions, scene.fixed]),
                     np.concatenate([frame.dr, np.zeros(F)]),
                     np.concatenate([frame.moved, zeros]), np.concatenate([frame.redeposited, zeros]),
                     np.concatenate([np.zeros(len(frame.positions), np.int64), np.ones(F, np.int64)]))


def _flags(N: int, grains) -> np.ndarray:
    """``(N,)`` int8: 1 for ``grains``, 0 for the others; -1 everywhere when ``grains`` is None."""
    out = np.full(N, -1 if grains is None else 0, np.int8)
    if grains is not None:
        out[grains] = 1
    return out


def pick(steps: np.ndarray, spec: str, what: str) -> np.ndarray:
    """The indices into ``steps`` that ``--frames`` picks.

    Parameters
    ----------
    steps : ndarray
        The steps of the frames, increasing.
    spec : str
        ``all``, ``last``, ``S`` (the frame at step S) or ``S0:S1`` (the frames
        from step S0 to step S1, both included; either may be left out).
    what : str
        The frames, for messages (``"the snapshots of run.h5"``).

    Raises
    ------
    ConfigError
        (``--frames``) a spec of another form, or a step that is not stored.
    """
    spec = spec.strip()
    if spec == "all":
        return np.arange(len(steps))
    if spec == "last":
        return np.arange(len(steps) - 1, len(steps))
    lo, colon, hi = spec.partition(":")
    ends = [_at(steps, s, spec, what) if s.strip() else None for s in (lo, hi)] if colon \
        else [_at(steps, lo, spec, what)] * 2
    a = 0 if ends[0] is None else ends[0]
    b = len(steps) - 1 if ends[1] is None else ends[1]
    if a > b:
        raise ConfigError("--frames", f"{spec!r}: the range runs backwards")
    return np.arange(a, b + 1)


def _at(steps: np.ndarray, text: str, spec: str, what: str) -> int:
    """The index of the step ``text`` in ``steps`` (ConfigError keyed ``--frames`` otherwise)."""
    try:
        step = int(text)
    except ValueError:
        raise ConfigError("--frames", f"expected all, last, a step S or a range S0:S1, got {spec!r}") \
            from None
    hit = np.flatnonzero(steps == step)
    if not hit.size:
        shown = ", ".join(map(str, steps[:6])) + (f", ... {steps[-1]}" if len(steps) > 6 else "")
        raise ConfigError("--frames", f"{step} is not the step of a frame of {what} ({shown})")
    return int(hit[0])


def open_frames(path, avalanche: int | None = None) -> Frames:
    """The frames of the run file or replay file ``path``.

    Parameters
    ----------
    path : str or Path
    avalanche : int, optional
        A replay file only: just the frames of this replayed avalanche (from
        the pile before its arch breaks to its end).

    Raises
    ------
    FileFormatError
        Not a run file or replay file, a damaged one, a run file without
        snapshots.
    ConfigError
        (``--avalanche``) given for a run file, or an avalanche the replay
        file does not hold.
    """
    from granclog.store.replay import is_replay_file

    if is_replay_file(path):
        return _replay_frames(Path(path), avalanche)
    if avalanche is not None:
        raise ConfigError("--avalanche", f"picks an avalanche of a replay file; {path} is not one "
                          f"(`granclog replay {path} --avalanche {avalanche}` writes one)")
    return _run_frames(Path(path))


# ------------------------------------------------------------------------------- run files


def _run_frames(path: Path) -> Frames:
    from granclog.store import load_run

    data = load_run(path, arrays=False)
    steps = np.asarray(data.snapshot_steps, np.int64)
    if not len(steps):
        raise FileFormatError(f"{path}: holds no snapshots (stage {data.stage}): nothing to export")
    scene = Scene.of(path, "granclog run", "avalanche", data.config_obj(), data.fixed)
    return Frames(scene, steps, lambda picked: len(steps) + len(picked),
                  lambda picked, tick: _run_iter(data, scene, picked, tick))


def _redeposits(data):
    """``between(lo, hi)``: the grains re-deposited in the measured avalanches ``lo < step <= hi``
    (None when the file kept no re-deposits)."""
    grains, counts = data.events.get("redeposited"), data.observables.get("redeposits")
    if grains is None or counts is None or (np.asarray(counts) < 0).any():
        return lambda lo, hi: None
    at = np.repeat(np.asarray(data.observable_steps, np.int64), np.asarray(counts, np.int64))

    def between(lo, hi):
        return grains[np.searchsorted(at, lo, "right"):np.searchsorted(at, hi, "right")]
    return between


def _changes(data, read, tick) -> tuple[np.ndarray, np.ndarray]:
    """For every grain, the first frame ``i >= 1`` in which it had moved since frame ``i - 1``
    and the last one, counting the file's current state as frame ``F`` (one pass over the
    frames; ``F + 1`` and 0 for a grain that never did)."""
    steps, N = data.snapshot_steps, len(data.moved_since)
    F = len(steps)
    first, last = np.full(N, F + 1), np.zeros(N, np.int64)
    prev = read(0)
    tick()
    for i in range(1, F + 1):
        now = read(i) if i < F else np.asarray(data.positions)
        moved = (now != prev).any(axis=1)     # a re-deposited grain is elsewhere too
        first[moved & (first > F)] = i
        last[moved] = i
        prev = now
        if i < F:
            tick()
    return first, last


def _run_iter(data, scene: Scene, picked: np.ndarray, tick) -> Iterator[Frame]:
    from granclog.store import read_snapshot

    steps, N = data.snapshot_steps, scene.N

    def read(i):
        return read_snapshot(data.path, int(steps[i]))

    between = _redeposits(data)
    first, last = _changes(data, read, tick)
    flagged = np.asarray(data.moved_since, bool)
    held = {}
    for k in map(int, picked):
        pos = read(k)
        if k:
            before = held.get(k - 1)
            dr = periodic_distance(pos, read(k - 1) if before is None else before, scene.Lx)
            redep = _flags(N, between(steps[k - 1], steps[k]))
        else:
            dr, redep = np.full(N, np.nan), _flags(N, None)
        moved = np.where(flagged, np.where((last <= k) | (first <= k), 1, -1), 0).astype(np.int8)
        held = {k: pos}
        tick()
        yield Frame(int(steps[k]), float(data.snapshot_times[k]), pos, dr, moved, redep)


# ---------------------------------------------------------------------------- replay files


def _replay_frames(path: Path, avalanche: int | None) -> Frames:
    from granclog.runner.replay import read_replay

    rep = read_replay(path)
    scene = Scene.of(path, "granclog replay", "time step", rep.cfg)
    lo, hi = 0, len(rep.frames) - 1
    if avalanche is not None:
        hit = [a for a in rep.avalanches if a.step == avalanche]
        if not hit:
            have = ", ".join(str(a.step) for a in rep.avalanches)
            raise ConfigError("--avalanche", f"{avalanche} is not an avalanche of {path} (it replays {have})")
        lo, hi = hit[0].first, hit[0].last
    return Frames(scene, rep.frame_steps[lo:hi + 1], len,
                  lambda picked, tick: _replay_iter(rep, scene, lo + np.asarray(picked), tick))


def _replay_iter(rep, scene: Scene, picked: np.ndarray, tick) -> Iterator[Frame]:
    ev, N = rep.events, scene.N
    ends = {n: np.cumsum(ev.lists[n][1]) for n in ("moved", "left", "redeposited")}

    def grains(name, a, b):
        """The grains of the event list ``name`` in the time steps ``a < t <= b``."""
        i, j = np.searchsorted(ev.steps, a, "right"), np.searchsorted(ev.steps, b, "right")
        lo, hi = (int(ends[name][x - 1]) if x else 0 for x in (i, j))
        return ev.lists[name][0][lo:hi]

    moved, since = np.zeros(N, bool), rep.frame_steps[0]
    for k in map(int, picked):
        t = rep.frame_steps[k]
        for name in ("moved", "left"):
            moved[grains(name, since, t)] = True
        since = t
        if k:
            dr = periodic_distance(rep.frames[k], rep.frames[k - 1], scene.Lx)
            redep = _flags(N, grains("redeposited", rep.frame_steps[k - 1], t))
        else:
            dr, redep = np.full(N, np.nan), _flags(N, None)
        tick()
        yield Frame(int(t), float(t), rep.frames[k], dr, np.where(moved, 1, -1).astype(np.int8), redep)
