"""Tolerances, the cheapest setting within them, and the study's table and CSV.

``--tolerance rho=0.02,p1=0.01`` bounds the deviation of each named
observable from the limit: a setting is *within tolerance* when, for every
name, the 95% interval of its deviation lies inside ``[-tol, +tol]``.  The
units are those of the deviation columns: a fraction of the limit's value for
the relative observables (``rho``, ``duration``, ``moves``, ``peak60``,
``peak120``, ``background``: ``rho=0.02`` is 2%), the observable's own units
for the others (``p1``: a probability, ``alpha`` and ``slope``: exponents,
``phi``: a packing fraction).  A name given twice is refused.

The choice: among the settings within tolerance, the one of least cost whose
cost range lies wholly below the reference's (*shown cheaper*); when none is,
the reference, naming the cheapest one within tolerance that is *not shown
cheaper*.  An observable that no run measured (no contact-angle sample within
the run, say) is reported as *no data*, not as "none within".
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from granclog.errors import ConfigError

from .axes import STEP_KEYS, parse_pairs
from .numbers import OBSERVABLES, Estimate

__all__ = ["TradeoffRow", "parse_tolerance", "within", "no_data", "shown_cheaper", "cheapest", "choice_line",
           "work_columns", "work_fractions", "work_table", "format_tables", "columns", "write_csv"]

#: the columns of every row before the axis keys' and the observables'
BASE_COLUMNS = ("label", "delta", "epsilon", "eta", "eta_used", "reference", "deviation", "seeds", "avalanches",
                "truncated", "cost_unit", "cost_ratio", "cost_ratio_lo", "cost_ratio_hi", "cpu_ms_per_aval",
                "segment_moves_per_aval", "wall_s_per_seed", "wall_s_per_seed_lo", "wall_s_per_seed_hi",
                "burnin_avalanches_per_seed")


@dataclass(frozen=True)
class TradeoffRow:
    """One setting of a study: what it costs and what it measures (a line of the tables and the CSV).

    Attributes
    ----------
    label : str
        The setting's label (its folder).
    axis_values : dict
        Config key -> the setting's value, for every axis key.
    delta, epsilon, eta, eta_used : float
        The step's keys (``eta_used``: the shortest move the engine uses).
    reference : bool
        Whether it is the reference.
    deviation : str
        How its deviation was estimated: ``paired``, ``unpaired``, or ``ref``.
    seeds, avalanches, truncated : int
        Its seeds, avalanches per seed, and avalanches cut at max_steps.
    cost_unit : str
        The setting whose CPU time per avalanche is the unit of cost.
    cost_ratio, cost_ratio_lo, cost_ratio_hi : float
        The cost ratio with its range; ``cpu_ms_per_aval`` its CPU milliseconds per avalanche.
    segment_moves_per_aval : float
        Grain moves per avalanche of the timing segments.
    wall_s_per_seed, wall_s_per_seed_lo, wall_s_per_seed_hi, burnin_avalanches_per_seed : float
        Mean [min, max] over its seeds of the wall seconds each run file records, and the
        mean of the burn-in avalanches.
    work : dict
        :func:`work_fractions` by :func:`work_columns`.
    observables : dict
        Observable name -> :class:`~.numbers.Estimate`.
    series, point, order, point_name
        Where it sits in the figure (its line, its text on it, its place along it, the
        line axis' keys).

    ``row[column]`` (and ``row.get``) reads a value by its CSV column name (:meth:`columns`),
    as the figure does.
    """

    label: str
    axis_values: dict
    delta: float
    epsilon: float
    eta: float
    eta_used: float
    reference: bool
    deviation: str
    seeds: int
    avalanches: int
    truncated: int
    cost_unit: str
    cost_ratio: float
    cost_ratio_lo: float
    cost_ratio_hi: float
    cpu_ms_per_aval: float
    segment_moves_per_aval: float
    wall_s_per_seed: float
    wall_s_per_seed_lo: float
    wall_s_per_seed_hi: float
    burnin_avalanches_per_seed: float
    work: dict
    observables: dict
    series: str
    point: str
    order: int
    point_name: str

    def columns(self) -> dict:
        """Every value by its column name: the fields, the axis keys, the work columns and
        six per observable (``rho``, ``rho_lo``, ... ``rho_dev_hi``)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name not in ("axis_values", "work", "observables")}
        out.update(self.axis_values)
        out.update(self.work)
        for name, e in self.observables.items():
            out.update(e.columns(name))
        return out

    def __getitem__(self, column: str):
        return self.columns()[column]

    def get(self, column: str, default=None):
        return self.columns().get(column, default)


