"""Run files: HDF5 in the H5MD 1.1 layout, atomic checkpoints, exclusive writer lock.

Layout (schema :data:`SCHEMA_VERSION` = 2)::

    /h5md                          attrs version=[1, 1]; groups creator (attrs name, version) and
                                   author (attr name), fixed-length UTF-8 strings
    /parameters                    attrs toml (the resolved config), source_toml (the original text);
                                   one subgroup per section with one attribute per key, attr seed
    /particles/grains/box          attrs dimension=2, boundary=["periodic", "none"]; dataset edges=[Lx, Ly]
    /particles/grains/position/    value [frames, N, 2] float64 (the pile at the end of avalanche
                                   `step`), step [frames] int64, time [frames] float64
    /observables/<name>/           value [n], step [n] int64, time [n] float64: one row per measured
                                   avalanche, for each series of granclog.records.SERIES: rho duration
                                   moves moved_grains foot truncated redeposits (int64), arch_size
                                   (int64) and arch_span (float64) only with measure.arches; the
                                   series of a group share one step and one time dataset (hard links)
    /observables/redeposited/      value [m] int64, step [m] int64, time [m] float64: one row per
                                   grain that left in a measured avalanche (step) and was re-deposited
                                   (it keeps its index); /observables/redeposits counts the rows
    /observables/burnin/<name>/    the same for the burn-in avalanches (with output.keep_burnin;
                                   no arch series)
    /granclog                      attrs schema_version, creator_version, model_version (the
                                   dynamics that made the file; absent in files of model 1)
    /granclog/provenance           attrs granclog, python, numpy, numba, h5py, scipy: the versions
                                   that wrote the file since avalanche since_avalanche (an attr);
                                   subgroups 0, 1, ...: the earlier versions, oldest first
    /granclog/state                attrs stage ("init" | "burnin" | "measure" | "done")
    /granclog/state/counters       attrs: the runner's counters and the engine's counters (engine_*)
    /granclog/state/engine/<k>     every array of Engine.state_dict()
    /granclog/state/positions      (N, 2) current positions;  moved_since (N,) bool
    /granclog/state/histograms/<k> Engine.histograms() (displacement histograms, the steady-state
                                   contact-angle sum "angles" over "angles_samples" samples, ...)
                                   plus angles_initial: the deposited pile's contact-angle counts
    /granclog/replay/              optional (absent in files written before replay): the engine
                                   state of the frames a replay can start from, one row per frame
                                   that has it: step [k] int64 (the frame's position/step),
                                   counters [k, C] int64 (Engine.state_dict()["counters"]), opened
                                   [k] int8 (the hole was open), n_candidates [k] int64 and
                                   candidates [m] int64 (the grains of the next time step, the
                                   frames' lists concatenated)

Step clock: every ``step`` of every element is the engine's global avalanche
counter: the opening flow is avalanche 0, the burn-in avalanches are 1 .. B,
the measured ones B + 1, B + 2, ...  A record at step s describes avalanche s
(its arch, when measured, is the one it broke, found on the pile before it),
a configuration at step s is the pile at the end of avalanche s, a
re-deposit at step s happened in avalanche s: equal steps are equal moments.
``time`` is the engine's time step counter at the end of that avalanche (the
pseudo-dynamics time steps run since the hole opened, as float64: time in
units of one time step), so equal steps have equal times.  Steps and times
increase along every element (those of ``redeposited`` repeat within an
avalanche).

Record schema: :mod:`granclog.records` defines every series (name, dtype,
required or optional, the schema that introduced it).  A file lacking a
required series of its schema is damaged; an optional one may be missing.

Older schemas are migrated on read (:attr:`RunData.migrated` says how) and
rewritten in this schema by the next checkpoint.  Schema 1 numbered the
measured records and frames 1, 2, ... by measured avalanche (now B + 1, ...,
with B the burn-in avalanches), stored no record times (rebuilt exactly: an
avalanche runs ``duration + 1 - truncated`` time steps, back from the engine's
counter), kept the arch records in the engine state (now
``/observables/arch_size``, ``arch_span``) and no re-deposits (``redeposits``
is ``records.NOT_RECORDED`` = -1 for its avalanches, ``redeposited`` has no
rows for them).

Atomicity: the run file is never modified in place.  A checkpoint builds the
new file in memory (HDF5's ``core`` driver without a backing store): an
object-level copy of the committed file, the records buffered since the last
checkpoint and the new state.  It then writes that image to ``OUT.tmp`` with
plain ``os.write``, fsyncs it and ``os.replace``-s it onto ``OUT`` (then fsyncs
the directory); :func:`write_text_atomic` does the same for text files.  A
``kill -9`` at any instant leaves either the old or the new complete file.  A
left-over ``OUT.tmp`` is garbage and is overwritten by the next writer.  The
in-memory image costs up to twice the file's size in memory during a checkpoint.

Full disk: HDF5 never writes to disk (a write error inside HDF5 leaves the
library in a state that can crash the process), so a full disk or quota is an
ordinary ``OSError`` (ENOSPC, EDQUOT) of ``os.write``/``os.fsync``: the ``.tmp``
is removed and :class:`granclog.errors.DiskFullError` names the file and the
space needed (the image size plus a small margin), ``OUT`` is untouched.
Before writing, the free space (``shutil.disk_usage``) is compared with that,
and a checkpoint that cannot fit is refused at once.

Replay state: with the positions of a frame, the counters, the candidates of
the next time step and the opened flag are everything the next avalanche
depends on (the measurement accumulators never change a trajectory), so
:mod:`granclog.runner.replay` recomputes any avalanche after a frame that has
them.  A frame costs ``16 N`` bytes of positions (32 000 for N = 2000); its
replay state ``8 + 8 C + 1 + 8 = 73`` bytes (C = 7 engine counters) plus 8 per
candidate (none after an avalanche that came to rest; every grain still moving
after one cut at ``max_steps``), stored in chunks of 16 frames; the group costs
about 10 kB once (HDF5 metadata and the first chunks).  Files written before the replay state
existed have no ``/granclog/replay``: they stay readable, and their frames
cannot start a replay (:attr:`RunData.snapshot_states` is empty); a resume
stores the state with every later frame.

Reading: :func:`load_run` reads a file (snapshots optionally on first access);
it judges the layout, not the physics, so that any file can be inspected.
:func:`check_state` judges the stored pile (N, every grain inside the bin, no
overlaps) before a run resumes from it.

Locking: a writer holds an exclusive ``fcntl.flock`` on the side file
``OUT.lock`` (it holds the writer's pid and is left in place when the writer
ends).  Because a lock on a deleted file protects nothing, :class:`RunLock`
checks after taking the flock that the path ``OUT.lock`` still names the
locked inode (else it retries), and :meth:`RunLock.verify` -- called by the
runner after every avalanche or deposition chunk and before every checkpoint --
recreates and relocks ``OUT.lock`` if it was deleted.  A second writer started
after that finds the lock held and is refused; one that took a new
``OUT.lock`` in the short window before makes the first writer stop at its next
verify, without writing (:class:`RunLockedError` either way), so at most one
process ever goes on writing.  ``fcntl`` is imported only when a lock is taken:
reading run files works where it does not exist (Windows).
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from granclog import MODEL_VERSION, __version__
from granclog.errors import DiskFullError, FileFormatError, GranclogError
from granclog.records import EVENTS, NOT_RECORDED, SERIES, required_names

SCHEMA_VERSION = 2
#: the oldest schema that is still read (and migrated)
OLDEST_SCHEMA = 1
CREATOR = "granclog"
STAGES = ("init", "burnin", "measure", "done")
#: the observables group of the measured avalanches and of the burn-in
MEASURED, BURNIN = "observables", "observables/burnin"
#: the packages whose versions /granclog/provenance records (beside granclog and python)
PROVENANCE_PACKAGES = ("numpy", "numba", "h5py", "scipy")
_OBS_CHUNK = 1024
_REPLAY_CHUNK = 16  # rows of the /granclog/replay chunks: frames are few, a chunk is stored whole
_WRITE_CHUNK = 1 << 24  # bytes per os.write of a file image
_DISK_FULL = frozenset(e for e in (errno.ENOSPC, getattr(errno, "EDQUOT", None)) if e is not None)
_SERIES = {s.name: s for s in SERIES}


class RunLockedError(GranclogError):
    """Another process is writing the same run file (its ``OUT.lock`` is held)."""


@dataclass
class RunData:
    """Everything a run file holds, read into memory by :func:`load_run`.

    ``snapshots`` (frames, N, 2) is read from ``path`` on first access when
    :func:`load_run` was asked for lazy snapshots (the frames the file held when
    it was loaded: a later checkpoint only appends frames).  Every ``*_steps``
    array is on the file's one step clock (the engine's global avalanche
    counter, see the module docstring), every ``*_times`` array is the
    engine's time step counter at those steps.

    Attributes
    ----------
    path : Path
        The run file.
    config : dict
        The resolved config as a nested dict (``/parameters`` attribute ``toml``).
    config_toml : str
        The resolved config as TOML; :meth:`config_obj` parses it.
    stage : str
        The stage in progress or next to run: ``"init"``, ``"burnin"``,
        ``"measure"`` or ``"done"``.
    counters : dict
        The runner's counters (``deposited``, ``hole_open``,
        ``burnin_avalanches``, ``burnin_outflow``, ``measured``,
        ``measured_outflow``, ``snapshots``, ``last_snapshot``,
        ``elapsed_s``) and the engine's, prefixed ``engine_``.
    positions : ndarray
        ``(n_deposited, 2)`` current positions.
    moved_since : ndarray
        ``(N,)`` bool: grains moved since the measurement began.
    snapshots : ndarray
        ``(frames, N, 2)`` stored frames (a property; the constructor takes
        ``_snapshots``, None to read them from ``path`` on first access).
    snapshot_steps : ndarray
        ``(frames,)`` the avalanche at whose end each frame was taken.
    snapshot_times : ndarray
        ``(frames,)`` engine time step of each frame.
    snapshot_states : SnapshotStates
        The replay state stored with the frames (``/granclog/replay``; empty
        for files written before replay).
    observables : dict
        Series name (:data:`granclog.records.SERIES`) -> array, one entry per
        measured avalanche; an optional series only when the file holds it.
    observable_steps : ndarray
        The avalanche of each measured record.
    observable_times : ndarray
        The engine time step at the end of each measured avalanche.
    events : dict
        Event list name (:data:`granclog.records.EVENTS`) -> array of the
        measured avalanches' events, in avalanche order:
        ``events["redeposited"]`` holds the grains that left and were
        re-deposited, ``observables["redeposits"]`` of them per avalanche.
    burnin, burnin_steps, burnin_times, burnin_events
        The same for the burn-in records (empty without
        ``output.keep_burnin``); step 0 is the opening flow.
    histograms : dict
        ``/granclog/state/histograms``: :meth:`granclog.engine.Engine.histograms`
        plus ``angles_initial``; empty when loaded with ``arrays=False``.
    source_toml : str
        The config text the run was started from (before ``--set``).
    engine_state : dict
        :meth:`granclog.engine.Engine.state_dict` as stored; empty when
        loaded with ``arrays=False``.
    schema_version : int
        Layout version of the file as stored (:data:`SCHEMA_VERSION`, or an
        older one that was migrated on read).
    model_version : int
        Model version of the dynamics that made the file (1 for files that
        do not record it).
    provenance : dict
        ``/granclog/provenance``: the versions of granclog, Python and
        :data:`PROVENANCE_PACKAGES` that wrote the file, and
        ``since_avalanche``; empty for files of schema 1.
    migrated : str
        Empty for a file of this schema; else one sentence saying what was
        migrated on read (the next checkpoint writes the file in this schema).
    """

    path: Path
    config: dict  # nested dict of the resolved config
    config_toml: str  # the resolved config as TOML (round-trips through config.parse_config)
    stage: str
    counters: dict
    positions: np.ndarray  # (N, 2)
    moved_since: np.ndarray  # (N,) bool
    _snapshots: np.ndarray | None = field(repr=False)  # (frames, N, 2); None: not read yet
    snapshot_steps: np.ndarray  # (frames,)
    observables: dict  # name -> array, measured avalanches only
    burnin: dict  # name -> array
    histograms: dict  # name -> array
    snapshot_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    snapshot_states: "SnapshotStates" = field(default_factory=lambda: SnapshotStates.empty())
    observable_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    observable_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    events: dict = field(default_factory=dict)
    burnin_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    burnin_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    burnin_events: dict = field(default_factory=dict)
    source_toml: str = ""
    engine_state: dict = field(default_factory=dict, repr=False)
    schema_version: int = SCHEMA_VERSION
    model_version: int = MODEL_VERSION
    provenance: dict = field(default_factory=dict)
    migrated: str = ""

    def config_obj(self):
        """The stored config as a :class:`granclog.config.Config`.

        Returns
        -------
        Config
            Parsed from ``config_toml``, with ``source_toml`` set to the
            stored original text.

        Raises
        ------
        ConfigError
            The stored config is not valid for this granclog.
        """
        from granclog.config import parse_config

        cfg = parse_config(self.config_toml, origin=f"{self.path}:/parameters")
        object.__setattr__(cfg, "source_toml", self.source_toml)
        return cfg

    @property
    def n_measured(self) -> int:
        """Number of measured avalanche records (length of ``observables["rho"]``)."""
        return int(len(self.observables.get("rho", ())))

    @property
    def snapshots(self) -> np.ndarray:
        """The stored frames, (frames, N, 2) float64 (read on first access if lazy).

        Raises
        ------
        FileFormatError
            A lazy read failed: the file is gone, damaged or holds fewer
            frames than when it was loaded.
        """
        if self._snapshots is None:
            self._snapshots = _read_snapshots(self.path, len(self.snapshot_steps))
        return self._snapshots

    @snapshots.setter
    def snapshots(self, value) -> None:
        self._snapshots = value


@dataclass
class SnapshotStates:
    """The engine state stored with the frames that can start a replay (``/granclog/replay``).

    Attributes
    ----------
    steps : ndarray
        ``(k,)`` int64: the steps of the frames that have the state, increasing
        (a subset of :attr:`RunData.snapshot_steps`).
    counters : ndarray
        ``(k, C)`` int64: ``Engine.state_dict()["counters"]`` at each of them.
    opened : ndarray
        ``(k,)`` bool: the hole was open.
    n_candidates : ndarray
        ``(k,)`` int64: how many candidates of the next time step each has.
    candidates : ndarray
        ``(n_candidates.sum(),)`` int64: those candidates, frame after frame.
    """

    steps: np.ndarray
    counters: np.ndarray
    opened: np.ndarray
    n_candidates: np.ndarray
    candidates: np.ndarray

    @classmethod
    def empty(cls) -> "SnapshotStates":
        """No frame with a replay state (a file written before replay)."""
        z = np.zeros(0, np.int64)
        return cls(z, np.zeros((0, 0), np.int64), np.zeros(0, bool), z, z)

    def __len__(self) -> int:
        return len(self.steps)

    def at(self, step: int) -> dict:
        """The stored state of the frame at ``step``.

        Parameters
        ----------
        step : int
            One of :attr:`steps`.

        Returns
        -------
        dict
            ``counters`` (int64 array), ``candidates`` (int64 array) and
            ``opened`` (bool).

        Raises
        ------
        KeyError
            No frame at ``step`` has a replay state.
        """
        hit = np.flatnonzero(self.steps == step)
        if not hit.size:
            raise KeyError(step)
        k = int(hit[0])
        lo = int(self.n_candidates[:k].sum())
        return {"counters": self.counters[k].copy(),
                "candidates": self.candidates[lo:lo + int(self.n_candidates[k])].copy(),
                "opened": bool(self.opened[k])}


@dataclass
class _Columns:
    """The rows of one observables group, as arrays: what is read or appended.

    ``values`` maps series names to one value per row; ``events`` maps each
    event list to ``(values, steps, times)``, one entry per event.
    """

    steps: np.ndarray
    times: np.ndarray
    values: dict
    events: dict


class _Rows:
    """The records of one observables group buffered since the last checkpoint."""

    def __init__(self):
        self.steps: list[int] = []
        self.times: list[float] = []
        self.values: dict[str, list] = {}
        self.events: dict[str, list] = {e.name: [] for e in EVENTS}

    def add(self, values: Mapping, events: Mapping, step: int, time: float) -> None:
        lists = {e.name for e in EVENTS}
        if not lists <= set(events):
            raise ValueError(f"the record of avalanche {step} lacks the event lists "
                             f"{sorted(lists - set(events))}")
        evs = {e.name: np.array(events[e.name], dtype=e.dtype).ravel() for e in EVENTS}
        row = dict(values, **{e.count: evs[e.name].size for e in EVENTS})
        # the counts of the event lists are derived, never given
        unknown = sorted((set(values) - set(_SERIES)) | {e.count for e in EVENTS if e.count in values}
                         | (set(events) - lists))
        missing = [n for n in required_names(SCHEMA_VERSION) if n in _SERIES and n not in row]
        if unknown or missing:
            raise ValueError(f"the record of avalanche {step}: unknown series {unknown}, "
                             f"missing required series {missing}")
        if self.steps and set(row) != set(self.values):
            raise ValueError(f"the record of avalanche {step} holds the series {sorted(row)}, the "
                             f"ones before it {sorted(self.values)}: an optional series is written "
                             "for every avalanche of a run or for none")
        for name, v in row.items():
            self.values.setdefault(name, []).append(v)
        for name, ev in evs.items():
            self.events[name].append(ev)
        self.steps.append(int(step))
        self.times.append(float(time))

    def columns(self) -> _Columns:
        steps, times = np.array(self.steps, np.int64), np.array(self.times, np.float64)
        events = {}
        for e in EVENTS:
            counts = np.array(self.values.get(e.count, ()), np.int64)
            vals = (np.concatenate(self.events[e.name]) if self.events[e.name]
                    else np.zeros(0, e.dtype))
            events[e.name] = (vals, np.repeat(steps, counts), np.repeat(times, counts))
        values = {n: np.array(v, dtype=_SERIES[n].dtype) for n, v in self.values.items()}
        return _Columns(steps, times, values, events)

    def __len__(self) -> int:
        return len(self.steps)


@dataclass
class Pending:
    """Records and snapshots produced since the last checkpoint (kept in memory).

    Attributes
    ----------
    measured, burnin : _Rows
        The records of the measured and of the burn-in avalanches.
    snapshots : list
        ``(step, time, positions copy, replay state or None)`` of each
        buffered frame.
    """

    measured: _Rows = field(default_factory=_Rows)
    burnin: _Rows = field(default_factory=_Rows)
    snapshots: list = field(default_factory=list)

    def add(self, values: Mapping, *, step: int, time: float, burnin: bool,
            events: Mapping) -> None:
        """Buffer the record of one avalanche.

        Parameters
        ----------
        values : mapping
            Series name -> value: every required series of
            :data:`granclog.records.SERIES` but the counts of the event
            lists (derived from ``events``), and the optional series measured
            (for every avalanche of the run, or for none).
        step : int
            The avalanche's index on the global clock (0: the opening flow).
        time : float
            The engine's time step counter at its end.
        burnin : bool
            A burn-in record (``/observables/burnin``), else a measured one.
        events : mapping
            Event list name (:data:`granclog.records.EVENTS`) -> the
            avalanche's events (``"redeposited"``: the grains that left).

        Raises
        ------
        ValueError
            An unknown or missing series, or other optional series than the
            records buffered before.
        """
        (self.burnin if burnin else self.measured).add(values, events, step, time)

    def add_snapshot(self, step: int, time: float, positions: np.ndarray,
                     replay: Mapping | None = None) -> None:
        """Buffer a frame: the pile at the end of avalanche ``step``, at engine time ``time``.

        Parameters
        ----------
        step : int
            The avalanche at whose end the frame is taken.
        time : float
            The engine's time step counter then.
        positions : ndarray
            ``(N, 2)`` the pile (copied).
        replay : mapping, optional
            The replay state of the frame (``/granclog/replay``): ``counters``
            and ``candidates`` (``Engine.state_dict()["counters"]`` and
            ``["candidates"]``) and ``opened`` (``Engine.opened``); without it
            the frame cannot start a replay.
        """
        state = None
        if replay is not None:
            state = (np.array(replay["counters"], dtype=np.int64).ravel(),
                     np.array(replay["candidates"], dtype=np.int64).ravel(), bool(replay["opened"]))
        self.snapshots.append((int(step), float(time), np.array(positions, dtype=np.float64, copy=True),
                               state))

    def __len__(self) -> int:
        return len(self.measured) + len(self.burnin) + len(self.snapshots)


def provenance() -> dict[str, str]:
    """The versions of the software that writes run files in this process.

    Returns
    -------
    dict of str to str
        ``granclog``, ``python`` and each of :data:`PROVENANCE_PACKAGES`
        (from the installed distributions' metadata, without importing them;
        ``"not installed"`` for a missing one).
    """
    import platform
    from importlib import metadata

    out = {"granclog": __version__, "python": platform.python_version()}
    for dist in PROVENANCE_PACKAGES:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def provenance_changes(data: RunData) -> str:
    """How the installed versions differ from those that last wrote ``data``.

    Parameters
    ----------
    data : RunData
        A loaded run file.

    Returns
    -------
    str
        E.g. ``"numpy 2.4.6 -> 2.5.0, python 3.11.7 -> 3.12.1"``; empty when
        nothing differs or the file records no versions (schema 1).
    """
    if not data.provenance:
        return ""
    now = provenance()
    return ", ".join(f"{k} {data.provenance.get(k, 'unrecorded')} -> {v}" for k, v in now.items()
                     if str(data.provenance.get(k)) != v)
# ------------------------------------------------------------------ locking


class RunLock:
    """Exclusive writer lock on ``OUT.lock``; refuses a second writer at once.

    See the module docstring for the scheme: the flock is taken on the inode
    that the path ``OUT.lock`` names, and :meth:`verify` keeps it that way.

    Parameters
    ----------
    path : Path
        The run file ``OUT``; the lock file is ``OUT.lock`` beside it.

    Attributes
    ----------
    path : Path
        The run file.
    lock_path : Path
        The lock file.

    Notes
    -----
    Nothing is locked on construction: call :meth:`acquire`, or use the lock
    as a context manager (``with RunLock(out):`` acquires and releases it).
    The lock file holds the writer's pid and is left in place on release.
    """

    _TRIES = 20

    def __init__(self, path: Path):
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        self._fd: int | None = None
        self._ident = None  # (st_dev, st_ino) of the locked file

    def _take(self) -> tuple[int, tuple]:
        """Lock the file the path names now: (fd, identity); _Held(pid text) if held."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            raise GranclogError(f"{self.path}: writing run files needs fcntl.flock "
                                "(Linux, macOS); reading them works everywhere") from None
        for _ in range(self._TRIES):
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
                except OSError:
                    holder = ""
                os.close(fd)
                raise _Held(holder) from None
            except BaseException:
                os.close(fd)
                raise
            st = os.fstat(fd)
            ident = (st.st_dev, st.st_ino)
            if _file_ident(self.lock_path) == ident:
                try:  # the pid is for the refusal message only: a full disk must not stop us
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                except OSError:
                    pass
                return fd, ident
            os.close(fd)  # deleted or replaced between open and flock: lock what is there now
        raise RunLockedError(f"{self.path}: the lock file {self.lock_path} keeps being deleted or "
                             "replaced; is another program removing it?")

    def acquire(self) -> "RunLock":
        """Take the lock, without waiting.

        Returns
        -------
        RunLock
            ``self``.

        Raises
        ------
        RunLockedError
            Another process holds the lock (the message names its pid when
            the lock file says it), or ``OUT.lock`` keeps being deleted or
            replaced.
        GranclogError
            ``fcntl`` is not available (Windows).
        OSError
            The lock file cannot be created.
        """
        try:
            self._fd, self._ident = self._take()
        except _Held as held:
            raise RunLockedError(
                f"{self.path}: another granclog process{held.who} is writing this run file "
                f"(lock {self.lock_path} is held); wait for it to finish or stop it first"
            ) from None
        return self

    def verify(self) -> None:
        """Make sure this writer still holds the lock that ``OUT.lock`` names.

        Cheap (one ``os.stat``) when nothing happened.  If ``OUT.lock`` was
        deleted or replaced, it is recreated and locked again; if another
        process holds the new one, :class:`RunLockedError` is raised and the
        caller must stop writing.

        Raises
        ------
        RunLockedError
            Another process took the lock after ``OUT.lock`` was deleted.
        """
        if self._fd is None:
            raise RuntimeError("RunLock.verify() without acquire()")
        if _file_ident(self.lock_path) == self._ident:
            return
        try:
            fd, ident = self._take()
        except _Held as held:
            raise RunLockedError(
                f"{self.path}: the lock file {self.lock_path} was deleted while this process was "
                f"writing, and another granclog process{held.who} has taken it since; stopping "
                "without writing (the run file holds the last checkpoint)"
            ) from None
        os.close(self._fd)  # the lock on the deleted inode protects nothing
        self._fd, self._ident = fd, ident

    def release(self) -> None:
        """Release the lock; a no-op when it is not held.

        ``OUT.lock`` stays, emptied of the pid when it is still this lock's file.
        """
        if self._fd is not None:
            fd, self._fd = self._fd, None
            try:
                if _file_ident(self.lock_path) == self._ident:
                    os.ftruncate(fd, 0)
            except OSError:
                pass
            finally:
                os.close(fd)  # closing releases the flock

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


