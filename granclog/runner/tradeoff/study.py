"""The driver of a trade-off study: plan, run (on Dask, resumable), time, analyse, report."""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cost import study_costs
from .numbers import Context, run_numbers, setting_row
from .plan import Setting, check_study_file, plan_study, reference_of, settings_of, write_study_file
from .report import cheapest, format_tables, parse_tolerance, work_fractions, write_csv

__all__ = ["CSV_FILE", "FIGURE", "TradeoffResult", "run_tradeoff", "summarise"]

CSV_FILE = "tradeoff.csv"
#: the figure's file stem: OUT/tradeoff.png and .pdf
FIGURE = "tradeoff"


@dataclass
class TradeoffResult:
    """What :func:`run_tradeoff` did.

    Attributes
    ----------
    records : list of dict
        One per run file (:func:`granclog.runner.sweep.run_one`).
    unfinished : str or None
        What to tell about the runs that did not finish
        (:func:`granclog.runner.sweep.unfinished_message`); then nothing was analysed.
    rows : list of dict
        One per setting, in the order of the settings (empty when unfinished).
    observables : tuple of Observable
        The observables of the rows.
    best : dict or None
        The cheapest row within the tolerance (None: no tolerance, or none within it).
    files : list of Path
        The CSV and the figure written.
    """

    records: list
    unfinished: str | None
    rows: list
    observables: tuple
    best: dict | None
    files: list


def summarise(cfg, settings, runs, costs) -> tuple[list[dict], tuple]:
    """The rows of the study from its finished run files and its costs.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config.
    settings : list of Setting
        Its settings (the row order).
    runs : list of SweepRun
        :func:`~.plan.plan_study`, all finished.
    costs : Costs
        :func:`~.cost.study_costs`.

    Returns
    -------
    rows : list of dict
        One per setting: its parameters, seeds, avalanches per seed, truncated
        avalanches, the cost ratio with its range and the default's CPU
        milliseconds per avalanche, and :func:`~.numbers.setting_row`.
    observables : tuple of Observable
        The observables of the config.
    """
    from granclog.analysis.groups import RunGroup, observable
    from granclog.store import load_run

    ref = reference_of(settings)
    ref_rho = np.concatenate([RunGroup([load_run(r.path, arrays=False)], ()).rho()
                              for r in runs if r.setting == ref.label])
    ctx = Context.of(cfg, settings, ref_rho)
    values = {s.label: {o.name: {} for o in ctx.observables} for s in settings}
    truncated = dict.fromkeys(values, 0)
    for r in runs:
        run = load_run(r.path)
        for name, v in run_numbers(run, ctx).items():
            values[r.setting][name][r.index] = v
        truncated[r.setting] += int(np.count_nonzero(observable(run, "truncated")))
    rows = []
    for s in settings:
        ratio = costs.ratio(s.label)
        row = {"label": s.label, "delta": s.delta, "epsilon": s.epsilon, "eta": s.eta, "eta_used": s.eta_used,
               "reference": s == ref, "seeds": sum(r.setting == s.label for r in runs),
               "avalanches": int(cfg.protocol.avalanches), "truncated": truncated[s.label],
               "cost_ratio": ratio[0], "cost_ratio_lo": ratio[1], "cost_ratio_hi": ratio[2],
               "cpu_ms_per_aval": costs.ms_per_avalanche(s.label),
               "segment_moves_per_aval": costs.moves[s.label],
               **work_fractions(costs.work.get(s.label, {}))}
        row.update(setting_row(values[s.label], values[ref.label], ctx.observables))
        rows.append(row)
    return rows, ctx.observables


def run_tradeoff(cfg, outdir, deltas, epsilons, *, etas=None, seeds: int = 4, tolerance: str | None = None,
                 cost_avalanches: int = 50, cost_rounds: int = 5, scheduler: str | None = None,
                 workers: int | None = None, quiet: bool = False, out=None) -> TradeoffResult:
    """Run (or resume) the study ``deltas x epsilons (x etas)`` times ``seeds`` into ``outdir``.

    Order: check the settings, the tolerance and ``OUT/tradeoff.toml`` (nothing
    runs before); write it; run every (setting, seed) run file on Dask
    (:func:`granclog.runner.sweep.run_runs`: finished files are checked and
    skipped, the others resume from their checkpoints); when all finished,
    time the settings against the default (:func:`~.cost.study_costs`),
    analyse the run files (:func:`summarise`), print the tables and write
    ``OUT/tradeoff.csv`` and the figure ``OUT/tradeoff.png`` / ``.pdf``.

    Parameters
    ----------
    cfg : granclog.config.Config
        The scene (one hole size); its delta, epsilon and eta are the default
        setting the costs are measured against, its seed the root seed.
    outdir : str or Path
        The study folder.
    deltas, epsilons : sequence of float
        The settings' values.
    etas : sequence of float, optional
        Values of ``dynamics.eta`` (0: derived); default the config's.
    seeds : int
        Seeds per setting.
    tolerance : str, optional
        ``"rho=0.02,p1=0.01"`` (:func:`~.report.parse_tolerance`).
    cost_avalanches, cost_rounds : int
        Avalanches per timed segment, and alternating rounds.
    scheduler, workers, quiet
        As for :func:`granclog.runner.sweep.run_sweep`.
    out : file, optional
        Where the tables go (default stdout).

    Returns
    -------
    TradeoffResult

    Raises
    ------
    ConfigError
        A refused setting, tolerance, seed count, a list of hole sizes, or a
        folder that holds another study, before anything runs.
    granclog.runner.experiment.Interrupted
        SIGINT, SIGTERM or SIGHUP while the runs ran (each keeps its checkpoint).
    """
    from granclog.plot.tradeoff import fig_tradeoff

    from ..sweep import run_runs, unfinished_message
    from .numbers import observables_of

    out = sys.stdout if out is None else out
    outdir = Path(outdir)
    settings = settings_of(cfg, deltas, epsilons, etas)
    tol = parse_tolerance(tolerance, observables_of(cfg))
    runs = plan_study(cfg, settings, seeds, outdir)
    check_study_file(cfg, outdir)
    write_study_file(cfg, settings, runs, seeds, outdir)
    records = run_runs(runs, cfg, scheduler=scheduler, workers=workers, quiet=quiet, out=out, what="tradeoff")
    msg = unfinished_message(records)
    if msg:
        return TradeoffResult(records, msg, [], (), None, [])
    costs = study_costs(cfg, settings, Setting.of(cfg), outdir, seeds, cost_avalanches, cost_rounds, quiet=quiet)
    rows, observables = summarise(cfg, settings, runs, costs)
    print("", format_tables(rows, observables, tol), sep="\n", file=out, flush=True)
    write_csv(rows, observables, tol, outdir / CSV_FILE)
    files = [outdir / CSV_FILE, *fig_tradeoff(rows, observables, tol, outdir, FIGURE)]
    for f in files:
        print(f, file=out)
    return TradeoffResult(records, None, rows, observables, cheapest(rows, tol) if tol else None, files)
