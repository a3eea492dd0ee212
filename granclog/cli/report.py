"""``granclog info``: what a run file (or every run file of a folder) holds and how far it got;
:func:`info_record` is the JSON object of ``info --json``."""

from __future__ import annotations

import math
from pathlib import Path

import click

from granclog import MODEL_VERSION

from .common import cli, common_options, granclog_module


def _finite(x):
    """A float for JSON: None for NaN/inf (JSON has neither)."""
    x = float(x)
    return x if math.isfinite(x) else None


def jsonable(v):
    import numpy as np

    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return _finite(v)
    if isinstance(v, bytes):
        return v.decode(errors="replace")
    return v


def _short_batches_note(b, explain: bool = False) -> str:
    """Why the batch-means interval of ``b`` (an ``analysis.BatchDesign``) is or
    may be too narrow ("" when it is not), with what follows if ``explain``.
    Needs no scipy."""
    if not b.batches_short:
        return ""
    an = granclog_module("analysis")
    if b.batch_tau < an.MIN_BATCH_TAU:
        note = f"batches shorter than {an.MIN_BATCH_TAU:g} tau_int, tau_int {b.tau_int:.1f} avalanches"
        why = "the interval covers less than it says"
    else:
        note = f"run shorter than {an.MIN_RUN_TAU:g} tau_int, tau_int {b.tau_int:.1f} avalanches"
        why = (f"tau_int comes out low, so the batches may be shorter than {an.MIN_BATCH_TAU:g} "
               "tau_int and the interval cover less than it says")
    return f"{note}: {why}; pool independent seeds" if explain else note


def info_record(d) -> dict:
    """The JSON object ``granclog info --json`` prints for one run file.

    Parameters
    ----------
    d : granclog.store.RunData
        A run file read with ``load_run(path, arrays=False)``.

    Returns
    -------
    dict
        ``path``, ``schema_version``, ``model_version``, ``model_current``
        (whether this granclog can resume it), ``stage``, ``counters``,
        ``config`` (the resolved config as a nested dict), ``avalanches`` (the
        target), ``n_measured``, ``rho`` (None without measured avalanches;
        else ``mean``, ``max``, ``p1`` = P(rho = 1), ``truncated``, and from
        two avalanches on the 95% interval ``ci_lo``, ``ci_hi`` (``ci``,
        ``ci_method``), the integrated autocorrelation time ``tau_int``, the
        effective sample size ``ess``, the batches ``n_batches`` of
        ``batch_len`` avalanches = ``batch_tau`` tau_int, and ``batches_short``:
        batches under 5 tau_int or a run under 50 tau_int), ``fixed_grains`` (how many
        the file holds in ``/particles/fixed``), ``burnin_records``,
        ``snapshots`` (count), ``snapshot_steps``, ``wall_time_s``.  NaN is
        written as null.
    """
    rho = None
    if d.n_measured:
        r = d.observables["rho"]
        rho = {"mean": float(r.mean())}
        if d.n_measured >= 2:
            st = granclog_module("analysis").outflow_stats(r)
            rho.update(ci_lo=st.mean_lo, ci_hi=st.mean_hi, ci=0.95, ci_method=st.method,
                       tau_int=st.tau_int, ess=st.ess, n_batches=st.n_batches,
                       batch_len=st.batch_len, batch_tau=st.batch_tau, batches_short=st.batches_short)
        rho.update(max=int(r.max()), p1=float((r == 1).mean()),
                   truncated=int(d.observables["truncated"].sum()))
    return jsonable({
        "path": str(d.path), "schema_version": d.schema_version, "model_version": d.model_version,
        "model_current": d.model_version == MODEL_VERSION, "stage": d.stage,
        "counters": dict(d.counters), "config": d.config,
        "avalanches": d.config["protocol"]["avalanches"], "n_measured": d.n_measured, "rho": rho,
        "fixed_grains": len(d.fixed),
        "burnin_records": len(d.burnin_steps), "snapshots": len(d.snapshot_steps),
        "snapshot_steps": [int(x) for x in d.snapshot_steps],
        "wall_time_s": float(d.counters.get("elapsed_s", 0.0)),
    })


def _of(done, target) -> str:
    """'k/target', or 'k' when there is no target (a target of 0 is "no requirement")."""
    return f"{done}/{target}" if target else f"{done}"


@cli.command()
@click.argument("path", type=click.Path())
@click.option("--json", "as_json", is_flag=True,
              help="One JSON object (a folder: one JSON object per run file and line).")
@common_options
def info(path, as_json):
    """Print what the run file PATH holds and how far it got (a folder: one line per run file)."""
    import json

    from granclog.store import load_run

    if Path(path).is_dir():
        _info_folder(path, as_json)
        return
    d = load_run(path, arrays=False)
    click.echo(json.dumps(info_record(d)) if as_json else "\n".join(_info_lines(d)))


