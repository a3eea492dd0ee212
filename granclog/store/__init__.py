"""Run files: HDF5 in the H5MD 1.1 layout (schema :data:`SCHEMA_VERSION`), atomic checkpoints,
an exclusive writer lock; and the replay files of :mod:`granclog.store.replay`.

The run file's layout (its elements, the step clock they share, the record
schema and the older schemas still read) is described in docs/file-format.md.

Modules (their main names are importable from here; :mod:`~granclog.store.replay`'s
from it):

- :mod:`~granclog.store.layout`: the constants, the H5MD header and elements,
  :func:`write_h5md_file` (H5MD files that are not run files);
- :mod:`~granclog.store.rows`: :class:`Pending`, what is buffered between checkpoints;
- :mod:`~granclog.store.write`: :func:`write_checkpoint`;
- :mod:`~granclog.store.atomic`: atomic and durable writes, the full disk;
- :mod:`~granclog.store.lock`: :class:`RunLock`, the exclusive writer lock;
- :mod:`~granclog.store.outputs`: may a command write here;
- :mod:`~granclog.store.read`: :func:`load_run`, :func:`read_snapshot`, and
  :mod:`~granclog.store.data` the :class:`RunData` they return;
- :mod:`~granclog.store.migrate`: the files of an older schema, read in this one;
- :mod:`~granclog.store.check`: :func:`check_file`, :func:`check_state`, :func:`bad_grain`;
- :mod:`~granclog.store.versions`: :func:`provenance` and the model version of a file;
- :mod:`~granclog.store.replay`: the replay file, written and read.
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
