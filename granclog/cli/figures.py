"""The commands that draw: ``plot`` (the figures of run files, or the frames of
replay files) and ``replay`` (avalanches recomputed from a snapshot or the deposit, written time
step by time step)."""

from __future__ import annotations

import math
from pathlib import Path

import click

from granclog.plot import FIGURES as PLOT_FIGURES   # the figures' registry: imports no matplotlib
from granclog.plot import REGISTRY as PLOT_REGISTRY
from granclog.plot import REPLAY_COLORS

from .common import State, cli, common_options, echo, granclog_module, nonempty


@cli.command(epilog="\b\nFigures (--only):\n"
                    + "\n".join(f"  {s.name:<7} {s.description}" for s in PLOT_REGISTRY.values()))
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--out", "figdir", required=True, type=click.Path(file_okay=False), callback=nonempty,
              help="Figure folder.")
@click.option("--only", multiple=True, type=click.Choice(PLOT_FIGURES),
              help="Draw only this figure (repeatable; default: every figure the data allow).")
@click.option("--step", default=None, metavar="T",
              help="Replay files: draw only the frame at time step T (replay_t<T>).")
@click.option("--color", type=click.Choice(tuple(REPLAY_COLORS)), default=None,
              help="Replay files: colour the grains by displacement since the avalanche began "
                   "(the default), or by speed in the step.")
@click.option("--region", default=None, metavar="x0,x1,y0,y1",
              help="Replay files: draw only this part of the bin.")
@common_options
def plot(paths, figdir, only, step, color, region):
    """Draw the figures the data in PATH... allow (run files or sweep folders).

    PATH may instead be replay files (`granclog replay` writes them): then, for
    every replayed avalanche K, the frame before its arch breaks and the one
    where it clogs again (replay_before_a<K>, replay_clog_a<K>; PNG and PDF),
    drawn as `granclog replay --png` draws them, or with --step T the frame at
    time step T (replay_t<T>).  Replay files and run files are plotted apart.
    """
    from granclog.store import check_file

    replays = [p for p in paths if not Path(p).is_dir() and granclog_module("store.replay").is_replay_file(p)]
    for p in paths:
        if not Path(p).is_dir() and p not in replays:
            check_file(p)
    if replays:
        _plot_replays(paths, replays, Path(figdir), only, step, color, region)
        return
    for option, value in (("--step", step), ("--color", color), ("--region", region)):
        if value is not None:
            _not_for_runs(option, paths)
    _check_summary(Path(figdir) / "summary.json")
    figs = granclog_module("plot").plot_paths([Path(p) for p in paths], Path(figdir), only=only,
                                      quiet=State.quiet)
    for f in figs:
        click.echo(str(f))
    if not figs:
        echo("granclog plot: the data allow none of the figures asked for"
              + (f" ({', '.join(only)})" if only else "") + "; nothing written")


def _check_summary(path: Path) -> None:
    """Refuse a FIGDIR whose ``summary.json`` granclog did not write: `plot` replaces its own
    (a JSON object of ``groups`` and the sections of granclog.analysis.summary) only."""
    import json

    from granclog.errors import ConfigError

    if not (path.exists() or path.is_symlink()):
        return
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        data = None
    if not (isinstance(data, dict) and "groups" in data
            and set(data) <= {"groups", *granclog_module("analysis.summary").SECTIONS}):
        raise ConfigError(str(path), "is not a summary.json that granclog plot wrote, and plot would "
                          "replace it; move it away or choose another -o")


def _not_for_runs(option: str, paths) -> None:
    """Refuse an option of replay files given with run files only (ConfigError keyed ``option``)."""
    from granclog.errors import ConfigError

    raise ConfigError(option, f"is for replay files (written by `granclog replay`); {paths[0]} is a "
                      + ("folder of run files" if Path(paths[0]).is_dir() else "run file"))


def _plot_replays(paths, replays, figdir: Path, only, step, color, region) -> None:
    """``granclog plot`` of replay files: the frames of their avalanches (or at ``step``)."""
    from granclog.errors import ConfigError

    runs = [p for p in paths if p not in replays]
    if runs:
        raise ConfigError(str(runs[0]), f"a run file or folder beside the replay file {replays[0]}; "
                          "plot replay files and run files apart")
    if only:
        raise ConfigError("--only", f"picks figures of run files; {replays[0]} is a replay file")
    box = _region(region) if region is not None else None
    rp = granclog_module("runner.replay")
    reps = {}
    for p in replays:
        if not any(Path(p).resolve() == Path(q).resolve() for q in reps):   # each file once
            reps[p] = rp.read_replay(p)
            if box is not None:
                _region_in_bin(region, box, reps[p].cfg, p)
    frames = {p: _frame_at(rep, step, "--step", f" of {p}") for p, rep in reps.items()} \
        if step is not None else None
    figs = granclog_module("plot").plot_replays(reps, figdir, frames, color=color or "displacement", region=box,
                                        quiet=State.quiet)
    for f in figs:
        click.echo(str(f))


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


def _region_in_bin(text: str, box, cfg, path) -> None:
    """Refuse a ``--region`` that lies entirely outside the bin of ``cfg`` (ConfigError keyed
    ``--region``, naming ``path``): it would draw blank pictures."""
    Lx, Ly = float(cfg.bin.Lx), float(cfg.bin.Ly)
    x0, x1, y0, y1 = box
    if x1 <= 0.0 or x0 >= Lx or y1 <= 0.0 or y0 >= Ly:
        from granclog.errors import ConfigError

        raise ConfigError("--region", f"{text!r} lies outside the bin of {path} (0 <= x <= {Lx:g}, "
                          f"0 <= y <= {Ly:g}): nothing to draw")


