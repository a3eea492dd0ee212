"""May a command write here?  The checks a command makes before it writes, so that none
replaces a file granclog did not write.

- :func:`file_type`: what a path holds (a granclog run or replay file, another
  file, a folder), as the messages say it;
- :func:`check_replay_outputs`: ``granclog replay -o STEM`` replaces ``STEM.h5``
  only when it is a replay file, and the movie or PNGs beside it only when they
  belong to such a file (a ``STEM.h5`` that is a replay file); a file that is
  not a replay file is refused (:class:`ConfigError` keyed by the file);
- :func:`writing`: the writer lock (:class:`granclog.store.RunLock`) of a file
  held while it is written, so that a replay never writes a file a run is
  writing (nor one another replay is writing);
- :func:`check_study_folder`: ``granclog sweep -o DIR`` and ``granclog tradeoff
  -o DIR`` write into a folder that is new, empty, or one of granclog's studies
  of that kind (it holds the study's description file, or only run folders of
  run files); a folder holding anything else is refused.

What a run file at a run's path may be (a run of the same config, to resume)
is judged when the run starts (:mod:`granclog.runner.resume`).
"""

from __future__ import annotations

import os
import re
from contextlib import contextmanager
from pathlib import Path

from granclog.errors import ConfigError

from .lock import RunLock

__all__ = ["RUN_FILE", "REPLAY_FILE", "file_type", "describe", "check_replay_outputs", "writing",
           "check_study_folder"]

#: the root attribute ``file_type`` of a run file and of a replay file
RUN_FILE, REPLAY_FILE = "granclog run", "granclog replay"

_HDF5 = b"\x89HDF\r\n\x1a\n"

#: the files of a run folder of a study: the run file, its lock and its checkpoint's temporary
_RUN_FOLDER_FILE = re.compile(r"seed=\d+\.h5(?:\.lock|\.tmp)?")


def file_type(path) -> str:
    """What ``path`` holds: ``"folder"``, ``"missing"``, ``"other"`` (not HDF5), ``"hdf5"``
    (HDF5 of no granclog file type), or the root attribute ``file_type`` of a
    granclog file (:data:`RUN_FILE`, :data:`REPLAY_FILE`)."""
    path = Path(path)
    if path.is_dir():
        return "folder"
    if not (path.exists() or path.is_symlink()):
        return "missing"
    try:
        with open(path, "rb") as fh:
            if fh.read(8) != _HDF5:
                return "other"
    except OSError:
        return "other"
    import h5py

    try:
        with h5py.File(path, "r") as f:
            value = f.attrs.get("file_type", "")
    except Exception:  # noqa: BLE001 - truncated or corrupt: not a file of ours to judge
        return "hdf5"
    value = value.decode() if isinstance(value, bytes) else str(value)
    return value if value in (RUN_FILE, REPLAY_FILE) else "hdf5"


def describe(kind: str) -> str:
    """:func:`file_type`'s answer as a phrase: ``"a granclog run file"``, ..."""
    return {"folder": "a folder", "other": "a file that is not HDF5", "hdf5": "an HDF5 file that granclog "
            "did not write", RUN_FILE: "a granclog run file", REPLAY_FILE: "a granclog replay file"}[kind]


def check_replay_outputs(h5, companions=()) -> None:
    """Refuse to write the replay file ``h5`` and its ``companions`` (movie, PNGs) where
    that would replace what is not a replay's.

    ``h5`` may be replaced only when it is a replay file; a companion that
    exists only when ``h5`` is a replay file (the companions of a replay are
    the files beside its replay file), and never a folder.

    Raises
    ------
    ConfigError
        Keyed by the file that would be replaced, one line saying what it is;
        nothing is written.
    """
    h5 = Path(h5)
    kind = file_type(h5)
    if kind not in ("missing", REPLAY_FILE):
        raise ConfigError(str(h5), f"is {describe(kind)}, not a replay file; granclog replay replaces "
                          "only its own replay files: choose another -o")
    for c in map(Path, companions):
        if c.is_dir():
            raise ConfigError(str(c), "is a folder; choose another -o")
        if kind == "missing" and (c.exists() or c.is_symlink()):
            raise ConfigError(str(c), f"exists, and no replay file {h5} beside it says granclog wrote it; "
                              "move it away or choose another -o")


@contextmanager
def writing(path):
    """Hold the writer lock of ``path`` (``path.lock``) while the caller writes it.

    A lock file this call creates is removed again at the end (while still
    held, which :class:`RunLock` tolerates), so a replay leaves no lock file
    beside its outputs; one that was there stays.  Without the folder of
    ``path`` there is nothing to lock (no file, no writer): nothing is
    locked, and nothing created.

    Raises
    ------
    RunLockedError
        Another process is writing ``path``.
    """
    if not Path(path).parent.is_dir():
        yield None
        return
    lock = RunLock(Path(path))
    made = not lock.lock_path.exists()
    lock.acquire()
    try:
        yield lock
    finally:
        if made:
            try:
                os.unlink(lock.lock_path)
            except OSError:
                pass
        lock.release()


def check_study_folder(folder, description: str, run_folder: str, what: str) -> None:
    """Refuse an existing folder that is not empty and not a granclog ``what`` (a sweep, a
    trade-off study) before anything is written into it.

    Accepted: no folder, an empty one, one holding the study's ``description``
    file (the study itself judges it), or one holding only run folders (names
    matching the regular expression ``run_folder``) of run files
    ``seed=<k>.h5`` with their ``.lock`` and ``.tmp`` (the folders that runs
    of ``granclog run -o DIR/R=<R>/seed=<k>.h5`` make).

    Raises
    ------
    ConfigError
        Keyed by the folder, naming the first entry that is none of these.
    """
    folder = Path(folder)
    if not folder.is_dir() or (folder / description).is_file():
        return
    runs = re.compile(run_folder)
    for entry in sorted(folder.iterdir()):
        if entry.is_dir() and not entry.is_symlink() and runs.fullmatch(entry.name):
            stray = next((p for p in sorted(entry.iterdir()) if not _RUN_FOLDER_FILE.fullmatch(p.name)), None)
            if stray is None:
                continue
            entry = stray
        raise ConfigError(str(folder), f"holds {entry.relative_to(folder).as_posix()}, which is no part of a "
                          f"granclog {what} (and no {description}); use a new or empty folder for -o")
