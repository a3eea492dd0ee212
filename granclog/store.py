"""Run files: HDF5 in the H5MD 1.1 layout, atomic checkpoints, exclusive writer lock.

Layout (schema :data:`SCHEMA_VERSION`)::

    /h5md                          attrs version=[1, 1]; groups creator (name, version), author (name)
    /parameters                    attrs toml (the resolved config), source_toml (the original text);
                                   one subgroup per section with one attribute per key, attr seed
    /particles/grains/box          attrs dimension=2, boundary=["periodic", "none"]; dataset edges=[Lx, Ly]
    /particles/grains/position/    value [frames, N, 2] float64, step [frames] int64 (measured
                                   avalanches done), time [frames] float64 (engine time step)
    /observables/<name>/           value [n] int64, step [n] int64 (1-based measured avalanche index)
                                   for name in RECORD_FIELDS: rho duration moves moved_grains foot truncated
    /observables/burnin/<name>/    the same for the burn-in (step 0 = the opening flow)
    /granclog                      attrs schema_version, creator_version, model_version (the
                                   dynamics that made the file; absent in files of model 1)
    /granclog/state                attrs stage ("init" | "burnin" | "measure" | "done")
    /granclog/state/counters       attrs: the runner's counters and the engine's counters (engine_*)
    /granclog/state/engine/<k>     every array of Engine.state_dict()
    /granclog/state/positions      (N, 2) current positions;  moved_since (N,) bool
    /granclog/state/histograms/<k> Engine.histograms() (displacement histograms, the steady-state
                                   contact-angle sum "angles" over "angles_samples" samples, ...)
                                   plus angles_initial: the deposited pile's contact-angle counts

Atomicity: the run file is never modified in place.  A checkpoint copies the
committed file to ``OUT.tmp``, appends the records buffered since the last
checkpoint and the new state, flushes, fsyncs and ``os.replace``-s it onto
``OUT`` (then fsyncs the directory).  A ``kill -9`` at any instant leaves either
the old or the new complete file.  A left-over ``OUT.tmp`` is garbage and is
overwritten by the next writer.

A writer holds an exclusive ``fcntl.flock`` on the side file ``OUT.lock``
(which is left in place: deleting a lock file races with other writers).
"""

from __future__ import annotations

import fcntl
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from granclog import MODEL_VERSION, __version__
from granclog.errors import FileFormatError, GranclogError

SCHEMA_VERSION = 1
CREATOR = "granclog"
STAGES = ("init", "burnin", "measure", "done")
RECORD_FIELDS = ("rho", "duration", "moves", "moved_grains", "foot", "truncated")
_OBS_CHUNK = 1024


class RunLockedError(GranclogError):
    """Another process is writing the same run file."""


@dataclass
class RunData:
    """Everything a run file holds, read into memory by :func:`load_run`."""

    path: Path
    config: dict  # nested dict of the resolved config
    config_toml: str  # the resolved config as TOML (round-trips through config.parse_config)
    stage: str
    counters: dict
    positions: np.ndarray  # (N, 2)
    moved_since: np.ndarray  # (N,) bool
    snapshots: np.ndarray  # (frames, N, 2)
    snapshot_steps: np.ndarray  # (frames,)
    observables: dict  # name -> int64 array, measured avalanches only
    burnin: dict  # name -> int64 array
    histograms: dict  # name -> array
    snapshot_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    observable_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    burnin_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    source_toml: str = ""
    engine_state: dict = field(default_factory=dict, repr=False)
    schema_version: int = SCHEMA_VERSION
    model_version: int = MODEL_VERSION

    def config_obj(self):
        """The stored config as a :class:`granclog.config.Config`."""
        from granclog.config import parse_config

        cfg = parse_config(self.config_toml, origin=f"{self.path}:/parameters")
        object.__setattr__(cfg, "source_toml", self.source_toml)
        return cfg

    @property
    def n_measured(self) -> int:
        return int(len(self.observables.get("rho", ())))


@dataclass
class Pending:
    """Records produced since the last checkpoint (kept in memory)."""

    measured: dict = field(default_factory=lambda: {k: [] for k in RECORD_FIELDS})
    measured_steps: list = field(default_factory=list)
    burnin: dict = field(default_factory=lambda: {k: [] for k in RECORD_FIELDS})
    burnin_steps: list = field(default_factory=list)
    snapshots: list = field(default_factory=list)  # (step, time, positions copy)

    def add(self, rec, step: int, *, burnin: bool) -> None:
        target, steps = (self.burnin, self.burnin_steps) if burnin else (self.measured, self.measured_steps)
        for k in RECORD_FIELDS:
            target[k].append(int(getattr(rec, k)))
        steps.append(int(step))

    def add_snapshot(self, step: int, time: float, positions: np.ndarray) -> None:
        self.snapshots.append((int(step), float(time), np.array(positions, dtype=np.float64, copy=True)))

    def __len__(self) -> int:
        return len(self.measured_steps) + len(self.burnin_steps) + len(self.snapshots)


