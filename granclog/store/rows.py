"""The records and frames buffered between checkpoints (:class:`Pending`), and the
rows of one observables group as arrays (what is read from a file or appended to it)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from granclog.records import EVENTS, required_names

from .layout import SCHEMA_VERSION, SERIES_BY_NAME


@dataclass
class Columns:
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
        unknown = sorted((set(values) - set(SERIES_BY_NAME)) | {e.count for e in EVENTS if e.count in values}
                         | (set(events) - lists))
        missing = [n for n in required_names(SCHEMA_VERSION) if n in SERIES_BY_NAME and n not in row]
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

    def columns(self) -> Columns:
        steps, times = np.array(self.steps, np.int64), np.array(self.times, np.float64)
        events = {}
        for e in EVENTS:
            counts = np.array(self.values.get(e.count, ()), np.int64)
            vals = (np.concatenate(self.events[e.name]) if self.events[e.name]
                    else np.zeros(0, e.dtype))
            events[e.name] = (vals, np.repeat(steps, counts), np.repeat(times, counts))
        values = {n: np.array(v, dtype=SERIES_BY_NAME[n].dtype) for n, v in self.values.items()}
        return Columns(steps, times, values, events)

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
