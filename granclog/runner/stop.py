"""Stopping by a signal: the signals that stop a run or a sweep, their handlers, :class:`Interrupted`.

SIGINT (Ctrl-C), SIGTERM (a job's time limit) and SIGHUP (a closed terminal or
ssh session) stop a run after a checkpoint (:mod:`granclog.runner.experiment`)
and a sweep after its cluster is closed (:mod:`granclog.runner.sweep`); both then
raise :class:`Interrupted`, and the CLI exits with status 128 + the signal
number.  The handlers are installed whatever the inherited disposition: a process
started in the background by a script inherits SIGINT as ignored, and Python then
never raises KeyboardInterrupt.  Signal handlers exist in the main thread only.
"""

from __future__ import annotations

import signal
import threading

from granclog.errors import GranclogError

__all__ = ["Interrupted", "STOP_SIGNAL_NAMES", "STOP_SIGNALS", "install", "restore"]

#: the names of the signals that stop a run or a sweep
STOP_SIGNAL_NAMES = ("SIGINT", "SIGTERM", "SIGHUP")
#: those of them this platform has
STOP_SIGNALS = tuple(getattr(signal, n) for n in STOP_SIGNAL_NAMES if hasattr(signal, n))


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
    """Make ``handler`` the handler of every stop signal (main thread only).

    Returns
    -------
    dict
        The old handler of each signal, for :func:`restore`; empty (nothing
        installed) outside the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in STOP_SIGNALS}


def restore(old: dict) -> None:
    """Put back the handlers :func:`install` returned."""
    for s, h in old.items():
        signal.signal(s, h)
