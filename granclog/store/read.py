"""Reading run files.

:func:`load_run` reads a file (snapshots optionally on first access); it judges
the layout, not the physics, so that any file can be inspected.
:func:`granclog.store.check_state` judges the stored pile (N, every grain inside
the bin, no overlaps) before a run resumes from it.  A file of an older schema
is read in this one (:mod:`granclog.store.migrate`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granclog.errors import FileFormatError
from granclog.records import EVENTS, SERIES, required_names

from .data import RunData, SnapshotStates
from .layout import BURNIN, CREATOR, MEASURED, OLDEST_SCHEMA, SCHEMA_VERSION, STAGES, read_attrs, text_attr
from .migrate import V1_ARCH, migration_note, read_groups_v1
from .rows import Columns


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


def schema_of(f, path: Path) -> int:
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
        name = text_attr(name)
    if name == CREATOR and "granclog" not in f and "replay" in f:
        raise FileFormatError(f"{path}: a granclog replay file, not a run file "
                              "(`granclog plot` draws its frames)")
    if name != CREATOR or "granclog" not in f:
        who = f" (written by {name!r})" if name else ""
        raise FileFormatError(f"{path}: an HDF5 file that is not a granclog run file{who}")
    schema = schema_of(f, path)
    if "granclog/state" not in f:
        raise FileFormatError(f"{path}: incomplete granclog run file: no /granclog/state")
    par = f["parameters"]
    toml_text = par.attrs["toml"]
    source = par.attrs.get("source_toml", toml_text)
    from granclog.config import parse_toml_text

    config = parse_toml_text(toml_text, f"{path}:/parameters")
    st = f["granclog/state"]
    stage = text_attr(st.attrs["stage"])
    if stage not in STAGES:
        raise FileFormatError(f"{path}: unknown stage {stage!r}")
    counters = read_attrs(st["counters"])
    groups = read_groups(f, path, schema, counters)
    meas, bur = groups[MEASURED], groups[BURNIN]
    n_meas = len(meas.steps)
    if "measured" in counters and int(counters["measured"]) != n_meas:
        raise FileFormatError(
            f"{path}: damaged run file: counters say {counters['measured']} measured avalanches, "
            f"/observables holds {n_meas}"
        )
    snap_steps, snap_times = frame_clock(f, schema, counters)
    snaps = None if lazy_snapshots else f["particles/grains/position/value"][: len(snap_steps)]
    states = _read_replay_states(f, path, snap_steps)
    if arrays:
        engine_state = {k: v[()] for k, v in st["engine"].items()
                        if schema > 1 or k not in V1_ARCH}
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
        positions=st["engine/positions"][: int(counters["deposited"])],
        moved_since=st["engine/moved_since"][()].astype(bool),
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
        provenance=read_attrs(prov) if prov is not None else {},
        migrated=migration_note(path, schema, counters, "arch_size" in meas.values),
        fixed=(f["particles/fixed/position"][()] if "particles/fixed/position" in f
               else np.zeros((0, 2))),
    )


def read_groups(f, path: Path, schema: int, counters: dict) -> dict[str, Columns]:
    """The records of the measured and of the burn-in avalanches, in this schema."""
    if schema == 1:
        return read_groups_v1(f, path, counters)
    return {group: _read_columns(f[group], path, schema) for group in (MEASURED, BURNIN)}


def _read_columns(g, path: Path, schema: int) -> Columns:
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
    return Columns(steps, times, values, events)


def frame_clock(f, schema: int, counters: dict) -> tuple[np.ndarray, np.ndarray]:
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
            counters = read_attrs(f["granclog/state/counters"])
            steps, _ = frame_clock(f, schema_of(f, path), counters)
            hit = np.flatnonzero(steps == step)
            if not hit.size:
                raise FileFormatError(f"{path}: holds no snapshot of avalanche {step}")
            return f["particles/grains/position/value"][int(hit[0])]
    except FileFormatError:
        raise
    except Exception as exc:
        raise FileFormatError(f"{path}: cannot read the snapshot of avalanche {step}: "
                              f"{type(exc).__name__}: {exc}") from None
