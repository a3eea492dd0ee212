"""What a setting costs: CPU time per measured avalanche against a unit setting, alternating.

Every setting and the unit run a short segment of ``A`` avalanches from a
steady state of their scene, one after the other in one process, and this is
repeated for several rounds in alternating order (forwards, then backwards,
...), so that a drift of the machine's speed (another job, the clock) falls on
all settings alike.  Each round gives each setting's CPU seconds per avalanche
divided by the unit's of the same round; the cost of a setting is the median
of these ratios over the rounds, reported with their range.  The unit is the
*default* (the config's own values of the axis keys) when the study has its
scene, timed even when it is not among the settings; else the reference.

Round ``i`` starts each setting from steady state ``i mod K`` of ``K`` piles
of its own scene (:attr:`~.axes.Setting.scene`: settings that differ only in
delta, epsilon and eta share them): the final piles of the seeds of the
scene's setting of least epsilon (then delta, eta).  A segment is one sample of
avalanches whose sizes are heavy-tailed, so a single pile can make a setting
look cheaper or dearer than it is (a factor of 1.5 was seen); over several
piles the median and range of the ratios show that spread.  Those piles have
no pair closer than ``2r - epsilon`` for the smallest epsilon of their scene,
so every setting of the scene accepts them.  The results go to ``OUT/cost.toml``
and are reused by a rerun of the same study (the same settings, unit,
segment length, rounds and piles), so that a resumed study prints the same
table; any change measures them all again.

The run files record no CPU time per stage, only the wall-clock seconds of
each run over all its calls (``elapsed_s``: deposit, burn-in, measurement and
checkpoints); the cost per seed is reported from those
(:func:`granclog.runner.tradeoff.summarise`).

The same segments say where the work goes: each setting's engine work tally
(:meth:`granclog.engine.Engine.tally`: visits by outcome, falls and rolls by
length), summed over its rounds.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["COST_FILE", "Costs", "alternate", "measure_costs", "pile_sources", "study_costs"]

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


def measure_costs(cfg, timed: dict, unit: str, states: dict, avalanches: int, rounds: int,
                  timer=time.process_time) -> Costs:
    """:func:`alternate` on real engines: each segment of round ``i`` runs ``avalanches``
    avalanches of its setting from ``states[label][i % len(states[label])]``.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config (unused: each setting carries its own).
    timed : dict of str to Setting
        The settings to time by label, the unit among them.
    unit : str
        The label whose cost is 1.
    states : dict of str to sequence of (dict, int)
        Per label, the steady states of its scene (:meth:`Engine.state_dict` of
        measured runs) with the seeds of their runs.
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

    def engine(label, i):
        state, seed = states[label][i % len(states[label])]
        c = timed[label].cfg
        return Engine.from_state(c.engine_params(), seed, c.measure_spec(), state)

    def prepare(label, i):
        eng = engine(label, i)

        def go():
            m0 = eng.counters["moves"]
            for _ in protocol.measure(eng, avalanches):
                pass
            return avalanches, eng.counters["moves"] - m0, eng.tally()
        return go

    engine(unit, 0).avalanche()  # load the kernels
    return alternate(prepare, list(timed), unit, rounds, timer)


def pile_sources(settings, seeds: int, rounds: int) -> dict:
    """Per scene, the run files whose final piles time its settings: seeds
    ``0 .. min(seeds, rounds) - 1`` of its setting of least (epsilon, delta, eta used).

    Returns
    -------
    dict of tuple to list of str
        Scene (:attr:`~.axes.Setting.scene`) -> paths relative to the study folder.
    """
    out = {}
    for scene in dict.fromkeys(s.scene for s in settings):
        src = min((s for s in settings if s.scene == scene), key=lambda s: (s.epsilon, s.delta, s.eta_used))
        out[scene] = [f"{src.label}/seed={k}.h5" for k in range(min(seeds, rounds))]
    return out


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


def study_costs(cfg, settings, unit, outdir, seeds: int, avalanches: int, rounds: int,
                quiet: bool = True) -> Costs:
    """The costs of a study: read from ``OUT/cost.toml`` when it was made for this set-up,
    else measured (:func:`measure_costs` from the final piles of :func:`pile_sources`,
    as many per scene as there are rounds, at most one per seed) and written there.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config.
    settings : list of Setting
        The study's settings.
    unit : Setting
        The setting whose cost is 1 (timed too when it is not among ``settings``);
        its scene is one of theirs.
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

    sources = pile_sources(settings, seeds, rounds)
    timed = {s.label: s for s in settings}
    timed.setdefault(unit.label, unit)
    key = {"default": unit.label, "avalanches": int(avalanches), "rounds": int(rounds),
           "states": [p for paths in sources.values() for p in paths], "settings": sorted(timed)}
    path = Path(outdir) / COST_FILE
    got = _stored(path, key)
    if got is not None:
        return got
    if not quiet:
        print(f"granclog tradeoff: timing {len(timed)} settings, {rounds} rounds of {avalanches} "
              f"avalanches each, from the steady states of {', '.join(key['states'])}", file=sys.stderr, flush=True)
    piles = {p: load_run(Path(outdir) / p) for p in key["states"]}
    states = {lab: [(piles[p].engine_state, piles[p].config_obj().seed) for p in sources[s.scene]]
              for lab, s in timed.items()}
    costs = measure_costs(cfg, timed, unit.label, states, avalanches, rounds)
    write_text_atomic(path, "# granclog tradeoff: CPU seconds per avalanche of each setting, per round "
                      "(alternating, in one process, each from piles of its own scene)\n"
                      + dump_toml({**key, "seconds_per_avalanche": costs.seconds,
                                   "moves_per_avalanche": costs.moves,
                                   "work": {lab: {"visits": w["visits"],
                                                  "moves_by_length": w["moves_by_length"]}
                                            for lab, w in costs.work.items()}}))
    return costs
