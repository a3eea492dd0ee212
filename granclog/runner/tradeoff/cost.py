"""What a setting costs: CPU time per avalanche against the default setting, alternating.

Every setting and the default (the config's own delta, epsilon and eta) run a
short segment of ``A`` avalanches from the *same* steady state, one after the
other in one process, and this is repeated for several rounds in alternating
order (forwards, then backwards, ...), so that a drift of the machine's speed
(another job, the clock) falls on all settings alike.  Each round gives each
setting's CPU seconds per avalanche divided by the default's of the same
round; the cost of a setting is the median of these ratios over the rounds,
reported with their range.

Round ``i`` starts from steady state ``i mod K`` of ``K`` piles: the final
piles of the reference (finest) setting's seeds.  A segment is one sample of
avalanches whose sizes are heavy-tailed, so a single pile can make a setting
look cheaper or dearer than it is (a factor of 1.5 was seen); over several
piles the median and range of the ratios show that spread.  Those piles have
no pair closer than ``2r - epsilon`` for the smallest epsilon of the study, so
every setting accepts them.  The results go to ``OUT/cost.toml``
and are reused by a rerun of the same study (the same settings, default,
segment length, rounds and piles), so that a resumed study prints the same
table; any change measures them all again.

The same segments say where the work goes: each setting's engine work tally
(:meth:`granclog.engine.Engine.tally`: visits by outcome, falls and rolls by
length), summed over its rounds.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["COST_FILE", "Costs", "alternate", "measure_costs", "study_costs"]

COST_FILE = "cost.toml"


@dataclass(frozen=True)
class Costs:
    """CPU seconds per avalanche of every timed setting, per round.

    Attributes
    ----------
    seconds : dict of str to list of float
        Per setting label, the CPU seconds per avalanche of each round.
    moves : dict of str to float
        Per setting label, the grain moves per avalanche of its segments (all rounds).
    default : str
        The label whose cost is 1.
    work : dict of str to dict
        Per setting label, the engine's work tally summed over its segments
        (:meth:`granclog.engine.Engine.tally`; empty where not measured).
    """

    seconds: dict
    moves: dict
    default: str
    work: dict = field(default_factory=dict)

    def ratio(self, label: str) -> tuple[float, float, float]:
        """(median, smallest, largest) over the rounds of the setting's cost over the default's."""
        r = np.asarray(self.seconds[label]) / np.asarray(self.seconds[self.default])
        return float(np.median(r)), float(r.min()), float(r.max())

    def ms_per_avalanche(self, label: str) -> float:
        """The setting's median CPU milliseconds per avalanche over the rounds."""
        return 1e3 * float(np.median(self.seconds[label]))


def alternate(prepare, labels, default: str, rounds: int, timer=time.process_time) -> Costs:
    """Time a segment of every setting, ``rounds`` times, in alternating order.

    Parameters
    ----------
    prepare : callable
        ``prepare(label, i)`` sets the segment of round ``i`` up (not timed)
        and returns ``go``; ``go()`` runs it (timed) and returns
        ``(avalanches, moves, work)``, ``work`` the segment's work tally
        (:meth:`granclog.engine.Engine.tally`), summed over the rounds.
    labels : sequence of str
        The settings to time; ``default`` among them.
    default : str
        The setting every ratio is taken against.
    rounds : int
        Rounds; round ``i`` runs ``labels`` forwards for even ``i``, backwards for odd.
    timer : callable
        Seconds of CPU time (default :func:`time.process_time`; a test passes a fake).

    Returns
    -------
    Costs

    Raises
    ------
    ValueError
        ``default`` not among ``labels``, or ``rounds < 1``.
    """
    labels = list(labels)
    if default not in labels or rounds < 1:
        raise ValueError(f"need the default {default!r} among the labels and rounds >= 1, got {rounds}")
    seconds = {lab: [] for lab in labels}
    done = {lab: [0, 0] for lab in labels}  # avalanches, moves over the rounds
    work = {lab: {} for lab in labels}
    for i in range(rounds):
        for lab in labels if i % 2 == 0 else labels[::-1]:
            go = prepare(lab, i)
            t0 = timer()
            n, m, w = go()
            seconds[lab].append((timer() - t0) / n)
            done[lab][0] += n
            done[lab][1] += m
            _add_work(work[lab], w)
    return Costs(seconds, {lab: m / n for lab, (n, m) in done.items()}, default, work)


