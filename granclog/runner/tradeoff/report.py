"""Tolerances, the cheapest setting within them, and the study's table and CSV.

``--tolerance rho=0.02,p1=0.01`` bounds the deviation of each named
observable from the limit: a setting is *within tolerance* when, for every
name, the 95% interval of its deviation lies inside ``[-tol, +tol]``.  The
units are those of the deviation columns: a fraction of the limit's value for
the relative observables (``rho``, ``duration``, ``moves``, ``peak60``,
``peak120``, ``background``: ``rho=0.02`` is 2%), the observable's own units
for the others (``p1``: a probability, ``alpha`` and ``slope``: exponents,
``phi``: a packing fraction).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from granclog.errors import ConfigError

from .numbers import OBSERVABLES

__all__ = ["parse_tolerance", "within", "cheapest", "choice_line", "work_columns", "work_fractions", "work_table",
           "format_tables",
           "columns", "write_csv"]

#: the columns of every row before the observables'
BASE_COLUMNS = ("label", "delta", "epsilon", "eta", "eta_used", "reference", "seeds", "avalanches",
                "truncated", "cost_ratio", "cost_ratio_lo", "cost_ratio_hi", "cpu_ms_per_aval",
                "segment_moves_per_aval")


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
        Keyed ``--tolerance``: not ``NAME=VALUE,...``, an unknown name, a value
        that is not a positive number, or an observable the config does not
        measure (naming the ``measure.*`` key that turns it on).
    """
    if not text:
        return {}
    known = {o.name: o for o in OBSERVABLES}
    measured = {o.name for o in observables}
    out = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        name, eq, value = (x.strip() for x in part.partition("="))
        if not eq:
            raise ConfigError("--tolerance", f"expected NAME=VALUE, got {part!r}")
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


def within(row: dict, tolerance: dict) -> bool:
    """Whether the deviation interval of every observable of ``tolerance`` lies inside ``±tol``."""
    for name, tol in tolerance.items():
        lo, hi = row[f"{name}_dev_lo"], row[f"{name}_dev_hi"]
        if not (math.isfinite(lo) and math.isfinite(hi) and -tol <= lo and hi <= tol):
            return False
    return True


def cheapest(rows, tolerance: dict) -> dict | None:
    """The row of least ``cost_ratio`` :func:`within` ``tolerance``; None when no row is."""
    ok = [r for r in rows if math.isfinite(r["cost_ratio"]) and within(r, tolerance)]
    return min(ok, key=lambda r: r["cost_ratio"]) if ok else None


def choice_line(rows, tolerance: dict) -> str:
    """The sentence naming the cheapest setting within ``tolerance``, or saying that none is."""
    tol = ", ".join(f"{k}={v:g}" for k, v in tolerance.items())
    best = cheapest(rows, tolerance)
    if best is None:
        return (f"within tolerance {tol}: none (no setting's deviation interval lies inside it; more seeds "
                "narrow the intervals)")
    note = " (the reference itself: no coarser setting is shown to be within it)" if best["reference"] else ""
    return (f"within tolerance {tol}: cheapest {best['label']} at {best['cost_ratio']:.3g} x the default's "
            f"CPU time per avalanche{note}")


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


def work_table(rows) -> str:
    """The table of where the work goes: one line per row (``label``, ``segment_moves_per_aval``
    and :func:`work_columns`)."""
    names, edges = _tally_layout()
    head = ["setting", "moves/aval", *(f"{v} %" for v in names), *(f"move < {e:g} %" for e in edges)]
    lines = [[r["label"], f"{r['segment_moves_per_aval']:.4g}",
              *(f"{100 * r[c]:.3g}" if math.isfinite(r[c]) else "-" for c in work_columns())] for r in rows]
    return ("where the work goes (the timing segments): visits by outcome, % of all visits; falls and "
            "rolls shorter than each length, % of all falls and rolls\n" + _grid(head, lines))


def _pm(v: float, lo: float, hi: float, scale: float = 1.0, sign: bool = False, unit: str = "") -> str:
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


def format_tables(rows, observables, tolerance: dict) -> str:
    """The two tables: each setting's values (mean ± 95% half-width over the seeds), and its
    deviations from the limit (relative ones in %), with its cost and, given a tolerance,
    whether it is within it; then the choice."""
    ref = next(r for r in rows if r["reference"])
    cost = [f"{r['cost_ratio']:.3g} [{r['cost_ratio_lo']:.3g}, {r['cost_ratio_hi']:.3g}]" for r in rows]
    values = [[r["label"], str(r["seeds"]), c] + [_pm(r[o.name], r[f"{o.name}_lo"], r[f"{o.name}_hi"])
                                                 for o in observables] for r, c in zip(rows, cost)]
    devs = []
    for r, c in zip(rows, cost):
        line = [r["label"], c] + [
            "ref" if r["reference"] else _pm(r[f"{o.name}_dev"], r[f"{o.name}_dev_lo"], r[f"{o.name}_dev_hi"],
                                             100.0 if o.relative else 1.0, True, "%" if o.relative else "")
            for o in observables]
        devs.append(line + (["yes" if within(r, tolerance) else "no"] if tolerance else []))
    labels = [o.label for o in observables]
    out = [f"values (mean ± 95% over the seeds); cost: CPU time per avalanche over the default's "
           f"(median [range] of the rounds)",
           _grid(["setting", "seeds", "cost"] + labels, values), "",
           f"deviation from the limit delta -> 0, epsilon -> 0, estimated by the finest setting {ref['label']} "
           "(± 95%, paired by seed; relative in %)",
           _grid(["setting", "cost"] + labels + (["within"] if tolerance else []), devs)]
    if tolerance:
        out += ["", choice_line(rows, tolerance)]
    return "\n".join(out + ["", work_table(rows)])


def columns(observables) -> list[str]:
    """The CSV columns: :data:`BASE_COLUMNS`, :func:`work_columns`, six per observable, and ``within``."""
    per = [f"{o.name}{s}" for o in observables for s in ("", "_lo", "_hi", "_dev", "_dev_lo", "_dev_hi")]
    return [*BASE_COLUMNS, *work_columns(), *per, "within"]


def write_csv(rows, observables, tolerance: dict, path: Path) -> None:
    """Write the rows as CSV (``within`` empty without a tolerance)."""
    cols = columns(observables)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({**{k: r[k] for k in cols[:-1]}, "within": within(r, tolerance) if tolerance else ""})
