"""Figures of the paper from granclog run files, and replayed avalanches from replay files.

The only package of granclog that imports matplotlib, and only in its
drawing modules: this module holds the registry of the figures
(:data:`REGISTRY`, :data:`FIGURES`) and imports nothing heavy, so that the
command line reads its choices from here at once. Every number drawn is
computed by :mod:`granclog.analysis.summary`; the modules here only draw,
with the object-oriented API on Agg canvases (no pyplot, no GUI backend, no
global state), and write every figure as PNG and PDF.

Entry point: :func:`plot_paths` (used by ``granclog plot``). Run files that
agree on every key of the model, the bin, the hole and the burn-in
(:data:`granclog.analysis.groups.MODEL_KEYS`: N, Lx, Ly, radius, R, edge,
delta, epsilon, eta, max_steps, burnin_avalanches, burnin_outflow, and the
scene's walls and fixed grains) are
combined, whatever else differs (the seed, the run length, the schedule and
the checks of the dynamics, the measure and output options): their avalanche
records are concatenated and their histograms summed
(:func:`granclog.analysis.groups.group_runs`). Runs that differ in a key of
``MODEL_KEYS`` are never combined: R becomes the axis of Fig. 4,
the laws and the arch figure, N and Lx (with Ly and the burn-in) that of
Fig. 3, and any other difference splits a figure into figures of their own.
``summary.json`` lists every run file read under its group. A sweep folder
(``DIR/R=1.25/seed=3.h5``) or a tradeoff folder
(``DIR/delta=0.1_eps=1e-06/seed=0.h5``) is searched recursively for ``*.h5``
files.

Figures (each only when the data allow it; ``only`` / ``granclog plot --only``
picks some of :data:`FIGURES`). Every file is named
``<figure>_<what>_<parameters>.png`` (and ``.pdf``): ``<figure>`` is the
``--only`` name, ``<what>`` says what is drawn (:data:`FIGURE_FILES`), and
``<parameters>`` are those of ``N<N>_Lx<Lx>_R<R>`` (in this order) that have
one value over everything drawn in the figure (those that vary within it are
left out), then ``_<key>=<value>`` of the other keys that tell it apart from
a figure of the same N, Lx and R, and only those
(:func:`granclog.analysis.groups.family_names`; e.g.
``fig4_outflow_N150_Lx20_edge=line``, ``fig1_snapshot_N150_Lx20_R1_delta=0.05``;
the titles say them too):

- ``fig1_snapshot_N<N>_Lx<Lx>_R<R>``: discs to scale, hole marked,
  never-disturbed grains shaded, surface profile h(x);
- ``fig2_angles_N<N>_Lx<Lx>_R<R>``: P(phi), initial against steady state, at the
  stored bin width and rebinned to 5 deg;
- ``fig3_displacements_..._R<R>``: P(Delta s) on log-log axes for the family of
  sizes, fitted slopes, and the slope against L^-1/2 with its extrapolation;
  ``fig3_components_..._R<R>``: the same for |Delta x| and |Delta y| (one
  pair per hole; N and Lx in the name when the family has one size);
- ``fig4_outflow_N<N>_Lx<Lx>``: P(rho) on log-log axes for the R family, with
  maximum-likelihood tail fits (``..._R<R>`` too when the family has one hole);
- ``laws_outflow_N<N>_Lx<Lx>``: <rho> against R/r with the fit
  exp(alpha (R/r - 1)), sigma(R) against R/r with a straight line, and P(1)
  against R/r;
- ``arches_stats_N<N>_Lx<Lx>``: grains per arch and arch span against R/r for
  the R family (the grain radius may vary too), when the runs hold per-arch
  records ``arch_size``/``arch_span``.

All numbers behind the figures go to ``summary.json`` in the figure folder
(:func:`granclog.analysis.summary.summarize` gives the same without drawing).
A reused folder never mixes figures of earlier data with the new summary: the
figures are drawn into a hidden folder first, then :func:`plot_runs` deletes
the files of the folder that it owns (names of this scheme and
``summary.json``, see :func:`owned_files`; other files are left alone) and
moves the new ones in. Progress (loading files, computing the numbers, drawing
the figures: one count per figure written, as a PNG and a PDF) goes to stderr
unless ``quiet``.

Replays are drawn apart from the registry (they come from
:func:`granclog.runner.replay.replay`, or a replay file read by
:func:`granclog.runner.replay.read_replay`, not from run files):
:mod:`granclog.plot.replay_step` draws one replayed time step (``granclog
replay --png``), :mod:`granclog.plot.movie` the movie; :data:`REPLAY_COLORS`
lists their colourings for the command line.  :func:`plot_replays` (used by
``granclog plot REPLAY.h5 -o FIGDIR``) draws, for every replayed avalanche
``K``, ``replay_before_a<K>`` (the frame before its arch breaks) and
``replay_clog_a<K>`` (the frame where it clogs again), or one frame
``replay_t<T>`` (``--step T``), each as PNG and PDF, replacing only files of
the same names in the folder (they are not among the files :func:`plot_runs`
owns, so neither kind of plot deletes the other's).

Adding a figure: a module here with ``steps(numbers)`` (the drawing steps, one
per figure to write, each a callable of the folder that returns its files,
from a :class:`granclog.analysis.summary.Summary`), its numbers in
:mod:`granclog.analysis.summary`, and an entry of :data:`REGISTRY`.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["FigureSpec", "REGISTRY", "FIGURES", "FIGURE_FILES", "REPLAY_COLORS", "figure_specs",
           "owned_files",
           "plot_paths", "plot_runs", "plot_replays", "fig_tradeoff", "collect_runs", "group_runs",
           "fig_snapshot", "fig_angles", "fig_displacements", "fig_outflow", "fig_laws", "fig_arches"]


@dataclass(frozen=True)
class FigureSpec:
    """One figure of the registry.

    Attributes
    ----------
    name : str
        The ``--only`` name, and the first part of its file names.
    stems : tuple of str
        The file stems ``<figure>_<what>`` it writes.
    params : tuple of str
        The parameters that may follow a stem, in order, ``"?"`` marking those
        left out when they vary within the figure: ``("N", "Lx", "R?")``; the
        keys that tell figures apart may follow them (``_edge=line``).
    description : str
        One line: what it shows.
    module : str
        The module of :mod:`granclog.plot` that draws it (imported on use).
    function : str
        Its public drawing function, also reachable as ``granclog.plot.<function>``.
    summary : str or None
        The section of summary.json that holds its numbers
        (:data:`granclog.analysis.summary.SECTIONS`).
    """

    name: str
    stems: tuple
    params: tuple
    description: str
    module: str
    function: str
    summary: str | None

    def load(self):
        """The drawing module (imports matplotlib)."""
        return importlib.import_module(f"{__name__}.{self.module}")


#: The figures ``granclog plot`` draws, in drawing order, by ``--only`` name.
REGISTRY = {s.name: s for s in (
    FigureSpec("fig1", ("fig1_snapshot",), ("N", "Lx", "R"),
               "discs to scale, the hole, never-moved grains, surface profile h(x)",
               "fig1_snapshot", "fig_snapshot", None),
    FigureSpec("fig2", ("fig2_angles",), ("N", "Lx", "R"),
               "P(phi) of contact angles, initial against steady state",
               "fig2_angles", "fig_angles", "angles"),
    FigureSpec("fig3", ("fig3_displacements", "fig3_components"), ("N?", "Lx?", "R"),
               "P(Delta s) for the family of sizes, slopes and their extrapolation",
               "fig3_displacements", "fig_displacements", "displacements"),
    FigureSpec("fig4", ("fig4_outflow",), ("N", "Lx", "R?"),
               "P(rho) for the family of holes, with ML tail fits",
               "fig4_outflow", "fig_outflow", "outflow"),
    FigureSpec("laws", ("laws_outflow",), ("N", "Lx", "R?"),
               "<rho>, sigma and P(1) against R/r, with the fitted laws",
               "laws", "fig_laws", "laws"),
    FigureSpec("arches", ("arches_stats",), ("N?", "Lx?", "R?"),
               "grains per arch and arch span against R/r",
               "arches", "fig_arches", "arches"),
)}

#: The ``--only`` names, in drawing order.
FIGURES = tuple(REGISTRY)

#: The file stems of each figure (``<figure>_<what>``); a file name adds the
#: parameters and ``.png`` / ``.pdf``.
FIGURE_FILES = {s.name: s.stems for s in REGISTRY.values()}

#: The colourings of a replayed step (``granclog replay --color``, ``granclog plot --color``):
#: name -> colour bar label.
REPLAY_COLORS = {"displacement": "displacement since the avalanche began",
                 "speed": "speed (length per time step)"}

_NUM = r"-?\d+(?:\.\d+)?(?:e[+-]\d+)?"          # a number as "{:g}" writes it
_PARAM = {"N": r"_N\d+", "Lx": rf"_Lx{_NUM}", "R": rf"_R{_NUM}"}
_KEYS = rf"(?:_[A-Za-z][A-Za-z_]*={_NUM}|_[A-Za-z][A-Za-z_]*=[a-z]+)*"   # _edge=line_delta=0.05


def _name_pattern(spec: FigureSpec) -> str:
    params = "".join(f"(?:{_PARAM[p[:-1]]})?" if p.endswith("?") else _PARAM[p] for p in spec.params)
    return f"(?:{'|'.join(spec.stems)}){params}{_KEYS}"


#: The names :func:`plot_runs` writes, and so may delete in a reused folder.
_OWNED = re.compile(rf"(?:{'|'.join(map(_name_pattern, REGISTRY.values()))})\.(?:png|pdf)|summary\.json")


def figure_specs(only=None) -> list[FigureSpec]:
    """The registry entries named in ``only`` (default all), in drawing order.

    Raises
    ------
    ValueError
        A name that is not in :data:`FIGURES`.
    """
    want = set(FIGURES if not only else only)
    unknown = want - set(FIGURES)
    if unknown:
        raise ValueError(f"unknown figure(s) {sorted(unknown)}; choose from {', '.join(FIGURES)}")
    return [s for s in REGISTRY.values() if s.name in want]


def owned_files(figdir) -> list[Path]:
    """The files directly in ``figdir`` that :func:`plot_runs` writes: figures
    named as in :data:`FIGURE_FILES` (both formats) and ``summary.json``. Nothing
    else is ever deleted."""
    figdir = Path(figdir)
    if not figdir.is_dir():
        return []
    return sorted(p for p in figdir.iterdir()
                  if _OWNED.fullmatch(p.name) and (p.is_file() or p.is_symlink()))


#: Entry points imported on first use: name -> module.
_LAZY = {"plot_paths": f"{__name__}.driver", "plot_runs": f"{__name__}.driver",
         "plot_replays": f"{__name__}.driver",
         "fig_tradeoff": f"{__name__}.tradeoff",
         "collect_runs": "granclog.analysis.groups", "group_runs": "granclog.analysis.groups",
         **{s.function: f"{__name__}.{s.module}" for s in REGISTRY.values()}}


def __getattr__(name):
    """The entry points of :data:`_LAZY`, importing their module on first use."""
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
