"""Running a list of run files on Dask: the machinery behind ``granclog sweep`` and ``tradeoff``.

:func:`run_runs` checks every run's file and skips the finished ones, warms the
numba cache in this process (:func:`warm_numba_cache`), runs the others on a
Dask cluster (:func:`granclog.runner._dask.client`) with
:func:`granclog.runner.sweep_records.run_one`, contains each failure to its
run, and prints the table.  On SIGINT, SIGTERM or SIGHUP (handlers of its own,
:func:`install_stop_handlers`) it sets the sweep's stop (a ``distributed.Event``
every run watches, :func:`granclog.runner.sweep_records.run_one`): each running
run checkpoints at the end of its current avalanche and returns, and no other
begins; then it kills its own local workers and closes the cluster (in well
under a second), prints the table (each run's own wall time)
and raises :class:`granclog.runner.stop.Interrupted`.  Every unfinished run keeps
its last checkpoint.
"""

from __future__ import annotations

import signal
import sys
import time
import uuid

from . import stop
from ._dask import client as _client
from ._dask import kill_local_workers
from .sweep_plan import SweepRun
from .sweep_records import (UNFINISHED, SweepRecord, failed_record, failure_line, interrupted_record,
                            print_summary, run_one, skipped_record)

__all__ = ["run_runs", "warm_numba_cache", "install_stop_handlers"]


def warm_numba_cache(cfg) -> float:
    """Compile (or load) the engine's kernels once in this process.

    Then the on-disk numba cache is complete before workers start, and they
    load it instead of racing to compile.  Runs a tiny engine of the sweep's
    own options: deposit, open the hole, avalanches, state round trip.

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config (its first hole size is used).

    Returns
    -------
    float
        The seconds it took.
    """
    from dataclasses import replace

    from granclog.engine import Engine

    t0 = time.monotonic()
    c = cfg.expand()[0]
    p = c.engine_params()
    p = replace(p, N=min(p.N, 24))
    m = c.measure_spec()
    eng = Engine(p, c.seed, m)
    eng.deposit(p.N)
    eng.contact_angle_counts()
    eng.open_hole()
    eng.avalanche()
    eng.begin_measurement()
    for _ in range(2):
        eng.avalanche()
    eng.histograms()
    eng.surface_profile()
    Engine.from_state(p, c.seed, m, eng.state_dict()).avalanche()
    return time.monotonic() - t0


def run_runs(runs: list[SweepRun], cfg, *, scheduler: str | None = None, workers: int | None = None,
             quiet: bool = False, out=None, what: str = "sweep") -> list[SweepRecord]:
    """Run (or resume, or skip when finished) every run file of ``runs`` on Dask.

    The machinery of :func:`granclog.runner.sweep.run_sweep`, for any list of runs (a sweep's, a
    trade-off study's): each finished file is checked and skipped, the others
    run on the cluster with :func:`run_one`, failures are contained to their
    run, and the summary table is printed.

    Parameters
    ----------
    runs : list of SweepRun
        The runs, each with its own config and file (their names must differ).
    cfg : granclog.config.Config
        A config of the same kernels, to warm the numba cache (its first hole size).
    scheduler, workers, quiet, out
        As in :func:`granclog.runner.sweep.run_sweep` (``scheduler`` already checked).
    what : str
        What runs, for the progress bar, the log lines and the messages.

    Returns
    -------
    list of SweepRecord
        One record per run, in the order of ``runs`` (:func:`run_one`).

    Raises
    ------
    granclog.runner.stop.Interrupted
        On SIGINT, SIGTERM or SIGHUP, as in :func:`granclog.runner.sweep.run_sweep`
        (every running run checkpoints and stops first: :func:`_stop_runs`).
    """
    from contextlib import ExitStack

    from granclog.runner.resume import is_complete

    records: dict[int, SweepRecord] = {}
    todo = []
    for i, r in enumerate(runs):
        if is_complete(r.path, r.cfg):
            records[i] = skipped_record(r)
        else:
            todo.append(i)

    if todo:
        got: dict = {}
        old = install_stop_handlers(got)
        try:
            try:
                _warm(cfg, quiet, what)
                with ExitStack() as logs, ExitStack() as stack:
                    client = None
                    try:
                        client = _client(scheduler, workers, len(todo), stack, what=what)
                        _execute(client, runs, todo, records, quiet, what)
                    except KeyboardInterrupt:
                        _silence_shutdown_logs(logs)  # while `stack` closes the cluster
                        kill_local_workers(client)  # the runs have answered: no graceful close
                        raise
            except KeyboardInterrupt:
                # Ctrl-C, SIGTERM (a job's time limit), SIGHUP (a closed terminal): the cluster is
                # closed; every run file keeps its last checkpoint.  Report, then exit 128 + signal.
                got.setdefault("signum", signal.SIGINT)
                signum = got["signum"]
                for i in todo:
                    if i not in records:
                        records[i] = interrupted_record(runs[i])
                print_summary([records[i] for i in range(len(runs))], out=out)
                n = sum(r.status == "interrupted" for r in records.values())
                raise stop.Interrupted(signum, f"{what} interrupted by {signal.Signals(signum).name}: "
                                       f"{n} unfinished run(s) keep their last checkpoint; run the "
                                       "same command again to resume") from None
        finally:
            stop.restore(old)

    result = [records[i] for i in range(len(runs))]
    print_summary(result, out=out)
    return result