def _frame_at(rep, text: str, option: str, of: str = "") -> int:
    """The frame of the replay ``rep`` at the time step ``text`` (ConfigError keyed ``option``
    otherwise; ``of`` names the replay in the message)."""
    hit = [i for i, t in enumerate(rep.frame_steps) if str(t) == text.strip()]
    if not hit:
        from granclog.errors import ConfigError

        raise ConfigError(option, f"{text!r} is not the time step of a frame{of}; the frames run from "
                          f"{rep.frame_steps[0]} to {rep.frame_steps[-1]}"
                          + (f", every {rep.every} time steps" if rep.every > 1 else ""))
    return hit[0]


def _replay_stem(out, path, first: int) -> Path:
    """The outputs' stem: ``-o NAME`` and ``-o NAME.h5`` (``.gif``, ``.mp4``, ``.png``) alike,
    default PATH's name with ``_replay<K>``."""
    stem = Path(out) if out else Path(path).with_name(f"{Path(path).stem}_replay{first}")
    return stem.with_suffix("") if stem.suffix in (".h5", ".gif", ".mp4", ".png") else stem


@cli.command()
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--avalanche", "first", required=True, type=int, metavar="K",
              help="The first avalanche to replay (the run file's step clock).")
@click.option("--count", default=1, show_default=True, type=int, metavar="M", help="Avalanches to replay.")
@click.option("-o", "--out", type=click.Path(dir_okay=False), callback=nonempty,
              help="Output stem: OUT.h5 and the movie OUT.mp4 (OUT.gif without ffmpeg); "
                   "default PATH's name with _replay<K>.  OUT.h5 is replaced only if it is a "
                   "replay file.")
@click.option("--frames", default="every=1", show_default=True, metavar="every=S",
              help="Keep every S-th time step as a frame (and the end of each avalanche).")
@click.option("--region", default=None, metavar="x0,x1,y0,y1", help="Draw only this part of the bin.")
@click.option("--color", type=click.Choice(tuple(REPLAY_COLORS)), default="displacement",
              show_default=True, help="Colour the grains by displacement since the avalanche "
                                      "began, or by speed in the step.")
@click.option("--png", is_flag=True,
              help="PNGs instead of the movie: for every avalanche K, the frame before its arch "
                   "breaks and the one where it clogs again (OUT_before_a<K>.png, OUT_clog_a<K>.png).")
@click.option("--png-step", default=None, metavar="T",
              help="A PNG of the frame at time step T instead of the movie (OUT_t<T>.png).")
@common_options
def replay(path, first, count, out, frames, region, color, png, png_step):
    """Recompute avalanches K .. K+M-1 of the run file PATH from its last snapshot before K
    (or from the deposit, where none precedes K), check them against the file's records
    bit for bit, and write them time step by time step.

    A mismatch with the file is an error (exit 1) and writes nothing.  `granclog
    plot OUT.h5 -o FIGDIR` draws the frames of OUT.h5 again later, as --png does.
    """
    every = _frames_every(frames)
    box = _region(region) if region is not None else None
    if box is not None:
        from granclog.store import load_run

        _region_in_bin(region, box, load_run(path, arrays=False).config_obj(), path)
    stem, png = _replay_stem(out, path, first), png or png_step is not None
    h5, outputs = Path(f"{stem}.h5"), granclog_module("store.outputs")
    with outputs.writing(h5):                         # refused at once, before the work
        outputs.check_replay_outputs(h5, _images(stem, first, count, png, png_step))
    if not State.quiet:
        granclog_module("progress").compile_notice()
    rep = granclog_module("runner.replay").replay(path, first, count, every=every, quiet=State.quiet, say=echo)
    views = None
    if png:
        frame = None if png_step is None else _frame_at(rep, png_step, "--png-step")
        views = granclog_module("plot.replay_step").views(rep, frame)
    for f in _write_replay(rep, stem, views, color, box):
        click.echo(str(f))


def _images(stem: Path, first: int, count: int, png: bool, step) -> list[Path]:
    """The movie or the PNGs ``replay`` will write beside ``stem.h5``, known before it runs
    (the PNGs as :func:`granclog.plot.replay_step.views` names them, without ``replay_``)."""
    if not png:
        return [Path(f"{stem}{granclog_module('plot.movie').movie_suffix()}")]
    names = ([f"t{step.strip()}"] if step is not None else
             [f"{what}_a{k}" for k in range(first, first + count) for what in ("before", "clog")])
    return [Path(f"{stem}_{n}.png") for n in names]


def _write_replay(rep, stem: Path, views, color: str, box) -> list[Path]:
    """Write ``stem.h5`` and the movie, or the PNGs of ``views``, under the writer lock of
    ``stem.h5`` (each file atomically, the replay file first); return them."""
    outputs, rp = granclog_module("store.outputs"), granclog_module("store.replay")
    h5 = Path(f"{stem}.h5")
    pngs = None if views is None else [Path(f"{stem}_{name.removeprefix('replay_')}.png")
                                       for name, _, _ in views]
    stem.parent.mkdir(parents=True, exist_ok=True)
    with outputs.writing(h5):                         # no other process writes OUT.h5 meanwhile
        outputs.check_replay_outputs(h5, pngs or [Path(f"{stem}{granclog_module('plot.movie').movie_suffix()}")])
        written = [rp.write_replay(rep, h5)]
        if views is None:
            return written + [granclog_module("plot.movie").write_movie(rep, stem, color=color, region=box,
                                                                quiet=State.quiet)]
        step = granclog_module("plot.replay_step")
        return written + [step.fig_replay_step(rep, frame, p, avalanche=aval, color=color, region=box)
                          for (_, frame, aval), p in zip(views, pngs)]
