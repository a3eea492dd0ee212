"""The ``granclog`` command line: thin commands over the library, one error boundary.

Exit status: 0 success; 2 bad config, bad arguments or a bad/foreign run file
(one line ``Error: <key>: <problem>``, no traceback, nothing written);
128 + signal (130 SIGINT, 143 SIGTERM; 129 SIGHUP for a sweep) when interrupted
after a checkpoint; 1 for anything else (a sweep with runs that did not finish,
another process writing the file).  ``--debug`` (anywhere on the command line)
shows tracebacks.  Warnings (a hole no grain can pass) are one line on stderr.

Heavy modules (numba, h5py, matplotlib, dask) are imported inside the commands,
so ``granclog --help`` answers at once.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click

from granclog import MODEL_VERSION, __version__
from granclog.plot import FIGURES as PLOT_FIGURES   # the figures' registry: imports no matplotlib
from granclog.plot import REGISTRY as PLOT_REGISTRY
from granclog.plot import REPLAY_COLORS

DEFAULT_OUT = "granclog_default.h5"


class _State:
    debug = False
    quiet = False


def _common(f):
    """--quiet/--debug accepted on every command as well as on the group."""
    f = click.option("--debug", is_flag=True, expose_value=False, is_eager=True,
                     callback=_set_flag("debug"), help="Show tracebacks on errors.")(f)
    f = click.option("-q", "--quiet", is_flag=True, expose_value=False, is_eager=True,
                     callback=_set_flag("quiet"), help="No progress output.")(f)
    return f


def _set_flag(name):
    def cb(ctx, param, value):
        if value:
            setattr(_State, name, True)
        return value
    return cb


def _nonempty(ctx, param, value):
    """Refuse an empty option value (``-o ""`` would silently fall back to a default name)."""
    if value is not None and not str(value).strip():
        raise click.BadParameter("must not be empty", ctx=ctx, param=param)
    return value


_set_option = click.option(
    "--set", "overrides", multiple=True, metavar="KEY=VALUE",
    help="Override a config key, e.g. --set hole.R=1.25 (repeatable; values are TOML).",
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="granclog")
@_common
def cli():
    """granclog: grains draining through a hole, clogging and avalanching (Manna-Herrmann pseudo-dynamics)."""


def _echo(msg: str) -> None:
    if not _State.quiet:
        click.echo(msg, err=True)


def _warn(msg: str) -> None:
    """A warning: one line on stderr (also with --quiet, which silences progress only)."""
    click.echo(f"warning: {msg}", err=True)


def _print_summary(s: dict) -> None:
    _echo(s.get("message") or f"{s['path']}: {s['status']}")


def _load(config, overrides, *, warn: bool = True):
    """load_config, and the warning (once, for a whole sweep) when no grain can pass the hole."""
    from granclog.config import load_config

    cfg = load_config(config, list(overrides))
    if warn:
        w = cfg.hole_warning()
        if w:
            _warn(w)
    return cfg


def _module(name: str):
    """Import granclog.<name>; a missing module is a clear one-line error, not a traceback."""
    import importlib

    from granclog.errors import GranclogError

    try:
        return importlib.import_module(f"granclog.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"granclog.{name}":
            raise GranclogError(f"granclog.{name} is not available in this installation") from None
        raise


def _run(cfg, out: Path, until: str) -> dict:
    from granclog.runner.experiment import is_complete, run_experiment

    if not _State.quiet and not (until == "done" and out.exists() and is_complete(out, cfg)):
        _module("progress").compile_notice()  # a first run: say why it is slow to start
    return run_experiment(cfg, out, quiet=_State.quiet, until=until)


@cli.command()
@click.argument("config", type=click.Path(), required=False)
@click.option("-o", "--out", type=click.Path(dir_okay=False), callback=_nonempty,
              help="Run file (default: CONFIG's name with .h5).")
@_set_option
@click.option("--plot/--no-plot", "do_plot", default=None,
              help="Draw figures next to OUT when done (default: only for the built-in scene).")
@_common
def run(config, out, overrides, do_plot):
    """Deposit, burn in and measure; resume OUT if it exists.

    CONFIG is a TOML file or the name of a shipped config (`granclog configs`).
    Without CONFIG, run the built-in default scene (the paper's Fig. 1) into
    granclog_default.h5 and draw its figures into granclog_default_figs/.
    """
    cfg = _load(config, overrides)
    if cfg.is_sweep:
        from granclog.errors import ConfigError

        raise ConfigError("hole.R", f"a list of {len(cfg.R_values)} values makes a sweep; use "
                          "`granclog sweep CONFIG -o DIR`, or pick one with --set hole.R=...")
    out = Path(out) if out else (Path(Path(config).stem + ".h5") if config else Path(DEFAULT_OUT))
    s = _run(cfg, out, "done")
    _print_summary(s)
    if do_plot if do_plot is not None else config is None:
        figdir = out.with_name(out.stem + "_figs")
        figs = _module("plot").plot_paths([out], figdir, quiet=_State.quiet)
        _echo(f"{_figure_count(figs)} in {figdir}/")


@cli.command()
@click.argument("config", type=click.Path(), required=False)
@click.option("-o", "--out", type=click.Path(dir_okay=False), required=True, callback=_nonempty,
              help="Run file to create.")
@_set_option
@_common
def init(config, out, overrides):
    """Deposit the initial pile of CONFIG (default: built-in scene) into OUT."""
    cfg = _load(config, overrides)
    if cfg.is_sweep:
        cfg._single_R()
    _print_summary(_run(cfg, Path(out), "init"))


@cli.command()
@click.argument("path", type=click.Path(dir_okay=False))
@_common
def burnin(path):
    """Advance the run file PATH through its burn-in to the steady state."""
    from granclog.store import load_run

    cfg = load_run(path, arrays=False).config_obj()
    _print_summary(_run(cfg, Path(path), "burnin"))


def _finite(x):
    """A float for JSON: None for NaN/inf (JSON has neither)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _jsonable(v):
    import numpy as np

    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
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
    an = _module("analysis")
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
        batches under 5 tau_int or a run under 50 tau_int), ``burnin_records``,
        ``snapshots`` (count), ``snapshot_steps``, ``wall_time_s``.  NaN is
        written as null.
    """
    rho = None
    if d.n_measured:
        r = d.observables["rho"]
        rho = {"mean": float(r.mean())}
        if d.n_measured >= 2:
            st = _module("analysis").outflow_stats(r)
            rho.update(ci_lo=st.mean_lo, ci_hi=st.mean_hi, ci=0.95, ci_method=st.method,
                       tau_int=st.tau_int, ess=st.ess, n_batches=st.n_batches,
                       batch_len=st.batch_len, batch_tau=st.batch_tau, batches_short=st.batches_short)
        rho.update(max=int(r.max()), p1=float((r == 1).mean()),
                   truncated=int(d.observables["truncated"].sum()))
    return _jsonable({
        "path": str(d.path), "schema_version": d.schema_version, "model_version": d.model_version,
        "model_current": d.model_version == MODEL_VERSION, "stage": d.stage,
        "counters": dict(d.counters), "config": d.config,
        "avalanches": d.config["protocol"]["avalanches"], "n_measured": d.n_measured, "rho": rho,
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
@_common
def info(path, as_json):
    """Print what the run file PATH holds and how far it got (a folder: one line per run file)."""
    import json

    from granclog.store import describe_versions, load_run

    if Path(path).is_dir():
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
            note = _short_batches_note(_module("analysis").batch_design([d.observables["rho"]])) \
                if d.n_measured >= 2 else ""
            flag = f"  ({note}: see granclog info FILE)" if note else ""
            click.echo(f"{f}: {d.stage:7s} model {d.model_version}  {d.n_measured}/{A} avalanches  "
                       f"<rho> {rho}{flag}")
        if len(versions) > 1:
            msg = (f"warning: {path} mixes model versions " + describe_versions(versions)
                   + "; their runs are not comparable, and granclog plot will not pool them")
            click.echo(msg, err=as_json)  # JSON lines stay JSON: the warning goes to stderr
        return
    d = load_run(path, arrays=False)
    if as_json:
        click.echo(json.dumps(info_record(d)))
        return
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
        f"schedule={cfg['dynamics']['schedule']}",
        f"  stage     {d.stage}" + {
            "init": f" (deposited {c.get('deposited', 0)}/{cfg['grains']['N']})",
            "burnin": (f" (hole {'open' if c.get('hole_open') else 'closed'}, "
                       f"{_of(c.get('burnin_avalanches', 0), p['burnin_avalanches'])} avalanches, "
                       f"{_of(c.get('burnin_outflow', 0), p['burnin_outflow'])} grains out)"),
            "measure": " (measuring)",
            "done": " (finished)",
        }[d.stage],
        f"  measured  {d.n_measured}/{A} avalanches",
    ]
    if d.n_measured:
        rho = d.observables["rho"]
        st = _module("analysis").outflow_stats(rho) if d.n_measured >= 2 else None
        ci = f" [{st.mean_lo:.4f}, {st.mean_hi:.4f}] (95% CI, {st.n_batches} batch means)" if st else ""
        lines.append(f"  <rho>     {rho.mean():.4f}{ci}")
        if st and not math.isnan(st.tau_int):
            lines.append(f"            tau_int {st.tau_int:.1f} avalanches, effective sample size "
                         f"{st.ess:.0f}, batches of {st.batch_len:.0f} = {st.batch_tau:.1f} tau_int")
        note = _short_batches_note(st.batches, explain=True) if st else ""
        if note:
            lines.append(f"            warning: {note}")
        lines.append(f"            max {rho.max()}, P(1) = {(rho == 1).mean():.3f}, "
                     f"truncated {int(d.observables['truncated'].sum())}")
    lines.append(f"  burn-in   {len(d.burnin_steps)} records kept")
    steps = ", ".join(str(int(s)) for s in d.snapshot_steps[:8]) + (" ..." if len(d.snapshot_steps) > 8 else "")
    lines.append(f"  snapshots {len(d.snapshot_steps)}" + (f" at avalanches {steps}" if len(d.snapshot_steps) else ""))
    eng = {k[7:]: v for k, v in c.items() if k.startswith("engine_")}
    if eng:
        lines.append("  engine    " + " ".join(f"{k}={v}" for k, v in eng.items()))
    lines.append(f"  wall time {float(c.get('elapsed_s', 0.0)):.1f} s")
    click.echo("\n".join(lines))


@cli.command("config")
@click.argument("config", required=False)
@click.option("--keys", is_flag=True, help="List every config key with its type, default and meaning instead.")
@_set_option
@_common
def config_cmd(config, keys, overrides):
    """Print the resolved config CONFIG as TOML (every key, after --set).

    CONFIG is a TOML file or the name of a shipped config; without it, the
    built-in default scene.  The config gets the checks `granclog run` makes
    (a list of hole sizes, a sweep, is printed as it is).
    """
    if keys:
        from granclog.config import describe_keys

        click.echo(describe_keys())
        return
    click.echo(_load(config, overrides).to_toml(), nl=False)


@cli.command("configs")
@_common
def configs_cmd():
    """List the configs shipped with granclog (`granclog run NAME` runs one)."""
    from granclog.config import shipped_configs

    names = shipped_configs()
    width = max(map(len, names))
    for name, desc in names.items():
        click.echo(f"{name:<{width}}  {desc}".rstrip())


def _figure_count(figs) -> str:
    """'3 figures (png, pdf)': figures, not files (each figure is written in two formats)."""
    images = [Path(f) for f in figs if Path(f).suffix in (".png", ".pdf", ".svg")]
    n = len({f.with_suffix("") for f in images})
    fmts = sorted({f.suffix[1:] for f in images})
    return f"{n} figure{'s' if n != 1 else ''}" + (f" ({', '.join(fmts)})" if fmts else "")


@cli.command(epilog="\b\nFigures (--only):\n"
                    + "\n".join(f"  {s.name:<7} {s.description}" for s in PLOT_REGISTRY.values()))
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--out", "figdir", required=True, type=click.Path(file_okay=False), callback=_nonempty,
              help="Figure folder.")
@click.option("--only", multiple=True, type=click.Choice(PLOT_FIGURES),
              help="Draw only this figure (repeatable; default: every figure the data allow).")
@_common
def plot(paths, figdir, only):
    """Draw the figures the data in PATH... allow (run files or sweep folders)."""
    from granclog.store import check_file

    for p in paths:
        if not Path(p).is_dir():
            check_file(p)
    figs = _module("plot").plot_paths([Path(p) for p in paths], Path(figdir), only=only,
                                      quiet=_State.quiet)
    for f in figs:
        click.echo(str(f))
    if not figs:
        _echo("granclog plot: the data allow none of the figures asked for"
              + (f" ({', '.join(only)})" if only else "") + "; nothing written")


@cli.command()
@click.argument("config", type=click.Path())
@click.option("-o", "--out", "outdir", required=True, type=click.Path(file_okay=False), callback=_nonempty,
              help="Sweep folder.")
@click.option("--seeds", default=1, show_default=True, type=click.IntRange(min=1), help="Seeds per R.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Existing Dask scheduler (tcp://host:port).")
@click.option("--workers", default=None, type=click.IntRange(min=1), help="Local cluster workers.")
@_set_option
@_common
def sweep(config, outdir, seeds, scheduler, workers, overrides):
    """Run every hole size R listed in CONFIG, times --seeds seeds, on Dask.

    SIGINT, SIGTERM and SIGHUP stop it (exit 130, 143, 129): the workers stop,
    each unfinished run keeps its last checkpoint, and the same command resumes.
    """
    sw = _module("runner.sweep")
    if scheduler is not None:
        scheduler = sw.check_scheduler_address(scheduler)
    cfg = _load(config, overrides)
    res = sw.run_sweep(cfg, Path(outdir), seeds=seeds, scheduler=scheduler, workers=workers, quiet=_State.quiet)
    msg = sw.unfinished_message(res or [])
    if msg:
        raise click.ClickException(msg)


def _float_list(option: str, text: str, *, zero: bool = False) -> list[float]:
    """A comma-separated list of positive finite numbers (``zero``: 0 allowed too)."""
    import math

    from granclog.errors import ConfigError

    try:
        vals = [float(x) for x in text.replace(" ", "").strip("[]").split(",") if x]
    except ValueError:
        raise ConfigError(option, f"expected a comma-separated list of numbers, got {text!r}") from None
    if not vals or not all(math.isfinite(v) and (v > 0 or zero and v == 0) for v in vals):
        what = "non-negative" if zero else "positive"
        raise ConfigError(option, f"expected {what} finite numbers, got {text!r}")
    return vals


@cli.command()
@click.argument("config", type=click.Path())
@click.option("--delta", "deltas", required=True, metavar="LIST", help="Comma-separated delta values.")
@click.option("--epsilon", "epsilons", required=True, metavar="LIST", help="Comma-separated epsilon values.")
@click.option("--eta", "etas", default=None, metavar="LIST",
              help="Comma-separated eta values (0: derived from epsilon); default the config's.")
@click.option("-o", "--out", "outdir", type=click.Path(file_okay=False), default=None, callback=_nonempty,
              help="Study folder (default: CONFIG's name with _tradeoff).")
@click.option("--seeds", default=4, show_default=True, type=click.IntRange(min=1),
              help="Seeds per setting (4 or more recommended).")
@click.option("--avalanches", default=None, type=click.IntRange(min=1),
              help="Measured avalanches per run (protocol.avalanches).")
@click.option("--tolerance", default=None, metavar="NAME=TOL,...",
              help="Name the cheapest setting within these deviations from the limit, e.g. rho=0.02,p1=0.01 "
                   "(relative for rho, duration, moves, peak60, peak120, background; absolute otherwise).")
@click.option("--cost-avalanches", default=50, show_default=True, type=click.IntRange(min=1),
              help="Avalanches per timed segment.")
@click.option("--cost-rounds", default=5, show_default=True, type=click.IntRange(min=1),
              help="Alternating rounds of timed segments.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Existing Dask scheduler (tcp://host:port).")
@click.option("--workers", default=None, type=click.IntRange(min=1), help="Local cluster workers.")
@_set_option
@_common
def tradeoff(config, deltas, epsilons, etas, outdir, seeds, avalanches, tolerance, cost_avalanches,
             cost_rounds, scheduler, workers, overrides):
    """Measure what each setting of delta, epsilon (and eta) costs and changes.

    Every (setting, seed) is a run file in the study folder, run on Dask like
    `granclog sweep` (the same command resumes a stopped study); then the
    settings are timed against CONFIG's own, alternating, and a table, a CSV
    and a figure give each observable's deviation from the limit delta,
    epsilon -> 0 (docs/tradeoff.md).
    """
    d = _float_list("--delta", deltas)
    e = _float_list("--epsilon", epsilons)
    h = _float_list("--eta", etas, zero=True) if etas is not None else None
    sw = _module("runner.sweep")
    if scheduler is not None:
        scheduler = sw.check_scheduler_address(scheduler)
    cfg = _load(config, overrides)
    if avalanches is not None:
        cfg = cfg.with_values(**{"protocol.avalanches": avalanches})
    if seeds < 4:
        _warn(f"--seeds {seeds}: intervals over fewer than 4 seeds are wide (4 or more are recommended)")
    res = _module("runner.tradeoff").run_tradeoff(
        cfg, Path(outdir) if outdir else Path(f"{Path(config).stem}_tradeoff"), d, e, etas=h, seeds=seeds,
        tolerance=tolerance, cost_avalanches=cost_avalanches, cost_rounds=cost_rounds, scheduler=scheduler,
        workers=workers, quiet=_State.quiet)
    if res.unfinished:
        raise click.ClickException(res.unfinished)


def _frames_every(text: str) -> int:
    """``every=S`` as the integer S >= 1 (ConfigError keyed ``--frames`` otherwise)."""
    from granclog.errors import ConfigError

    key, _, value = text.replace(" ", "").partition("=")
    if key != "every" or not value.isdigit() or int(value) < 1:
        raise ConfigError("--frames", f"expected every=S with an integer S >= 1, got {text!r}")
    return int(value)


def _region(text: str) -> tuple[float, float, float, float]:
    """``x0,x1,y0,y1`` as four finite floats with x0 < x1 and y0 < y1 (ConfigError keyed ``--region``)."""
    from granclog.errors import ConfigError

    try:
        box = tuple(float(v) for v in text.split(","))
    except ValueError:
        box = ()
    if len(box) != 4 or not all(map(math.isfinite, box)) or not (box[0] < box[1] and box[2] < box[3]):
        raise ConfigError("--region", f"expected x0,x1,y0,y1 with x0 < x1 and y0 < y1, got {text!r}")
    return box


def _png_frames(rep, png: str) -> list[tuple[int, str]]:
    """The frames ``--png`` draws, with their file name suffixes."""
    if png == "ends":
        return [(0, "before"), (rep.avalanches[-1].last, "clog")]
    from granclog.errors import ConfigError

    hit = [i for i, t in enumerate(rep.frame_steps) if str(t) == png.strip()]
    if not hit:
        raise ConfigError("--png", f"{png!r} is not the time step of a frame; the frames run from "
                          f"{rep.frame_steps[0]} to {rep.frame_steps[-1]}"
                          + (f", every {rep.every} time steps" if rep.every > 1 else ""))
    return [(hit[0], f"t{png.strip()}")]


@cli.command()
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--avalanche", "first", required=True, type=int, metavar="K",
              help="The first avalanche to replay (the run file's step clock).")
@click.option("--count", default=1, show_default=True, type=int, metavar="M", help="Avalanches to replay.")
@click.option("-o", "--out", type=click.Path(dir_okay=False), callback=_nonempty,
              help="Output stem: OUT.h5 and the movie OUT.mp4 (OUT.gif without ffmpeg); "
                   "default PATH's name with _replay<K>.")
@click.option("--frames", default="every=1", show_default=True, metavar="every=S",
              help="Keep every S-th time step as a frame (and the end of each avalanche).")
@click.option("--region", default=None, metavar="x0,x1,y0,y1", help="Draw only this part of the bin.")
@click.option("--color", type=click.Choice(tuple(REPLAY_COLORS)), default="displacement",
              show_default=True, help="Colour the grains by displacement since the avalanche "
                                      "began, or by speed in the step.")
@click.option("--png", is_flag=False, flag_value="ends", default=None, metavar="[STEP]",
              help="PNGs instead of the movie: the frame before the arch breaks and the one where "
                   "it clogs again (OUT_before.png, OUT_clog.png), or the frame at time step STEP.")
@_common
def replay(path, first, count, out, frames, region, color, png):
    """Recompute avalanches K .. K+M-1 of the run file PATH from its last snapshot before K,
    check them against the file's records bit for bit, and write them time step by time step.

    A mismatch with the file is an error (exit 1) and writes nothing.
    """
    every = _frames_every(frames)
    box = _region(region) if region is not None else None
    stem = Path(out) if out else Path(path).with_name(f"{Path(path).stem}_replay{first}")
    if stem.suffix in (".h5", ".gif", ".mp4"):
        stem = stem.with_suffix("")
    if not _State.quiet:
        _module("progress").compile_notice()
    rp = _module("runner.replay")
    rep = rp.replay(path, first, count, every=every, quiet=_State.quiet)
    pngs = _png_frames(rep, png) if png is not None else None
    stem.parent.mkdir(parents=True, exist_ok=True)
    written = [rp.write_replay(rep, Path(f"{stem}.h5"))]
    if pngs is None:
        written.append(_module("plot.movie").write_movie(rep, stem, color=color, region=box,
                                                         quiet=_State.quiet))
    else:
        step = _module("plot.replay_step")
        written += [step.fig_replay_step(rep, frame, Path(f"{stem}_{name}.png"), color=color,
                                         region=box) for frame, name in pngs]
    for f in written:
        click.echo(str(f))


# ------------------------------------------------------------------ error boundary


def _error(msg: str) -> None:
    click.echo(f"Error: {msg}", err=True)


def run_cli(argv=None) -> int:
    """Run the CLI and return its exit status (the one error boundary).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 success; 2 a bad config, argument or run file (``ConfigError``,
        ``FileFormatError``, a usage error: one line ``Error: <key>:
        <problem>`` on stderr, no traceback unless ``--debug``); 128 + signal
        number when interrupted after a checkpoint (130 SIGINT, 143 SIGTERM,
        129 SIGHUP); 1 anything else.
    """
    from granclog.errors import ConfigError, FileFormatError, GranclogError

    argv = list(sys.argv[1:] if argv is None else argv)
    _State.debug = "--debug" in argv
    _State.quiet = False
    try:
        cli.main(args=argv, prog_name="granclog", standalone_mode=False)
        return 0
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.UsageError as exc:
        if _State.debug:
            raise
        msg = exc.format_message()
        if exc.ctx is not None:
            msg += f" (see `{exc.ctx.command_path} --help`)"
        _error(msg)
        return 2
    except (ConfigError, FileFormatError) as exc:
        if _State.debug:
            raise
        _error(str(exc))
        return 2
    except click.Abort:
        _error("aborted")
        return 1
    except click.ClickException as exc:
        if _State.debug:
            raise
        _error(exc.format_message())
        return 1
    except GranclogError as exc:
        from granclog.runner.experiment import Interrupted

        if isinstance(exc, Interrupted):
            _error(str(exc))
            return 128 + int(exc.signum)
        if _State.debug:
            raise
        _error(str(exc))
        return 1
    except KeyboardInterrupt:
        _error("interrupted (the run file holds the last checkpoint)")
        return 130
    except Exception as exc:  # noqa: BLE001 - the one boundary
        if _State.debug:
            raise
        _error(f"{type(exc).__name__}: {exc} (run with --debug for the traceback)")
        return 1


def main(argv=None) -> None:
    """The ``granclog`` (and ``python -m granclog``) entry point: exit with :func:`run_cli`'s status."""
    sys.exit(run_cli(argv))


if __name__ == "__main__":  # pragma: no cover
    main()