def parse_tolerance(text: str | None, observables) -> dict:
    """``"rho=0.02,p1=0.01"`` as ``{"rho": 0.02, "p1": 0.01}``, checked against the study.

    Parameters
    ----------
    text : str or None
        The value of ``--tolerance`` (None or empty: no tolerance).
    observables : sequence of Observable
        The observables the study measures.

    Returns
    -------
    dict of str to float

    Raises
    ------
    ConfigError
        Keyed ``--tolerance``: not ``NAME=VALUE,...``, a name given twice, an
        unknown name, a value that is not a positive number, or an observable
        the config does not measure (naming the ``measure.*`` key that turns it on).
    """
    known = {o.name: o for o in OBSERVABLES}
    measured = {o.name for o in observables}
    out = {}
    for name, value in parse_pairs("--tolerance", text):
        if name not in known:
            raise ConfigError("--tolerance", f"unknown observable {name!r}; choose from {', '.join(known)}")
        if name not in measured:
            why = (f"is measured only with measure.{known[name].needs} = true" if known[name].needs
                   else "is not measured: no grain can pass the hole (hole.R < grains.radius, or "
                        "hole.R = 0 with hole.edge = 'line')")
            raise ConfigError("--tolerance", f"{name!r} {why}")
        try:
            tol = float(value)
        except ValueError:
            tol = float("nan")
        if not (math.isfinite(tol) and tol > 0):
            raise ConfigError("--tolerance", f"{name}: expected a positive number, got {value!r}")
        out[name] = tol
    return out


def within(row: TradeoffRow, tolerance: dict) -> bool:
    """Whether the deviation interval of every observable of ``tolerance`` lies inside ``±tol``."""
    for name, tol in tolerance.items():
        lo, hi = row.observables[name].dev_lo, row.observables[name].dev_hi
        if not (math.isfinite(lo) and math.isfinite(hi) and -tol <= lo and hi <= tol):
            return False
    return True


def no_data(rows, name: str) -> bool:
    """Whether the reference has no value of ``name`` (so no setting has a deviation): no run
    measured it, or the reference's runs did not."""
    ref = next(r for r in rows if r.reference)
    return not math.isfinite(ref.observables[name].mean)


def shown_cheaper(row: TradeoffRow, ref: TradeoffRow) -> bool:
    """Whether ``row``'s cost range lies wholly below the reference's."""
    return row.cost_ratio_hi < ref.cost_ratio_lo


def cheapest(rows, tolerance: dict) -> TradeoffRow | None:
    """The row :func:`within` ``tolerance`` of least ``cost_ratio`` that is :func:`shown_cheaper`
    than the reference; else the reference (within by construction); None when an observable
    of ``tolerance`` has :func:`no_data` or no row is within."""
    if any(no_data(rows, name) for name in tolerance):
        return None
    ref = next(r for r in rows if r.reference)
    ok = [r for r in rows if math.isfinite(r.cost_ratio) and within(r, tolerance)]
    cheaper = [r for r in ok if not r.reference and shown_cheaper(r, ref)]
    if cheaper:
        return min(cheaper, key=lambda r: r.cost_ratio)
    return ref if ref in ok else None


def _cost(r: TradeoffRow) -> str:
    return f"{r.cost_ratio:.3g} [{r.cost_ratio_lo:.3g}, {r.cost_ratio_hi:.3g}]"


