"""What every command of the ``granclog`` command line shares: the click group, the
options ``--quiet``/``--debug``/``--set``/``-o``, messages on stderr, lazy imports.

The commands live in the modules beside this one (:mod:`granclog.cli.runs`,
:mod:`~granclog.cli.report`, :mod:`~granclog.cli.studies`,
:mod:`~granclog.cli.figures`); :mod:`granclog.cli` registers them on :data:`cli`
and holds the one error boundary (:func:`granclog.cli.run_cli`).
"""

from __future__ import annotations

from pathlib import Path

import click

from granclog import __version__


class State:
    debug = False
    quiet = False


def common_options(f):
    """--quiet/--debug accepted on every command as well as on the group."""
    f = click.option("--debug", is_flag=True, expose_value=False, is_eager=True,
                     callback=_set_flag("debug"), help="Show tracebacks on errors.")(f)
    f = click.option("-q", "--quiet", is_flag=True, expose_value=False, is_eager=True,
                     callback=_set_flag("quiet"), help="No progress output.")(f)
    return f


def _set_flag(name):
    def cb(ctx, param, value):
        if value:
            setattr(State, name, True)
        return value
    return cb


def nonempty(ctx, param, value):
    """Refuse an empty option value (``-o ""`` would silently fall back to a default name)."""
    if value is not None and not str(value).strip():
        raise click.BadParameter("must not be empty", ctx=ctx, param=param)
    return value


set_option = click.option(
    "--set", "overrides", multiple=True, metavar="KEY=VALUE",
    help="Override a config key, e.g. --set hole.R=1.25 (repeatable; values are TOML).",
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="granclog")
@common_options
def cli():
    """granclog: grains draining through a hole, clogging and avalanching (Manna-Herrmann pseudo-dynamics)."""


def echo(msg: str) -> None:
    if not State.quiet:
        click.echo(msg, err=True)


def warn(msg: str) -> None:
    """A warning: one line on stderr (also with --quiet, which silences progress only)."""
    click.echo(f"warning: {msg}", err=True)


def load(config, overrides):
    """load_config, and the warning (once, for a whole sweep) when no grain can pass the hole."""
    from granclog.config import load_config

    cfg = load_config(config, list(overrides))
    w = cfg.hole_warning()
    if w:
        warn(w)
    return cfg


def granclog_module(name: str):
    """Import granclog.<name>; a missing module is a clear one-line error, not a traceback."""
    import importlib

    from granclog.errors import GranclogError

    try:
        return importlib.import_module(f"granclog.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"granclog.{name}":
            raise GranclogError(f"granclog.{name} is not available in this installation") from None
        raise


def figure_count(figs) -> str:
    """'3 figures (png, pdf)': figures, not files (each figure is written in two formats)."""
    images = [Path(f) for f in figs if Path(f).suffix in (".png", ".pdf", ".svg")]
    n = len({f.with_suffix("") for f in images})
    fmts = sorted({f.suffix[1:] for f in images})
    return f"{n} figure{'s' if n != 1 else ''}" + (f" ({', '.join(fmts)})" if fmts else "")
