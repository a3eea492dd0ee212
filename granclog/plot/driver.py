"""Drawing the figures of :data:`granclog.plot.FIGURES` into a figure folder.

:func:`plot_paths` reads run files and checks them; :func:`plot_runs` groups
the runs, has each figure module of the registry draw from one
:class:`granclog.analysis.summary.Summary` (every number computed once), and
replaces the files it owns in the folder only once everything is drawn.
:func:`plot_replays` draws replayed avalanches (:mod:`granclog.plot.replay_step`)
into a figure folder the same way.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import warnings
from pathlib import Path

from granclog import MODEL_VERSION
from granclog.analysis.groups import collect_runs, group_runs
from granclog.analysis.summary import Summary

from . import figure_specs, owned_files


def _draw(steps, stage: Path, quiet: bool) -> list[Path]:
    """Run the drawing steps (one figure each, as PNG and PDF) into ``stage``,
    with a progress report that counts the figures as they are written.

    Raises
    ------
    RuntimeError
        A step writes a file that an earlier one wrote (two figures of one name).
    """
    from granclog.progress import Progress

    drawn: list[Path] = []
    with Progress("drawing figures", len(steps), unit="figure", quiet=quiet) as bar:
        for step in steps:
            new = step(stage)
            twice = sorted(p.name for p in set(new) & set(drawn))
            if twice:
                raise RuntimeError(f"two figures would be written as {', '.join(twice)}")
            drawn += new
            bar.update(1)
    return drawn


def _steps(specs, numbers, quiet: bool) -> list:
    """The drawing steps of the figures ``specs`` from ``numbers``, one per
    figure to write; their numbers are computed here, with a progress report."""
    from granclog.progress import Progress

    steps = []
    with Progress("computing numbers", len(specs), unit="kind", quiet=quiet) as bar:
        for spec in specs:
            steps += spec.load().steps(numbers)
            bar.update(1)
    return steps


def plot_runs(runs, figdir: Path, only=None, quiet: bool = True) -> list[Path]:
    """Draw every figure the runs allow into ``figdir`` (or only those named in
    ``only``, a subset of :data:`granclog.plot.FIGURES`); return the files written.

    The figures are drawn into a hidden folder inside ``figdir`` first. When
    something was drawn, the files of ``figdir`` that this function owns
    (:func:`granclog.plot.owned_files`: the figures it names and
    ``summary.json``) are deleted and the new ones moved in, so that no figure
    of earlier data is left beside the new summary; nothing else in
    ``figdir`` is touched. When nothing could be drawn (or drawing fails),
    ``figdir`` is left as it was. With ``quiet=False``, progress goes to
    stderr (granclog.progress).

    Parameters
    ----------
    runs : list
        Loaded runs (:class:`granclog.store.RunData`); grouped by
        :func:`granclog.analysis.groups.group_runs`.
    figdir : Path
        The figure folder (created; removed again if it was new and stays empty).
    only : iterable of str, optional
        Names of :data:`granclog.plot.FIGURES` to draw; default all.
    quiet : bool
        No progress report.

    Returns
    -------
    list of Path
        The files written, in drawing order (figure by figure of the
        registry), ``summary.json`` last: the sections of
        :func:`granclog.analysis.summary.summarize` of the figures drawn.
        Empty when nothing could be drawn.

    Raises
    ------
    ValueError
        An unknown name in ``only``.
    """
    figdir = Path(figdir)
    specs = figure_specs(only)
    numbers = Summary(group_runs(runs))

    def draw(stage: Path) -> list[Path]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            drawn = _draw(_steps(specs, numbers, quiet), stage, quiet)
            if not drawn:
                return []
            summary = numbers.as_dict([s.summary for s in specs if s.summary])
        (stage / "summary.json").write_text(json.dumps(summary, indent=1))
        return drawn + [stage / "summary.json"]

    return _replace(figdir, draw, owned_files)


def _replace(figdir: Path, draw, stale) -> list[Path]:
    """``draw(stage)`` into a hidden folder inside ``figdir``; when it drew something,
    delete the files ``stale(figdir)`` and move the new ones in (each once), and
    return them in drawing order.  Nothing drawn, or a failure: ``figdir`` is left
    as it was (and removed again if it was new)."""
    existed = figdir.exists()
    stage = None
    try:
        figdir.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".granclog-plot-", dir=figdir))
        drawn = draw(stage)
        if not drawn:
            return []
        for p in stale(figdir):
            p.unlink()
        return [p.replace(figdir / p.name) for p in dict.fromkeys(drawn)]   # each file once
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        if not existed and figdir.is_dir() and next(figdir.iterdir(), None) is None:
            figdir.rmdir()


def plot_replays(replays, figdir: Path, frames=None, *, color: str = "displacement", region=None,
                 quiet: bool = True) -> list[Path]:
    """Draw replayed avalanches into ``figdir``; return the files written (PNG and PDF).

    For every traced avalanche ``K`` of every replay, ``replay_before_a<K>``
    (the frame before its arch breaks) and ``replay_clog_a<K>`` (the frame
    where it clogs again); with ``frames``, one frame of each replay instead,
    ``replay_t<T>`` (:func:`granclog.plot.replay_step.views`); drawn as
    ``granclog replay --png`` draws them.  They are drawn into a hidden folder
    first, then moved in, replacing only files of the same names (a failure
    leaves ``figdir`` as it was).

    Parameters
    ----------
    replays : dict
        Replay file (str or Path) -> the :class:`granclog.runner.frames.Replay`
        it holds (:func:`granclog.runner.replay.read_replay`).
    figdir : Path
        The figure folder (created).
    frames : dict, optional
        Replay file -> the frame of it to draw.
    color, region
        As for :class:`granclog.plot.replay_step.FrameDrawer`.
    quiet : bool
        No progress report.

    Returns
    -------
    list of Path
        The files written, in drawing order.

    Raises
    ------
    ConfigError
        Two replay files would draw a figure of the same name (the same
        avalanche or time step), keyed by the second file.
    """
    from functools import partial

    from .replay_step import fig_replay_view, views

    steps, drawn_by = [], {}
    for path, rep in replays.items():
        for name, frame, aval in views(rep, None if frames is None else frames[path]):
            if name in drawn_by:
                from granclog.errors import ConfigError

                raise ConfigError(str(path), f"draws {name}, as {drawn_by[name]} does; plot them "
                                  "into separate folders")
            drawn_by[name] = path
            steps.append(partial(fig_replay_view, rep, name=name, frame=frame, avalanche=aval,
                                 color=color, region=region))
    return _replace(Path(figdir), lambda stage: _draw(steps, stage, quiet), lambda _: [])


def _check_versions(runs, paths) -> None:
    """Refuse runs of more than one model version (:class:`granclog.errors.ModelVersionError`)."""
    versions: dict[int, int] = {}
    for r in runs:
        v = getattr(r, "model_version", MODEL_VERSION)
        versions[v] = versions.get(v, 0) + 1
    if len(versions) > 1:
        from granclog.errors import ModelVersionError
        from granclog.store import describe_versions

        raise ModelVersionError(
            f"{', '.join(map(str, paths))}: runs of model versions {describe_versions(versions)} "
            "are not comparable; plot each version's files separately")


def plot_paths(paths, figdir: Path, loader=None, only=None, quiet: bool = True) -> list[Path]:
    """Draw every figure the data in ``paths`` allow (``only``: just these of
    :data:`granclog.plot.FIGURES`); return the files written.

    Each path is a run file or a folder searched recursively for ``*.h5`` run
    files (e.g. a sweep folder ``DIR/R=1.25/seed=3.h5``); a folder without any
    is a :class:`granclog.errors.FileFormatError`. Runs that agree on every key
    of :data:`granclog.analysis.groups.MODEL_KEYS` are combined
    (:func:`granclog.analysis.groups.group_runs`). ``loader`` (default :func:`granclog.store.load_run`)
    reads one file. The figures it owns in ``figdir`` are replaced (see
    :func:`plot_runs`), after the data have been read and checked. With
    ``quiet=False``, progress (loading files, drawing figures) goes to stderr:
    tqdm bars on a terminal, a log line every ~10 s otherwise.

    Parameters
    ----------
    paths : iterable of str or Path
        Run files and folders.
    figdir : Path
        The figure folder.
    loader : callable, optional
        Reads one run file.
    only : iterable of str, optional
        Names of :data:`granclog.plot.FIGURES` to draw; default all.
    quiet : bool
        No progress report.

    Returns
    -------
    list of Path
        As :func:`plot_runs`; empty when no run was loaded.

    Raises
    ------
    ValueError
        An unknown name in ``only`` (before anything is read).
    FileFormatError
        A folder without run files, or a run file named directly that
        cannot be read (unreadable files inside a folder are skipped with a
        warning, see :func:`granclog.analysis.groups.collect_runs`).
    ModelVersionError
        The runs were made by more than one model version.
    """
    figure_specs(only)
    paths = list(paths)
    for p in map(Path, paths):
        if p.is_dir() and next(p.rglob("*.h5"), None) is None:
            from granclog.errors import FileFormatError

            raise FileFormatError(f"{p}: a folder without run files (*.h5)")
    runs = collect_runs(paths, loader, quiet=quiet)
    if not runs:
        return []
    _check_versions(runs, paths)
    return plot_runs(runs, Path(figdir), only, quiet=quiet)
