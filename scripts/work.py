"""Where the work goes, and what it costs, from the steady state of a finished run file.

    python scripts/work.py RUN.h5 --delta 0.1,0.2 --epsilon 1e-6,1e-4 [--avalanches 50] [--rounds 3]

Every setting (``--delta`` x ``--epsilon``) and the run's own runs a segment
of ``--avalanches`` avalanches from the run file's final pile, one after the
other in this process, for ``--rounds`` rounds in alternating order (as
``granclog tradeoff`` times its settings, ``runner.tradeoff.cost``); it prints
each setting's CPU time per avalanche over the run's own setting (median
[range] of the rounds) and the engine's work tally of its segment: visits by
outcome and falls and rolls by length. Only an epsilon at least the run's is
accepted (the pile's closest pairs must be valid contacts for it).
"""
from __future__ import annotations

import argparse

from granclog.runner.tradeoff.axes import axes_of, default_of, settings_of
from granclog.runner.tradeoff.cost import measure_costs
from granclog.runner.tradeoff.report import work_fractions, work_table
from granclog.store import load_run


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a finished granclog run file")
    ap.add_argument("--delta", required=True, help="comma-separated delta values")
    ap.add_argument("--epsilon", required=True, help="comma-separated epsilon values")
    ap.add_argument("--avalanches", type=int, default=50, help="avalanches per segment")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds")
    a = ap.parse_args(argv)
    run = load_run(a.run)
    cfg = run.config_obj()
    axes = axes_of([("dynamics.delta", _floats(a.delta), "--delta"),
                    ("dynamics.epsilon", _floats(a.epsilon), "--epsilon")])
    default = default_of(cfg, axes)
    timed = {s.label: s for s in settings_of(cfg, axes)}
    timed.setdefault(default.label, default)
    states = dict.fromkeys(timed, [(run.engine_state, cfg.seed)])
    costs = measure_costs(cfg, timed, default.label, states, a.avalanches, a.rounds)
    print(f"{a.run}: N={cfg.grains.N} Lx={cfg.bin.Lx} R={cfg.hole.R}; {a.rounds} rounds of {a.avalanches} "
          f"avalanches from its final pile; cost over the run's own setting {default.label}")
    rows = []
    for label in costs.seconds:
        med, lo, hi = costs.ratio(label)
        print(f"  {label:24s} cost {med:.3g} [{lo:.3g}, {hi:.3g}]  {costs.ms_per_avalanche(label):.3g} ms/aval")
        rows.append((label, costs.moves[label], work_fractions(costs.work[label])))
    print(work_table(rows))


if __name__ == "__main__":
    main()
