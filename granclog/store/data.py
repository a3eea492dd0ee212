"""What :func:`granclog.store.load_run` returns: :class:`RunData`, with the replay
state of its frames (:class:`SnapshotStates`) and the lazy read of its snapshots."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granclog import MODEL_VERSION
from granclog.errors import FileFormatError

from .layout import ENGINE_PREFIX, SCHEMA_VERSION


@dataclass
class RunData:
    """Everything a run file holds, read into memory by :func:`load_run`.

    ``snapshots`` (frames, N, 2) is read from ``path`` on first access when
    :func:`load_run` was asked for lazy snapshots (the frames the file held when
    it was loaded: a later checkpoint only appends frames).  Every ``*_steps``
    array is on the file's one step clock (the engine's global avalanche
    counter, see docs/file-format.md), every ``*_times`` array is the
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
        ``(n_deposited, 2)`` current positions: those of the deposited grains
        (``counters["deposited"]``) in the engine state,
        ``/granclog/state/engine/positions``.
    moved_since : ndarray
        ``(N,)`` bool: grains moved since the measurement began (the engine
        state's ``moved_since``).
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
    fixed : ndarray
        ``(F, 2)``: the centres of the fixed grains (``/particles/fixed/position``);
        ``(0, 2)`` in the paper's bin and in files written before fixed grains.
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
    #: the fixed grains' centres, /particles/fixed/position ((0, 2): none, and files before them)
    fixed: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def engine_counters(self) -> dict:
        """The engine's counters (``avalanches``, ``moves``, ...): those of
        :attr:`counters` prefixed ``engine_``, without the prefix."""
        return {k[len(ENGINE_PREFIX):]: v for k, v in self.counters.items() if k.startswith(ENGINE_PREFIX)}

    @property
    def runner_counters(self) -> dict:
        """The runner's counters: those of :attr:`counters` that are not the engine's."""
        return {k: v for k, v in self.counters.items() if not k.startswith(ENGINE_PREFIX)}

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
