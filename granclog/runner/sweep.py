"""Sweeps: every hole size ``R`` of a config times K seeds, run on dask.distributed.

Entry point: :func:`run_sweep` (used by ``granclog sweep``).

Layout of a sweep folder ``DIR`` (``granclog plot DIR`` reads it)::

    DIR/sweep.toml             the sweep: seeds, the run list and the full config
    DIR/R=<R>/seed=<k>.h5      one run file per (R, seed index k = 0 .. K-1)

``<R>`` is ``repr(float(R))``, the shortest text that reads back as the same
float (``R=1.0``, ``R=1.25``); ``k`` is the seed *index*.  The run's own seed is
:func:`derive_seed` ``(root, k)``: index 0 keeps the config's root seed (so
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
     background by a script inherits SIGINT ignored: close the cluster, print the table,
     raise Interrupted: exit 130 / 143 / 129.  The workers of a LocalCluster ignore SIGINT
     (a Ctrl-C reaches the whole process group): the client stops them.)

A run interrupted anywhere resumes from its last checkpoint the next time (that
is :func:`granclog.runner.experiment.run_experiment`'s job); a finished file is never
rewritten.  A failed run does not stop the others, and the next sweep retries it
(a "bad-file" run once its file is moved away, a "locked" one once the other writer is done).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from granclog.config import RESUME_EXEMPT
from granclog.errors import ConfigError

from ._dask import WORKER_ENV, check_scheduler_address, client as _client

__all__ = [
    "SweepRun", "derive_seed", "format_R", "plan_sweep", "run_sweep", "run_runs", "run_one",
    "SWEEP_FILE", "warm_numba_cache",
    "unfinished_message", "STOP_SIGNALS", "UNFINISHED",
]

SWEEP_FILE = "sweep.toml"

#: keys that may differ between a sweep folder's sweep.toml and a rerun: the list of R
#: values (a sweep may be extended; each run file still checks its own config) and the
#: checkpoint cadence (which does not change results)
#: keys a sweep folder may change between calls: hole.R (a sweep may gain R values) and
#: what a single run may change on resume (config.RESUME_EXEMPT: the checkpoint cadence,
#: the avalanche target, which extends finished runs, and the invariant checks)
_SWEEP_EXEMPT = RESUME_EXEMPT | {"hole.R"}

_STATUS_ORDER = ("failed", "bad-file", "locked", "interrupted", "done", "resumed", "skipped")

#: statuses of a run that did not finish for a reason other than an interruption:
#: "failed" (an error; a dead worker), "bad-file" (what lies at its path is not a run file
#: of this sweep: move it away), "locked" (another process is writing its file)
UNFINISHED = ("failed", "bad-file", "locked")

#: the signals that stop a sweep (checkpointed runs, the table, exit 128 + signal):
#: Ctrl-C, a job's time limit, a closed terminal or ssh session
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


# --------------------------------------------------------------------------- plan


def derive_seed(root: int, k: int) -> int:
    """The seed of seed index ``k`` of a sweep with root seed ``root``.

    ``k = 0`` returns ``root`` itself; ``k >= 1`` a deterministic 63-bit hash of
    ``(root, k)`` (numpy ``SeedSequence``), so every (root, k) has its own stream.

    Parameters
    ----------
    root : int
        The config's seed, in ``[0, 2**63)``.
    k : int
        Seed index, >= 0.

    Returns
    -------
    int
        A seed in ``[0, 2**63)``.

    Raises
    ------
    ConfigError
        Keyed ``seed``, for a root out of range.
    ValueError
        A negative ``k``.
    """
    root, k = int(root), int(k)
    if not 0 <= root < 2**63:
        raise ConfigError("seed", f"must be in [0, 2^63), got {root}")
    if k < 0:
        raise ValueError(f"seed index must be >= 0, got {k}")
    if k == 0:
        return root
    import numpy as np

    words = np.random.SeedSequence([root, k]).generate_state(2, np.uint32)
    return ((int(words[0]) << 32) | int(words[1])) & (2**63 - 1)


def format_R(R: float) -> str:
    """Folder-name form of a hole size: the shortest text that reads back exactly.

    Parameters
    ----------
    R : float
        A hole size.

    Returns
    -------
    str
        ``repr(float(R))``, e.g. ``"1.0"``, ``"1.25"`` (as in ``R=1.25/``).
    """
    return repr(float(R))


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: hole size, seed index and derived seed, config, file.

    Attributes
    ----------
    R : float
        The hole size.
    index : int
        Seed index k (0 .. seeds-1).
    seed : int
        The run's seed, :func:`derive_seed` ``(root, index)``.
    cfg : granclog.config.Config
        The run's config: a single ``hole.R`` and this seed.
    path : Path
        Its run file, ``DIR/R=<R>/seed=<index>.h5``.
    setting : str
        What the run's folder stands for when it is not the hole size (a
        trade-off study's ``"delta=0.1_eps=1e-06"``); empty in a sweep.
    """

    R: float
    index: int
    seed: int
    cfg: Any  # granclog.config.Config with a single R and the derived seed
    path: Path
    setting: str = ""

    @property
    def where(self) -> str:
        """``"R=<R>"``, or the setting when there is one: the run's folder."""
        return self.setting or f"R={format_R(self.R)}"

    @property
    def name(self) -> str:
        """``"R=<R>/seed=<index>"`` (or ``"<setting>/seed=<index>"``), the run's place in its folder."""
        return f"{self.where}/seed={self.index}"

    def params(self) -> dict:
        """``R``, ``index``, ``seed``, ``path`` (as str) and, in a study of settings,
        ``setting``: the start of a run record."""
        out = {"R": self.R, "index": self.index, "seed": self.seed, "path": str(self.path)}
        if self.setting:
            out["setting"] = self.setting
        return out


