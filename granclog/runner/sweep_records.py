"""A sweep's run records: how each is made, and how they are reported.

One record (a :class:`SweepRecord`) per run: :func:`run_one` makes it on a Dask worker by running
the file (and, when the sweep is interrupted, by checkpointing and stopping it:
its ``stop`` event); the client makes those of a run skipped as finished, a run
whose worker failed and a run whose worker did not answer the stop.  A run that did not finish is reported
once, on stderr, as it happens (:func:`failure_line`); :func:`format_summary` is
the table of all runs and :func:`unfinished_message` the closing line.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

from granclog.errors import ConfigError

from ._dask import WORKER_ENV
from .sweep_plan import SweepRun, format_R

__all__ = ["SweepRecord", "run_one", "numba_compilations", "skipped_record", "failed_record", "interrupted_record",
           "failure_line", "unfinished_message", "format_summary", "print_summary", "UNFINISHED"]

_STATUS_ORDER = ("failed", "bad-file", "locked", "interrupted", "done", "resumed", "skipped")

#: statuses of a run that did not finish for a reason other than an interruption:
#: "failed" (an error; a dead worker), "bad-file" (what lies at its path is not a run file
#: of this sweep: move it away), "locked" (another process is writing its file)
UNFINISHED = ("failed", "bad-file", "locked")


@dataclass(frozen=True)
class SweepRecord:
    """What became of one run of a sweep (or of a trade-off study).

    Attributes
    ----------
    R, index, seed, path, setting
        The run's hole size, seed index, seed, file (as str) and setting
        (:class:`~granclog.runner.sweep_plan.SweepRun`; ``setting`` empty in a sweep).
    status : str
        "done" (ran from scratch), "resumed" (continued a checkpoint),
        "skipped" (already finished), "interrupted" (stopped by the sweep's
        stop), "failed" (an error), "bad-file" (what lies at its path is not a
        run file of this run), "locked" (another process is writing its file).
    measured, avalanches : int
        Avalanches measured, and the config's target.
    rho_mean : float
        Mean outflow (NaN without measured avalanches).
    wall_s : float
        This call's time (NaN where not known).
    from_stage : str or None
        The stage the run started from (None: no file).
    from_measured : int
        The avalanches its file held then.
    error : str
        One line (no class name for "bad-file" and "locked"); empty when none.
    traceback : str
        On a failure only; empty otherwise.
    host : str or None
        The worker's host.
    numba_threads, numba_compiled : int or None
        The worker's numba thread count and kernels it compiled.
    """

    R: float
    index: int
    seed: int
    path: str
    status: str
    avalanches: int
    setting: str = ""
    measured: int = 0
    rho_mean: float = float("nan")
    wall_s: float = 0.0
    from_stage: str | None = None
    from_measured: int = 0
    error: str = ""
    traceback: str = ""
    numba_threads: int | None = None
    numba_compiled: int | None = None
    host: str | None = None

    @property
    def where(self) -> str:
        """``"R=<R>"``, or the setting when there is one: the run's folder."""
        return self.setting or f"R={format_R(self.R)}"


def _record(run: SweepRun, status: str, **fields) -> SweepRecord:
    """A record of ``run``: ``fields`` over the values of a run that measured nothing, took
    no time and ran on no known worker."""
    return SweepRecord(R=run.R, index=run.index, seed=run.seed, path=str(run.path), setting=run.setting,
                       status=status, avalanches=run.cfg.protocol.avalanches, **fields)


# --------------------------------------------------------------------------- worker side


def _file_progress(path: Path) -> tuple[str | None, int]:
    """(stage, measured avalanches) of an existing run file; (None, 0) if there is none."""
    from granclog.store import load_run

    if not path.exists():
        return None, 0
    try:
        d = load_run(path, arrays=False)
        return d.stage, int(d.counters.get("measured", 0))
    except Exception:  # noqa: BLE001 - run_experiment reports a bad file properly
        return "unreadable", 0


