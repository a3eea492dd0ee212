"""The studies over many run files, on Dask: ``sweep`` (hole sizes times seeds) and
``tradeoff`` (what the settings of any config keys cost and change)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import State, cli, common_options, granclog_module, load, nonempty, set_option, warn


@cli.command()
@click.argument("config", type=click.Path())
@click.option("-o", "--out", "outdir", required=True, type=click.Path(file_okay=False), callback=nonempty,
              help="Sweep folder.")
@click.option("--seeds", default=1, show_default=True, type=click.IntRange(min=1), help="Seeds per R.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Existing Dask scheduler (tcp://host:port).")
@click.option("--workers", default=None, type=click.IntRange(min=1), help="Local cluster workers.")
@set_option
@common_options
def sweep(config, outdir, seeds, scheduler, workers, overrides):
    """Run every hole size R listed in CONFIG, times --seeds seeds, on Dask.

    SIGINT, SIGTERM and SIGHUP stop it (exit 130, 143, 129): the workers stop,
    each unfinished run keeps its last checkpoint, and the same command resumes.
    """
    granclog_module("store.outputs").check_study_folder(outdir, granclog_module("runner.sweep_plan").SWEEP_FILE, r"R=.+", "sweep")
    if scheduler is not None:
        scheduler = granclog_module("runner._dask").check_scheduler_address(scheduler)
    cfg = load(config, overrides)
    res = granclog_module("runner.sweep").run_sweep(cfg, Path(outdir), seeds=seeds, scheduler=scheduler,
                                           workers=workers, quiet=State.quiet)
    msg = granclog_module("runner.sweep_records").unfinished_message(res or [])
    if msg:
        raise click.ClickException(msg)


@cli.command()
@click.argument("config", type=click.Path())
@click.option("--axis", "axes", multiple=True, metavar="KEY=V1,V2,...",
              help="An axis of the study: any config key and its values, read like --set values "
                   "(e.g. --axis grains.N=500,1000; repeatable, a product of the axes).")
@click.option("--tie", "ties", multiple=True, metavar="KEY,KEY,...",
              help="Axes that vary together, value by value (e.g. --tie grains.N,bin.Lx; repeatable).")
@click.option("--delta", "deltas", default=None, metavar="LIST", help="Short for --axis dynamics.delta=LIST.")
@click.option("--epsilon", "epsilons", default=None, metavar="LIST", help="Short for --axis dynamics.epsilon=LIST.")
@click.option("--eta", "etas", default=None, metavar="LIST",
              help="Short for --axis dynamics.eta=LIST (0: derived from epsilon).")
@click.option("--reference", default=None, metavar="KEY=VALUE,...",
              help="The setting that stands for the limit (default: the last value of each axis of the "
                   "scene, then the smallest delta, epsilon, eta).")
@click.option("-o", "--out", "outdir", type=click.Path(file_okay=False), default=None, callback=nonempty,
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
@set_option
@common_options
def tradeoff(config, axes, ties, deltas, epsilons, etas, reference, outdir, seeds, avalanches, tolerance,
             cost_avalanches, cost_rounds, scheduler, workers, overrides):
    """Measure what each setting of any config keys (delta, epsilon, eta, the scene) costs and changes.

    The settings are the product of the axes (--axis, --delta, --epsilon,
    --eta); tied axes (--tie) vary together. Every (setting, seed) is a run
    file in the study folder, run on Dask like `granclog sweep` (the same
    command resumes a stopped study); then the settings are timed from final
    piles of their own scene, alternating, and a table, a CSV and a figure give
    each observable's deviation from the reference (docs/tradeoff.md).
    """
    outdir = outdir or f"{Path(config).stem}_tradeoff"
    # a setting's run folder is named by its axis values (KEY=VALUE joined by _)
    granclog_module("store.outputs").check_study_folder(outdir, granclog_module("runner.tradeoff.plan").STUDY_FILE,
                                                r"[^=]+=.+", "trade-off study")
    tr = granclog_module("runner.tradeoff.axes")
    items = [(*tr.parse_axis(a), "--axis") for a in axes]
    for key, text, opt in (("dynamics.delta", deltas, "--delta"), ("dynamics.epsilon", epsilons, "--epsilon"),
                           ("dynamics.eta", etas, "--eta")):
        if text is not None:
            items.append((key, tr.parse_values(key, text), opt))
    tie_keys = [tr.parse_keys(t) for t in ties]
    ref = tr.parse_pairs("--reference", reference)
    if scheduler is not None:
        scheduler = granclog_module("runner._dask").check_scheduler_address(scheduler)
    cfg = load(config, overrides)
    if avalanches is not None:
        cfg = cfg.with_values(**{"protocol.avalanches": avalanches})
    if seeds < 4:
        warn(f"--seeds {seeds}: intervals over fewer than 4 seeds are wide (4 or more are recommended)")
    res = granclog_module("runner.tradeoff").run_tradeoff(
        cfg, Path(outdir), axes=items, ties=tie_keys,
        reference=ref, seeds=seeds, tolerance=tolerance, cost_avalanches=cost_avalanches,
        cost_rounds=cost_rounds, scheduler=scheduler, workers=workers, quiet=State.quiet)
    if res.unfinished:
        raise click.ClickException(res.unfinished)