def _add_work(total: dict, w: dict) -> None:
    """Add the work tally ``w`` to ``total`` (visits by outcome, moves by length)."""
    visits = total.setdefault("visits", {})
    for k, v in w.get("visits", {}).items():
        visits[k] = visits.get(k, 0) + v
    lengths = w.get("moves_by_length", [])
    old = total.get("moves_by_length", [0] * len(lengths))
    total["moves_by_length"] = [a + b for a, b in zip(old, lengths)]


def measure_costs(cfg, settings, default, states, avalanches: int, rounds: int,
                  timer=time.process_time) -> Costs:
    """:func:`alternate` on real engines: each segment of round ``i`` runs ``avalanches``
    avalanches of its setting from ``states[i % len(states)]``.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config (scene and measurements).
    settings : list of Setting
        The study's settings.
    default : Setting
        The config's own setting (timed too when it is not among ``settings``).
    states : sequence of (dict, int)
        Steady states (:meth:`Engine.state_dict` of measured runs) with the
        seeds of their runs.
    avalanches, rounds : int
        Segment length and rounds.
    timer : callable
        As in :func:`alternate`.

    Returns
    -------
    Costs
    """
    from granclog.engine import Engine

    from .. import protocol

    timed = {s.label: s for s in settings}
    timed.setdefault(default.label, default)
    measure = cfg.measure_spec()

    def prepare(label, i):
        state, seed = states[i % len(states)]
        eng = Engine.from_state(timed[label].config(cfg).engine_params(), seed, measure, state)

        def go():
            m0 = eng.counters["moves"]
            for _ in protocol.measure(eng, avalanches):
                pass
            return avalanches, eng.counters["moves"] - m0, eng.tally()
        return go

    state, seed = states[0]
    Engine.from_state(default.config(cfg).engine_params(), seed, measure, state).avalanche()  # load kernels
    return alternate(prepare, list(timed), default.label, rounds, timer)


def _stored(path: Path, key: dict) -> Costs | None:
    """The costs in ``path`` when it was written for ``key`` (same study set-up), else None."""
    from granclog.config import tomllib

    try:
        d = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    if {k: d.get(k) for k in key} != key:
        return None
    return Costs(d["seconds_per_avalanche"], d["moves_per_avalanche"], key["default"], d["work"])


def study_costs(cfg, settings, default, outdir, seeds: int, avalanches: int, rounds: int,
                quiet: bool = True) -> Costs:
    """The costs of a study: read from ``OUT/cost.toml`` when it was made for this set-up,
    else measured (:func:`measure_costs` from the final piles of the reference's run files,
    one per seed, as many as there are rounds) and written there.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config.
    settings : list of Setting
        The study's settings; the first of :func:`~.plan.reference_of` gives the state.
    default : Setting
        The config's own setting.
    outdir : Path
        The study folder, whose runs are finished.
    seeds : int
        Seeds per setting.
    avalanches, rounds : int
        Segment length and rounds.
    quiet : bool
        No line on stderr while timing.

    Returns
    -------
    Costs
    """
    import sys

    from granclog.config import dump_toml
    from granclog.store import load_run, write_text_atomic

    from .plan import reference_of

    sources = [f"{reference_of(settings).label}/seed={k}.h5" for k in range(min(seeds, rounds))]
    key = {"default": default.label, "avalanches": int(avalanches), "rounds": int(rounds), "states": sources,
           "settings": sorted({s.label for s in settings} | {default.label})}
    path = Path(outdir) / COST_FILE
    got = _stored(path, key)
    if got is not None:
        return got
    if not quiet:
        print(f"granclog tradeoff: timing {len(key['settings'])} settings, {rounds} rounds of {avalanches} "
              f"avalanches each, from the steady states of {', '.join(sources)}", file=sys.stderr, flush=True)
    runs = [load_run(Path(outdir) / s) for s in sources]
    costs = measure_costs(cfg, settings, default, [(r.engine_state, r.config_obj().seed) for r in runs],
                          avalanches, rounds)
    write_text_atomic(path, "# granclog tradeoff: CPU seconds per avalanche of each setting, per round "
                      "(alternating, in one process)\n"
                      + dump_toml({**key, "seconds_per_avalanche": costs.seconds,
                                   "moves_per_avalanche": costs.moves,
                                   "work": {lab: {"visits": w["visits"],
                                                  "moves_by_length": w["moves_by_length"]}
                                            for lab, w in costs.work.items()}}))
    return costs