def _info_folder(path, as_json: bool) -> None:
    """``granclog info DIR``: one line (or JSON object) per run file, and a warning
    when the folder mixes model versions."""
    import json

    from granclog.store import describe_versions, load_run

    files = sorted(Path(path).rglob("*.h5"))
    if not files:
        from granclog.errors import FileFormatError

        raise FileFormatError(f"{path}: a folder without run files (*.h5)")
    versions: dict[int, int] = {}
    for f in files:
        try:
            d = load_run(f, arrays=False)
        except Exception as exc:  # noqa: BLE001 - report and go on
            if as_json:
                click.echo(json.dumps({"path": str(f), "error": str(exc)}))
            else:
                click.echo(f"{f}: unreadable: {exc}")
            continue
        versions[d.model_version] = versions.get(d.model_version, 0) + 1
        if as_json:
            click.echo(json.dumps(info_record(d)))
            continue
        A = d.config["protocol"]["avalanches"]
        rho = f"{d.observables['rho'].mean():.4f}" if d.n_measured else "-"
        note = _short_batches_note(granclog_module("analysis").batch_design([d.observables["rho"]])) \
            if d.n_measured >= 2 else ""
        flag = f"  ({note}: see granclog info FILE)" if note else ""
        click.echo(f"{f}: {d.stage:7s} model {d.model_version}  {d.n_measured}/{A} avalanches  "
                   f"<rho> {rho}{flag}")
    if len(versions) > 1:
        msg = (f"warning: {path} mixes model versions " + describe_versions(versions)
               + "; their runs are not comparable, and granclog plot will not pool them")
        click.echo(msg, err=as_json)  # JSON lines stay JSON: the warning goes to stderr


def _info_lines(d) -> list[str]:
    """The lines ``granclog info FILE`` prints for the run file ``d``."""
    c, cfg = d.counters, d.config
    A = cfg["protocol"]["avalanches"]
    p = cfg["protocol"]
    lines = [
        f"{d.path}: granclog run file (schema {d.schema_version}, model version {d.model_version}"
        + ("" if d.model_version == MODEL_VERSION else f"; this granclog runs model {MODEL_VERSION}: "
           "it cannot resume or extend this file") + ")",
        *([f"  migrated  {d.migrated.removeprefix(f'{d.path}: ')}"] if d.migrated else []),
        f"  scene     N={cfg['grains']['N']} Lx={cfg['bin']['Lx']:g} Ly={cfg['bin']['Ly']:g} "
        f"r={cfg['grains']['radius']:.6g} R={cfg['hole']['R']} edge={cfg['hole']['edge']} "
        f"seed={cfg['seed']} delta={cfg['dynamics']['delta']:g} epsilon={cfg['dynamics']['epsilon']:g} "
        f"schedule={cfg['dynamics']['schedule']} walls={cfg.get('scene', {}).get('walls', 'periodic')}",
        *_fixed_lines(d),
        f"  stage     {d.stage}" + {
            "init": f" (deposited {c.get('deposited', 0)}/{cfg['grains']['N']})",
            "burnin": (f" (hole {'open' if c.get('hole_open') else 'closed'}, "
                       f"{_of(c.get('burnin_avalanches', 0), p['burnin_avalanches'])} avalanches, "
                       f"{_of(c.get('burnin_outflow', 0), p['burnin_outflow'])} grains out)"),
            "measure": " (measuring)",
            "done": " (finished)",
        }[d.stage],
        f"  measured  {d.n_measured}/{A} avalanches",
        *_rho_lines(d),
        f"  burn-in   {len(d.burnin_steps)} records kept",
    ]
    steps = ", ".join(str(int(s)) for s in d.snapshot_steps[:8]) + (" ..." if len(d.snapshot_steps) > 8 else "")
    lines.append(f"  snapshots {len(d.snapshot_steps)}" + (f" at avalanches {steps}" if len(d.snapshot_steps) else ""))
    eng = d.engine_counters
    if eng:
        lines.append("  engine    " + " ".join(f"{k}={v}" for k, v in eng.items()))
    lines.append(f"  wall time {float(c.get('elapsed_s', 0.0)):.1f} s")
    return lines


def _fixed_lines(d) -> list[str]:
    """The line of the fixed grains (none in the paper's bin): how many the file
    holds and what made them."""
    if not len(d.fixed):
        return []
    sc = d.config.get("scene", {})
    what = []
    if sc.get("walls") == "rough":
        what.append("a rough wall on the seam")
    ob, hop = sc.get("obstacle", {}), sc.get("hopper", {})
    if ob.get("diameter", 0):
        what.append(f"an obstacle ring of diameter {ob['diameter']:g} at height {ob.get('height', 0):g}")
    if hop.get("angle_deg", 0):
        what.append(f"a hopper at {hop['angle_deg']:g} deg")
    if sc.get("fixed"):
        what.append(f"{len(sc['fixed'])} listed")
    return [f"  fixed     {len(d.fixed)} fixed grains: " + ", ".join(what)]


def _rho_lines(d) -> list[str]:
    """The ``<rho>`` lines of ``granclog info FILE`` (none without measured avalanches)."""
    if not d.n_measured:
        return []
    rho = d.observables["rho"]
    st = granclog_module("analysis").outflow_stats(rho) if d.n_measured >= 2 else None
    ci = f" [{st.mean_lo:.4f}, {st.mean_hi:.4f}] (95% CI, {st.n_batches} batch means)" if st else ""
    lines = [f"  <rho>     {rho.mean():.4f}{ci}"]
    if st and not math.isnan(st.tau_int):
        lines.append(f"            tau_int {st.tau_int:.1f} avalanches, effective sample size "
                     f"{st.ess:.0f}, batches of {st.batch_len:.0f} = {st.batch_tau:.1f} tau_int")
    note = _short_batches_note(st.batches, explain=True) if st else ""
    if note:
        lines.append(f"            warning: {note}")
    lines.append(f"            max {rho.max()}, P(1) = {(rho == 1).mean():.3f}, "
                 f"truncated {int(d.observables['truncated'].sum())}")
    return lines
