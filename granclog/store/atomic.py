"""Whole files written atomically and durably, and a full disk said in one line.

Atomicity: a file is never modified in place.  A checkpoint builds the new
run file in memory (:func:`memory_file`: HDF5's ``core`` driver without a
backing store): an object-level copy of the committed file, the records
buffered since the last checkpoint and the new state.  It then writes that
image to ``OUT.tmp`` with plain ``os.write``, fsyncs it and ``os.replace``-s it
onto ``OUT`` (then fsyncs the directory); :func:`write_text_atomic` does the
same for text files.  A ``kill -9`` at any instant leaves either the old or the
new complete file.  A left-over ``OUT.tmp`` is garbage and is overwritten by
the next writer.  The in-memory image costs up to twice the file's size in
memory during a checkpoint.

Full disk: HDF5 never writes to disk (a write error inside HDF5 leaves the
library in a state that can crash the process), so a full disk or quota is an
ordinary ``OSError`` (ENOSPC, EDQUOT) of ``os.write``/``os.fsync``: the ``.tmp``
is removed and :class:`granclog.errors.DiskFullError` names the file and the
space needed (the image size plus a small margin), ``OUT`` is untouched.
Before writing, the free space (``shutil.disk_usage``) is compared with that,
and a checkpoint that cannot fit is refused at once.
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

from granclog.errors import DiskFullError, GranclogError

_WRITE_CHUNK = 1 << 24  # bytes per os.write of a file image
_DISK_FULL = frozenset(e for e in (errno.ENOSPC, getattr(errno, "EDQUOT", None)) if e is not None)
#: the oldest HDF5 whose in-memory file images of this format reopen: HDF5 1.14.6 and
#: older write images that fail to reopen ("incorrect metadata checksum"), fixed in 2.0
MIN_HDF5 = (2, 0, 0)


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


def unlink_quietly(path: Path) -> None:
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
        unlink_quietly(tmp)
        if isinstance(exc, OSError) and exc.errno in _DISK_FULL:
            raise _disk_full(path, _space_needed(memoryview(data).nbytes), what, keeps) from None
        raise
    fsync_dir(path)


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


def fsync_dir(path: Path) -> None:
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


def _tmp_path(path: Path) -> Path:
    """``OUT.tmp``: where the new image of the file ``OUT`` is written before the rename."""
    return path.with_name(path.name + ".tmp")


def commit_image(path: Path, image: bytes, what: str, keeps_old: str) -> None:
    """Write the file image to ``path`` atomically (through ``path.tmp``), refusing at once
    when the free space is short (:class:`DiskFullError`; ``keeps_old`` says what stays
    when ``path`` exists)."""
    tmp = _tmp_path(path)
    keeps = keeps_old if path.exists() else "nothing was written"
    unlink_quietly(tmp)  # a left-over .tmp is garbage; its space counts as free
    free, need = _free_bytes(path.parent if str(path.parent) else Path(".")), _space_needed(len(image))
    if free is not None and free < need:
        raise _disk_full(path, need, what, keeps)
    _write_bytes_atomic(path, image, tmp, what=what, keeps=keeps)


def remove_stale_tmp(path: Path) -> None:
    """Delete a left-over ``OUT.tmp`` (call only while holding the lock)."""
    tmp = _tmp_path(Path(path))
    try:
        tmp.unlink()
    except FileNotFoundError:
        pass


def memory_file(path: Path):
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