def _warm(cfg, quiet: bool, what: str = "sweep") -> None:
    """warm_numba_cache, saying so when the kernels must be compiled (a cold cache)."""
    from granclog.progress import compile_notice

    if not quiet:
        compile_notice()
    try:
        warm_numba_cache(cfg)
    except Exception as exc:  # noqa: BLE001 - the workers then compile for themselves
        if not quiet:
            print(f"granclog {what}: warming the numba cache failed ({exc}); going on", file=sys.stderr)


def install_stop_handlers(got: dict) -> dict:
    """Make SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt, once (main thread only).

    Installed explicitly: a process started in the background by a script
    inherits SIGINT as ignored, and Python then never raises KeyboardInterrupt.
    The first signal is recorded in ``got["signum"]`` and raises; later ones are
    ignored, so that the shutdown (closing the cluster) is not cut short.
    Returns the old handlers, to restore.
    """
    def handler(signum, frame):
        if "signum" in got:
            return
        got["signum"] = signum
        raise KeyboardInterrupt

    return stop.install(handler)


def _silence_shutdown_logs(stack) -> None:
    """Mute distributed's (and asyncio's, tornado's) loggers until ``stack`` closes (after
    the cluster): an interrupted cluster logs cancelled tasks and closed comms as errors."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        lg = logging.getLogger(name)
        old = lg.level
        lg.setLevel(logging.CRITICAL + 1)
        stack.callback(lg.setLevel, old)


def _execute(client, runs, todo, records, quiet, what: str = "sweep") -> None:
    """Run ``todo`` on ``client``, filling ``records``; on KeyboardInterrupt, stop the runs
    first (:func:`_stop_runs`), then re-raise."""
    from distributed import Event

    tag = uuid.uuid4().hex[:8]
    stop = Event(f"granclog-stop-{tag}", client=client)  # set: every run checkpoints and stops
    futures = {}
    try:
        for i in todo:
            r = runs[i]
            futures[client.submit(run_one, r, stop, key=f"granclog-{r.name}-{tag}", pure=False,
                                  retries=0)] = i
        _collect(futures, runs, records, quiet, what)
    except KeyboardInterrupt:
        _stop_runs(stop, futures, records)
        raise


#: at most this long an interrupted sweep waits for its runs to checkpoint and stop
#: (each stops at the end of its current avalanche); then the cluster is closed anyway
STOP_WAIT_S = 10.0


def _stop_runs(stop, futures, records) -> None:
    """Set the sweep's ``stop`` and collect the records of the runs that answer within
    :data:`STOP_WAIT_S`: each running run checkpoints at the end of its avalanche and
    returns "interrupted" with its wall time; a run not yet begun does not begin."""
    from distributed import wait

    pending = [f for f, i in futures.items() if i not in records]
    try:
        stop.set()
        wait(pending, timeout=STOP_WAIT_S)
    except Exception:  # noqa: BLE001 - a timeout, a lost scheduler: the files tell the rest
        pass
    for f in pending:
        if f.status == "finished":
            records[futures[f]] = f.result()


def _collect(futures, runs, records, quiet, what: str) -> None:
    """Collect the runs' records as they finish: a bar on a terminal, else a log line per
    run; every run that did not finish reported in one line."""
    from distributed import as_completed
    from tqdm import tqdm

    t_submit = time.monotonic()
    n_done = len(runs) - len(futures)
    failed = 0
    # a bar on a terminal; one log line per finished run otherwise (batch jobs, pipes)
    tty = getattr(sys.stderr, "isatty", lambda: False)()
    bar = tqdm(total=len(runs), initial=n_done, desc=what, unit="run", file=sys.stderr,
               disable=quiet or not tty, dynamic_ncols=True, mininterval=0.5)
    try:
        for f in as_completed(futures):
            i = futures[f]
            try:
                rec = f.result()
            except Exception as exc:  # noqa: BLE001 - a dead worker, a lost connection ...
                rec = failed_record(runs[i], exc, time.monotonic() - t_submit)
            records[i] = rec
            n_done += 1
            if rec.status in UNFINISHED:
                failed += 1
                tqdm.write(failure_line(rec, what), file=sys.stderr)  # the one report, even when quiet
            elif not quiet and not tty:
                print(f"granclog {what}: {n_done}/{len(runs)} runs; {runs[i].name} {rec.status} "
                      f"in {rec.wall_s:.1f} s", file=sys.stderr, flush=True)
            bar.set_postfix_str(f"last {runs[i].name} {rec.status}" +
                                (f", {failed} not finished" if failed else ""), refresh=False)
            bar.update(1)
            f.release()
    finally:
        bar.close()
