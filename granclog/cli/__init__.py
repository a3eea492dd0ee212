"""The ``granclog`` command line: thin commands over the library, one error boundary.

Exit status: 0 success; 2 bad config, bad arguments or a bad/foreign run file
(one line ``Error: <key>: <problem>``, no traceback, nothing written);
128 + signal (130 SIGINT, 143 SIGTERM, 129 SIGHUP) when interrupted: after a
checkpoint, or before a run began (the handlers come before the slow imports,
:mod:`granclog.runner.stop`); 1 for anything else (a sweep with runs that did
not finish, another process writing the file).  ``--debug`` (anywhere on the command line)
shows tracebacks.  Warnings (a hole no grain can pass) are one line on stderr.

Heavy modules (numba, h5py, matplotlib, dask) are imported inside the commands,
so ``granclog --help`` answers at once.

The click group and what every command shares are in :mod:`granclog.cli.common`;
the commands, by concern, in :mod:`granclog.cli.runs` (``run``, ``init``,
``burnin``, ``config``, ``configs``), :mod:`granclog.cli.report` (``info``),
:mod:`granclog.cli.studies` (``sweep``, ``tradeoff``) and
:mod:`granclog.cli.figures` (``plot``, ``replay``); this module registers them
and holds the one error boundary, :func:`run_cli`.
"""

from __future__ import annotations

import sys

import click

from .common import State, cli
from .export import export_cmd  # noqa: F401 - registers `granclog export`
from .figures import PLOT_FIGURES, plot, replay
from .plan import plan_cmd  # noqa: F401 - registers `granclog plan`
from .report import info, info_record
from .runs import DEFAULT_OUT, burnin, config_cmd, configs_cmd, init, run
from .studies import sweep, tradeoff

__all__ = ["cli", "run_cli", "main", "info_record", "DEFAULT_OUT", "PLOT_FIGURES", "run", "init",
           "burnin", "info", "config_cmd", "configs_cmd", "plot", "sweep", "tradeoff", "replay"]


# ------------------------------------------------------------------ error boundary


def _error(msg: str) -> None:
    click.echo(f"Error: {msg}", err=True)


def run_cli(argv=None) -> int:
    """Run the CLI and return its exit status (the one error boundary).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 success; 2 a bad config, argument or run file (``ConfigError``,
        ``FileFormatError``, a usage error: one line ``Error: <key>:
        <problem>`` on stderr, no traceback unless ``--debug``); 128 + signal
        number when interrupted (130 SIGINT, 143 SIGTERM, 129 SIGHUP), after a
        checkpoint or before anything was written (click's "Abort" of a
        KeyboardInterrupt included); 1 anything else.
    """
    from granclog.errors import ConfigError, FileFormatError, GranclogError
    from granclog.runner import stop

    argv = list(sys.argv[1:] if argv is None else argv)
    State.debug = "--debug" in argv
    State.quiet = False
    with stop.early():  # a signal before the run's own handlers: exit 128 + signal, not "aborted"
        try:
            stop.raise_held()
            cli.main(args=argv, prog_name="granclog", standalone_mode=False)
            return 0
        except click.exceptions.Exit as exc:
            return exc.exit_code
        except click.UsageError as exc:
            if State.debug:
                raise
            msg = exc.format_message()
            if exc.ctx is not None:
                msg += f" (see `{exc.ctx.command_path} --help`)"
            _error(msg)
            return 2
        except (ConfigError, FileFormatError) as exc:
            if State.debug:
                raise
            _error(str(exc))
            return 2
        except click.Abort as exc:
            if isinstance(exc.__cause__ or exc.__context__, KeyboardInterrupt):
                return _interrupted(stop.early_signum())  # click's name for a KeyboardInterrupt
            _error("aborted")
            return 1
        except click.ClickException as exc:
            if State.debug:
                raise
            _error(exc.format_message())
            return 1
        except GranclogError as exc:
            if isinstance(exc, stop.Interrupted):
                _error(str(exc))
                return 128 + int(exc.signum)
            if State.debug:
                raise
            _error(str(exc))
            return 1
        except KeyboardInterrupt:
            return _interrupted(stop.early_signum())
        except Exception as exc:  # noqa: BLE001 - the one boundary
            if State.debug:
                raise
            _error(f"{type(exc).__name__}: {exc} (run with --debug for the traceback)")
            return 1


def _interrupted(signum: int) -> int:
    """Report a KeyboardInterrupt (a stop signal before a run's own handlers, or a second
    SIGINT during a run); the status 128 + ``signum``."""
    import signal

    _error(f"interrupted by {signal.Signals(signum).name} (every run file keeps its last checkpoint; "
           "run the same command again to resume)")
    return 128 + int(signum)


def main(argv=None) -> None:
    """The ``granclog`` (and ``python -m granclog``) entry point: exit with :func:`run_cli`'s status."""
    sys.exit(run_cli(argv))
