"""The one Dask set-up of granclog's runners (``sweep`` and ``tradeoff``).

Every worker runs one thread (``NUMBA_NUM_THREADS=1`` and the BLAS pools: the
kernels are serial, and a run per core is the parallelism). :func:`client`
connects to a running scheduler (a cluster) or starts a ``LocalCluster`` of
single-threaded worker processes on this machine, one per available core
(:func:`cores`) unless told otherwise.
"""
from __future__ import annotations

import os
import re
import signal
import sys
import threading

from granclog.errors import ConfigError

#: the environment of every worker: one thread
WORKER_ENV = {
    "NUMBA_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}


def cores() -> int:
    """The cores this process may run on (its CPU affinity; all of them where unknown)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _worker_setup_env(dask_worker=None):
    """One thread per worker (the worker plugin runs this on every worker of a scheduler)."""
    for k, v in WORKER_ENV.items():
        os.environ[k] = v
    if "numba" in sys.modules:  # already imported: its thread pool size is fixed; shrink it
        try:
            import numba

            numba.set_num_threads(1)
        except Exception:  # noqa: BLE001 - granclog's kernels are serial anyway
            pass


def dask_setup(worker=None) -> None:
    """Preload hook of the workers of a LocalCluster of :func:`client` (``preload=["granclog.runner._dask"]``).

    One thread, and SIGINT ignored: a Ctrl-C in a terminal reaches every process
    of the group, and a worker would die with a KeyboardInterrupt traceback; the
    client stops the workers itself.  (Workers of an external scheduler
    are left alone: their signals are their owner's.)
    """
    _worker_setup_env(worker)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _single_thread_plugin():
    from distributed.diagnostics.plugin import WorkerPlugin

    class GranclogSingleThread(WorkerPlugin):
        name = "granclog-single-thread"

        def setup(self, worker):
            _worker_setup_env(worker)

    return GranclogSingleThread()


_ADDRESS = re.compile(r"(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(?P<port>[0-9]+)")


def check_scheduler_address(address: str) -> str:
    """Check the form of a Dask scheduler address (``tcp://host:port``).

    Parameters
    ----------
    address : str
        ``[scheme://]host:port`` with scheme tcp, tls, ws, wss or ucx (default tcp).

    Returns
    -------
    str
        ``address`` itself.

    Raises
    ------
    ConfigError
        Keyed ``--scheduler``, for anything else (before any work is done).
    """
    m = _ADDRESS.fullmatch(address.strip()) if isinstance(address, str) else None
    ok = (m is not None and (m["scheme"] or "tcp") in ("tcp", "tls", "ws", "wss", "ucx")
          and 0 < int(m["port"]) < 65536)
    if not ok:
        raise ConfigError("--scheduler", f"{address!r} is not a Dask scheduler address; expected "
                          "tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)")
    return address.strip()


def client(scheduler: str | None, workers: int | None, n_todo: int, stack, *, what: str = "sweep"):
    """A dask Client: to ``scheduler``, or to a new LocalCluster (closed by ``stack``) of
    ``workers`` processes (default: one per core, at most ``n_todo``)."""
    import logging

    from distributed import Client, LocalCluster

    from granclog.errors import GranclogError

    if scheduler:
        if workers:
            print(f"granclog {what}: --workers is ignored with --scheduler (the scheduler's workers run "
                  f"the {what})", file=sys.stderr)
        try:
            client = stack.enter_context(Client(scheduler, timeout="30s"))
        except ValueError as exc:  # an address dask cannot parse
            raise ConfigError("--scheduler", f"{scheduler!r}: {exc}") from None
        except (OSError, TimeoutError) as exc:
            raise GranclogError(f"--scheduler {scheduler}: no Dask scheduler answered there within "
                                f"30 s ({exc})") from None
        # workers started by hand or by a job queue may lack NUMBA_NUM_THREADS=1; a worker
        # plugin reaches the present workers and every worker that joins later
        client.register_plugin(_single_thread_plugin())
        return client
    W = workers or max(1, min(n_todo, cores()))
    cluster = stack.enter_context(LocalCluster(
        n_workers=W, threads_per_worker=1, processes=True, env=dict(WORKER_ENV),
        host="127.0.0.1", dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
        preload=["granclog.runner._dask"],  # dask_setup: one thread, SIGINT ignored
    ))
    return stack.enter_context(Client(cluster))


def kill_local_workers(client) -> None:
    """SIGKILL the worker processes of a LocalCluster of :func:`client`, before it is closed.

    For an interrupted run list only, after its runs have checkpointed and returned
    (or did not answer in time: their files survive a ``kill -9`` too).  A graceful
    close waits for each worker's interpreter to exit, 1-4 s on a loaded machine;
    after this the close takes milliseconds.  A client of an external scheduler has
    no ``cluster``: its workers are their owner's and are left alone (as is ``None``,
    an interruption before the client was made).
    """
    cluster = getattr(client, "cluster", None)
    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(getattr(nanny, "process", None), "pid", None)
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:  # already gone
                pass
