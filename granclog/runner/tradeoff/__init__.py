"""Speed against accuracy: what a coarser step ``delta``, tolerance ``epsilon`` or
shortest move ``eta``, or another scene (any config key), costs and changes, for
each observable (``granclog tradeoff``).

Entry point: :func:`run_tradeoff`.  A study is a grid of settings (the product
of its axes, tied axes together: :mod:`.axes`) times K seeds, the same kind of
grid as a sweep's hole sizes times seeds
(:func:`granclog.runner.sweep_plan.plan_grid`); each (setting, seed) is an
ordinary run file, with its own deposit and the scene's full burn-in
(``protocol.burnin_avalanches`` and ``protocol.burnin_outflow``), run by the
sweep's machinery on Dask, so that a killed study resumes (:mod:`.plan`).
Then (pseudocode)::

    settings = the product of the axes, each checked like a config (a bin too low for its
               grains refused); reference = the last value of each scene axis, then the
               finest (smallest delta, epsilon, eta), or --reference
    check OUT/tradeoff.toml against the config (ConfigError naming the key); write it
    run_runs(every (setting, seed) run)                # skip finished, resume the others
    costs = OUT/cost.toml, or: a segment of each setting and of the unit from final piles
            of its own scene, alternating for several rounds in one process;
            cost = median over the rounds of (CPU s/avalanche) / (the unit's)       (cost)
    for every run file: rho, P(1), tail alpha, duration, moves; with measure.displacements
            the slope of P(ds); with measure.contact_angles the peaks of P(phi) at 60 and
            120 deg, its background and the packing fraction                 (numbers)
    per setting: mean over the seeds with the t interval of the seed values; deviation
            from the reference: t interval of the paired (same seed index) differences in
            the reference's scene, else the Welch interval between independent seeds
            (numbers); wall seconds per seed from the run files (all stages)
    table on stdout, OUT/tradeoff.csv, OUT/tradeoff.png/.pdf; with --tolerance the
            cheapest setting whose deviation intervals lie inside it and whose cost range
            lies below the reference's, else the reference; "no data" for an observable
            no run measured                                                   (report)
"""
from .axes import (STEP_KEYS, Axis, Setting, axes_of, axis_options, default_of, parse_axis, reference_of,
                   reference_options, settings_of)
from .cost import COST_FILE, Costs, alternate, measure_costs, pile_sources, study_costs
from .numbers import (OBSERVABLES, PAIRED, UNPAIRED, Context, Estimate, Observable, observables_of, run_numbers,
                      seed_interval, setting_row, study_observables, welch_interval)
from .plan import STUDY_FILE, StudyFile, check_study_file, plan_study, read_study_file, write_study_file
from .report import TradeoffRow, cheapest, choice_line, columns, format_tables, no_data, parse_tolerance, \
    shown_cheaper, within, write_csv
from .study import CSV_FILE, FIGURE, TradeoffResult, run_tradeoff, summarise

__all__ = ["COST_FILE", "CSV_FILE", "FIGURE", "OBSERVABLES", "PAIRED", "STEP_KEYS", "STUDY_FILE", "UNPAIRED", "Axis",
           "Context", "Costs", "Estimate", "Observable", "Setting", "StudyFile", "TradeoffResult", "TradeoffRow",
           "alternate", "axes_of", "axis_options", "check_study_file",
           "cheapest", "choice_line", "columns", "default_of", "format_tables", "measure_costs", "no_data",
           "observables_of", "parse_axis", "parse_tolerance", "pile_sources", "plan_study", "read_study_file",
           "reference_of", "reference_options",
           "run_numbers", "run_tradeoff", "seed_interval", "setting_row", "settings_of", "shown_cheaper",
           "study_costs", "study_observables", "summarise", "welch_interval", "within", "write_csv",
           "write_study_file"]
