"""The driver of a trade-off study: plan, run (on Dask, resumable), time, analyse, report."""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .axes import STEP_KEYS, axes_of, default_of, reference_of, settings_of, short_name, value_text
from .cost import study_costs
from .numbers import PAIRED, UNPAIRED, Context, run_numbers, setting_row, study_observables
from .plan import check_study_file, plan_study, write_study_file
from .report import TradeoffRow, cheapest, format_tables, parse_tolerance, work_fractions, write_csv

__all__ = ["CSV_FILE", "FIGURE", "TradeoffResult", "run_tradeoff", "summarise"]

CSV_FILE = "tradeoff.csv"
#: the figure's file stem: OUT/tradeoff.png and .pdf
FIGURE = "tradeoff"


@dataclass
class TradeoffResult:
    """What :func:`run_tradeoff` did.

    Attributes
    ----------
    records : list of SweepRecord
        One per run file (:func:`granclog.runner.sweep_records.run_one`).
    unfinished : str or None
        What to tell about the runs that did not finish
        (:func:`granclog.runner.sweep_records.unfinished_message`); then nothing was analysed.
    rows : list of TradeoffRow
        One per setting, in the order of the settings (empty when unfinished).
    observables : tuple of Observable
        The observables of the rows.
    best : TradeoffRow or None
        The cheapest row within the tolerance (None: no tolerance, or none within it).
    files : list of Path
        The CSV and the figure written.
    """

    records: list
    unfinished: str | None
    rows: list
    observables: tuple
    best: TradeoffRow | None
    files: list


def _line_axis(axes):
    """The axis the figure draws its lines through: the first that holds another key than
    delta, epsilon and eta, else the step's (delta before epsilon before eta)."""
    scene = [a for a in axes if not a.step]
    if scene:
        return scene[0]
    return min(axes, key=lambda a: min(STEP_KEYS.index(k) for k in a.keys))


def _figure_place(s, axes) -> dict:
    """Where a setting sits in the figure: its ``series`` (the other axes' values), its ``point``
    text on its line, its ``order`` along it, and ``point_name`` (the line axis' keys)."""
    line = _line_axis(axes) if axes else None
    keys = line.keys if line else ()
    here = tuple(s.value(k) for k in keys)
    text = ",".join(f"{v:g}" if isinstance(v, float) else value_text(v) for v in here)
    return {"series": ", ".join(f"{short}={t}" for k, short, t in s.parts if k not in keys),
            "point": text, "order": line.points.index(here) if line else 0,
            "point_name": ", ".join(short_name(k) for k in keys)}


def _spread(x) -> tuple[float, float, float]:
    """Mean, smallest and largest of the finite values (NaN when none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    nan = float("nan")
    return (float(x.mean()), float(x.min()), float(x.max())) if x.size else (nan, nan, nan)


def no_data_hints(settings) -> dict:
    """Why an observable may have no data, by name: contact angles never sampled (the first
    setting whose ``measure.contact_angles_every`` exceeds its ``protocol.avalanches``)."""
    for s in settings:
        m, a = s.cfg.measure, s.cfg.protocol.avalanches
        if m.contact_angles and m.contact_angles_every > a:
            why = (f"the runs took no contact-angle sample: measure.contact_angles_every = "
                   f"{m.contact_angles_every} > protocol.avalanches = {a}" + (f" in {s.label}" if len(settings) > 1
                                                                             else ""))
            return dict.fromkeys(("peak60", "peak120", "background"), why)
    return {}


def summarise(cfg, settings, runs, costs, axes=(), reference=None) -> tuple[list[TradeoffRow], tuple]:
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
    axes : list of Axis
        The study's axes (for the figure's lines).
    reference : Setting, optional
        The reference (default :func:`~.axes.reference_of` the settings).

    Returns
    -------
    rows : list of TradeoffRow
        One per setting: its label, axis values, delta, epsilon, eta, the
        kind of its deviation (``paired`` in the reference's scene, else
        ``unpaired``; ``ref`` for the reference), seeds, avalanches per seed, truncated avalanches, the cost
        ratio with its range and its CPU milliseconds per avalanche, the mean
        [min, max] over its seeds of the wall seconds each run file records
        (``elapsed_s``) and of the burn-in avalanches, and
        :func:`~.numbers.setting_row`.
    observables : tuple of Observable
        The observables every setting measures.
    """
    from granclog.analysis.groups import RunGroup, observable
    from granclog.store import load_run

    ref = reference or reference_of(settings)
    ref_rho = np.concatenate([RunGroup([load_run(r.path, arrays=False)], ()).rho()
                              for r in runs if r.setting == ref.label])
    ctx = Context.of(cfg, settings, ref_rho)
    values = {s.label: {o.name: {} for o in ctx.observables} for s in settings}
    truncated = dict.fromkeys(values, 0)
    wall, burnin = ({lab: [] for lab in values} for _ in range(2))
    for r in runs:
        run = load_run(r.path)
        for name, v in run_numbers(run, ctx).items():
            values[r.setting][name][r.index] = v
        truncated[r.setting] += int(np.count_nonzero(observable(run, "truncated")))
        wall[r.setting].append(float(run.counters.get("elapsed_s", float("nan"))))
        burnin[r.setting].append(float(run.counters.get("burnin_avalanches", float("nan"))))
    rows = []
    for s in settings:
        ratio = costs.ratio(s.label)
        w = _spread(wall[s.label])
        rows.append(TradeoffRow(
            label=s.label, axis_values=dict(s.values), delta=s.delta, epsilon=s.epsilon,
            eta=s.eta, eta_used=s.eta_used, reference=s == ref,
            deviation="ref" if s == ref else PAIRED if s.scene == ref.scene else UNPAIRED,
            seeds=sum(r.setting == s.label for r in runs),
            avalanches=int(s.cfg.protocol.avalanches), truncated=truncated[s.label],
            cost_unit=costs.default, cost_ratio=ratio[0], cost_ratio_lo=ratio[1],
            cost_ratio_hi=ratio[2], cpu_ms_per_aval=costs.ms_per_avalanche(s.label),
            segment_moves_per_aval=costs.moves[s.label],
            wall_s_per_seed=w[0], wall_s_per_seed_lo=w[1], wall_s_per_seed_hi=w[2],
            burnin_avalanches_per_seed=_spread(burnin[s.label])[0],
            work=work_fractions(costs.work.get(s.label, {})),
            observables=setting_row(values[s.label], values[ref.label], ctx.observables, s.scene == ref.scene),
            **_figure_place(s, axes)))
    return rows, ctx.observables


