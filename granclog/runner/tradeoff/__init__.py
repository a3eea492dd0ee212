"""Speed against accuracy: what a coarser step ``delta``, tolerance ``epsilon`` or
shortest move ``eta`` costs, for each observable (``granclog tradeoff``).

Entry point: :func:`run_tradeoff`.  A study is a grid of settings (``--delta``
x ``--epsilon`` [x ``--eta``]) times K seeds; each (setting, seed) is an
ordinary run file, with its own deposit and the scene's full burn-in
(``protocol.burnin_avalanches`` and ``protocol.burnin_outflow``), run by the
sweep's machinery on Dask, so that a killed study resumes (:mod:`.plan`).
Then (pseudocode)::

    settings = delta x epsilon x eta; reference = the finest (smallest delta, epsilon, eta)
    check OUT/tradeoff.toml against the config (ConfigError naming the key); write it
    run_runs(every (setting, seed) run)                # skip finished, resume the others
    costs = OUT/cost.toml, or: from the reference's seed-0 final state, a segment of each
            setting and of the default, alternating for several rounds in one process;
            cost = median over the rounds of (CPU s/avalanche) / (the default's)   (cost)
    for every run file: rho, P(1), tail alpha, duration, moves; with measure.displacements
            the slope of P(ds); with measure.contact_angles the peaks of P(phi) at 60 and
            120 deg, its background and the packing fraction                 (numbers)
    per setting: mean over the seeds with the t interval of the seed values; deviation
            from the reference: t interval of the paired (same seed index) differences
    table on stdout, OUT/tradeoff.csv, OUT/tradeoff.png/.pdf; with --tolerance the
            cheapest setting whose deviation intervals lie inside it, or none  (report)
"""
from .cost import COST_FILE, Costs, alternate, measure_costs, study_costs
from .numbers import OBSERVABLES, Context, Observable, observables_of, run_numbers, seed_interval, setting_row
from .plan import STUDY_FILE, Setting, check_study_file, plan_study, reference_of, settings_of
from .report import cheapest, choice_line, columns, format_tables, parse_tolerance, within, write_csv
from .study import CSV_FILE, FIGURE, TradeoffResult, run_tradeoff, summarise

__all__ = ["COST_FILE", "CSV_FILE", "FIGURE", "OBSERVABLES", "STUDY_FILE", "Context", "Costs", "Observable",
           "Setting", "TradeoffResult", "alternate", "check_study_file", "cheapest", "choice_line", "columns",
           "format_tables", "measure_costs", "observables_of", "parse_tolerance", "plan_study", "reference_of",
           "run_numbers", "run_tradeoff", "seed_interval", "setting_row", "settings_of", "study_costs",
           "summarise", "within", "write_csv"]