def plan_sweep(cfg, outdir, seeds: int = 1) -> list[SweepRun]:
    """Every (R, seed index) of the sweep, in order: R as listed, then k = 0 .. seeds-1.

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config (``hole.R`` a value or a list); its seed is the root seed.
    outdir : str or Path
        The sweep folder (nothing is written).
    seeds : int
        Seeds per hole size.

    Returns
    -------
    list of SweepRun
        ``len(cfg.R_values) * seeds`` runs.

    Raises
    ------
    ConfigError
        Keyed ``--seeds`` when ``seeds < 1``; a seed of a run out of range.
    """
    if int(seeds) < 1:
        raise ConfigError("--seeds", f"must be >= 1, got {seeds}")
    outdir = Path(outdir)
    runs = []
    for c in cfg.expand():
        R = float(c.hole.R)
        for k in range(int(seeds)):
            s = derive_seed(cfg.seed, k)
            runs.append(SweepRun(R=R, index=k, seed=s, cfg=c.replace_seed(s),
                                 path=outdir / f"R={format_R(R)}" / f"seed={k}.h5"))
    return runs


# --------------------------------------------------------------------------- sweep.toml


def sweep_toml(cfg, runs: list[SweepRun], seeds: int, outdir: Path) -> str:
    """The text of ``DIR/sweep.toml``: seeds, the runs and the full (list-valued) config.

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config (``hole.R`` may be a list).
    runs : list of SweepRun
        :func:`plan_sweep` ``(cfg, outdir, seeds)``.
    seeds : int
        Seeds per hole size.
    outdir : Path
        The sweep folder; run paths are written relative to it.

    Returns
    -------
    str
        TOML (written by ``tomli-w``): ``seeds``, ``root_seed``, ``runs`` (one
        table per run: ``R``, ``index``, ``seed``, ``path``) and ``[config]``.
    """
    from granclog.config import dump_toml

    data = {
        "seeds": int(seeds),
        "root_seed": int(cfg.seed),
        "runs": [{"R": float(r.R), "index": int(r.index), "seed": int(r.seed),
                  "path": r.path.relative_to(outdir).as_posix()} for r in runs],
        "config": cfg.to_dict(),
    }
    return ("# granclog sweep: one run file per (R, seed index); rerunning the same sweep resumes it\n"
            + dump_toml(data))


