"""``granclog plan PATH --target rho=0.02,p1=0.01``: the seeds and avalanches a target needs.

From a pilot (a sweep or trade-off study folder, a folder of run files, or one
run file): per setting (or hole), the between-seed variance, the within-run
variance with ``tau_int`` and the CPU time per seed and per avalanche
(:mod:`granclog.analysis.plan`); then, per target, the cheapest (seeds,
measured avalanches per seed) whose predicted 95% interval reaches it (with
the ``--confidence`` upper bound on the between-seed variance), its
core-hours, and the command that extends the pilot to it: a command extends
runs and never shortens them, so its size is the cheapest with no fewer seeds
and avalanches a seed than the pilot holds (a fresh start of the unconstrained
plan is named when it costs less than that adds).  A study's command gives the
axes, ties and reference of its ``tradeoff.toml``
(:func:`granclog.runner.tradeoff.read_study_file`).  A sweep or study
folder gets one command for all its holes or settings, of the largest seeds
and avalanches any needs and never fewer than the folder lists: its
``sweep.toml`` (``tradeoff.toml``) lists the runs of what the command names, so
a command per hole would make the folder forget the other holes' runs.
"""

from __future__ import annotations

import math
import re
import shlex
from pathlib import Path

import click

from .common import State, cli, common_options, warn

#: keys that do not set a run's physics or length (RESUME_EXEMPT and the seed): runs
#: that differ only in them are seeds of one setting
_NOT_GROUPED = ("seed",)


def parse_targets(text: str) -> dict:
    """``"rho=0.02,p1=0.01"`` as ``{"rho": 0.02, "p1": 0.01}``.

    The names are those of ``granclog tradeoff --tolerance`` that are means over
    avalanches (:data:`granclog.analysis.plan.PER_AVALANCHE`); a relative one
    (``rho``, ``duration``, ``moves``) is a fraction of the mean, ``p1`` a
    probability.

    Raises
    ------
    ConfigError
        Keyed ``--target``: no targets, not ``NAME=VALUE``, an unknown name,
        one that is not a mean over avalanches, a name given twice, or a value
        that is not a positive number.
    """
    from granclog.analysis.plan import PER_AVALANCHE
    from granclog.errors import ConfigError
    from granclog.runner.tradeoff.numbers import OBSERVABLES

    known = {o.name for o in OBSERVABLES}
    plannable = ", ".join(PER_AVALANCHE)
    out = {}
    for part in (p.strip() for p in (text or "").split(",") if p.strip()):
        name, eq, value = (x.strip() for x in part.partition("="))
        if not eq:
            raise ConfigError("--target", f"expected NAME=VALUE, got {part!r}")
        if name not in PER_AVALANCHE:
            why = ("is not a mean over avalanches (one value per run)" if name in known
                   else "unknown observable")
            raise ConfigError("--target", f"{name!r} {why}; choose from {plannable}")
        if name in out:
            raise ConfigError("--target", f"{name!r} given twice")
        try:
            tol = float(value)
        except ValueError:
            tol = math.nan
        if not (math.isfinite(tol) and tol > 0):
            raise ConfigError("--target", f"{name}: expected a positive number, got {value!r}")
        out[name] = tol
    if not out:
        raise ConfigError("--target", f"no targets; give NAME=VALUE,... with NAME among {plannable}")
    return out


def _relative() -> dict:
    from granclog.runner.tradeoff.numbers import OBSERVABLES

    return {o.name: o.relative for o in OBSERVABLES}


# ------------------------------------------------------------------ the pilot


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        out.update(_flat(v, key + ".") if isinstance(v, dict) else {key: v})
    return out