def run_one(run: SweepRun, stop=None) -> SweepRecord:
    """Run (or resume) one run of a sweep (executed on a Dask worker).

    Parameters
    ----------
    run : SweepRun
        One entry of :func:`plan_sweep`.
    stop : distributed.Event or threading.Event, optional
        The sweep's stop: once it is set, the run checkpoints at the end of its
        current avalanche (or deposit chunk) and returns, "interrupted"; a run
        that finds it set does not begin.

    Returns
    -------
    SweepRecord
        The run's record, with the worker's ``host``, numba thread count and
        compilations, and ``wall_s`` the time of this call.

    Notes
    -----
    Never raises for a run's own failure (it becomes the record); only
    KeyboardInterrupt and SystemExit propagate.
    """
    os.environ.update(WORKER_ENV)  # (the cluster or worker plugin set them already)
    t0 = time.monotonic()
    f = dict(status="failed", host=_host())
    try:
        if stop is not None and stop.is_set():  # the sweep was stopped before this run began
            return replace(interrupted_record(run), host=f["host"], wall_s=time.monotonic() - t0)
        f["from_stage"], f["from_measured"] = _file_progress(run.path)
        from granclog.runner.experiment import Runner

        import numba

        f["numba_threads"] = int(numba.config.NUMBA_NUM_THREADS)
        runner = Runner(run.cfg, Path(run.path), quiet=True)  # run_experiment, with a stop
        with _stopped_by(stop, runner):
            s = runner.run(until="done", handle_signals=False)
        f["numba_compiled"] = numba_compilations()
        f["measured"] = s.measured
        f["rho_mean"] = float(s.rho_mean) if s.measured else float("nan")
        if s.status == "already-done":
            f["status"] = "skipped"
        elif s.status == "done":
            f["status"] = "resumed" if f["from_stage"] is not None else "done"
        else:  # pragma: no cover - run_experiment(until="done") without stop_after ends "done"
            f["error"] = f"run ended with status {s.status!r}"
    except BaseException as exc:  # noqa: BLE001 - contain every failure to its run
        f.update(_ended_by(run, exc))
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
    return _record(run, **f, wall_s=time.monotonic() - t0)


def _ended_by(run: SweepRun, exc: BaseException) -> dict:
    """The fields of the record of a run that ``exc`` ended: stopped by the sweep (after a
    checkpoint), another process writing its file, a file not its own, or a failure."""
    from granclog.errors import FileFormatError
    from granclog.store import RunLockedError

    from .stop import Interrupted

    if isinstance(exc, Interrupted):
        return dict(status="interrupted", measured=_file_progress(run.path)[1])
    tb = traceback.format_exc()
    if isinstance(exc, RunLockedError):
        return dict(status="locked", traceback=tb,
                    error=f"another process{_lock_holder(run.path)} is writing {run.path}")
    if isinstance(exc, FileFormatError):  # the advice is the sweep's own (failure_line)
        return dict(status="bad-file", traceback=tb, error=str(exc).split("; move it away")[0])
    if isinstance(exc, ConfigError) and str(run.path) in str(exc) and "differs" in str(exc):
        # a run file of another config at this run's path
        return dict(status="bad-file", traceback=tb, error=str(exc).split("; resume with the same config")[0])
    return dict(status="failed", traceback=tb, error=f"{type(exc).__name__}: {exc}")


#: seconds between two looks of a run's watcher at the sweep's stop (a look waits on the
#: scheduler, which answers at once when the stop is set)
STOP_POLL_S = 0.2


@contextmanager
def _stopped_by(stop, runner):
    """While the block runs, a thread watches ``stop``; once it is set, ``runner`` stops as
    a signal stops a run of the main thread (``runner.policy.request_stop``): at the end
    of its current avalanche (or deposit chunk) it checkpoints and raises Interrupted.
    (Signal handlers exist in the main thread only; a worker runs its task in another.)"""
    if stop is None:
        yield
        return
    done = threading.Event()

    def watch():
        try:
            while not done.is_set():
                if stop.wait(STOP_POLL_S):
                    runner.policy.request_stop(signal.SIGINT)
                    return
        except Exception:  # noqa: BLE001 - the scheduler is gone: the cluster is closing
            return

    threading.Thread(target=watch, name="granclog-stop", daemon=True).start()
    try:
        yield
    finally:
        done.set()


def _lock_holder(path: Path) -> str:
    """' (pid N)' of the process holding a run file's lock, as its lock file says, or ''."""
    try:
        pid = Path(path).with_name(Path(path).name + ".lock").read_text().strip()
    except OSError:
        return ""
    return f" (pid {pid})" if pid.isdigit() else ""


def numba_compilations() -> int:
    """Kernels of granclog this process compiled instead of loading from the cache."""
    n = 0
    for name, mod in list(sys.modules.items()):
        if not name.startswith("granclog.") or mod is None:
            continue
        for obj in vars(mod).values():
            stats = getattr(obj, "stats", None)
            misses = getattr(stats, "cache_misses", None)
            if misses is not None and hasattr(obj, "py_func"):
                n += sum(misses.values())
    return n


def _host() -> str:
    import socket

    return socket.gethostname()


# --------------------------------------------------------------------------- client side