def check_sweep_file(cfg, outdir: Path, *, name: str = SWEEP_FILE, exempt=_SWEEP_EXEMPT,
                     what: str = "sweep") -> None:
    """Refuse a sweep folder made by a different sweep (ConfigError naming the key).

    All keys but those of ``exempt`` must match; ``--seeds`` may change
    too (seed k's seed depends only on the root seed and k).  A key the stored
    config lacks (written before the key existed) counts as its default.

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config.
    outdir : Path
        The sweep folder; a folder without its ``name`` file passes.
    name : str
        The folder's description file (``sweep.toml``; a trade-off study's
        ``tradeoff.toml``), holding the full config as ``[config]``.
    exempt : collection of str
        The keys that may differ (default: ``hole.R`` and what a resume may change).
    what : str
        What the folder holds, for the messages.

    Raises
    ------
    ConfigError
        Keyed by the path of the file when it cannot be read, is not
        TOML or holds no ``[config]``; else keyed by the first key whose
        value differs.
    """
    from granclog.config import tomllib
    from granclog.config.schema import KEYS

    p = Path(outdir) / name
    if not p.exists():
        return
    try:
        stored = tomllib.loads(p.read_text())["config"]
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise ConfigError(str(p), f"not a granclog {what} file ({exc}); use a new -o DIR") from None
    flat_stored = {"seed": stored.get("seed")}
    for sec, vals in stored.items():
        if isinstance(vals, dict):
            for k, v in vals.items():
                flat_stored[f"{sec}.{k}"] = v
    mine = cfg.flat()
    for key in list(mine) + [k for k in flat_stored if k not in mine]:
        if key in exempt:
            continue
        a = mine.get(key)
        b = flat_stored.get(key, KEYS[key].default if key in KEYS else None)
        if a != b:
            raise ConfigError(key, f"{a!r} differs from {b!r} in {p}: that folder holds another "
                              f"{what}; rerun with the same config, or use a new -o DIR")


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically and durably (the store's fsync-and-rename)."""
    from granclog.store import write_text_atomic

    write_text_atomic(path, text)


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


def run_one(run: SweepRun) -> dict:
    """Run (or resume) one run of a sweep (executed on a Dask worker).

    Parameters
    ----------
    run : SweepRun
        One entry of :func:`plan_sweep`.

    Returns
    -------
    dict
        The run's record: its parameters (``R``, ``index``, ``seed``,
        ``path``), ``status`` ("done": ran from scratch, "resumed": continued
        a checkpoint, "skipped": already finished, "failed": an error,
        "bad-file": what lies at its path is not a run file of this run,
        "locked": another process is writing its file), ``measured`` /
        ``avalanches``, ``rho_mean`` (NaN without measured avalanches),
        ``wall_s`` (this call), the stage and measured count it started from
        (``from_stage``, ``from_measured``), ``error`` (one line, no class
        name for "bad-file" and "locked"), ``traceback`` (on a failure only),
        and the worker's ``host``, numba thread count (``numba_threads``) and
        compilations (``numba_compiled``).

    Notes
    -----
    Never raises for a run's own failure (it becomes the record); only
    KeyboardInterrupt and SystemExit propagate.
    """
    os.environ.update(WORKER_ENV)  # (the cluster or worker plugin set them already)
    t0 = time.monotonic()
    rec = dict(run.params(), status="failed", measured=0, avalanches=run.cfg.protocol.avalanches,
               rho_mean=float("nan"), wall_s=0.0, from_stage=None, from_measured=0, error="",
               numba_threads=None, numba_compiled=None, host=_host())
    try:
        rec["from_stage"], rec["from_measured"] = _file_progress(run.path)
        from granclog.runner.experiment import run_experiment

        import numba

        rec["numba_threads"] = int(numba.config.NUMBA_NUM_THREADS)
        s = run_experiment(run.cfg, run.path, quiet=True, handle_signals=False)
        rec["numba_compiled"] = numba_compilations()
        rec["measured"], rec["rho_mean"] = int(s["measured"]), float(s["rho_mean"])
        if rec["measured"] == 0:
            rec["rho_mean"] = float("nan")
        if s["status"] == "already-done":
            rec["status"] = "skipped"
        elif s["status"] == "done":
            rec["status"] = "resumed" if rec["from_stage"] is not None else "done"
        else:  # pragma: no cover - run_experiment(until="done") without stop_after ends "done"
            rec["error"] = f"run ended with status {s['status']!r}"
    except BaseException as exc:  # noqa: BLE001 - contain every failure to its run
        from granclog.errors import FileFormatError
        from granclog.store import RunLockedError

        rec["traceback"] = traceback.format_exc()
        if isinstance(exc, RunLockedError):
            rec["status"] = "locked"
            rec["error"] = f"another process{_lock_holder(run.path)} is writing {run.path}"
        elif isinstance(exc, FileFormatError):
            rec["status"] = "bad-file"  # the advice is the sweep's own (_failure_line)
            rec["error"] = str(exc).split("; move it away")[0]
        elif isinstance(exc, ConfigError) and str(run.path) in str(exc) and "differs" in str(exc):
            rec["status"] = "bad-file"  # a run file of another config at this run's path
            rec["error"] = str(exc).split("; resume with the same config")[0]
        else:
            rec["error"] = f"{type(exc).__name__}: {exc}"
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
    rec["wall_s"] = time.monotonic() - t0
    return rec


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


def _skipped_record(run: SweepRun) -> dict:
    from granclog.store import load_run

    d = load_run(run.path, arrays=False)
    A = run.cfg.protocol.avalanches
    rho = int(d.counters.get("measured_outflow", 0)) / A if A else float("nan")
    return dict(run.params(), status="skipped", measured=int(d.n_measured), avalanches=A,
                rho_mean=rho, wall_s=0.0, from_stage="done", from_measured=int(d.n_measured),
                error="", numba_threads=None, numba_compiled=None, host=None)


def _failed_record(run: SweepRun, exc: BaseException, wall_s: float) -> dict:
    return dict(run.params(), status="failed", measured=0, avalanches=run.cfg.protocol.avalanches,
                rho_mean=float("nan"), wall_s=wall_s, from_stage=None, from_measured=0,
                error=f"{type(exc).__name__}: {exc}", numba_threads=None, numba_compiled=None,
                host=None)


# --------------------------------------------------------------------------- numba cache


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


# --------------------------------------------------------------------------- the sweep


def run_sweep(cfg, outdir, *, seeds: int = 1, scheduler: str | None = None,
              workers: int | None = None, quiet: bool = False, out=None) -> list[dict]:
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
    list of dict
        One record per run, in plan order; see :func:`run_one` for the keys.
        :func:`unfinished_message` tells whether some did not finish.

    Raises
    ------
    ConfigError
        Before running anything: ``outdir`` holds a different sweep, a bad
        ``--scheduler`` address, or ``seeds < 1``.
    GranclogError
        No Dask scheduler answered at ``scheduler`` within 30 s.
    DiskFullError
        ``sweep.toml`` could not be written.
    granclog.runner.experiment.Interrupted
        On SIGINT, SIGTERM or SIGHUP (main thread only; handlers are installed
        for the time of the sweep, also when the signal was inherited as
        ignored): the cluster is closed, the table printed, and every
        unfinished run keeps its last checkpoint.
    """
    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler)
    outdir = Path(outdir)
    runs = plan_sweep(cfg, outdir, seeds)
    check_sweep_file(cfg, outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    _write_atomic(outdir / SWEEP_FILE, sweep_toml(cfg, runs, seeds, outdir))
    return run_runs(runs, cfg, scheduler=scheduler, workers=workers, quiet=quiet, out=out)


def run_runs(runs: list[SweepRun], cfg, *, scheduler: str | None = None, workers: int | None = None,
             quiet: bool = False, out=None, what: str = "sweep") -> list[dict]:
    """Run (or resume, or skip when finished) every run file of ``runs`` on Dask.

    The machinery of :func:`run_sweep`, for any list of runs (a sweep's, a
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
        As in :func:`run_sweep` (``scheduler`` already checked).
    what : str
        What runs, for the progress bar, the log lines and the messages.

    Returns
    -------
    list of dict
        One record per run, in the order of ``runs`` (:func:`run_one`).

    Raises
    ------
    granclog.runner.experiment.Interrupted
        On SIGINT, SIGTERM or SIGHUP, as in :func:`run_sweep`.
    """
    from contextlib import ExitStack

    from granclog.runner.experiment import is_complete

    records: dict[int, dict] = {}
    todo = []
    for i, r in enumerate(runs):
        if is_complete(r.path, r.cfg):
            records[i] = _skipped_record(r)
        else:
            todo.append(i)

    if todo:
        got: dict = {}
        old = _install_stop_handlers(got)
        try:
            try:
                _warm(cfg, quiet, what)
                with ExitStack() as logs, ExitStack() as stack:
                    try:
                        client = _client(scheduler, workers, len(todo), stack, what=what)
                        _execute(client, runs, todo, records, quiet, what)
                    except KeyboardInterrupt:
                        _silence_shutdown_logs(logs)  # while `stack` closes the cluster
                        raise
            except KeyboardInterrupt:
                # Ctrl-C, SIGTERM (a job's time limit), SIGHUP (a closed session): the cluster is
                # closed; every run file keeps its last checkpoint.  Report, then exit 128 + signal.
                from granclog.runner.experiment import Interrupted

                got.setdefault("signum", signal.SIGINT)
                signum = got["signum"]
                for i in todo:
                    if i not in records:
                        records[i] = _interrupted_record(runs[i])
                print_summary([records[i] for i in range(len(runs))], out=out)
                n = sum(r["status"] == "interrupted" for r in records.values())
                raise Interrupted(signum, f"{what} interrupted by {signal.Signals(signum).name}: {n} "
                                  "unfinished run(s) keep their last checkpoint; run the same command "
                                  "again to resume") from None
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)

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


def _install_stop_handlers(got: dict) -> dict:
    """Make SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt, once (main thread only).

    Installed explicitly: a process started in the background by a script
    inherits SIGINT as ignored, and Python then never raises KeyboardInterrupt.
    The first signal is recorded in ``got["signum"]`` and raises; later ones are
    ignored, so that the shutdown (closing the cluster) is not cut short.
    Returns the old handlers, to restore.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum, frame):
        if "signum" in got:
            return
        got["signum"] = signum
        raise KeyboardInterrupt

    old = {}
    for name in STOP_SIGNALS:
        sig = getattr(signal, name, None)
        if sig is not None:
            old[sig] = signal.signal(sig, handler)
    return old


def _silence_shutdown_logs(stack) -> None:
    """Mute distributed's (and asyncio's, tornado's) loggers until ``stack`` closes (after
    the cluster): an interrupted cluster logs cancelled tasks and closed comms as errors."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        lg = logging.getLogger(name)
        old = lg.level
        lg.setLevel(logging.CRITICAL + 1)
        stack.callback(lg.setLevel, old)


def _interrupted_record(run: SweepRun) -> dict:
    """The record of a run that was unfinished when the sweep was interrupted (read from its
    file after the workers stopped: it may have finished while the cluster shut down)."""
    from granclog.runner.experiment import is_complete

    if is_complete(run.path, run.cfg):
        return dict(_skipped_record(run), status="done", from_stage=None, from_measured=0)
    stage, measured = _file_progress(run.path)
    return dict(run.params(), status="interrupted", measured=measured,
                avalanches=run.cfg.protocol.avalanches, rho_mean=float("nan"), wall_s=0.0,
                from_stage=stage, from_measured=measured, error="", numba_threads=None,
                numba_compiled=None, host=None)


def _execute(client, runs, todo, records, quiet, what: str = "sweep") -> None:
    from distributed import as_completed
    from tqdm import tqdm

    tag = uuid.uuid4().hex[:8]
    t_submit = time.monotonic()
    futures = {}
    for i in todo:
        r = runs[i]
        f = client.submit(run_one, r, key=f"granclog-{r.name}-{tag}", pure=False, retries=0)
        futures[f] = i
    n_done = len(runs) - len(todo)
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
                rec = _failed_record(runs[i], exc, time.monotonic() - t_submit)
            records[i] = rec
            n_done += 1
            if rec["status"] in UNFINISHED:
                failed += 1
                tqdm.write(_failure_line(rec, what), file=sys.stderr)  # the one report, even when quiet
            elif not quiet and not tty:
                print(f"granclog {what}: {n_done}/{len(runs)} runs; {runs[i].name} {rec['status']} "
                      f"in {rec['wall_s']:.1f} s", file=sys.stderr, flush=True)
            bar.set_postfix_str(f"last {runs[i].name} {rec['status']}" +
                                (f", {failed} not finished" if failed else ""), refresh=False)
            bar.update(1)
            f.release()
    finally:
        bar.close()


def _failure_line(rec: dict, what: str = "sweep") -> str:
    """The one line that reports a run that did not finish (printed as it happens)."""
    where = rec.get("setting") or f"R={format_R(rec['R'])}"
    who = f"granclog {what}: {where} seed {rec['index']}"
    if rec["status"] == "locked":
        return f"{who}: {rec['error']}; run the same command again when that process is done"
    if rec["status"] == "bad-file":
        return f"{who}: {rec['error']}; move {rec['path']} away, then run the same command again"
    return f"{who} (seed {rec['seed']}, {rec['path']}) failed: {rec['error']}"


def unfinished_message(records: list[dict]) -> str | None:
    """What to tell the user about the runs that did not finish, or None if all did.

    Parameters
    ----------
    records : list of dict
        :func:`run_sweep`'s records.

    Returns
    -------
    str or None
        E.g. ``"2 of 4 runs did not finish: 1 bad file (move it away, then run
        the same command again), 1 failed (the same command retries it)"``.
    """
    n = {s: sum(r["status"] == s for r in records) for s in UNFINISHED}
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


def format_summary(records: list[dict]) -> str:
    """The summary table: one line per run, then the totals by status.

    Why a run did not finish is reported once, on stderr, as it happens
    (:func:`_failure_line`), not again here.
    """
    # the first column: the hole size, or the setting of a study of settings
    first = [r.get("setting") or format_R(r["R"]) for r in records]
    title = "setting" if any(r.get("setting") for r in records) else "R"
    w = max([8, len(title)] + [len(f) for f in first])
    head = f"{title:>{w}} {'seed':>4} {'status':>11} {'avalanches':>13} {'<rho>':>8} {'wall s':>8}  file"
    lines = [head]
    for f, r in zip(first, records):
        rho = f"{r['rho_mean']:.4f}" if r["rho_mean"] == r["rho_mean"] else "-"
        lines.append(f"{f:>{w}} {r['index']:>4} {r['status']:>11} "
                     f"{str(r['measured']) + '/' + str(r['avalanches']):>13} {rho:>8} "
                     f"{r['wall_s']:>8.1f}  {r['path']}")
    counts = {s: sum(r["status"] == s for r in records) for s in _STATUS_ORDER}
    lines.append(f"{len(records)} runs: " + ", ".join(f"{n} {s}" for s, n in counts.items() if n))
    return "\n".join(lines)


def print_summary(records: list[dict], out=None) -> None:
    """Print :func:`format_summary` to ``out`` (default stdout)."""
    print(format_summary(records), file=out if out is not None else sys.stdout, flush=True)
