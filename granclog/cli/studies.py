"""The studies over many run files, on Dask: ``sweep`` (hole sizes times seeds) and
``tradeoff`` (what the settings of delta, epsilon, eta cost and change)."""

from __future__ import annotations

import math
from pathlib import Path

import click

from .common import _State, _common, _load, _module, _nonempty, _set_option, _warn, cli


@cli.command()
@click.argument("config", type=click.Path())
@click.option("-o", "--out", "outdir", required=True, type=click.Path(file_okay=False), callback=_nonempty,
              help="Sweep folder.")
@click.option("--seeds", default=1, show_default=True, type=click.IntRange(min=1), help="Seeds per R.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Existing Dask scheduler (tcp://host:port).")
@click.option("--workers", default=None, type=click.IntRange(min=1), help="Local cluster workers.")
@_set_option
@_common
def sweep(config, outdir, seeds, scheduler, workers, overrides):
    """Run every hole size R listed in CONFIG, times --seeds seeds, on Dask.

    SIGINT, SIGTERM and SIGHUP stop it (exit 130, 143, 129): the workers stop,
    each unfinished run keeps its last checkpoint, and the same command resumes.
    """
    sw = _module("runner.sweep")
    if scheduler is not None:
        scheduler = sw.check_scheduler_address(scheduler)
    cfg = _load(config, overrides)
    res = sw.run_sweep(cfg, Path(outdir), seeds=seeds, scheduler=scheduler, workers=workers, quiet=_State.quiet)
    msg = sw.unfinished_message(res or [])
    if msg:
        raise click.ClickException(msg)


def _float_list(option: str, text: str, *, zero: bool = False) -> list[float]:
    """A comma-separated list of positive finite numbers (``zero``: 0 allowed too)."""
    from granclog.errors import ConfigError

    try:
        vals = [float(x) for x in text.replace(" ", "").strip("[]").split(",") if x]
    except ValueError:
        raise ConfigError(option, f"expected a comma-separated list of numbers, got {text!r}") from None
    if not vals or not all(math.isfinite(v) and (v > 0 or zero and v == 0) for v in vals):
        what = "non-negative" if zero else "positive"
        raise ConfigError(option, f"expected {what} finite numbers, got {text!r}")
    return vals


@cli.command()
@click.argument("config", type=click.Path())
@click.option("--delta", "deltas", required=True, metavar="LIST", help="Comma-separated delta values.")
@click.option("--epsilon", "epsilons", required=True, metavar="LIST", help="Comma-separated epsilon values.")
@click.option("--eta", "etas", default=None, metavar="LIST",
              help="Comma-separated eta values (0: derived from epsilon); default the config's.")
@click.option("-o", "--out", "outdir", type=click.Path(file_okay=False), default=None, callback=_nonempty,
              help="Study folder (default: CONFIG's name with _tradeoff).")
@click.option("--seeds", default=4, show_default=True, type=click.IntRange(min=1),
              help="Seeds per setting (4 or more recommended).")
@click.option("--avalanches", default=None, type=click.IntRange(min=1),
              help="Measured avalanches per run (protocol.avalanches).")
@click.option("--tolerance", default=None, metavar="NAME=TOL,...",
              help="Name the cheapest setting within these deviations from the limit, e.g. rho=0.02,p1=0.01 "
                   "(relative for rho, duration, moves, peak60, peak120, background; absolute otherwise).")
@click.option("--cost-avalanches", default=50, show_default=True, type=click.IntRange(min=1),
              help="Avalanches per timed segment.")
@click.option("--cost-rounds", default=5, show_default=True, type=click.IntRange(min=1),
              help="Alternating rounds of timed segments.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Existing Dask scheduler (tcp://host:port).")
@click.option("--workers", default=None, type=click.IntRange(min=1), help="Local cluster workers.")
@_set_option
@_common
def tradeoff(config, deltas, epsilons, etas, outdir, seeds, avalanches, tolerance, cost_avalanches,
             cost_rounds, scheduler, workers, overrides):
    """Measure what each setting of delta, epsilon (and eta) costs and changes.

    Every (setting, seed) is a run file in the study folder, run on Dask like
    `granclog sweep` (the same command resumes a stopped study); then the
    settings are timed against CONFIG's own, alternating, and a table, a CSV
    and a figure give each observable's deviation from the limit delta,
    epsilon -> 0 (docs/tradeoff.md).
    """
    d = _float_list("--delta", deltas)
    e = _float_list("--epsilon", epsilons)
    h = _float_list("--eta", etas, zero=True) if etas is not None else None
    sw = _module("runner.sweep")
    if scheduler is not None:
        scheduler = sw.check_scheduler_address(scheduler)
    cfg = _load(config, overrides)
    if avalanches is not None:
        cfg = cfg.with_values(**{"protocol.avalanches": avalanches})
    if seeds < 4:
        _warn(f"--seeds {seeds}: intervals over fewer than 4 seeds are wide (4 or more are recommended)")
    res = _module("runner.tradeoff").run_tradeoff(
        cfg, Path(outdir) if outdir else Path(f"{Path(config).stem}_tradeoff"), d, e, etas=h, seeds=seeds,
        tolerance=tolerance, cost_avalanches=cost_avalanches, cost_rounds=cost_rounds, scheduler=scheduler,
        workers=workers, quiet=_State.quiet)
    if res.unfinished:
        raise click.ClickException(res.unfinished)