class _Held(Exception):
    def __init__(self, holder: str):
        self.who = f" (pid {holder})" if holder else ""


def _file_ident(path: Path):
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return (st.st_dev, st.st_ino)


# ------------------------------------------------------------------ writing


def require_model_version(data: RunData, action: str) -> None:
    """Refuse to ``action`` a run file made by another model version.

    Parameters
    ----------
    data : RunData
        The loaded run file.
    action : str
        What was to be done, for the message (``"resume or extend"``).

    Raises
    ------
    ModelVersionError
        ``data.model_version`` is not this granclog's ``MODEL_VERSION``.
    """
    if data.model_version != MODEL_VERSION:
        from granclog.errors import ModelVersionError

        raise ModelVersionError(
            f"{data.path}: made by model version {data.model_version}, this granclog runs model "
            f"version {MODEL_VERSION}; cannot {action} it (start a new run file with -o)"
        )


def describe_versions(versions: dict) -> str:
    """Model versions and their file counts, as text for a message.

    Parameters
    ----------
    versions : dict of int to int
        ``{model version: file count}``, not empty.

    Returns
    -------
    str
        E.g. ``"1 (3 files) and 2 (5 files)"``, versions in increasing order.
    """
    parts = [f"{v} ({n} file{'s' if n != 1 else ''})" for v, n in sorted(versions.items())]
    return ", ".join(parts[:-1]) + " and " + parts[-1] if len(parts) > 1 else parts[0]


