"""Writing run files: a checkpoint commits the buffered records, frames and the
current state atomically (:mod:`granclog.store.atomic`).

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
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granclog.records import EVENTS, SERIES

from .atomic import commit_image, memory_file
from .layout import (
    BURNIN,
    MEASURED,
    SCHEMA_VERSION,
    STAGES,
    create_element,
    create_layout,
    create_series,
    read_attrs,
    text_attr,
    write_parameters,
)
from .lock import RunLock
from .migrate import V2_STATE_COPY
from .read import frame_clock, read_groups, schema_of
from .rows import Columns, Pending
from .versions import write_provenance

_REPLAY_CHUNK = 16  # rows of the /granclog/replay chunks: frames are few, a chunk is stored whole


def write_checkpoint(
    path: Path,
    cfg,
    *,
    stage: str,
    counters: dict,
    engine_state: dict,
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
    A file of an older schema is rewritten in this one (see
    :mod:`granclog.store.migrate`).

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
        :meth:`granclog.engine.Engine.state_dict`: the file's only copy of the
        current positions and ``moved_since`` (:attr:`RunData.positions`).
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
    image = _checkpoint_image(path, cfg, stage, counters, engine_state, histograms, pending, author)
    if lock is not None:
        lock.verify()
    commit_image(path, image, "the checkpoint", f"{path.name} holds its last checkpoint")
    pending.__init__()


def _engine_avalanches(f) -> int:
    """The avalanches the engine of the run file ``f`` had run (0 without counters)."""
    cg = f.get("granclog/state/counters")
    return int(cg.attrs.get("engine_avalanches", 0)) if cg is not None else 0


def _checkpoint_image(path, cfg, stage, counters, engine_state, histograms, pending, author) -> bytes:
    """The new run file as bytes, built in memory (HDF5 never writes to the disk)."""
    import h5py

    N = int(cfg.grains.N)
    old = h5py.File(path, "r") if path.exists() else None
    try:
        f = memory_file(path)
        try:
            if old is None:
                create_layout(f, cfg, N, author=author)
                since = 0
            else:
                since = _engine_avalanches(old)
                if schema_of(old, path) > 1:
                    # object-level copy (not a byte copy): the new file is compact, so repeated
                    # checkpoints never accumulate freed space; hard links within a copied
                    # group (the shared step and time of /observables) stay hard links; the
                    # copy of the engine state's positions that schema 2 kept is left behind
                    _copy_group(old, f, skip={"/parameters", *V2_STATE_COPY})
                    f["granclog"].attrs["schema_version"] = SCHEMA_VERSION
                    write_parameters(f, cfg)
                else:
                    _write_migrated(old, f, cfg, path)
                old.close()
                old = None
            write_provenance(f["granclog"], since)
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
            _write_state(f["granclog"], stage, counters, engine_state, histograms)
            f.flush()
            return f.id.get_file_image()
        finally:
            f.close()
    finally:
        if old is not None:
            old.close()


def _copy_group(src, dst, skip: set) -> None:
    """Copy the attributes and members of the group ``src`` into the group ``dst``, but the
    members whose paths are in ``skip`` (a group holding one of them is copied member by member)."""
    for k, v in src.attrs.items():
        dst.attrs[k] = v
    for name, obj in src.items():
        if obj.name in skip:
            continue
        if any(s.startswith(obj.name + "/") for s in skip):
            _copy_group(obj, dst.require_group(name), skip)
        else:
            src.copy(obj, dst, name=name)


def _write_migrated(old, f, cfg, path: Path) -> None:
    """Write ``old``, a run file of schema 1, into the empty file ``f`` in this
    schema (the state is written afterwards, as for every checkpoint)."""
    schema = schema_of(old, path)
    counters = read_attrs(old["granclog/state/counters"])
    create_layout(f, cfg, int(cfg.grains.N), author=text_attr(old["h5md/author"].attrs["name"]),
                   creator_version=text_attr(old["h5md/creator"].attrs["version"]))
    for k, v in old["granclog"].attrs.items():
        if k != "schema_version":
            f["granclog"].attrs[k] = v
    pos = f["particles/grains/position"]
    steps, times = frame_clock(old, schema, counters)
    _append(pos["value"], old["particles/grains/position/value"][: len(steps)])
    _append(pos["step"], steps)
    _append(pos["time"], times)
    for group, cols in read_groups(old, path, schema, counters).items():
        _write_rows(f[group], cols)


def _append(ds, values) -> None:
    values = np.asarray(values)
    if len(values) == 0:
        return
    n = ds.shape[0]
    ds.resize(n + len(values), axis=0)
    ds[n:] = values


def _write_rows(g, cols: Columns) -> None:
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
            create_element(g, s.name, s.dtype, first)
        _append(g[s.name]["value"], value)
    _append(first["step"], cols.steps)
    _append(first["time"], cols.times)
    for e in EVENTS:
        el = g[e.name]
        for key, value in zip(("value", "step", "time"), cols.events[e.name]):
            _append(el[key], value)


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
            create_series(g, name, dtype, _REPLAY_CHUNK)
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


def _write_state(gg, stage, counters, engine_state, histograms) -> None:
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