def choice_line(rows, tolerance: dict, hints: dict | None = None) -> str:
    """The sentence naming the cheapest setting within ``tolerance`` (:func:`cheapest`), or
    saying that none is, or that an observable has no data (``hints``: why, by name)."""
    tol = ", ".join(f"{k}={v:g}" for k, v in tolerance.items())
    head = f"within tolerance {tol}:"
    empty = [k for k in tolerance if no_data(rows, k)]
    if empty:
        why = "; ".join(f"{k}: {(hints or {}).get(k, 'no run has a value of it')}" for k in empty)
        return f"{head} cannot tell: no data for {', '.join(empty)} ({why})"
    best = cheapest(rows, tolerance)
    if best is None:
        return (f"{head} none (no setting's deviation interval lies inside it; more seeds "
                "narrow the intervals)")
    unit = f"x {best.cost_unit}'s CPU time per measured avalanche"
    if not best.reference:
        return f"{head} cheapest {best.label} at {_cost(best)} {unit} (shown cheaper than the reference)"
    others = sorted((r for r in rows if not r.reference and math.isfinite(r.cost_ratio)
                     and within(r, tolerance)), key=lambda r: r.cost_ratio)
    if not others:
        return f"{head} the reference itself, {best.label} (no other setting is shown to be within it)"
    o = others[0]
    return (f"{head} the reference {best.label} ({_cost(best)}): {o.label} is within it at "
            f"{_cost(o)} {unit}, not shown cheaper (its cost range reaches the reference's)")


def _tally_layout() -> tuple[tuple, tuple]:
    """The engine's visit outcomes (``geometry.ST_NAMES``) and move length edges
    (``tally.MOVE_LENGTH_EDGES``), imported only when a study reports (numba)."""
    from granclog.engine.geometry import ST_NAMES
    from granclog.engine.tally import MOVE_LENGTH_EDGES

    return ST_NAMES, MOVE_LENGTH_EDGES


def work_columns() -> list[str]:
    """Where the work goes, from the timing segments (:func:`work_fractions`): the fraction
    of visits of each outcome (``visit_rest`` ...), and of falls and rolls shorter than
    each edge of the engine's move length bins (``moves_below_1e-09`` ...)."""
    visits, edges = _tally_layout()
    return [*(f"visit_{v}" for v in visits), *(f"moves_below_{e:g}" for e in edges)]


def work_fractions(work: dict) -> dict:
    """:func:`work_columns` from a work tally (:meth:`granclog.engine.Engine.tally`; NaN when empty)."""
    nan = float("nan")
    names, edges = _tally_layout()
    visits = work.get("visits", {})
    nv = sum(visits.values())
    out = {f"visit_{v}": visits.get(v, 0) / nv if nv else nan for v in names}
    lengths = np.asarray(work.get("moves_by_length", []), dtype=float)
    below = np.cumsum(lengths)[:len(edges)] / lengths.sum() if lengths.sum() else [nan] * len(edges)
    out.update({f"moves_below_{e:g}": float(b) for e, b in zip(edges, below)})
    return out


def work_table(settings) -> str:
    """The table of where the work goes: one line per setting, given as (label, grain moves per
    avalanche of the timing segments, :func:`work_fractions`)."""
    names, edges = _tally_layout()
    head = ["setting", "segment moves/aval", *(f"{v} %" for v in names), *(f"move < {e:g} %" for e in edges)]
    lines = [[label, f"{moves:.4g}", *(f"{100 * work[c]:.3g}" if math.isfinite(work[c]) else "-"
                                       for c in work_columns())] for label, moves, work in settings]
    return ("where the work goes (the timing segments): segment moves/aval counts the grain moves per "
            "avalanche of the timing segments only (a short sample from a few final piles; the values table's "
            "moves/aval counts every measured avalanche of the runs); visits by outcome, % of all visits; "
            "falls and rolls shorter than each length, % of all falls and rolls\n" + _grid(head, lines))