def _mb(n: int) -> str:
    return f"{n / 1e6:.3f} MB" if n < 1e7 else f"{n / 1e6:.1f} MB"


def _free_bytes(folder: Path) -> int | None:
    try:
        return int(shutil.disk_usage(folder).free)
    except OSError:
        return None


def _space_needed(size: int) -> int:
    """Free bytes to ask for a file of ``size`` bytes: a margin for the filesystem's blocks."""
    return size + size // 100 + (1 << 16)


def _disk_full(path: Path, need: int, what: str, keeps: str) -> DiskFullError:
    folder = path.parent if str(path.parent) else Path(".")
    free = _free_bytes(folder)
    have = f", {_mb(free)} free" if free is not None else ""
    return DiskFullError(f"{path}: not enough disk space to write {what}: it needs about {_mb(need)} "
                         f"free in {folder}{have}; free some space and run the same command again "
                         f"({keeps})")


def _unlink(path: Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _write_bytes_atomic(path: Path, data, tmp: Path, *, what: str, keeps: str) -> None:
    """Write ``data`` to ``tmp``, fsync, ``os.replace`` onto ``path``, fsync the folder.

    On any failure ``tmp`` is removed and ``path`` is untouched; a full disk
    or quota (ENOSPC, EDQUOT) is a :class:`DiskFullError`."""
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_BINARY", 0), 0o666)
        try:
            view = memoryview(data).cast("B")
            while len(view):
                n = os.write(fd, view[:_WRITE_CHUNK])
                view = view[n:]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        _unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in _DISK_FULL:
            raise _disk_full(path, _space_needed(memoryview(data).nbytes), what, keeps) from None
        raise
    _fsync_dir(path)


def write_text_atomic(path: str | Path, text: str, *, encoding: str = "utf-8") -> None:
    """Replace the text file ``path`` atomically and durably.

    The text goes to a temporary file next to ``path`` (``NAME.tmp<pid>``),
    which is fsynced and ``os.replace``-d onto ``path``; then the folder is
    fsynced.  A crash at any moment leaves either the old or the new file.

    Parameters
    ----------
    path : str or Path
        The file to write (its folder must exist).
    text : str
        The whole new content.
    encoding : str, optional
        Text encoding, default UTF-8.

    Raises
    ------
    DiskFullError
        The disk or quota is full; the temporary file is removed and ``path``
        is unchanged.
    OSError
        Any other failure to write (the temporary file is removed).
    """
    path = Path(path)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    _write_bytes_atomic(path, text.encode(encoding), tmp, what="it",
                        keeps=f"{path.name} is unchanged")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path.parent if str(path.parent) else ".", os.O_RDONLY)
    except OSError:  # pragma: no cover
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _series(g, name, dtype, chunk: int = _OBS_CHUNK):
    return g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(chunk,))


