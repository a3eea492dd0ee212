"""Sweeps: every hole size ``R`` of a config times K seeds, run on dask.distributed.

Entry point: :func:`run_sweep` (used by ``granclog sweep``).

Layout of a sweep folder ``DIR`` (``granclog plot DIR`` reads it)::

    DIR/sweep.toml             the sweep: seeds, the run list and the full config
    DIR/R=<R>/seed=<k>.h5      one run file per (R, seed index k = 0 .. K-1)

``<R>`` is ``repr(float(R))``, the shortest text that reads back as the same
float (``R=1.0``, ``R=1.25``); ``k`` is the seed *index*.  The run's own seed is
:func:`granclog.runner.sweep_plan.derive_seed` ``(root, k)``: index 0 keeps the config's root seed (so
``seed=0.h5`` is exactly the file ``granclog run CONFIG --set hole.R=<R>``
writes), and index k >= 1 gets a 63-bit hash of (root, k) from numpy's
``SeedSequence``.

Order of :func:`run_sweep` (pseudocode)::

    runs = plan_sweep(cfg, DIR, K)                   # (R, k) -> config with derived seed, path
    check DIR/sweep.toml against cfg (ConfigError naming the first differing key); write it
    todo = [run for run in runs if not is_complete(run.path, run.cfg)]   # files are checked
    if todo:
        warm the numba cache in this process (a tiny engine of the same kernels)
        client = Client(scheduler) + a worker plugin setting NUMBA_NUM_THREADS=1 etc.
                 or Client(LocalCluster(W workers, 1 thread each, env NUMBA_NUM_THREADS=1 ...))
        submit run_one(run) for each run in todo     # worker: run_experiment(cfg, path)
        for each future as_completed: update the progress bar, collect its record
            (an exception, a dead worker: a "failed" record with its parameters; a file at
             its path that is not its run file: "bad-file"; another writer: "locked"),
            and report each run that did not finish in one line on stderr
    print the summary table; return every record (the CLI exits 1 if one did not finish)
    (SIGINT / SIGTERM / SIGHUP, with handlers of its own, since a sweep started in the
     background by a script inherits SIGINT ignored: set the sweep's stop, a Dask Event
     every run_one watches, so that each running run checkpoints at the end of its
     avalanche and returns "interrupted" with its wall time, and no other begins; wait
     for them (at most STOP_WAIT_S), close the cluster, print the table, raise
     Interrupted: exit 130 / 143 / 129.  The workers of a LocalCluster ignore SIGINT
     (a Ctrl-C reaches the whole process group): the client stops them.)

A run interrupted anywhere resumes from its last checkpoint the next time (that
is :func:`granclog.runner.experiment.run_experiment`'s job); a finished file is never
rewritten.  A failed run does not stop the others, and the next sweep retries it
(a "bad-file" run once its file is moved away, a "locked" one once the other writer is done).

Where each part lives: the plan, the seeds and ``sweep.toml`` in
:mod:`granclog.runner.sweep_plan`; running the files on Dask (shared with
``granclog tradeoff``) in :mod:`granclog.runner.sweep_exec`; the run records, the
failure lines and the table in :mod:`granclog.runner.sweep_records`; each name is
imported from its own module.
"""

from __future__ import annotations

from pathlib import Path

from ._dask import check_scheduler_address
from .sweep_exec import run_runs
from .sweep_plan import SWEEP_FILE, check_sweep_file, plan_sweep, sweep_toml

__all__ = ["run_sweep"]


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically and durably (the store's fsync-and-rename)."""
    from granclog.store import write_text_atomic

    write_text_atomic(path, text)


def run_sweep(cfg, outdir, *, seeds: int = 1, scheduler: str | None = None,
              workers: int | None = None, quiet: bool = False, out=None) -> list:
    """Run every (R, seed) of ``cfg`` into ``outdir``; return one record per run.

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config; every value of ``hole.R`` is one hole size.
    outdir : str or Path
        The sweep folder (created); ``DIR/sweep.toml`` and ``DIR/R=<R>/seed=<k>.h5``.
    seeds : int
        Seeds per hole size (seed index k = 0 .. seeds-1, :func:`derive_seed`).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``).  Without it
        a ``LocalCluster`` of ``workers`` single-threaded worker processes
        (default: one per core, at most one per run) is started and closed
        (from a script, call this under ``if __name__ == "__main__":``, since
        the workers are spawned processes).
    workers : int, optional
        Workers of the LocalCluster.
    quiet : bool
        No progress bar or log lines (failures are still reported on stderr).
    out : file, optional
        Where the summary table goes (default stdout), in every case.

    Returns
    -------
    list of SweepRecord
        One record per run, in plan order
        (:class:`granclog.runner.sweep_records.SweepRecord`);
        :func:`granclog.runner.sweep_records.unfinished_message` tells whether
        some did not finish.

    Raises
    ------
    ConfigError
        Before running anything: ``outdir`` holds a different sweep, a bad
        ``--scheduler`` address, or ``seeds < 1``.
    GranclogError
        No Dask scheduler answered at ``scheduler`` within 30 s.
    DiskFullError
        ``sweep.toml`` could not be written.
    granclog.runner.stop.Interrupted
        On SIGINT, SIGTERM or SIGHUP (main thread only; handlers are installed
        for the time of the sweep, also when the signal was inherited as
        ignored): every running run checkpoints and stops, the cluster is
        closed, the table printed, and every unfinished run keeps its last
        checkpoint.
    """
    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler)
    outdir = Path(outdir)
    runs = plan_sweep(cfg, outdir, seeds)
    check_sweep_file(cfg, outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    _write_atomic(outdir / SWEEP_FILE, sweep_toml(cfg, runs, seeds, outdir))
    return run_runs(runs, cfg, scheduler=scheduler, workers=workers, quiet=quiet, out=out)
