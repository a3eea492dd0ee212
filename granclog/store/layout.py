"""The H5MD layout of granclog's files (the run file's is described in docs/file-format.md).

Its constants, the header every granclog H5MD file shares (``/h5md``,
``/parameters``, ``/particles/grains/box``), the empty elements of a new run
file, the attribute helpers of reading and writing, and
:func:`write_h5md_file` for the H5MD files that are not run files.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from granclog import MODEL_VERSION, __version__
from granclog.records import EVENTS, SERIES

from .atomic import commit_image, memory_file

SCHEMA_VERSION = 3
#: the oldest schema that is still read (and migrated)
OLDEST_SCHEMA = 1
CREATOR = "granclog"
#: the prefix of the engine's counters among the attrs of /granclog/state/counters
ENGINE_PREFIX = "engine_"
STAGES = ("init", "burnin", "measure", "done")
#: the observables group of the measured avalanches and of the burn-in
MEASURED, BURNIN = "observables", "observables/burnin"
_OBS_CHUNK = 1024
SERIES_BY_NAME = {s.name: s for s in SERIES}


def create_series(g, name, dtype, chunk: int = _OBS_CHUNK):
    return g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(chunk,))


def _fixed(text: str) -> np.ndarray:
    """``text`` as a fixed-length UTF-8 string, as H5MD asks of its string attributes."""
    import h5py

    raw = str(text).encode("utf-8")
    return np.array(raw, dtype=h5py.string_dtype("utf-8", max(len(raw), 1)))


def text_attr(value) -> str:
    """An HDF5 string attribute as str (fixed-length ones read as bytes)."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


def read_attrs(g) -> dict[str, Any]:
    out = {}
    for k, v in g.attrs.items():
        if isinstance(v, np.generic):
            v = v.item()
        elif isinstance(v, bytes):
            v = v.decode()
        out[k] = v
    return out


def default_author() -> str:
    """The author of a new run file when none is given.

    Returns
    -------
    str
        The environment variable ``GRANCLOG_AUTHOR``, else the login name
        (``USER``, ``LOGNAME``, else the password database's name of this
        user, as under cron or a bare ``env -i``), else ``"unknown"``.
    """
    env = os.environ
    return env.get("GRANCLOG_AUTHOR") or env.get("USER") or env.get("LOGNAME") or _user_name() or "unknown"


def _user_name() -> str:
    """This user's name in the password database ("" where there is none, e.g. Windows)."""
    try:
        import pwd

        return pwd.getpwuid(os.getuid()).pw_name
    except (ImportError, KeyError, OSError):
        return ""


def write_parameters(f, cfg) -> None:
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
        _write_table(par.create_group(sec), vals)


def _write_table(g, vals: dict) -> None:
    """The keys of one config table as attributes of ``g``: a sub-table
    (``[scene.obstacle]``) as a subgroup, a list of ``{x, y}`` tables
    (``scene.fixed``) as an ``(n, 2)`` float64 array."""
    for k, v in vals.items():
        if isinstance(v, dict):
            _write_table(g.create_group(k), v)
        elif isinstance(v, list) and (not v or isinstance(v[0], dict)) and k == "fixed":
            g.attrs[k] = np.array([[t["x"], t["y"]] for t in v], dtype=np.float64).reshape(-1, 2)
        else:
            g.attrs[k] = np.asarray(v) if isinstance(v, list) else v


def create_element(g, name: str, dtype, shared=None):
    """The empty H5MD element ``g/name``: ``value`` of ``dtype``, and ``step`` and
    ``time`` of its own, or hard links to those of the element ``shared``."""
    el = g.create_group(name)
    create_series(el, "value", dtype)
    if shared is None:
        create_series(el, "step", np.int64)
        create_series(el, "time", np.float64)
    else:
        el["step"], el["time"] = shared["step"], shared["time"]
    return el


def _create_observables(g) -> None:
    """The empty elements of every required series (sharing the clock of the first)
    and of every event list, in the observables group ``g``."""
    first = None
    for s in SERIES:
        if s.required:
            el = create_element(g, s.name, s.dtype, first)
            first = el if first is None else first
    for e in EVENTS:
        create_element(g, e.name, e.dtype)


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

    write_parameters(f, cfg)

    grains = f.create_group("particles/grains")
    box = grains.create_group("box")
    box.attrs["dimension"] = np.int32(2)
    box.attrs["boundary"] = np.array([b"periodic", b"none"], dtype=h5py.string_dtype("ascii", 8))
    box.create_dataset("edges", data=np.array([cfg.bin.Lx, cfg.bin.Ly], dtype=np.float64))
    return grains


def write_fixed(f, cfg, box) -> None:
    """``/particles/fixed`` of a scene with fixed grains: their box (a hard link
    to that of ``/particles/grains``) and their centres ``position``, a
    time-independent H5MD element ``(F, 2)`` (they never move). Nothing for the
    paper's bin, whose files stay as they were."""
    fixed = cfg.engine_params().fixed_grains()
    if not len(fixed):
        return
    g = f.create_group("particles/fixed")
    g["box"] = box
    g.create_dataset("position", data=fixed)


def create_layout(f, cfg, N: int, *, author: str | None, creator_version: str = __version__) -> None:
    grains = _write_header(f, cfg, "granclog run", author=author, creator_version=creator_version)
    write_fixed(f, cfg, grains["box"])
    pos = grains.create_group("position")
    pos.create_dataset("value", shape=(0, N, 2), maxshape=(None, N, 2), dtype=np.float64, chunks=(1, N, 2))
    create_series(pos, "step", np.int64)
    create_series(pos, "time", np.float64)

    _create_observables(f.create_group(MEASURED))
    _create_observables(f.create_group(BURNIN))

    gg = f.create_group("granclog")
    gg.attrs["schema_version"] = SCHEMA_VERSION
    gg.attrs["creator_version"] = creator_version
    gg.attrs["model_version"] = MODEL_VERSION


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
    f = memory_file(path)
    try:
        _write_header(f, cfg, file_type, author=author, creator_version=__version__)
        fill(f)
        f.flush()
        image = f.id.get_file_image()
    finally:
        f.close()
    commit_image(path, image, "the file", f"{path.name} is unchanged")
