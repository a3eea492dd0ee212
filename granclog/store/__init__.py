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
    /granclog/state/engine/<k>     every array of Engine.state_dict() (the current positions and
                                   moved_since among them)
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

Modules (the public names are all importable from here):

- :mod:`~granclog.store.layout`: the constants and the H5MD header and elements,
  :func:`write_h5md_file` (H5MD files that are not run files);
- :mod:`~granclog.store.rows`: :class:`Pending`, the records and frames buffered
  between checkpoints;
- :mod:`~granclog.store.write`: :func:`write_checkpoint` and the replay state of
  the frames;
- :mod:`~granclog.store.atomic`: atomic and durable writes, the full disk,
  :func:`write_text_atomic`;
- :mod:`~granclog.store.lock`: :class:`RunLock`, the exclusive writer lock;
- :mod:`~granclog.store.outputs`: may a command write here (a replay's outputs,
  a study's folder), so that none replaces a file granclog did not write;
- :mod:`~granclog.store.read`: :func:`load_run`, :func:`read_snapshot`; the
  :class:`RunData` it returns in :mod:`~granclog.store.data`;
- :mod:`~granclog.store.migrate`: the files of an older schema, read in this one;
- :mod:`~granclog.store.check`: :func:`check_file`, :func:`check_state`,
  :func:`bad_grain`;
- :mod:`~granclog.store.versions`: :func:`provenance` and the model version of a
  file.
"""

from .atomic import MIN_HDF5, remove_stale_tmp, write_text_atomic
from .check import bad_grain, check_file, check_state
from .data import RunData, SnapshotStates
from .layout import (
    BURNIN,
    CREATOR,
    MEASURED,
    OLDEST_SCHEMA,
    SCHEMA_VERSION,
    ENGINE_PREFIX,
    STAGES,
    default_author,
    write_h5md_file,
)
from .lock import RunLock, RunLockedError
from .read import load_run, read_snapshot
from .rows import Pending
from .versions import (
    PROVENANCE_PACKAGES,
    describe_versions,
    provenance,
    provenance_changes,
    require_model_version,
)
from .write import write_checkpoint

__all__ = [
    "BURNIN", "CREATOR", "MEASURED", "MIN_HDF5", "OLDEST_SCHEMA", "PROVENANCE_PACKAGES", "SCHEMA_VERSION",
    "ENGINE_PREFIX", "STAGES", "Pending", "RunData", "RunLock", "RunLockedError", "SnapshotStates", "bad_grain",
    "check_file", "check_state", "default_author", "describe_versions", "load_run", "provenance",
    "provenance_changes", "read_snapshot", "remove_stale_tmp", "require_model_version",
    "write_checkpoint", "write_h5md_file", "write_text_atomic",
]
