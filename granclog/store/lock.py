"""The exclusive writer lock of a run file.

A writer holds an exclusive ``fcntl.flock`` on the side file ``OUT.lock`` (it
holds the writer's pid and is left in place when the writer ends).  Because a
lock on a deleted file protects nothing, :class:`RunLock` checks after taking
the flock that the path ``OUT.lock`` still names the locked inode (else it
retries), and :meth:`RunLock.verify` -- called by the runner after every
avalanche or deposition chunk and before every checkpoint -- recreates and
relocks ``OUT.lock`` if it was deleted.  A second writer started after that
finds the lock held and is refused; one that took a new ``OUT.lock`` in the
short window before makes the first writer stop at its next verify, without
writing (:class:`RunLockedError` either way), so at most one process ever goes
on writing.  ``fcntl`` is imported only when a lock is taken: reading run files
works where it does not exist (Windows).
"""

from __future__ import annotations

import os
from pathlib import Path

from granclog.errors import GranclogError


class RunLockedError(GranclogError):
    """Another process is writing the same run file (its ``OUT.lock`` is held)."""


class RunLock:
    """Exclusive writer lock on ``OUT.lock``; refuses a second writer at once.

    See the module docstring for the scheme: the flock is taken on the inode
    that the path ``OUT.lock`` names, and :meth:`verify` keeps it that way.

    Parameters
    ----------
    path : Path
        The run file ``OUT``; the lock file is ``OUT.lock`` beside it.

    Attributes
    ----------
    path : Path
        The run file.
    lock_path : Path
        The lock file.

    Notes
    -----
    Nothing is locked on construction: call :meth:`acquire`, or use the lock
    as a context manager (``with RunLock(out):`` acquires and releases it).
    The lock file holds the writer's pid and is left in place on release.
    """

    _TRIES = 20

    def __init__(self, path: Path):
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        self._fd: int | None = None
        self._ident = None  # (st_dev, st_ino) of the locked file

    def _take(self) -> tuple[int, tuple]:
        """Lock the file the path names now: (fd, identity); _Held(pid text) if held."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            raise GranclogError(f"{self.path}: writing run files needs fcntl.flock "
                                "(Linux, macOS); reading them works everywhere") from None
        for _ in range(self._TRIES):
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
                except OSError:
                    holder = ""
                os.close(fd)
                raise _Held(holder) from None
            except BaseException:
                os.close(fd)
                raise
            st = os.fstat(fd)
            ident = (st.st_dev, st.st_ino)
            if _file_ident(self.lock_path) == ident:
                try:  # the pid is for the refusal message only: a full disk must not stop us
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                except OSError:
                    pass
                return fd, ident
            os.close(fd)  # deleted or replaced between open and flock: lock what is there now
        raise RunLockedError(f"{self.path}: the lock file {self.lock_path} keeps being deleted or "
                             "replaced; is another program removing it?")

    def acquire(self) -> "RunLock":
        """Take the lock, without waiting.

        Returns
        -------
        RunLock
            ``self``.

        Raises
        ------
        RunLockedError
            Another process holds the lock (the message names its pid when
            the lock file says it), or ``OUT.lock`` keeps being deleted or
            replaced.
        GranclogError
            ``fcntl`` is not available (Windows).
        OSError
            The lock file cannot be created.
        """
        try:
            self._fd, self._ident = self._take()
        except _Held as held:
            raise RunLockedError(
                f"{self.path}: another granclog process{held.who} is writing this run file "
                f"(lock {self.lock_path} is held); wait for it to finish or stop it first"
            ) from None
        return self

    def verify(self) -> None:
        """Make sure this writer still holds the lock that ``OUT.lock`` names.

        Cheap (one ``os.stat``) when nothing happened.  If ``OUT.lock`` was
        deleted or replaced, it is recreated and locked again; if another
        process holds the new one, :class:`RunLockedError` is raised and the
        caller must stop writing.

        Raises
        ------
        RunLockedError
            Another process took the lock after ``OUT.lock`` was deleted.
        """
        if self._fd is None:
            raise RuntimeError("RunLock.verify() without acquire()")
        if _file_ident(self.lock_path) == self._ident:
            return
        try:
            fd, ident = self._take()
        except _Held as held:
            raise RunLockedError(
                f"{self.path}: the lock file {self.lock_path} was deleted while this process was "
                f"writing, and another granclog process{held.who} has taken it since; stopping "
                "without writing (the run file holds the last checkpoint)"
            ) from None
        os.close(self._fd)  # the lock on the deleted inode protects nothing
        self._fd, self._ident = fd, ident

    def release(self) -> None:
        """Release the lock; a no-op when it is not held.

        ``OUT.lock`` stays, emptied of the pid when it is still this lock's file.
        """
        if self._fd is not None:
            fd, self._fd = self._fd, None
            try:
                if _file_ident(self.lock_path) == self._ident:
                    os.ftruncate(fd, 0)
            except OSError:
                pass
            finally:
                os.close(fd)  # closing releases the flock

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


class _Held(Exception):
    def __init__(self, holder: str):
        self.who = f" (pid {holder})" if holder else ""


def _file_ident(path: Path):
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return (st.st_dev, st.st_ino)