def plus_minus(v: float, lo: float, hi: float, scale: float = 1.0, sign: bool = False, unit: str = "") -> str:
    """``v±h`` (h the half-width of the symmetric interval) to two significant digits of h."""
    if not math.isfinite(v):
        return "-"
    v, h = v * scale, (hi - lo) / 2 * scale
    plus = "+" if sign else ""
    if not (math.isfinite(h) and h > 0):
        return f"{v:{plus}.4g}" + ("±0" if h == 0 else "") + unit
    d = max(0, 1 - math.floor(math.log10(h)))
    if d > 6:  # a small quantity (a length of order epsilon): in powers of ten
        return f"{v:{plus}.{max(1, math.floor(math.log10(abs(v) / h)) + 1) if v else 1}e}±{h:.1e}{unit}"
    return f"{v:{plus}.{d}f}±{h:.{d}f}{unit}"


def _grid(head, lines) -> str:
    w = [max(len(h), *(len(ln[i]) for ln in lines)) for i, h in enumerate(head)]
    return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(ln)).rstrip() for ln in [head, *lines])


def _range(v: float, lo: float, hi: float) -> str:
    return f"{v:.3g} [{lo:.3g}, {hi:.3g}]" if math.isfinite(v) else "-"


def format_tables(rows, observables, tolerance: dict, hints: dict | None = None) -> str:
    """The tables: each setting's values (mean ± 95% half-width over the seeds) with its costs,
    its deviations from the reference (relative ones in %, each paired or unpaired) with
    its cost and, given a tolerance, whether it is within it; then the choice
    (:func:`choice_line`, ``hints`` saying why an observable has no data) and
    where the work goes."""
    ref = next(r for r in rows if r.reference)
    unit = rows[0].cost_unit
    cost = [_cost(r) for r in rows]
    wall = [_range(r.wall_s_per_seed, r.wall_s_per_seed_lo, r.wall_s_per_seed_hi) for r in rows]
    values, devs = [], []
    for r, c, w in zip(rows, cost, wall):
        est = [r.observables[o.name] for o in observables]
        values.append([r.label, str(r.seeds), c, w] + [plus_minus(e.mean, e.lo, e.hi) for e in est])
        line = [r.label, r.deviation, c] + [
            "ref" if r.reference else plus_minus(e.dev, e.dev_lo, e.dev_hi, 100.0 if o.relative else 1.0, True,
                                                 "%" if o.relative else "")
            for o, e in zip(observables, est)]
        devs.append(line + (["yes" if within(r, tolerance) else "no"] if tolerance else []))
    labels = [o.label for o in observables]
    out = [f"values (mean ± 95% over the seeds); cost: CPU time per measured avalanche over {unit}'s "
           "(median [range] of the timing rounds, each setting from final piles of its own scene);\n"
           "wall s/seed: mean [min, max] over the seeds of the wall-clock seconds each run file records for "
           "its deposit, burn-in and measurement together (the run files keep no CPU time per stage); "
           "moves/aval: grain moves per measured avalanche of the runs",
           _grid(["setting", "seeds", "cost", "wall s/seed"] + labels, values), "",
           f"deviation from the limit, estimated by the reference {ref.label} (± 95%;\npaired: the same "
           "scene, differences seed by seed; unpaired: another scene, Welch interval between independent "
           "seeds; relative in %)",
           _grid(["setting", "kind", "cost"] + labels + (["within"] if tolerance else []), devs)]
    if tolerance:
        out += ["", choice_line(rows, tolerance, hints)]
    return "\n".join(out + ["", work_table([(r.label, r.segment_moves_per_aval, r.work) for r in rows])])


def columns(observables, axis_keys=()) -> list[str]:
    """The CSV columns: :data:`BASE_COLUMNS`, the axis keys not among them (``grains.N``, ...),
    :func:`work_columns`, six per observable, and ``within``."""
    per = [f"{o.name}{s}" for o in observables for s in Estimate.SUFFIXES]
    keys = [k for k in axis_keys if k not in STEP_KEYS]
    return [*BASE_COLUMNS, *keys, *work_columns(), *per, "within"]


def write_csv(rows, observables, tolerance: dict, path: Path, axis_keys=()) -> None:
    """Write the rows as CSV (``within`` empty without a tolerance)."""
    cols = columns(observables, axis_keys)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            values = r.columns()
            w.writerow({**{k: values[k] for k in cols[:-1]}, "within": within(r, tolerance) if tolerance else ""})