# ------------------------------------------------------------------ locking


class RunLock:
    """Exclusive writer lock on ``OUT.lock``; refuses a second writer at once."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        self._fh = None

    def acquire(self) -> "RunLock":
        fh = open(self.lock_path, "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip()
            fh.close()
            who = f" (pid {holder})" if holder else ""
            raise RunLockedError(
                f"{self.path}: another granclog process{who} is writing this run file "
                f"(lock {self.lock_path} is held); wait for it to finish or stop it first"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            try:
                self._fh.seek(0)
                self._fh.truncate()
                fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            finally:
                self._fh.close()
                self._fh = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


# ------------------------------------------------------------------ writing


def require_model_version(data: RunData, action: str) -> None:
    """Refuse to ``action`` a run file made by another model version."""
    if data.model_version != MODEL_VERSION:
        from granclog.errors import ModelVersionError

        raise ModelVersionError(
            f"{data.path}: made by model version {data.model_version}, this granclog runs model "
            f"version {MODEL_VERSION}; cannot {action} it (start a new run file with -o)"
        )


def describe_versions(versions: dict) -> str:
    """'1 (3 files) and 2 (5 files)' for a {model version: file count} dict."""
    parts = [f"{v} ({n} file{'s' if n != 1 else ''})" for v, n in sorted(versions.items())]
    return ", ".join(parts[:-1]) + " and " + parts[-1] if len(parts) > 1 else parts[0]


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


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


def _series(g, name, dtype):
    return g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(_OBS_CHUNK,))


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


def _create_layout(f, cfg, N: int) -> None:
    import h5py

    f.attrs["file_type"] = "granclog run"
    h = f.create_group("h5md")
    h.attrs["version"] = np.array([1, 1], dtype=np.int32)
    cr = h.create_group("creator")
    cr.attrs["name"] = CREATOR
    cr.attrs["version"] = __version__
    au = h.create_group("author")
    au.attrs["name"] = os.environ.get("USER") or os.environ.get("LOGNAME") or "unknown"

    _write_parameters(f, cfg)

    grains = f.create_group("particles/grains")
    box = grains.create_group("box")
    box.attrs["dimension"] = np.int32(2)
    box.attrs["boundary"] = np.array([b"periodic", b"none"], dtype=h5py.string_dtype("ascii", 8))
    box.create_dataset("edges", data=np.array([cfg.bin.Lx, cfg.bin.Ly], dtype=np.float64))
    pos = grains.create_group("position")
    pos.create_dataset("value", shape=(0, N, 2), maxshape=(None, N, 2), dtype=np.float64, chunks=(1, N, 2))
    _series(pos, "step", np.int64)
    _series(pos, "time", np.float64)

    obs = f.create_group("observables")
    bur = obs.create_group("burnin")
    for name in RECORD_FIELDS:
        for g in (obs, bur):
            sg = g.create_group(name)
            _series(sg, "value", np.int64)
            _series(sg, "step", np.int64)

    gg = f.create_group("granclog")
    gg.attrs["schema_version"] = SCHEMA_VERSION
    gg.attrs["creator_version"] = __version__
    gg.attrs["model_version"] = MODEL_VERSION


def _append(ds, values) -> None:
    values = np.asarray(values)
    if len(values) == 0:
        return
    n = ds.shape[0]
    ds.resize(n + len(values), axis=0)
    ds[n:] = values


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
) -> None:
    """Commit ``pending`` and the current state to ``path`` atomically.

    The caller must hold the :class:`RunLock`.  On success ``pending`` is
    emptied; on any failure ``path`` is left as it was.
    """
    import h5py

    if stage not in STAGES:  # pragma: no cover
        raise ValueError(stage)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    N = int(cfg.grains.N)
    old = h5py.File(path, "r") if path.exists() else None
    try:
        # HDF5 file format version 2 (libver >= 1.8), as H5MD recommends
        with h5py.File(tmp, "w", libver=("v108", "v110")) as f:
            if old is not None:
                # object-level copy (not a byte copy): the new file is compact, so
                # repeated checkpoints never accumulate freed space
                for k, v in old.attrs.items():
                    f.attrs[k] = v
                for name in old:
                    if name != "parameters":
                        old.copy(old[name], f, name=name)
                old.close()
                old = None
                _write_parameters(f, cfg)
            else:
                _create_layout(f, cfg, N)
            pos = f["particles/grains/position"]
            if pending.snapshots:
                steps, times, frames = zip(*pending.snapshots)
                _append(pos["value"], np.stack(frames))
                _append(pos["step"], np.array(steps, np.int64))
                _append(pos["time"], np.array(times, np.float64))
            for group, recs, steps in (
                ("observables", pending.measured, pending.measured_steps),
                ("observables/burnin", pending.burnin, pending.burnin_steps),
            ):
                if not steps:
                    continue
                for name in RECORD_FIELDS:
                    _append(f[f"{group}/{name}/value"], np.array(recs[name], np.int64))
                    _append(f[f"{group}/{name}/step"], np.array(steps, np.int64))
            _write_state(f["granclog"], stage, counters, engine_state, positions, moved_since, histograms)
            f.flush()
        _fsync_path(tmp)
        os.replace(tmp, path)
        _fsync_dir(path)
    except BaseException:
        if old is not None:
            old.close()
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    pending.__init__()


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
    """Raise :class:`FileFormatError` unless ``path`` is a readable granclog run file."""
    load_run(path, arrays=False)


def load_run(path: str | Path, *, arrays: bool = True) -> RunData:
    """Read a run file; any problem is a :class:`FileFormatError` with a clear message."""
    import h5py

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
            return _read(f, path, arrays)
    except FileFormatError:
        raise
    except Exception as exc:
        raise FileFormatError(f"{path}: damaged granclog run file: {type(exc).__name__}: {exc}") from None


def _read(f, path: Path, arrays: bool) -> RunData:
    creator = f.get("h5md/creator")
    name = creator.attrs.get("name") if creator is not None else None
    if isinstance(name, bytes):
        name = name.decode()
    if name != CREATOR or "granclog" not in f:
        who = f" (written by {name!r})" if name else ""
        raise FileFormatError(f"{path}: an HDF5 file that is not a granclog run file{who}")
    schema = int(f["granclog"].attrs.get("schema_version", -1))
    if schema != SCHEMA_VERSION:
        raise FileFormatError(
            f"{path}: granclog schema version {schema}, this granclog reads version {SCHEMA_VERSION}"
        )
    if "granclog/state" not in f:
        raise FileFormatError(f"{path}: incomplete granclog run file: no /granclog/state")
    par = f["parameters"]
    toml_text = par.attrs["toml"]
    source = par.attrs.get("source_toml", toml_text)
    from granclog.config import parse_toml_text

    config = parse_toml_text(toml_text, f"{path}:/parameters")
    st = f["granclog/state"]
    stage = st.attrs["stage"]
    if isinstance(stage, bytes):
        stage = stage.decode()
    if stage not in STAGES:
        raise FileFormatError(f"{path}: unknown stage {stage!r}")
    counters = _read_attrs(st["counters"])

    def series(group):
        vals = {n: f[f"{group}/{n}/value"][()] for n in RECORD_FIELDS}
        steps = f[f"{group}/{RECORD_FIELDS[0]}/step"][()]
        lens = {len(v) for v in vals.values()} | {len(f[f"{group}/{n}/step"]) for n in RECORD_FIELDS}
        if len(lens) != 1:
            raise FileFormatError(f"{path}: damaged run file: /{group} series of unequal lengths")
        return vals, steps

    obs, obs_steps = series("observables")
    bur, bur_steps = series("observables/burnin")
    n_meas = len(obs_steps)
    if "measured" in counters and int(counters["measured"]) != n_meas:
        raise FileFormatError(
            f"{path}: damaged run file: counters say {counters['measured']} measured avalanches, "
            f"/observables holds {n_meas}"
        )
    pos = f["particles/grains/position"]
    if arrays:
        snaps = pos["value"][()]
        engine_state = {k: v[()] for k, v in st["engine"].items()}
        hist = {k: v[()] for k, v in st["histograms"].items()}
    else:
        snaps = np.zeros((pos["value"].shape[0], 0, 2))
        engine_state, hist = {}, {}
    return RunData(
        path=path,
        config=config,
        config_toml=toml_text,
        stage=stage,
        counters=counters,
        positions=st["positions"][()],
        moved_since=st["moved_since"][()],
        snapshots=snaps,
        snapshot_steps=pos["step"][()],
        snapshot_times=pos["time"][()],
        observables=obs,
        observable_steps=obs_steps,
        burnin=bur,
        burnin_steps=bur_steps,
        histograms=hist,
        source_toml=source,
        engine_state=engine_state,
        schema_version=schema,
        model_version=int(f["granclog"].attrs.get("model_version", 1)),
    )