def _load_pilot(path: Path) -> tuple[str, list]:
    """(kind, runs): kind ``"sweep"``, ``"study"``, ``"folder"`` or ``"file"``; unreadable
    files of a folder are skipped with a warning line."""
    import warnings

    from granclog.analysis.groups import collect_runs
    from granclog.errors import FileFormatError
    from granclog.runner.sweep_plan import SWEEP_FILE
    from granclog.runner.tradeoff.plan import STUDY_FILE

    if not path.exists():
        raise FileFormatError(f"{path}: no such file or folder")
    if path.is_dir() and not any(path.rglob("*.h5")):
        raise FileFormatError(f"{path}: no run files (*.h5)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        runs = collect_runs([path], quiet=State.quiet)
    for w in caught:
        warn(str(w.message))
    if not runs:
        raise FileFormatError(f"{path}: no run files (*.h5)")
    if path.is_file():
        return "file", runs
    kind = "sweep" if (path / SWEEP_FILE).is_file() else "study" if (path / STUDY_FILE).is_file() else "folder"
    return kind, runs


def _groups(runs) -> list[tuple[dict, list]]:
    """Runs grouped by every config key but the seed and what a resume may change
    (and by model version): [(flat config of the first, runs)]."""
    from granclog.config import RESUME_EXEMPT

    out: dict = {}
    for r in runs:
        flat = _flat(r.config)
        key = (r.model_version,) + tuple(sorted((k, repr(v)) for k, v in flat.items()
                                                if k not in _NOT_GROUPED and k not in RESUME_EXEMPT))
        out.setdefault(key, (flat, []))[1].append(r)
    return list(out.values())


def _label(flat: dict, all_flats: list) -> str:
    """The keys in which this group differs from the others (``hole.R=1.0``)."""
    from granclog.config import RESUME_EXEMPT

    keys = [k for k in flat if k not in _NOT_GROUPED and k not in RESUME_EXEMPT
            and any(f.get(k) != flat[k] for f in all_flats)]
    if not keys:
        keys = ["grains.N", "bin.Lx", "hole.R"]
    return " ".join(f"{k}={flat[k]!r}" if isinstance(flat[k], (str, float)) else f"{k}={flat[k]}" for k in keys)


# ------------------------------------------------------------------ the command that extends it


def _toml_value(v) -> str:
    """``v`` as a one-line TOML value (a list as ``[1.0, 1.5]``)."""
    import tomli_w

    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(map(_toml_value, v)) + "]"
    return tomli_w.dumps({"v": v}).strip()[len("v = "):]


def _sets(cfg, skip=()) -> list[str]:
    """``--set`` items that turn the default scene into ``cfg`` (the keys it changes, and
    ``hole.R`` always)."""
    from granclog.config import load_config

    base = load_config(None).flat()
    return [f"--set {shlex.quote(f'{k}={_toml_value(v)}')}" for k, v in cfg.flat().items()
            if k not in skip and (v != base.get(k) or k == "hole.R")]


def _described(path: Path, name: str) -> dict:
    from granclog.config import tomllib

    return tomllib.loads((path / name).read_text(encoding="utf-8"))


def _index(path: Path) -> int | None:
    """The seed index k of a sweep's or study's run file ``seed=<k>.h5``."""
    m = re.fullmatch(r"seed=(\d+)\.h5", path.name)
    return int(m.group(1)) if m else None


def _folder_file(kind: str) -> str:
    from granclog.runner.sweep_plan import SWEEP_FILE
    from granclog.runner.tradeoff.plan import STUDY_FILE

    return SWEEP_FILE if kind == "sweep" else STUDY_FILE


def least_seeds(kind: str, path: Path, runs) -> int:
    """The seeds a sweep's or study's command must keep, so that its description file
    lists every run: those it lists now, and every run file's index (1 otherwise)."""
    if kind not in ("sweep", "study"):
        return 1
    d = _described(path, _folder_file(kind))
    idx = [int(r["index"]) for r in d.get("runs", [])] + [_index(r.path) for r in runs]
    return max([int(d.get("seeds", 1))] + [i + 1 for i in idx if i is not None])


def _hole_sizes(described: dict, runs) -> list[float]:
    """Every hole size of a sweep folder: its config's, its listed runs' and its run files'."""
    R = described["config"]["hole"]["R"]
    return list(dict.fromkeys([float(x) for x in (R if isinstance(R, list) else [R])]
                              + [float(r["R"]) for r in described.get("runs", [])]
                              + [float(r.config["hole"]["R"]) for r in runs]))


def unlisted(kind: str, path: Path, runs, blocks) -> list[str]:
    """The folders (``R=2.0``) of a sweep's or study's runs that no plan is made for."""
    if kind not in ("sweep", "study"):
        return []
    from granclog.runner.sweep_plan import format_R

    d = _described(path, _folder_file(kind))
    listed = [Path(r["path"]).parent.as_posix() for r in d.get("runs", [])]
    listed += [f"R={format_R(R)}" for R in _hole_sizes(d, runs)] if kind == "sweep" else []
    mine = {Path(where).name for _, where, *_ in blocks}
    return [w for w in dict.fromkeys(listed) if w not in mine]


def extend_command(kind: str, path: Path, runs, K: int, A: int) -> tuple[str | None, str]:
    """(command, note): what extends the pilot's ``runs`` (a sweep's or study's: all of
    them, every hole or setting at once) to K seeds of A avalanches, or (None, why not)."""
    from granclog import MODEL_VERSION

    old = sorted({r.model_version for r in runs if r.model_version != MODEL_VERSION})
    if old:
        return None, (f"made by model version {', '.join(map(str, old))}; this granclog runs model "
                      f"{MODEL_VERSION} and cannot extend it")
    first = runs[0]
    cfg = first.config_obj()
    q = shlex.quote
    if kind == "sweep":
        d = _described(path, _folder_file(kind))
        Rs = _hole_sizes(d, runs)
        cfg = cfg.with_values(seed=int(d["root_seed"]), **{"hole.R": Rs if len(Rs) > 1 else Rs[0]})
        return (" ".join(["granclog sweep default", *_sets(cfg, ("protocol.avalanches",)),
                          f"--set protocol.avalanches={A}", "-o", q(str(path)), f"--seeds {K}"]),
                "every hole at once (sweep.toml lists the runs of the holes a sweep is given): the "
                "largest seeds and avalanches any hole needs; runs the seeds a hole lacks and extends "
                "the finished ones")
    if kind == "study":
        from granclog.errors import ConfigError
        from granclog.runner.tradeoff import axis_options, read_study_file, reference_options

        try:
            study = read_study_file(path)
        except ConfigError as exc:
            return None, f"{exc.key}: {exc.message}"
        axes = axis_options(study.axes) + reference_options(study.settings, study.axes, study.reference)
        return (" ".join(["granclog tradeoff default", *_sets(study.cfg, ("protocol.avalanches",)),
                          *map(q, axes), "-o", q(str(path)), f"--seeds {K} --avalanches {A}"]),
                "every setting of the study at once (it compares them seed by seed), with its axes, ties "
                "and reference: the largest seeds and avalanches any setting needs")
    if kind == "file" and len(runs) == 1:
        from granclog.runner.sweep_plan import format_R

        new = Path(first.path.stem + "_plan")
        seed0 = new / f"R={format_R(cfg.hole.R)}" / "seed=0.h5"
        return (f"mkdir -p {q(str(seed0.parent))} && cp {q(str(first.path))} {q(str(seed0))} && "
                + " ".join(["granclog sweep default", *_sets(cfg, ("protocol.avalanches",)),
                            f"--set protocol.avalanches={A}", "-o", q(str(new)), f"--seeds {K}"]),
                f"a sweep whose seed 0 is a copy of {first.path} (the same seed): it extends the "
                "copy and runs the other seeds")
    return None, ("the runs are not a sweep's or a study's (no sweep.toml or tradeoff.toml), so no "
                  "command adds seeds to them; run a sweep of the planned size")


# ------------------------------------------------------------------ one setting


def plan_group(runs, targets: dict, relative: dict, confidence: float, least=(1, 0)) -> dict:
    """The numbers of one setting: decompositions (with the upper bound on sigma_b^2 at
    ``confidence`` that the plans use), costs, one plan per target and one for all (``all``:
    a fresh start), and the plan for all of at least ``least`` = (seeds, avalanches a seed),
    what the pilot holds (``extend``: a command extends runs, never shortens them)."""
    from granclog.analysis import plan as pl

    comps = {name: pl.decompose(pl.per_avalanche(runs, name), confidence=confidence) for name in targets}
    cost = pl.seed_costs(runs)
    timed = cost is not None
    if not timed:
        cost = pl.SeedCost(0.0, 1.0, 0)  # no wall time: minimise seeds x avalanches
    a_min = pl.min_avalanches(comps.values())
    h = {n: tol * abs(comps[n].mean) if relative[n] else tol for n, tol in targets.items()}
    rows = []
    for name in targets:
        best = pl.cheapest([(comps[name], h[name])], cost, a_min=a_min)
        rows.append({"target": name, "tolerance": targets[name], "relative": relative[name],
                     "half_width_target": h[name], "plan": best,
                     "notes": _notes(comps[name], h[name], best)})
    every = [(comps[n], h[n]) for n in targets]
    both = pl.cheapest(every, cost, a_min=a_min)
    ext = pl.cheapest(every, cost, k_min=max(pl.MIN_PLAN_SEEDS, least[0]), a_min=max(a_min, least[1]))
    return {"comps": comps, "cost": cost if timed else None, "unit": cost, "a_min": a_min, "h": h, "rows": rows,
            "all": both, "extend": ext}


def _notes(comp, h, best) -> list[str]:
    from granclog.analysis import plan as pl

    notes = []
    if not comp.estimated:
        notes.append(f"sigma_b^2 not estimated ({comp.seeds} seed{'s' if comp.seeds != 1 else ''}; "
                     f"{pl.MIN_SEEDS} or more needed): taken as 0, so this is a lower bound")
    if comp.batches_short:
        notes.append("the pilot's runs are short for their tau_int: the within-run variance may be low")
    if best is None:
        notes.append(f"not reachable with up to {pl.MAX_PLAN_SEEDS} seeds")
        return notes
    if comp.estimated:
        floor = float(pl.t975(comp.seeds - 1) * math.sqrt(comp.b2() / comp.seeds))
        if floor > h:
            notes.append(f"with the pilot's {comp.seeds} seeds no number of avalanches reaches it "
                         f"(the bound on sigma_b alone gives +-{floor:.3g})")
    v = float(comp.var_seed(best.avalanches))
    share = comp.b2() / v if v > 0 else 0.0
    if share >= 0.5:
        notes.append(f"sigma_b^2 (its bound) is {100 * share:.0f}% of a seed's variance: more avalanches "
                     "barely help, more seeds do")
    if v == 0:
        notes.append("the pilot shows no variance at all")
    return notes


def _added(g, runs, K: int, A: int, unit: bool = False) -> float | None:
    """CPU seconds that take a setting's ``runs`` to K seeds of A avalanches (None: untimed;
    ``unit``: in the units the plans minimise, avalanches when untimed)."""
    c = g["unit"] if unit else g["cost"]
    if c is None:
        return None
    return max(K - len(runs), 0) * (c.setup + A * c.aval) + sum(A - r.n_measured for r in runs) * c.aval


def pilot_size(kind: str, path: Path, runs) -> tuple[int, int]:
    """(seeds, avalanches a seed) the pilot holds, below which no command can go: the seeds its
    description file lists (:func:`least_seeds`) and its longest run's measured avalanches."""
    return least_seeds(kind, path, runs), max(r.n_measured for r in runs)


def _fresh(blocks, ext_units: float) -> dict | None:
    """A fresh start (a new folder) of the largest unconstrained plan any setting needs, when it
    costs less than extending the pilot (``ext_units``, in the plans' units): its size, its CPU
    seconds (None: untimed) and ``units``."""
    plans = [g["all"] for _, _, _, g, *_ in blocks if g["all"] is not None]
    if len(plans) < len(blocks):
        return None
    K, A = max(p.seeds for p in plans), max(p.avalanches for p in plans)
    units = sum(float(g["unit"].seconds(K, A)) for _, _, _, g, *_ in blocks)
    if not units < ext_units:
        return None
    timed = [g["cost"] is not None for _, _, _, g, *_ in blocks]
    if any(timed) and not all(timed):
        return None  # seconds and avalanches do not add up
    return {"seeds": K, "avalanches": A, "seconds": units if all(timed) else None, "units": units}


def extension(kind: str, path: Path, blocks, runs) -> dict:
    """Extending the pilot to at least each planned setting's plan, in one command.

    ``blocks`` are ``[(label, where, runs, numbers of plan_group, ...)]``; ``runs`` every
    run file of the pilot: the size never drops below what they hold (seeds listed, seed
    indices, measured avalanches).  Returns the size, the added CPU seconds (None when
    untimed), per setting label what it needs, its added CPU seconds and its predicted
    half-widths by target (``groups``), the folders listed without a plan
    (``unplanned``), and the command (None: why not).
    """
    from granclog.analysis import plan as pl

    least = pilot_size(kind, path, runs)
    planned = [g["extend"] for _, _, _, g, *_ in blocks if g["extend"] is not None]
    K = max([p.seeds for p in planned] + [len(use) for _, _, use, *_ in blocks] + [least[0]])
    A = max([p.avalanches for p in planned] + [least[1]])
    groups = {}
    size = (lambda p: None if p is None else [p.seeds, p.avalanches])
    for label, _, use, g, *_ in blocks:
        groups[label] = {"needs": size(g["extend"]), "fresh": size(g["all"]),
                         "seconds_added": _added(g, use, K, A),
                         "half_widths": {n: float(pl.half_width(c, K, A)) for n, c in g["comps"].items()}}
    secs = [x["seconds_added"] for x in groups.values()]
    cmd, note = extend_command(kind, path, runs, K, A)
    fresh = _fresh(blocks, sum(_added(g, use, K, A, unit=True) for _, _, use, g, *_ in blocks))
    return {"seeds": K, "avalanches": A, "least": {"seeds": least[0], "avalanches": least[1]},
            "seconds_added": None if None in secs else sum(secs), "command": cmd, "note": note, "groups": groups,
            "fresh": fresh, "unplanned": unlisted(kind, path, runs, blocks)}


# ------------------------------------------------------------------ output


def _g(x, digits: int = 3) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def _hw(row, x) -> str:
    if row["relative"]:
        return f"{_g(x)} ({_g(100 * x / (row['half_width_target'] / row['tolerance']), 2)}%)"
    return _g(x)


def _target_text(name, tol, relative) -> str:
    return f"{name} {100 * tol:g}%" if relative else f"{name} {tol:g}"


def _predicted(ext, label, rows) -> str:
    hw = ext["groups"][label]["half_widths"]
    return ", ".join(f"{r['target']} +-{_hw(r, hw[r['target']])}" for r in rows)


def _extend_lines(ext, what: str, rows_of: dict) -> list[str]:
    """The lines of an extension: its size and cost, the command, and the predicted
    half-widths (per setting, with what each needs and what the command gives it,
    when it extends several)."""
    more = f", adds {_g(ext['seconds_added'] / 3600)} core-hours" if ext["seconds_added"] is not None else ""
    single = len(rows_of) == 1 and not ext["unplanned"]
    size = f"{ext['seeds']} seeds x {ext['avalanches']} avalanches"
    n = ext["least"]["seeds"]
    least = f"the pilot's {n} seed{'s' if n != 1 else ''} x {ext['least']['avalanches']} avalanches"
    head = (f"  extend {what}to {size} (planned with no fewer than {least}: it extends runs, never shortens "
            f"them){more}" + (f"; predicted {_predicted(ext, *next(iter(rows_of.items())))}" if single else ""))
    out = [head + ":", f"    {ext['command'] or ext['note']}"] + ([f"    ({ext['note']})"] if ext["command"] else [])
    out += _fresh_lines(ext)
    if single:
        return out
    for label, rows in rows_of.items():
        x = ext["groups"][label]
        needs = "not reachable" if x["needs"] is None else "{} x {}".format(*x["needs"])
        if x["fresh"] is not None and x["fresh"] != x["needs"]:
            needs += " (a fresh start {} x {})".format(*x["fresh"])
        adds = f", adds {_g(x['seconds_added'] / 3600)} core-hours" if x["seconds_added"] is not None else ""
        out.append(f"  {label}: needs {needs}; gets {ext['seeds']} x {ext['avalanches']}{adds}; predicted "
                   f"{_predicted(ext, label, rows)}")
    return out + [f"  {w}: no plan (no run file with 2 or more measured avalanches); gets {ext['seeds']} x "
                  f"{ext['avalanches']}, core-hours not counted" for w in ext["unplanned"]]


def _fresh_lines(ext) -> list[str]:
    """The line of a fresh start cheaper than the extension, if there is one."""
    f = ext["fresh"]
    if f is None:
        return []
    if f["seconds"] is None:
        cost = f"{_g(f['units'])} measured avalanches in all, less than the extension adds"
    else:
        cost = (f"{_g(f['seconds'] / 3600)} core-hours, less than the {_g(ext['seconds_added'] / 3600)} "
                "the extension adds")
    return [f"  a fresh start (in a new folder) is cheaper: {f['seeds']} seeds x {f['avalanches']} avalanches (the "
            f"plans above, free of the pilot's size), {cost}"]


def _b2_text(c) -> str:
    """sigma_b^2: its point estimate and the upper bound the plans use."""
    if not c.estimated:
        return "sigma_b^2 not estimated (taken as 0)"
    point = "0 (clipped from " + _g(c.sigma_b2_raw) + ")" if c.sigma_b2_raw < 0 else _g(c.sigma_b2)
    return f"sigma_b^2 {point}, {100 * c.confidence:g}% upper bound {_g(c.sigma_b2_upper)}"


def _lines(label, where, runs, g, ext) -> list[str]:
    ns = sorted({r.n_measured for r in runs})
    out = [f"{label}: {len(runs)} seed{'s' if len(runs) != 1 else ''} x "
           f"{'-'.join(map(str, [ns[0], ns[-1]] if len(ns) > 1 else ns))} avalanches ({where})"]
    conf = next(iter(g["comps"].values())).confidence
    for name, c in g["comps"].items():
        out.append(f"  {name:8s} mean {_g(c.mean, 4)}  {_b2_text(c)}  sigma_w^2 {_g(c.sigma_w2)}  tau_int "
                   f"{_g(c.tau_int)} (batch means {_g(c.tau_batch)})  Var(seed mean) = "
                   f"{_g(c.b2())} + {_g(c.g)}/A")
    out.append(f"  (the plans use the {100 * conf:g}% upper bound on sigma_b^2, not its point estimate: "
               f"--confidence {conf:g})")
    cost = g["cost"]
    if cost is None:
        out.append("  cost     no wall time recorded: plans minimise seeds x avalanches, core-hours unknown")
    else:
        out.append(f"  cost     a seed: {_g(cost.setup)} s set-up + {_g(cost.aval)} s per avalanche "
                   f"(from the wall time of {cost.runs} run{'s' if cost.runs != 1 else ''}; see below)")
    out.append(f"  {'target':12s} {'seeds':>6s} {'avalanches':>10s} {'95% half-width':>18s} {'core-hours':>10s}")
    rows = list(g["rows"])
    if len(rows) > 1:
        rows.append({"target": "all", "plan": g["all"], "notes": []})
    for row in rows:
        p = row["plan"]
        text = "all" if row["target"] == "all" else _target_text(row["target"], row["tolerance"], row["relative"])
        notes = f"  {'; '.join(row['notes'])}" if row["notes"] else ""
        if p is None:
            out.append(f"  {text:12s} {'-':>6s} {'-':>10s} {'-':>18s} {'-':>10s}" + notes)
            continue
        hw = (", ".join(f"{r['target']} {_hw(r, x)}" for r, x in zip(g["rows"], p.half_widths))
              if row["target"] == "all" else _hw(row, p.half_widths[0]))
        ch = _g(p.seconds / 3600) if cost is not None else "-"
        out.append(f"  {text:12s} {p.seeds:6d} {p.avalanches:10d} {hw:>18s} {ch:>10s}" + notes)
    out.append(f"  (at least {g['a_min']} avalanches a seed: one batch of 5 tau_int)")
    return out + (_extend_lines(ext, "", {label: g["rows"]}) if ext else [])


def _core_hours(ext) -> dict:
    """An extension for JSON: its added CPU time in core-hours, in all and per setting."""
    def ch(s):
        return None if s is None else s / 3600

    groups = {k: {**{a: b for a, b in v.items() if a != "seconds_added"}, "core_hours_added": ch(v["seconds_added"])}
              for k, v in ext["groups"].items()}
    fresh = ext["fresh"] and {**{k: v for k, v in ext["fresh"].items() if k != "seconds"},
                              "core_hours": ch(ext["fresh"]["seconds"])}
    return {**{k: v for k, v in ext.items() if k != "seconds_added"}, "groups": groups, "fresh": fresh,
            "core_hours_added": ch(ext["seconds_added"])}


def _record(label, where, runs, g, ext) -> dict:
    from dataclasses import asdict

    from .report import jsonable

    comps = {n: {**asdict(c), "estimated": c.estimated, "tau_batch": c.tau_batch, "sigma_b2_planned": c.b2()}
             for n, c in g["comps"].items()}
    plan = (lambda p: None if p is None else {**asdict(p), "core_hours": p.seconds / 3600 if g["cost"] else None})
    rec = {"group": label, "where": where, "seeds": len(runs), "avalanches": [r.n_measured for r in runs],
           "observables": comps, "cost": None if g["cost"] is None else asdict(g["cost"]),
           "min_avalanches": g["a_min"],
           "targets": [{"target": r["target"], "tolerance": r["tolerance"], "relative": r["relative"],
                        "half_width_target": r["half_width_target"], "plan": plan(r["plan"]), "notes": r["notes"]}
                       for r in g["rows"]],
           "all": plan(g["all"]), "extend_plan": plan(g["extend"])}
    if ext is not None:
        rec["extend"] = _core_hours(ext)
    return jsonable(rec)


def _plan_groups(kind, path, runs, targets, confidence) -> list[tuple]:
    """(label, where, runs, numbers, extension or None) per setting of the pilot; a
    sweep's or study's settings get no extension of their own (one extends them all)."""
    relative = _relative()
    whole = pilot_size(kind, path, runs)  # a sweep's or study's one command extends every setting
    groups = _groups(runs)
    flats = [f for f, _ in groups]
    blocks = []
    for flat, members in groups:
        label = _label(flat, flats)
        where = str(members[0].path.parent if kind in ("sweep", "study") else path)
        use = [r for r in members if r.n_measured >= 2]
        if len(use) < len(members):
            warn(f"{label}: {len(members) - len(use)} run file(s) with fewer than 2 measured avalanches left out")
        if not use:
            continue
        unfinished = sum(r.stage != "done" for r in use)
        if unfinished:
            warn(f"{label}: {unfinished} of {len(use)} runs unfinished; planned from what they measured so far")
        least = whole if kind in ("sweep", "study") else pilot_size(kind, path, members)
        g = plan_group(use, targets, relative, confidence, least)
        own = g["extend"] is not None and kind not in ("sweep", "study")
        ext = extension(kind, path, [(label, where, use, g)], members) if own else None
        blocks.append((label, where, use, g, ext))
    if not blocks:
        from granclog.errors import FileFormatError

        raise FileFormatError(f"{path}: no run file with 2 or more measured avalanches")
    return blocks


def _confidence(value: float) -> float:
    from granclog.errors import ConfigError

    if not 0 < value < 1:
        raise ConfigError("--confidence", f"expected a number between 0 and 1 (exclusive), got {value:g}")
    return value


@cli.command("plan")
@click.argument("path", type=click.Path())
@click.option("--target", "target", required=True, metavar="NAME=VALUE,...",
              help="Half-widths of the 95% intervals to reach, e.g. rho=0.02,p1=0.01 (relative for rho, duration, "
                   "moves: 0.02 is 2% of the mean; p1 absolute).")
@click.option("--confidence", type=float, default=None, metavar="C",
              help="Plan with the one-sided C upper confidence bound on the between-seed variance sigma_b^2 "
                   "(default 0.8; 0.5 is about the point estimate).")
@click.option("--json", "as_json", is_flag=True, help="One JSON object.")
@common_options
def plan_cmd(path, target, confidence, as_json):
    """How many seeds and avalanches reach a target interval, from the pilot PATH.

    PATH is a sweep or trade-off study folder, a folder of run files or a run
    file. Per setting (hole), the between-seed and within-run variances and the
    cost of a seed, and per target the cheapest (seeds, avalanches per seed),
    its core-hours and the command that extends the pilot to it (a sweep's or
    study's: one command for all its holes or settings).
    """
    import json

    from granclog.analysis.plan import CONFIDENCE, COST_SOURCE

    targets = parse_targets(target)
    confidence = _confidence(CONFIDENCE if confidence is None else confidence)
    path = Path(path)
    kind, runs = _load_pilot(path)
    blocks = _plan_groups(kind, path, runs, targets, confidence)
    whole = None
    if kind in ("sweep", "study") and any(b[3]["extend"] is not None for b in blocks):
        whole = extension(kind, path, blocks, runs)
    if as_json:
        doc = {"path": str(path), "kind": kind, "targets": targets, "confidence": confidence,
               "groups": [_record(*b) for b in blocks]}
        if whole:
            doc["extend"] = _core_hours(whole)
        click.echo(json.dumps(doc))
        return
    out = []
    for b in blocks:
        out += _lines(*b) + [""]
    if whole:
        what = "every hole " if kind == "sweep" else "every setting "
        out += [f"{kind}: one command for all:",
                *_extend_lines(whole, what, {label: g["rows"] for label, _, _, g, _ in blocks}), ""]
    elif kind in ("sweep", "study"):
        out += [f"{kind}: no setting reaches its targets, so no command", ""]
    click.echo("\n".join(out + [f"cost: {COST_SOURCE}; core-hours are K x (set-up + A x per avalanche)"]))