def _fixed(text: str) -> np.ndarray:
    """``text`` as a fixed-length UTF-8 string, as H5MD asks of its string attributes."""
    import h5py

    raw = str(text).encode("utf-8")
    return np.array(raw, dtype=h5py.string_dtype("utf-8", max(len(raw), 1)))


def _text(value) -> str:
    """An HDF5 string attribute as str (fixed-length ones read as bytes)."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


def default_author() -> str:
    """The author of a new run file when none is given.

    Returns
    -------
    str
        The environment variable ``GRANCLOG_AUTHOR``, else the login name
        (``USER``, ``LOGNAME``), else ``"unknown"``.
    """
    env = os.environ
    return env.get("GRANCLOG_AUTHOR") or env.get("USER") or env.get("LOGNAME") or "unknown"


def _write_parameters(f, cfg) -> None:
    """/parameters from ``cfg`` (replacing any there: a resume may change the
    keys of config.RESUME_EXEMPT, and the file then says what it was run for)."""
    if "parameters" in f:
        del f["parameters"]
    par = f.create_group("parameters")
    par.attrs["toml"] = cfg.to_toml()
    par.attrs["source_toml"] = cfg.source_toml or cfg.to_toml()
    d = cfg.to_dict()
    par.attrs["seed"] = d.pop("seed")
    for sec, vals in d.items():
        sg = par.create_group(sec)
        for k, v in vals.items():
            sg.attrs[k] = np.asarray(v) if isinstance(v, list) else v


def _element(g, name: str, dtype, shared=None):
    """The empty H5MD element ``g/name``: ``value`` of ``dtype``, and ``step`` and
    ``time`` of its own, or hard links to those of the element ``shared``."""
    el = g.create_group(name)
    _series(el, "value", dtype)
    if shared is None:
        _series(el, "step", np.int64)
        _series(el, "time", np.float64)
    else:
        el["step"], el["time"] = shared["step"], shared["time"]
    return el


def _create_observables(g) -> None:
    """The empty elements of every required series (sharing the clock of the first)
    and of every event list, in the observables group ``g``."""
    first = None
    for s in SERIES:
        if s.required:
            el = _element(g, s.name, s.dtype, first)
            first = el if first is None else first
    for e in EVENTS:
        _element(g, e.name, e.dtype)


def _write_header(f, cfg, file_type: str, *, author: str | None, creator_version: str):
    """``file_type``, /h5md, /parameters and /particles/grains/box of a new granclog file;
    returns the group /particles/grains."""
    import h5py

    f.attrs["file_type"] = file_type
    h = f.create_group("h5md")
    h.attrs["version"] = np.array([1, 1], dtype=np.int32)
    cr = h.create_group("creator")
    cr.attrs["name"] = _fixed(CREATOR)
    cr.attrs["version"] = _fixed(creator_version)
    h.create_group("author").attrs["name"] = _fixed(author or default_author())

    _write_parameters(f, cfg)

    grains = f.create_group("particles/grains")
    box = grains.create_group("box")
    box.attrs["dimension"] = np.int32(2)
    box.attrs["boundary"] = np.array([b"periodic", b"none"], dtype=h5py.string_dtype("ascii", 8))
    box.create_dataset("edges", data=np.array([cfg.bin.Lx, cfg.bin.Ly], dtype=np.float64))
    return grains


def _create_layout(f, cfg, N: int, *, author: str | None, creator_version: str = __version__) -> None:
    grains = _write_header(f, cfg, "granclog run", author=author, creator_version=creator_version)
    pos = grains.create_group("position")
    pos.create_dataset("value", shape=(0, N, 2), maxshape=(None, N, 2), dtype=np.float64, chunks=(1, N, 2))
    _series(pos, "step", np.int64)
    _series(pos, "time", np.float64)

    _create_observables(f.create_group(MEASURED))
    _create_observables(f.create_group(BURNIN))

    gg = f.create_group("granclog")
    gg.attrs["schema_version"] = SCHEMA_VERSION
    gg.attrs["creator_version"] = creator_version
    gg.attrs["model_version"] = MODEL_VERSION


def _write_provenance(gg, since_avalanche: int) -> None:
    """This process's :func:`provenance` in ``gg/provenance``; other versions found
    there move to the next numbered subgroup (``since_avalanche``: the
    avalanches the file's engine had run when this writer took over)."""
    now = provenance()
    pv = gg.require_group("provenance")
    before = _read_attrs(pv)
    if {k: v for k, v in before.items() if k != "since_avalanche"} == now:
        return
    if before:
        earlier = pv.create_group(str(len(pv)))
        for k, v in before.items():
            earlier.attrs[k] = v
    for k in list(pv.attrs):
        del pv.attrs[k]
    for k, v in now.items():
        pv.attrs[k] = v
    pv.attrs["since_avalanche"] = int(since_avalanche)


def _append(ds, values) -> None:
    values = np.asarray(values)
    if len(values) == 0:
        return
    n = ds.shape[0]
    ds.resize(n + len(values), axis=0)
    ds[n:] = values


def _write_rows(g, cols: _Columns) -> None:
    """Append the records ``cols`` to the observables group ``g``.

    Raises
    ------
    ValueError
        The records lack a series the group holds, or bring an optional one
        it lacks while it already holds records.
    """
    if not len(cols.steps):
        return
    first = g[SERIES[0].name]
    held = first["step"].shape[0]
    for s in SERIES:
        value = cols.values.get(s.name)
        if value is None:
            if s.name in g:
                raise ValueError(f"{g.name}: the new records lack the series {s.name!r}")
            continue
        if s.name not in g:
            if held:
                raise ValueError(f"{g.name}: cannot begin the series {s.name!r} after {held} records")
            _element(g, s.name, s.dtype, first)
        _append(g[s.name]["value"], value)
    _append(first["step"], cols.steps)
    _append(first["time"], cols.times)
    for e in EVENTS:
        el = g[e.name]
        for key, value in zip(("value", "step", "time"), cols.events[e.name]):
            _append(el[key], value)


def _write_migrated(old, f, cfg, path: Path) -> None:
    """Write ``old``, a run file of an older schema, into the empty file ``f`` in this
    schema (the state is written afterwards, as for every checkpoint)."""
    schema = _schema(old, path)
    counters = _read_attrs(old["granclog/state/counters"])
    _create_layout(f, cfg, int(cfg.grains.N), author=_text(old["h5md/author"].attrs["name"]),
                   creator_version=_text(old["h5md/creator"].attrs["version"]))
    for k, v in old["granclog"].attrs.items():
        if k != "schema_version":
            f["granclog"].attrs[k] = v
    pos = f["particles/grains/position"]
    steps, times = _frame_clock(old, schema, counters)
    _append(pos["value"], old["particles/grains/position/value"][: len(steps)])
    _append(pos["step"], steps)
    _append(pos["time"], times)
    for group, cols in _read_groups(old, path, schema, counters).items():
        _write_rows(f[group], cols)


def _engine_avalanches(f) -> int:
    """The avalanches the engine of the run file ``f`` had run (0 without counters)."""
    cg = f.get("granclog/state/counters")
    return int(cg.attrs.get("engine_avalanches", 0)) if cg is not None else 0


def write_checkpoint(
    path: Path,
    cfg,
    *,
    stage: str,
    counters: dict,
    engine_state: dict,
    positions: np.ndarray,
    moved_since: np.ndarray,
    histograms: dict,
    pending: Pending,
    lock: RunLock | None = None,
    author: str | None = None,
) -> None:
    """Commit ``pending`` and the current state to ``path`` atomically.

    The caller must hold the :class:`RunLock` (pass it as ``lock`` to have it
    verified before ``OUT.tmp`` is touched).  On success ``pending`` is
    emptied; on any failure ``path`` is left as it was and ``pending`` is kept.
    A full disk or quota raises :class:`DiskFullError` (nothing is left behind).
    A file of an older schema is rewritten in this one (see the module
    docstring).

    Parameters
    ----------
    path : Path
        The run file ``OUT``; created with the H5MD layout if missing.
    cfg : granclog.config.Config
        The run's config, written to ``/parameters`` (replacing what was there).
    stage : str
        One of :data:`STAGES`.
    counters : dict
        Written as the attributes of ``/granclog/state/counters``.
    engine_state : dict
        :meth:`granclog.engine.Engine.state_dict`.
    positions : ndarray
        ``(n, 2)`` current positions.
    moved_since : ndarray
        ``(N,)`` moved-since flags.
    histograms : dict
        Arrays for ``/granclog/state/histograms``.
    pending : Pending
        Records and snapshots since the last checkpoint; appended.
    lock : RunLock, optional
        Verified (:meth:`RunLock.verify`) once the new file image is built.
    author : str, optional
        ``/h5md/author@name`` of a new file (default :func:`default_author`);
        the author of an existing file is kept.

    Raises
    ------
    DiskFullError
        Not enough free space or quota; the free space is checked before
        writing.
    RunLockedError
        ``lock`` was lost to another process; nothing is written.
    FileFormatError
        The file at ``path`` is of a schema this granclog cannot read.
    ValueError
        An unknown ``stage``, or records whose series do not match those
        the file holds.
    OSError
        Any other failure to read the old file or write the new one.
    """
    if stage not in STAGES:  # pragma: no cover
        raise ValueError(stage)
    path = Path(path)
    image = _checkpoint_image(path, cfg, stage, counters, engine_state, positions, moved_since,
                              histograms, pending, author)
    if lock is not None:
        lock.verify()
    _commit_image(path, image, "the checkpoint", f"{path.name} holds its last checkpoint")
    pending.__init__()


def _commit_image(path: Path, image: bytes, what: str, keeps_old: str) -> None:
    """Write the file image to ``path`` atomically (through ``path.tmp``), refusing at once
    when the free space is short (:class:`DiskFullError`; ``keeps_old`` says what stays
    when ``path`` exists)."""
    tmp = path.with_name(path.name + ".tmp")
    keeps = keeps_old if path.exists() else "nothing was written"
    _unlink(tmp)  # a left-over .tmp is garbage; its space counts as free
    free, need = _free_bytes(path.parent if str(path.parent) else Path(".")), _space_needed(len(image))
    if free is not None and free < need:
        raise _disk_full(path, need, what, keeps)
    _write_bytes_atomic(path, image, tmp, what=what, keeps=keeps)


#: the oldest HDF5 whose in-memory file images of this format reopen: HDF5 1.14.6 and
#: older write images that fail to reopen ("incorrect metadata checksum"), fixed in 2.0
MIN_HDF5 = (2, 0, 0)


def _memory_file(path: Path):
    """A new HDF5 file in memory (core driver, no backing store), file format version 2
    (libver >= 1.8) as H5MD recommends; its image is ``f.id.get_file_image()``.

    Raises
    ------
    GranclogError
        h5py is built against an HDF5 older than :data:`MIN_HDF5` (nothing is written).
    """
    import h5py

    have = tuple(h5py.version.hdf5_version_tuple)
    if have < MIN_HDF5:
        raise GranclogError(
            f"h5py {h5py.__version__} is built against HDF5 {'.'.join(map(str, have))}, whose "
            f"in-memory file images granclog's checkpoints cannot reopen (fixed in HDF5 "
            f"{'.'.join(map(str, MIN_HDF5))}): install h5py >= 3.16 from PyPI, whose wheels bundle it")
    return h5py.File(f"{path}.image", "w", driver="core", backing_store=False,
                     block_size=1 << 20, libver=("v108", "v110"))


def write_h5md_file(path: str | Path, cfg, fill, *, file_type: str, author: str | None = None) -> None:
    """Write a new granclog H5MD file (not a run file) atomically, as checkpoints are written.

    The file gets the attribute ``file_type``, ``/h5md`` (creator and author as
    in a run file), ``/parameters`` and ``/particles/grains/box`` of ``cfg``;
    ``fill(f)`` adds the rest.  It is built in memory, then written to
    ``path.tmp``, fsynced and renamed onto ``path``.

    Parameters
    ----------
    path : str or Path
        The file (replaced if it exists; its folder must exist).
    cfg : granclog.config.Config
        The config of the run the file comes from.
    fill : callable
        ``fill(f)`` with the open in-memory ``h5py.File``.
    file_type : str
        The root attribute ``file_type`` (run files have ``"granclog run"``).
    author : str, optional
        ``/h5md/author@name`` (default :func:`default_author`).

    Raises
    ------
    DiskFullError
        Not enough free space; ``path`` is left as it was.
    OSError
        Any other failure to write.
    """
    path = Path(path)
    f = _memory_file(path)
    try:
        _write_header(f, cfg, file_type, author=author, creator_version=__version__)
        fill(f)
        f.flush()
        image = f.id.get_file_image()
    finally:
        f.close()
    _commit_image(path, image, "the file", f"{path.name} is unchanged")


def _checkpoint_image(path, cfg, stage, counters, engine_state, positions, moved_since, histograms,
                      pending, author) -> bytes:
    """The new run file as bytes, built in memory (HDF5 never writes to the disk)."""
    import h5py

    N = int(cfg.grains.N)
    old = h5py.File(path, "r") if path.exists() else None
    try:
        f = _memory_file(path)
        try:
            if old is None:
                _create_layout(f, cfg, N, author=author)
                since = 0
            else:
                since = _engine_avalanches(old)
                if _schema(old, path) == SCHEMA_VERSION:
                    # object-level copy (not a byte copy): the new file is compact, so repeated
                    # checkpoints never accumulate freed space; hard links within a copied
                    # group (the shared step and time of /observables) stay hard links
                    for k, v in old.attrs.items():
                        f.attrs[k] = v
                    for name in old:
                        if name != "parameters":
                            old.copy(old[name], f, name=name)
                    _write_parameters(f, cfg)
                else:
                    _write_migrated(old, f, cfg, path)
                old.close()
                old = None
            _write_provenance(f["granclog"], since)
            pos = f["particles/grains/position"]
            if pending.snapshots:
                steps, times, frames, states = zip(*pending.snapshots)
                _append(pos["value"], np.stack(frames))
                _append(pos["step"], np.array(steps, np.int64))
                _append(pos["time"], np.array(times, np.float64))
                _write_replay_states(f["granclog"], steps, states)
            for group, rows in ((MEASURED, pending.measured), (BURNIN, pending.burnin)):
                if len(rows):
                    _write_rows(f[group], rows.columns())
            _write_state(f["granclog"], stage, counters, engine_state, positions, moved_since, histograms)
            f.flush()
            return f.id.get_file_image()
        finally:
            f.close()
    finally:
        if old is not None:
            old.close()


def _write_replay_states(gg, steps, states) -> None:
    """Append the replay state of the buffered frames that have one to ``gg/replay``
    (created with the first; see the module docstring)."""
    rows = [(step, st) for step, st in zip(steps, states) if st is not None]
    if not rows:
        return
    n_counters = len(rows[0][1][0])
    g = gg.get("replay")
    if g is None:
        g = gg.create_group("replay")
        for name, dtype in (("step", np.int64), ("opened", np.int8), ("n_candidates", np.int64),
                            ("candidates", np.int64)):
            _series(g, name, dtype, _REPLAY_CHUNK)
        g.create_dataset("counters", shape=(0, n_counters), maxshape=(None, n_counters),
                         dtype=np.int64, chunks=(_REPLAY_CHUNK, n_counters))
    _append(g["step"], np.array([step for step, _ in rows], np.int64))
    _append(g["counters"], np.stack([st[0] for _, st in rows]))
    _append(g["opened"], np.array([st[2] for _, st in rows], np.int8))
    _append(g["n_candidates"], np.array([len(st[1]) for _, st in rows], np.int64))
    _append(g["candidates"], np.concatenate([st[1] for _, st in rows]))


def _put(g, name: str, value) -> None:
    """Overwrite dataset ``name`` in place when shape and dtype allow, else recreate it."""
    value = np.asarray(value)
    ds = g.get(name)
    if ds is not None and ds.shape == value.shape and ds.dtype == value.dtype:
        if value.size:
            ds[...] = value
        return
    if ds is not None:
        del g[name]
    g.create_dataset(name, data=value)


def _write_state(gg, stage, counters, engine_state, positions, moved_since, histograms) -> None:
    st = gg.require_group("state")
    st.attrs["stage"] = stage
    cg = st.require_group("counters")
    for k in list(cg.attrs):
        if k not in counters:
            del cg.attrs[k]
    for k, v in counters.items():
        cg.attrs[k] = v
    for sub, arrays in (("engine", engine_state), ("histograms", histograms)):
        g = st.require_group(sub)
        for k in list(g):
            if k not in arrays:
                del g[k]
        for k, v in arrays.items():
            _put(g, k, v)
    _put(st, "positions", np.asarray(positions, dtype=np.float64))
    _put(st, "moved_since", np.asarray(moved_since, dtype=bool))


def remove_stale_tmp(path: Path) -> None:
    """Delete a left-over ``OUT.tmp`` (call only while holding the lock)."""
    tmp = Path(path).with_name(Path(path).name + ".tmp")
    try:
        tmp.unlink()
    except FileNotFoundError:
        pass


# ------------------------------------------------------------------ reading


def _read_attrs(g) -> dict[str, Any]:
    out = {}
    for k, v in g.attrs.items():
        if isinstance(v, np.generic):
            v = v.item()
        elif isinstance(v, bytes):
            v = v.decode()
        out[k] = v
    return out


def check_file(path: str | Path) -> None:
    """Raise :class:`FileFormatError` unless ``path`` is a readable granclog run file.

    Parameters
    ----------
    path : str or Path
        The file to check; read as by ``load_run(path, arrays=False)``.

    Raises
    ------
    FileFormatError
        As :func:`load_run`.  Neither the model version nor the stored pile
        is judged (see :func:`require_model_version`, :func:`check_state`).
    """
    load_run(path, arrays=False)


def load_run(path: str | Path, *, arrays: bool = True, lazy_snapshots: bool | None = None) -> RunData:
    """Read a run file; any problem is a :class:`FileFormatError` with a clear message.

    Parameters
    ----------
    path : str or Path
        The run file.
    arrays : bool, optional
        Also read the engine state and the histograms (default).  With
        ``arrays=False`` they are empty dicts: the cheap way to read the
        config, stage, counters and records of a big file.
    lazy_snapshots : bool, optional
        Read ``RunData.snapshots`` only when it is first accessed (from
        ``path``, which must then still be there).  Default: lazy when
        ``arrays`` is false, read at once otherwise.

    Returns
    -------
    RunData

    Raises
    ------
    FileFormatError
        Not a (complete, readable) granclog run file.  The stored state is
        not judged here (see :func:`check_state`), so that a damaged pile
        can still be inspected.
    """
    import h5py

    if lazy_snapshots is None:
        lazy_snapshots = not arrays

    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    if path.is_dir():
        raise FileFormatError(f"{path}: is a directory, not a run file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot read: {exc}") from None
    if head != b"\x89HDF\r\n\x1a\n":
        raise FileFormatError(f"{path}: not an HDF5 file (random bytes, or not a granclog run file)")
    try:
        f = h5py.File(path, "r")
    except Exception as exc:  # truncated / corrupt
        raise FileFormatError(
            f"{path}: cannot open as HDF5 (truncated or corrupt file?): {exc}"
        ) from None
    try:
        with f:
            return _read(f, path, arrays, lazy_snapshots)
    except FileFormatError:
        raise
    except Exception as exc:
        raise FileFormatError(f"{path}: damaged granclog run file: {type(exc).__name__}: {exc}") from None


def _schema(f, path: Path) -> int:
    """The schema version of the granclog run file ``f``, if this granclog reads it."""
    schema = int(f["granclog"].attrs.get("schema_version", -1))
    if not OLDEST_SCHEMA <= schema <= SCHEMA_VERSION:
        newer = " (written by a newer granclog)" if schema > SCHEMA_VERSION else ""
        raise FileFormatError(f"{path}: granclog schema version {schema}{newer}, this granclog reads "
                              f"versions {OLDEST_SCHEMA} to {SCHEMA_VERSION}")
    return schema


def _read(f, path: Path, arrays: bool, lazy_snapshots: bool) -> RunData:
    creator = f.get("h5md/creator")
    name = creator.attrs.get("name") if creator is not None else None
    if name is not None:
        name = _text(name)
    if name != CREATOR or "granclog" not in f:
        who = f" (written by {name!r})" if name else ""
        raise FileFormatError(f"{path}: an HDF5 file that is not a granclog run file{who}")
    schema = _schema(f, path)
    if "granclog/state" not in f:
        raise FileFormatError(f"{path}: incomplete granclog run file: no /granclog/state")
    par = f["parameters"]
    toml_text = par.attrs["toml"]
    source = par.attrs.get("source_toml", toml_text)
    from granclog.config import parse_toml_text

    config = parse_toml_text(toml_text, f"{path}:/parameters")
    st = f["granclog/state"]
    stage = _text(st.attrs["stage"])
    if stage not in STAGES:
        raise FileFormatError(f"{path}: unknown stage {stage!r}")
    counters = _read_attrs(st["counters"])
    groups = _read_groups(f, path, schema, counters)
    meas, bur = groups[MEASURED], groups[BURNIN]
    n_meas = len(meas.steps)
    if "measured" in counters and int(counters["measured"]) != n_meas:
        raise FileFormatError(
            f"{path}: damaged run file: counters say {counters['measured']} measured avalanches, "
            f"/observables holds {n_meas}"
        )
    snap_steps, snap_times = _frame_clock(f, schema, counters)
    snaps = None if lazy_snapshots else f["particles/grains/position/value"][: len(snap_steps)]
    states = _read_replay_states(f, path, snap_steps)
    if arrays:
        engine_state = {k: v[()] for k, v in st["engine"].items()
                        if schema > 1 or k not in _V1_ARCH}
        hist = {k: v[()] for k, v in st["histograms"].items()}
    else:
        engine_state, hist = {}, {}
    prov = f.get("granclog/provenance")
    return RunData(
        path=path,
        config=config,
        config_toml=toml_text,
        stage=stage,
        counters=counters,
        positions=st["positions"][()],
        moved_since=st["moved_since"][()],
        _snapshots=snaps,
        snapshot_steps=snap_steps,
        snapshot_times=snap_times,
        snapshot_states=states,
        observables=meas.values,
        observable_steps=meas.steps,
        observable_times=meas.times,
        events={k: v[0] for k, v in meas.events.items()},
        burnin=bur.values,
        burnin_steps=bur.steps,
        burnin_times=bur.times,
        burnin_events={k: v[0] for k, v in bur.events.items()},
        histograms=hist,
        source_toml=source,
        engine_state=engine_state,
        schema_version=schema,
        model_version=int(f["granclog"].attrs.get("model_version", 1)),
        provenance=_read_attrs(prov) if prov is not None else {},
        migrated=_migration_note(path, schema, counters, "arch_size" in meas.values),
    )


def _read_groups(f, path: Path, schema: int, counters: dict) -> dict[str, _Columns]:
    """The records of the measured and of the burn-in avalanches, in this schema."""
    if schema == 1:
        return _read_groups_v1(f, path, counters)
    return {group: _read_columns(f[group], path, schema) for group in (MEASURED, BURNIN)}


def _read_columns(g, path: Path, schema: int) -> _Columns:
    """The records of the observables group ``g`` of a file of ``schema`` >= 2."""
    for name in required_names(schema):
        if name not in g:
            raise FileFormatError(f"{path}: damaged run file: {g.name}/{name} is missing")
    first = g[SERIES[0].name]
    steps, times = first["step"][()], first["time"][()]
    values = {}
    for s in SERIES:
        if s.name in g:
            el = g[s.name]
            values[s.name] = el["value"][()]
            if not len(values[s.name]) == len(el["step"]) == len(el["time"]) == len(steps):
                raise FileFormatError(f"{path}: damaged run file: {g.name} series of unequal lengths "
                                      f"({s.name})")
    events = {}
    for e in EVENTS:
        if e.name not in g:
            continue
        cols = tuple(g[e.name][k][()] for k in ("value", "step", "time"))
        counts = values[e.count]
        if len({len(c) for c in cols}) != 1 or len(cols[0]) != int(counts[counts >= 0].sum()):
            raise FileFormatError(f"{path}: damaged run file: {g.name}/{e.name} does not hold the "
                                  f"rows that {g.name}/{e.count} counts")
        events[e.name] = cols
    return _Columns(steps, times, values, events)


#: where schema 1 kept the arch records: the engine state
_V1_ARCH = ("arch_size", "arch_span")


def _read_groups_v1(f, path: Path, counters: dict) -> dict[str, _Columns]:
    """The records of a schema-1 file, migrated (see the module docstring)."""
    burnin_avalanches = int(counters.get("burnin_avalanches", 0))
    out = {}
    for group, offset in ((MEASURED, burnin_avalanches), (BURNIN, 0)):
        g = f[group]
        values = {}
        for name in required_names(1):
            if name not in g:
                raise FileFormatError(f"{path}: damaged run file: {g.name}/{name} is missing")
            values[name] = g[name]["value"][()]
        steps = g[SERIES[0].name]["step"][()] + offset
        if {len(v) for v in values.values()} | {len(g[n]["step"]) for n in values} != {len(steps)}:
            raise FileFormatError(f"{path}: damaged run file: {g.name} series of unequal lengths")
        values["redeposits"] = np.full(len(steps), NOT_RECORDED, np.int64)
        events = {e.name: (np.zeros(0, e.dtype), np.zeros(0, np.int64), np.zeros(0)) for e in EVENTS}
        out[group] = _Columns(steps, np.zeros(len(steps)), values, events)
    eng, meas = f["granclog/state/engine"], out[MEASURED]
    arch = [eng[k][()] if k in eng else np.zeros(0) for k in _V1_ARCH]
    if any(len(a) for a in arch):
        if {len(a) for a in arch} != {len(meas.steps)}:
            raise FileFormatError(f"{path}: damaged run file: {len(arch[0])} arch sizes and "
                                  f"{len(arch[1])} spans in /granclog/state/engine for "
                                  f"{len(meas.steps)} measured avalanches")
        for s, a in zip(_V1_ARCH, arch):
            meas.values[s] = a.astype(_SERIES[s].dtype)
    _rebuild_times(out, counters, path)
    return out


def _rebuild_times(groups: dict[str, _Columns], counters: dict, path: Path) -> None:
    """Fill the record times of a schema-1 file: back from the engine's time step
    counter, avalanche ``s`` ran ``duration + 1 - truncated`` time steps."""
    cols = [groups[BURNIN], groups[MEASURED]]
    steps = np.concatenate([c.steps for c in cols])
    if not len(steps):
        return
    last = int(counters["engine_avalanches"]) - 1
    if not np.array_equal(steps, np.arange(last - len(steps) + 1, last + 1)):
        raise FileFormatError(f"{path}: damaged run file: the records of avalanches "
                              f"{int(steps[0])} .. {int(steps[-1])} do not run without gaps to the "
                              f"engine's last avalanche {last}")
    ran = np.concatenate([c.values["duration"] + 1 - c.values["truncated"] for c in cols])
    after = ran[::-1].cumsum()[::-1] - ran  # time steps run after each avalanche
    times = (int(counters["engine_step"]) - after).astype(np.float64)
    n = len(cols[0].steps)
    cols[0].times, cols[1].times = times[:n], times[n:]


def _frame_clock(f, schema: int, counters: dict) -> tuple[np.ndarray, np.ndarray]:
    """``step`` and ``time`` of the stored frames, in this schema."""
    pos = f["particles/grains/position"]
    steps = pos["step"][()]
    if schema == 1:  # measured avalanches done
        steps = steps + int(counters.get("burnin_avalanches", 0))
    return steps, pos["time"][()]


def _read_replay_states(f, path: Path, snap_steps: np.ndarray) -> SnapshotStates:
    """``/granclog/replay`` (empty when the file has none), checked against the frames."""
    g = f.get("granclog/replay")
    if g is None:
        return SnapshotStates.empty()
    st = SnapshotStates(steps=g["step"][()], counters=g["counters"][()],
                        opened=g["opened"][()].astype(bool), n_candidates=g["n_candidates"][()],
                        candidates=g["candidates"][()])
    k = len(st.steps)
    if (st.counters.ndim != 2 or not len(st.counters) == len(st.opened) == len(st.n_candidates) == k
            or (st.n_candidates < 0).any() or int(st.n_candidates.sum()) != len(st.candidates)):
        raise FileFormatError(f"{path}: damaged run file: the datasets of /granclog/replay do not "
                              "hold one row per frame")
    if not np.isin(st.steps, snap_steps).all() or (np.diff(st.steps) <= 0).any():
        raise FileFormatError(f"{path}: damaged run file: /granclog/replay/step names frames that "
                              "/particles/grains/position does not hold")
    return st


def read_snapshot(path: str | Path, step: int) -> np.ndarray:
    """The stored frame at ``step`` of a run file: the pile at the end of avalanche ``step``.

    Parameters
    ----------
    path : str or Path
        The run file.
    step : int
        A step of :attr:`RunData.snapshot_steps`.

    Returns
    -------
    ndarray
        ``(N, 2)`` float64 positions.

    Raises
    ------
    FileFormatError
        The file cannot be read, or holds no frame at ``step``.
    """
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            counters = _read_attrs(f["granclog/state/counters"])
            steps, _ = _frame_clock(f, _schema(f, path), counters)
            hit = np.flatnonzero(steps == step)
            if not hit.size:
                raise FileFormatError(f"{path}: holds no snapshot of avalanche {step}")
            return f["particles/grains/position/value"][int(hit[0])]
    except FileFormatError:
        raise
    except Exception as exc:
        raise FileFormatError(f"{path}: cannot read the snapshot of avalanche {step}: "
                              f"{type(exc).__name__}: {exc}") from None


def _migration_note(path: Path, schema: int, counters: dict, arch: bool) -> str:
    """What reading a file of ``schema`` changed, in one sentence ("" for this schema)."""
    if schema == SCHEMA_VERSION:
        return ""
    b = int(counters.get("burnin_avalanches", 0))
    moved = ", its arch records moved from the state to /observables" if arch else ""
    return (f"{path}: a run file of schema {schema}, read as schema {SCHEMA_VERSION}: steps on the "
            f"global avalanche clock (measured avalanche k is step {b} + k), record times rebuilt"
            f"{moved}; its avalanches' re-deposits were not recorded (redeposits = {NOT_RECORDED}); "
            f"the next checkpoint writes it in schema {SCHEMA_VERSION}")


def _read_snapshots(path: Path, frames: int) -> np.ndarray:
    """The first ``frames`` stored frames of ``path`` (for lazy RunData.snapshots)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            value = f["particles/grains/position/value"]
            if value.shape[0] < frames:
                raise FileFormatError(f"{path}: holds {value.shape[0]} snapshots, {frames} when "
                                      "it was loaded (replaced by another run file?)")
            return value[:frames]
    except FileFormatError:
        raise
    except Exception as exc:
        raise FileFormatError(f"{path}: cannot read the snapshots: {type(exc).__name__}: {exc}") from None


# ------------------------------------------------------------------ state check

def check_state(data: RunData) -> None:
    """Refuse a run file whose stored pile the engine cannot continue from.

    Judges the engine state (``/granclog/state/engine/positions``, what a
    resumed run starts from) and its copy ``/granclog/state/positions`` against
    the file's own config: ``N`` grains (the deposited ones at stage
    ``"init"``), each finite and inside the bin (``0 <= x < Lx``, ``y > 0``,
    ``y + r <= Ly``, and ``y >= r - epsilon`` wherever there is floor under
    the centre, i.e. everywhere but over the hole of the ``corner`` model), no
    two centres closer than ``2r - epsilon`` (all pairs, minimum image in x).
    It does not judge whether the pile is at rest (``dynamics.check`` does
    that as the run goes on).  :func:`load_run` does not call it, so that
    ``granclog info`` can still read a damaged file.

    Parameters
    ----------
    data : RunData
        Loaded with ``arrays=True`` (the engine state is needed).

    Raises
    ------
    FileFormatError
        One line naming the file, the first bad grain (index and position)
        and what is wrong with it.
    ValueError
        ``data`` has no engine state (loaded with ``arrays=False``).
    """
    if not data.engine_state:
        raise ValueError("check_state needs the engine state: load_run(path, arrays=True)")
    p, c = data.path, data.config
    N = int(c["grains"]["N"])
    eng = data.engine_state
    where = "/granclog/state/engine/positions"
    pos = np.asarray(eng.get("positions", np.zeros((0, 0))))
    if pos.shape != (N, 2) or not np.issubdtype(pos.dtype, np.floating):
        raise FileFormatError(f"{p}: {where} holds an array of shape {pos.shape} and type {pos.dtype}; "
                              f"the config's N = {N} grains need ({N}, 2) floats")
    sc = np.asarray(eng.get("scalars", ()))
    if sc.ndim != 1 or sc.size < 1 or not np.issubdtype(sc.dtype, np.integer):
        raise FileFormatError(f"{p}: /granclog/state/engine/scalars is missing or damaged")
    n_dep = int(sc[0])
    if not (0 <= n_dep <= N and (n_dep == N or data.stage == "init")):
        raise FileFormatError(f"{p}: the engine state says {n_dep} of N = {N} grains are deposited, "
                              f"impossible at stage {data.stage!r}")
    if int(data.counters.get("deposited", n_dep)) != n_dep:
        raise FileFormatError(f"{p}: the counters say {data.counters['deposited']} grains are "
                              f"deposited, the engine state {n_dep}")
    copy = np.asarray(data.positions)
    if copy.shape != (n_dep, 2) or not np.issubdtype(copy.dtype, np.floating):
        raise FileFormatError(f"{p}: /granclog/state/positions holds an array of shape {copy.shape} "
                              f"and type {copy.dtype}; the engine state has {n_dep} grains deposited")
    geom = dict(Lx=float(c["bin"]["Lx"]), Ly=float(c["bin"]["Ly"]), r=float(c["grains"]["radius"]),
                R=float(c["hole"]["R"]), edge=str(c["hole"]["edge"]),
                epsilon=float(c["dynamics"]["epsilon"]))
    for name, xy in ((where, pos[:n_dep]), ("/granclog/state/positions", copy)):
        xy = xy.astype(np.float64)
        bad = bad_grain(xy, **geom)
        if bad is not None:
            i, what = bad
            raise FileFormatError(f"{p}: grain {i} at {_xy(xy[i])} in {name} {what}")


def _xy(v) -> str:
    return f"({float(v[0])!r}, {float(v[1])!r})"


def bad_grain(positions, *, Lx: float, Ly: float, r: float, R: float, edge: str,
              epsilon: float) -> tuple[int, str] | None:
    """The first grain of a pile that breaks the geometry of the bin, or None.

    Parameters
    ----------
    positions : (n, 2) array
        Centres of the grains.
    Lx, Ly, r, R, edge, epsilon
        The bin's width and height, the grain radius, the hole's half-width
        and edge model (``"corner"`` or ``"line"``), the contact tolerance.

    Returns
    -------
    (int, str) or None
        The lowest index of a grain that is not finite, lies outside the bin,
        sinks into the floor or overlaps another grain (for an overlap, the
        lower index of the first pair), and a phrase saying what is wrong
        (the partner and the distance, for an overlap); None for a valid pile.
    """
    pos = np.asarray(positions, dtype=np.float64)
    x, y = pos[:, 0], pos[:, 1]
    xc = 0.5 * Lx
    floor_text = ("(the line model has floor everywhere)" if edge == "line"
                  else f"(there is floor where |x - Lx/2| >= R = {R:g})")
    with np.errstate(invalid="ignore"):
        floor_here = np.ones(len(x), bool) if edge == "line" else ~(np.abs(x - xc) < R)
        tests = [
            (~(np.isfinite(x) & np.isfinite(y)), "is not a finite position"),
            (~((x >= 0.0) & (x < Lx)), f"lies outside the bin: x must be in [0, Lx = {Lx:g})"),
            (~(y > 0.0), "lies below the floor: y must be > 0"),
            (floor_here & (y < r - epsilon), "sinks into the floor: a centre over the floor must have "
             f"y >= r - epsilon = {r - epsilon:.9g} {floor_text}"),
            (y + r > Ly, f"sticks out of the top of the bin: y + r must be <= Ly = {Ly:g}"),
        ]
    bad_any = np.zeros(len(x), bool)
    for mask, _ in tests:
        bad_any |= mask
    if bad_any.any():
        i = int(np.argmax(bad_any))
        return i, next(text for mask, text in tests if mask[i])
    from granclog.engine.invariants import first_overlap

    pair = first_overlap(pos, Lx, 2.0 * r - epsilon)
    if pair is None:
        return None
    i, j, d = pair
    return i, (f"overlaps grain {j} at {_xy(pos[j])}: centres {d:.9g} apart, closer than "
               f"2r - epsilon = {2.0 * r - epsilon:.9g}")