def skipped_record(run: SweepRun) -> SweepRecord:
    """The record of a run found finished (its file checked by the caller)."""
    from granclog.store import load_run

    d = load_run(run.path, arrays=False)
    A = run.cfg.protocol.avalanches
    rho = int(d.counters.get("measured_outflow", 0)) / A if A else float("nan")
    return _record(run, "skipped", measured=int(d.n_measured), rho_mean=rho, from_stage="done",
                   from_measured=int(d.n_measured))


def failed_record(run: SweepRun, exc: BaseException, wall_s: float) -> SweepRecord:
    """The record of a run whose worker raised ``exc`` (a dead worker, a lost connection)."""
    return _record(run, "failed", wall_s=wall_s, error=f"{type(exc).__name__}: {exc}")


def interrupted_record(run: SweepRun) -> SweepRecord:
    """The record of a run unfinished when the sweep was interrupted whose worker did not
    answer the stop, read from its file (it may have finished meanwhile); its wall time is
    not known (NaN)."""
    from granclog.runner.resume import is_complete

    if is_complete(run.path, run.cfg):
        return replace(skipped_record(run), status="done", from_stage=None, from_measured=0,
                       wall_s=float("nan"))
    stage, measured = _file_progress(run.path)
    return _record(run, "interrupted", measured=measured, from_stage=stage, from_measured=measured,
                   wall_s=float("nan"))


# --------------------------------------------------------------------------- reports


def failure_line(rec: SweepRecord, what: str = "sweep") -> str:
    """The one line that reports a run that did not finish (printed as it happens)."""
    who = f"granclog {what}: {rec.where} seed {rec.index}"
    if rec.status == "locked":
        return f"{who}: {rec.error}; run the same command again when that process is done"
    if rec.status == "bad-file":
        return f"{who}: {rec.error}; move {rec.path} away, then run the same command again"
    return f"{who} (seed {rec.seed}, {rec.path}) failed: {rec.error}"


def unfinished_message(records: list[SweepRecord]) -> str | None:
    """What to tell the user about the runs that did not finish, or None if all did.

    Parameters
    ----------
    records : list of SweepRecord
        :func:`run_sweep`'s records.

    Returns
    -------
    str or None
        E.g. ``"2 of 4 runs did not finish: 1 bad file (move it away, then run
        the same command again), 1 failed (the same command retries it)"``.
    """
    n = {s: sum(r.status == s for r in records) for s in UNFINISHED}
    total = sum(n.values())
    if not total:
        return None
    parts = []
    if n["bad-file"]:
        parts.append(f"{n['bad-file']} with a file at its path that is not a run file of this sweep "
                     "(move it away, then run the same command again)")
    if n["locked"]:
        parts.append(f"{n['locked']} being written by another process (run the same command again "
                     "when it is done)")
    if n["failed"]:
        parts.append(f"{n['failed']} failed (the same command retries {'it' if n['failed'] == 1 else 'them'})")
    return f"{total} of {len(records)} runs did not finish: " + "; ".join(parts)


def format_summary(records: list[SweepRecord]) -> str:
    """The summary table: one line per run, then the totals by status.

    ``wall s`` is a run's time in this sweep ("-" where not known: a run whose
    worker did not answer the stop).  Why a run did not finish is reported once, on stderr, as it happens
    (:func:`failure_line`), not again here.
    """
    # the first column: the hole size, or the setting of a study of settings
    first = [r.setting or format_R(r.R) for r in records]
    title = "setting" if any(r.setting for r in records) else "R"
    w = max([8, len(title)] + [len(f) for f in first])
    head = f"{title:>{w}} {'seed':>4} {'status':>11} {'avalanches':>13} {'<rho>':>8} {'wall s':>8}  file"
    lines = [head]
    for f, r in zip(first, records):
        rho = f"{r.rho_mean:.4f}" if r.rho_mean == r.rho_mean else "-"
        wall = f"{r.wall_s:.1f}" if r.wall_s == r.wall_s else "-"
        lines.append(f"{f:>{w}} {r.index:>4} {r.status:>11} "
                     f"{str(r.measured) + '/' + str(r.avalanches):>13} {rho:>8} "
                     f"{wall:>8}  {r.path}")
    counts = {s: sum(r.status == s for r in records) for s in _STATUS_ORDER}
    lines.append(f"{len(records)} runs: " + ", ".join(f"{n} {s}" for s, n in counts.items() if n))
    return "\n".join(lines)


def print_summary(records: list[SweepRecord], out=None) -> None:
    """Print :func:`format_summary` to ``out`` (default stdout)."""
    print(format_summary(records), file=out if out is not None else sys.stdout, flush=True)
