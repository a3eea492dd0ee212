"""Stopping by a signal: the signals that stop a run or a sweep, their handlers, :class:`Interrupted`.

SIGINT (Ctrl-C), SIGTERM (a job's time limit) and SIGHUP (a closed terminal or
ssh login) stop a run after a checkpoint (:mod:`granclog.runner.experiment`)
and a sweep after its cluster is closed (:mod:`granclog.runner.sweep`); both then
raise :class:`Interrupted`, and the CLI exits with status 128 + the signal
number.  SIGINT's handler is installed whatever the inherited disposition: a process
started in the background by a script inherits SIGINT as ignored without anyone
asking for it, and Python then never raises KeyboardInterrupt.  SIGHUP and SIGTERM
inherited as ignored stay ignored: only a user asks for that (``nohup granclog run
... &``, ``trap '' TERM``), and a run under ``nohup`` must outlive the terminal.
Signal handlers exist in the main thread only.

Before a run or a sweep installs its own handlers, the command line has early ones
(:func:`hold`, :func:`early`, :func:`raise_held`), for SIGINT too whatever its
inherited disposition: ``python -m granclog`` installs them first of all, before
click, numba, h5py or matplotlib is imported, so that no stop signal is lost (or
turned into a traceback) while they load.  A signal that comes before the CLI's
error boundary is entered is held until it is; there (and later) it raises
KeyboardInterrupt, which the CLI reports as ``interrupted by SIG...`` with status
128 + the number of the first signal.  Until a run's own handlers are in place it
has written nothing, so nothing on disk is harmed.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from granclog.errors import GranclogError

__all__ = ["Interrupted", "STOP_SIGNAL_NAMES", "STOP_SIGNUMS", "install", "restore", "hold", "early",
           "raise_held", "early_signum"]

#: the names of the signals that stop a run or a sweep
STOP_SIGNAL_NAMES = ("SIGINT", "SIGTERM", "SIGHUP")
#: the numbers of those of them this platform has
STOP_SIGNUMS = tuple(getattr(signal, n) for n in STOP_SIGNAL_NAMES if hasattr(signal, n))


class Interrupted(GranclogError):
    """The run was stopped by a signal after writing a checkpoint.

    Parameters
    ----------
    signum : int
        The signal that stopped it (SIGINT, SIGTERM or SIGHUP).
    message : str
        What happened and how to resume.

    Attributes
    ----------
    signum : int
        As given; the CLI exits with status ``128 + signum``.
    """

    def __init__(self, signum: int, message: str):
        self.signum = signum
        super().__init__(message)


def install(handler) -> dict:
    """Make ``handler`` the handler of every stop signal (main thread only), but for SIGHUP
    and SIGTERM that are ignored (``nohup``: the module docstring).

    Returns
    -------
    dict
        The old handler of each signal installed, for :func:`restore`; empty
        (nothing installed) outside the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in STOP_SIGNUMS
            if s == signal.SIGINT or signal.getsignal(s) is not signal.SIG_IGN}


def restore(old: dict) -> None:
    """Put back the handlers :func:`install` returned."""
    for s, h in old.items():
        signal.signal(s, h)


#: the early handlers' state: the first stop signal ("signum") and whether they raise ("armed")
_EARLY: dict = {}


def _early_handler(signum, frame):
    _EARLY.setdefault("signum", signum)
    if _EARLY.get("armed"):
        raise KeyboardInterrupt


def hold() -> dict:
    """Install the early handlers, holding a stop signal until :func:`early` (first thing of
    ``python -m granclog``).  Returns the old handlers, for :func:`restore`."""
    return install(_early_handler)


@contextmanager
def early():
    """The early handlers for the time of the block (the CLI's error boundary): a stop signal
    raises KeyboardInterrupt (:func:`raise_held` for one held by :func:`hold`).  Restored,
    and forgotten, afterwards."""
    old = install(_early_handler)
    _EARLY["armed"] = True
    try:
        yield
    finally:
        _EARLY.clear()
        restore(old)


def raise_held() -> None:
    """Raise KeyboardInterrupt if a stop signal came before :func:`early` (held by :func:`hold`)."""
    if "signum" in _EARLY:
        raise KeyboardInterrupt


def early_signum() -> int:
    """The first stop signal the early handlers got (SIGINT if none: a KeyboardInterrupt of
    another origin, such as a second SIGINT during a run)."""
    return _EARLY.get("signum", signal.SIGINT)
