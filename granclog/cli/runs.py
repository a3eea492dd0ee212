"""The commands that make and configure run files: ``run``, ``init``, ``burnin``,
``config``, ``configs``."""

from __future__ import annotations

from pathlib import Path

import click

from .common import State, cli, common_options, echo, figure_count, granclog_module, load, nonempty, set_option

DEFAULT_OUT = "granclog_default.h5"


def _print_summary(s) -> None:
    echo(s.message or f"{s.path}: {s.status}")


def _run(cfg, out: Path, until: str):
    from granclog.runner.experiment import run_experiment
    from granclog.runner.resume import is_complete

    if not State.quiet and not (until == "done" and out.exists() and is_complete(out, cfg)):
        granclog_module("progress").compile_notice()  # a first run: say why it is slow to start
    return run_experiment(cfg, out, quiet=State.quiet, until=until)


@cli.command()
@click.argument("config", type=click.Path(), required=False)
@click.option("-o", "--out", type=click.Path(dir_okay=False), callback=nonempty,
              help="Run file (default: CONFIG's name with .h5).")
@set_option
@click.option("--plot/--no-plot", "do_plot", default=None,
              help="Draw figures next to OUT when done (default: only for the built-in scene).")
@common_options
def run(config, out, overrides, do_plot):
    """Deposit, burn in and measure; resume OUT if it exists.

    CONFIG is a TOML file or the name of a shipped config (`granclog configs`).
    Without CONFIG, run the built-in default scene (the paper's Fig. 1) into
    granclog_default.h5 and draw its figures into granclog_default_figs/.
    """
    cfg = load(config, overrides)
    if cfg.is_sweep:
        from granclog.errors import ConfigError

        raise ConfigError("hole.R", f"a list of {len(cfg.R_values)} values makes a sweep; use "
                          "`granclog sweep CONFIG -o DIR`, or pick one with --set hole.R=...")
    out = Path(out) if out else (Path(Path(config).stem + ".h5") if config else Path(DEFAULT_OUT))
    s = _run(cfg, out, "done")
    _print_summary(s)
    if do_plot if do_plot is not None else config is None:
        figdir = out.with_name(out.stem + "_figs")
        figs = granclog_module("plot").plot_paths([out], figdir, quiet=State.quiet)
        echo(f"{figure_count(figs)} in {figdir}/")


@cli.command()
@click.argument("config", type=click.Path(), required=False)
@click.option("-o", "--out", type=click.Path(dir_okay=False), required=True, callback=nonempty,
              help="Run file to create.")
@set_option
@common_options
def init(config, out, overrides):
    """Deposit the initial pile of CONFIG (default: built-in scene) into OUT."""
    cfg = load(config, overrides)
    if cfg.is_sweep:
        cfg.single_R()
    _print_summary(_run(cfg, Path(out), "init"))


@cli.command()
@click.argument("path", type=click.Path(dir_okay=False))
@common_options
def burnin(path):
    """Advance the run file PATH through its burn-in to the steady state."""
    from granclog.store import load_run

    cfg = load_run(path, arrays=False).config_obj()
    _print_summary(_run(cfg, Path(path), "burnin"))


@cli.command("config")
@click.argument("config", required=False)
@click.option("--keys", is_flag=True, help="List every config key with its type, default and meaning instead.")
@set_option
@common_options
def config_cmd(config, keys, overrides):
    """Print the resolved config CONFIG as TOML (every key, after --set).

    CONFIG is a TOML file or the name of a shipped config; without it, the
    built-in default scene.  The config gets the checks `granclog run` makes
    (a list of hole sizes, a sweep, is printed as it is).
    """
    if keys:
        from granclog.config import describe_keys

        click.echo(describe_keys())
        return
    click.echo(load(config, overrides).to_toml(), nl=False)


@cli.command("configs")
@common_options
def configs_cmd():
    """List the configs shipped with granclog (`granclog run NAME` runs one)."""
    from granclog.config import shipped_configs

    names = shipped_configs()
    width = max(map(len, names))
    for name, desc in names.items():
        click.echo(f"{name:<{width}}  {desc}".rstrip())