def _axis_items(deltas, epsilons, etas, axes) -> list:
    """The axes of :func:`run_tradeoff` as (key, values, option): ``axes`` first, then the short forms."""
    items = list(axes.items()) if isinstance(axes, dict) else list(axes or ())
    items = [it if len(it) == 3 else (*it, "--axis") for it in items]
    for key, vals, opt in (("dynamics.delta", deltas, "--delta"), ("dynamics.epsilon", epsilons, "--epsilon"),
                           ("dynamics.eta", etas, "--eta")):
        if vals is not None:
            items.append((key, list(vals), opt))
    return items


def run_tradeoff(cfg, outdir, deltas=None, epsilons=None, *, etas=None, axes=None, ties=(), reference=(),
                 seeds: int = 4, tolerance: str | None = None, cost_avalanches: int = 50, cost_rounds: int = 5,
                 scheduler: str | None = None, workers: int | None = None, quiet: bool = False,
                 out=None) -> TradeoffResult:
    """Run (or resume) the study of the settings of ``axes`` (and ``deltas``, ``epsilons``,
    ``etas``) times ``seeds`` into ``outdir``.

    Order: check the axes, the settings, the reference, the tolerance and
    ``OUT/tradeoff.toml`` (nothing runs before); write it; run every (setting,
    seed) run file on Dask (:func:`granclog.runner.sweep_exec.run_runs`: finished
    files are checked and skipped, the others resume from their checkpoints);
    when all finished, time the settings (:func:`~.cost.study_costs`),
    analyse the run files (:func:`summarise`), print the tables and write
    ``OUT/tradeoff.csv`` and the figure ``OUT/tradeoff.png`` / ``.pdf``.

    Parameters
    ----------
    cfg : granclog.config.Config
        The scene; its values of the axis keys are the default setting (the
        unit of cost when the study has its scene), its seed the root seed.
    outdir : str or Path
        The study folder.
    deltas, epsilons, etas : sequence of float, optional
        Short forms of the axes ``dynamics.delta``, ``dynamics.epsilon``,
        ``dynamics.eta`` (0: derived); without them the config's.
    axes : dict or sequence, optional
        Config key -> values (TOML values), or a sequence of ``(key, values)``
        or ``(key, values, option)``.
    ties : sequence of sequence of str
        Axis keys that vary together (:func:`~.axes.axes_of`).
    reference : sequence of (str, str)
        ``--reference`` as key, value text (:func:`~.axes.reference_of`).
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
        A refused axis, setting (a bin too low for its grains), reference,
        tolerance or seed count, a list of hole sizes, or a folder that holds
        another study, before anything runs.
    granclog.runner.stop.Interrupted
        SIGINT, SIGTERM or SIGHUP while the runs ran (each keeps its checkpoint).
    """
    from granclog.plot.tradeoff import fig_tradeoff

    from ..sweep_exec import run_runs
    from ..sweep_records import unfinished_message

    out = sys.stdout if out is None else out
    outdir = Path(outdir)
    grid = axes_of(_axis_items(deltas, epsilons, etas, axes), ties)
    settings = settings_of(cfg, grid)
    ref = reference_of(settings, grid, reference)
    default = default_of(cfg, grid)
    unit = default if default.scene in {s.scene for s in settings} else ref
    tol = parse_tolerance(tolerance, study_observables(cfg, settings))
    runs = plan_study(cfg, settings, seeds, outdir)
    check_study_file(cfg, outdir, grid)
    write_study_file(cfg, grid, settings, ref, default, runs, seeds, outdir)
    records = run_runs(runs, cfg, scheduler=scheduler, workers=workers, quiet=quiet, out=out, what="tradeoff")
    msg = unfinished_message(records)
    if msg:
        return TradeoffResult(records, msg, [], (), None, [])
    costs = study_costs(cfg, settings, unit, outdir, seeds, cost_avalanches, cost_rounds, quiet=quiet)
    rows, observables = summarise(cfg, settings, runs, costs, grid, ref)
    hints = no_data_hints(settings)
    print("", format_tables(rows, observables, tol, hints), sep="\n", file=out, flush=True)
    keys = [k for a in grid for k in a.keys]
    write_csv(rows, observables, tol, outdir / CSV_FILE, keys)
    files = [outdir / CSV_FILE, *fig_tradeoff(rows, observables, tol, outdir, FIGURE)]
    for f in files:
        print(f, file=out)
    return TradeoffResult(records, None, rows, observables, cheapest(rows, tol) if tol else None, files)
