"""Figures of the paper from granclog run files.

The only module of granclog that imports matplotlib. It draws with the
object-oriented API on Agg canvases (no pyplot, no GUI backend, no global
state), and writes every figure as PNG and PDF.

Entry point: :func:`plot_paths` (used by ``granclog plot``). Run files of the
same physical parameters (all config keys but ``seed``) are combined: their
avalanche records are concatenated and their histograms summed. A sweep folder
(``DIR/R=1.25/seed=3.h5``) is searched recursively for ``*.h5`` files.

Figures (each only when the data allow it; ``only`` / ``granclog plot --only``
picks some of :data:`FIGURES`: fig1, fig2, fig3, fig4, laws, arches). Every file
is named ``<figure>_<what>_<parameters>.png`` (and ``.pdf``): ``<figure>`` is the
``--only`` name, ``<what>`` says what is drawn, and ``<parameters>`` are those of
``N<N>_Lx<Lx>_R<R>`` (in this order) that have one value over everything drawn
in the figure (those that vary within it are left out):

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
- ``arches_stats_...``: grains per arch and arch span against R/r, when the runs
  hold per-arch records ``arch_size``/``arch_span`` (observables or engine state).

All numbers behind the figures go to ``summary.json`` in the figure folder.
A reused folder never mixes figures of earlier data with the new summary: the
figures are drawn into a hidden folder first, then :func:`plot_runs` deletes
the files of the folder that it owns (names of this scheme and
``summary.json``, see :func:`owned_files`; other files are left alone) and
moves the new ones in. Progress (loading files, drawing figures) goes to stderr
unless ``quiet``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure

from granclog import MODEL_VERSION
from granclog import analysis as an

__all__ = [
    "RunGroup",
    "collect_runs",
    "group_runs",
    "FIGURES",
    "FIGURE_FILES",
    "owned_files",
    "plot_paths",
    "plot_runs",
    "fig_snapshot",
    "fig_angles",
    "fig_displacements",
    "fig_outflow",
    "fig_laws",
    "fig_arches",
    "DISP_FIT_DECADES",
]

#: Default fit window of P(Delta s), in units of epsilon (lower end) and of the
#: grain diameter (upper end): from 100 epsilon to 0.1 d. Below, the lower
#: cut-off set by epsilon bends the distribution; above, the upper cut-off of
#: order one grain diameter.
DISP_FIT_DECADES = (100.0, 0.1)

#: Displacements below ``DISP_FLOOR * epsilon`` are rounding noise (the engine
#: makes no move shorter than eta = max(1e-3 epsilon, 1e-12)); they are not
#: drawn, and their number is reported in summary.json as ``below_floor``.
DISP_FLOOR = 1e-3

_MARKERS = "osD^v<>ph*"
_COLORS = ["#1b4f9c", "#d1495b", "#2e8540", "#edae49", "#6a4c93", "#00798c", "#8c564b", "#444444"]


# ---------------------------------------------------------------- data

def _cfg(run, *keys, default=None):
    d = run.config
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _hist(run, name):
    h = getattr(run, "histograms", None) or {}
    v = h.get(name)
    return None if v is None else np.asarray(v)


def _obs(run, name, burnin=False):
    src = (getattr(run, "burnin", None) if burnin else getattr(run, "observables", None)) or {}
    v = src.get(name)
    return np.zeros(0) if v is None else np.asarray(v)


def _freeze(x):
    if isinstance(x, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in x.items()))
    if isinstance(x, (list, tuple)):
        return tuple(_freeze(v) for v in x)
    return x


@dataclass
class RunGroup:
    """Runs of one set of physical parameters (they differ only in the seed).

    Attributes
    ----------
    runs : list
        The runs (:class:`granclog.store.RunData`, or objects with the same
        attributes).
    key : tuple
        The physical parameters they share (:func:`group_runs`).
    """

    runs: list
    key: tuple = field(repr=False)

    @property
    def first(self):
        """The first run; its config stands for the group's."""
        return self.runs[0]

    def cfg(self, *keys, default=None):
        """The first run's config value at ``keys`` (``cfg("hole", "R")``), or ``default``."""
        return _cfg(self.first, *keys, default=default)

    @property
    def N(self):
        """Number of grains (``grains.N``; the first run's grain count without it)."""
        return int(self.cfg("grains", "N", default=len(self.first.positions)))

    @property
    def Lx(self):
        """Bin width ``bin.Lx``."""
        return float(self.cfg("bin", "Lx"))

    @property
    def R(self):
        """Hole half-width ``hole.R``."""
        return float(self.cfg("hole", "R"))

    @property
    def r(self):
        """Grain radius ``grains.radius``."""
        return float(self.cfg("grains", "radius"))

    @property
    def epsilon(self):
        """Contact tolerance ``dynamics.epsilon`` (default 1e-6)."""
        return float(self.cfg("dynamics", "epsilon", default=1e-6))

    @property
    def tag(self):
        """``"N<N>_Lx<Lx>_R<R>"``, the group's name in file names and summary.json."""
        return f"N{self.N}_Lx{self.Lx:g}_R{self.R:g}"

    @property
    def family_tag(self):
        """``"N<N>_Lx<Lx>"``, the name of the family of hole sizes."""
        return f"N{self.N}_Lx{self.Lx:g}"

    @staticmethod
    def _rho_of(run):
        """Outflow of the complete avalanches of one run (truncated ones are cut
        at max_steps, so their outflow is incomplete: left out)."""
        rho = _obs(run, "rho").astype(np.int64)
        tr = _obs(run, "truncated")
        if tr.size == rho.size and tr.size:
            rho = rho[tr == 0]
        return rho

    def rho(self):
        """Outflow of the complete measured avalanches of all runs, concatenated
        (int64; avalanches cut at ``max_steps`` are left out)."""
        parts = [self._rho_of(r) for r in self.runs]
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)

    def rho_per_run(self):
        """As :meth:`rho`, one array per run."""
        return [self._rho_of(r) for r in self.runs]

    @property
    def n_truncated(self):
        """Measured avalanches cut at ``max_steps``, over all runs."""
        return int(sum(int(np.count_nonzero(_obs(r, "truncated"))) for r in self.runs))

    def hist_sum(self, name):
        """Histogram ``name`` summed over the runs that hold it.

        Returns
        -------
        ndarray or None
            None when no run holds it.

        Raises
        ------
        ValueError
            The runs' histograms differ in shape.
        """
        arrs = [_hist(r, name) for r in self.runs]
        arrs = [a for a in arrs if a is not None]
        if not arrs:
            return None
        if any(a.shape != arrs[0].shape for a in arrs):
            raise ValueError(f"histogram {name!r} differs in shape between seeds of {self.tag}")
        return np.sum(arrs, axis=0)

    def disp_edges(self):
        """The displacement bin edges of the first run that stores them, or None."""
        for r in self.runs:
            e = _hist(r, "disp_edges")
            if e is not None:
                return e
        return None

    @property
    def n_avalanches(self):
        """Measured avalanche records over all runs (truncated ones included)."""
        return int(sum(len(_obs(r, "rho")) for r in self.runs))


_PHYSICS_KEYS = {"bin": None, "grains": None, "hole": None,
                 "dynamics": ("delta", "epsilon"),
                 "protocol": ("burnin_avalanches", "burnin_outflow")}


def _physics_key(run):
    """The config keys that set the physics and the steady state: not the seed,
    the scheduler (exact either way), the run length or output options."""
    keep = {}
    for sect, names in _PHYSICS_KEYS.items():
        d = run.config.get(sect)
        if not isinstance(d, dict):
            continue
        keep[sect] = dict(d) if names is None else {k: d[k] for k in names if k in d}
    return _freeze(keep)


def group_runs(runs) -> list[RunGroup]:
    """Group runs that differ only in the seed (and in output/measure options).

    Runs go together when their sections ``bin``, ``grains`` and ``hole``,
    ``dynamics.delta``, ``dynamics.epsilon``, ``protocol.burnin_avalanches``
    and ``protocol.burnin_outflow`` agree; the scheduler, ``max_steps``, the
    run length and the measure and output options may differ.

    Parameters
    ----------
    runs : iterable
        Loaded runs (:class:`granclog.store.RunData`).

    Returns
    -------
    list of RunGroup
        Sorted by (N, Lx, R); runs keep their order within a group.
    """
    groups: dict = {}
    for r in runs:
        groups.setdefault(_physics_key(r), []).append(r)
    out = [RunGroup(v, k) for k, v in groups.items()]
    out.sort(key=lambda g: (g.N, g.Lx, g.R))
    return out


def _run_files(paths) -> list[tuple[Path, bool]]:
    """(file, found in a folder) for every path: a file, or a folder's ``*.h5``."""
    files: list[tuple[Path, bool]] = []
    for p in map(Path, paths):
        if p.is_dir():
            files.extend((f, True) for f in sorted(p.rglob("*.h5")))
        else:
            files.append((p, False))
    return files


def collect_runs(paths, loader=None, quiet: bool = True) -> list:
    """Load every run file in ``paths`` (files, or folders searched for ``*.h5``);
    with ``quiet=False``, report progress on stderr (granclog.runner.progress).

    Parameters
    ----------
    paths : iterable of str or Path
        Run files, or folders searched recursively (sorted) for ``*.h5``.
    loader : callable, optional
        Reads one file; default :func:`granclog.store.load_run`.
    quiet : bool
        No progress report.

    Returns
    -------
    list
        The loaded runs, each file once (by resolved path), in path order.

    Raises
    ------
    Exception
        Whatever ``loader`` raises for a file named directly
        (:class:`granclog.errors.FileFormatError` for ``load_run``).

    Warns
    -----
    UserWarning
        A file found in a folder that cannot be loaded; it is skipped.
    """
    from granclog.runner.progress import Progress

    if loader is None:
        from granclog.store import load_run as loader
    files = _run_files(paths)
    seen, runs = set(), []
    with Progress("loading run files", len(files), unit="file", quiet=quiet) as bar:
        for f, in_folder in files:
            rp = f.resolve()
            if rp in seen:
                bar.update(1)
                continue
            seen.add(rp)
            try:
                runs.append(loader(f))
            except Exception as exc:  # noqa: BLE001
                if not in_folder:
                    raise
                # a file of a folder that is being written or is damaged: say so, go on
                warnings.warn(f"skipping {f}: {exc}", stacklevel=2)
            bar.update(1)
    return runs


# ---------------------------------------------------------------- output

#: The file stems of each figure of :data:`FIGURES` (``<figure>_<what>``); a file
#: name adds the parameters of :func:`_params` and ``.png`` / ``.pdf``.
FIGURE_FILES = {"fig1": ("fig1_snapshot",), "fig2": ("fig2_angles",),
                "fig3": ("fig3_displacements", "fig3_components"), "fig4": ("fig4_outflow",),
                "laws": ("laws_outflow",), "arches": ("arches_stats",)}

_NUM = r"-?\d+(?:\.\d+)?(?:e[+-]\d+)?"          # a number as "{:g}" writes it
_N, _LX, _R = r"_N\d+", rf"_Lx{_NUM}", rf"_R{_NUM}"
#: The names :func:`plot_runs` writes, and so may delete in a reused folder.
_OWNED = re.compile(
    r"(?:"
    rf"(?:fig1_snapshot|fig2_angles){_N}{_LX}{_R}"
    rf"|fig3_(?:displacements|components)(?:{_N})?(?:{_LX})?{_R}"
    rf"|(?:fig4_outflow|laws_outflow){_N}{_LX}(?:{_R})?"
    rf"|arches_stats(?:{_N})?(?:{_LX})?(?:{_R})?"
    r")\.(?:png|pdf)|summary\.json")


def _params(groups) -> str:
    """``_N<N>_Lx<Lx>_R<R>``, keeping those parameters that have one value over
    ``groups`` (RunGroup objects), in this order; "" when all three vary."""
    out = ""
    for fmt in (lambda g: f"N{g.N}", lambda g: f"Lx{g.Lx:g}", lambda g: f"R{g.R:g}"):
        vals = {fmt(g) for g in groups}
        if len(vals) == 1:
            out += "_" + vals.pop()
    return out


def owned_files(figdir) -> list[Path]:
    """The files directly in ``figdir`` that :func:`plot_runs` writes: figures
    named as in :data:`FIGURE_FILES` (both formats) and ``summary.json``. Nothing
    else is ever deleted."""
    figdir = Path(figdir)
    if not figdir.is_dir():
        return []
    return sorted(p for p in figdir.iterdir()
                  if _OWNED.fullmatch(p.name) and (p.is_file() or p.is_symlink()))


def _new_fig(w, h):
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, figdir: Path, name: str) -> list[Path]:
    figdir.mkdir(parents=True, exist_ok=True)
    out = []
    for ext in ("png", "pdf"):
        p = figdir / f"{name}.{ext}"
        fig.savefig(p, dpi=150 if ext == "png" else None)
        out.append(p)
    return out


def _fmt(v, e, digits=2):
    if e is None or not np.isfinite(e) or e <= 0:
        return f"{v:.{digits}f}"
    d = max(0, -int(math.floor(math.log10(e))) + 1)
    d = min(d, 6)
    return f"{v:.{d}f} ± {e:.{d}f}"


# ---------------------------------------------------------------- fig 1

def fig_snapshot(run, figdir: Path, name: str | None = None, profile: bool = True) -> list[Path]:
    """Fig. 1: the discs to scale, the hole marked, never-disturbed grains shaded.

    Parameters
    ----------
    run : RunData
        The run drawn (its current positions).
    figdir : Path
        Folder of the figure (created).
    name : str, optional
        File stem; default ``fig1_snapshot_N<n>_Lx<Lx>_R<R>``.
    profile : bool
        Also draw the surface profile h(x).

    Returns
    -------
    list of Path
        The PNG and PDF written; empty when the run holds no positions.

    Notes
    -----
    Grains are shaded by ``moved_since`` only once the run has measured
    avalanches (stage ``"measure"`` or ``"done"``).
    """
    pos = np.asarray(run.positions, dtype=float)
    if pos.ndim != 2 or pos.shape[0] == 0:
        return []
    r = float(_cfg(run, "grains", "radius"))
    Lx = float(_cfg(run, "bin", "Lx"))
    R = float(_cfg(run, "hole", "R"))
    edge = _cfg(run, "hole", "edge", default="corner")
    xc = Lx / 2
    stage = getattr(run, "stage", "")
    moved = np.asarray(getattr(run, "moved_since", np.ones(len(pos), bool)), dtype=bool)
    measured = stage in ("measure", "done") and len(_obs(run, "rho")) > 0
    top = float(pos[:, 1].max() + r) if len(pos) else 1.0
    ymax = top + 2 * r
    w = float(np.clip(Lx / 8.0, 6.0, 14.0))      # keep discs a few pixels wide in wide bins
    h = min(max(w * ymax / Lx * 0.92 + 0.8, 3.0), 14.0)
    fig = _new_fig(w, h)
    ax = fig.add_subplot()
    # periodic images of grains cut by the x boundaries
    xs, ys, idx = [pos[:, 0]], [pos[:, 1]], [np.arange(len(pos))]
    lo = pos[:, 0] < r
    hi = pos[:, 0] > Lx - r
    xs += [pos[lo, 0] + Lx, pos[hi, 0] - Lx]
    ys += [pos[lo, 1], pos[hi, 1]]
    idx += [np.flatnonzero(lo), np.flatnonzero(hi)]
    X, Y, I = np.concatenate(xs), np.concatenate(ys), np.concatenate(idx)
    if measured:
        colors = np.where(moved[I], "#e9c46a", "#264653")
    else:
        colors = np.full(len(I), "#e9c46a")
    d = 2 * r
    coll = EllipseCollection(np.full(len(I), d), np.full(len(I), d), np.zeros(len(I)),
                             units="xy", offsets=np.column_stack([X, Y]),
                             offset_transform=ax.transData, facecolors=colors,
                             edgecolors="k", linewidths=0.25)
    ax.add_collection(coll)
    # floor and hole
    ax.plot([0, xc - R], [0, 0], color="k", lw=2, solid_capstyle="butt")
    ax.plot([xc + R, Lx], [0, 0], color="k", lw=2, solid_capstyle="butt")
    if edge == "line":
        ax.plot([xc - R, xc + R], [0, 0], color="#d62828", lw=3, ls=":", label=f"hole (2R = {2 * R:g}, line)")
    else:
        ax.plot([xc - R, xc + R], [0, 0], color="#d62828", lw=3, solid_capstyle="butt",
                label=f"hole (2R = {2 * R:g})")
        ax.plot([xc - R, xc + R], [0, 0], "o", color="#d62828", ms=3)
    if profile:
        try:
            from granclog.measure.kernels import surface_profile
            hx, hh = surface_profile(pos, Lx, r)
            ax.step(hx, hh, where="mid", color="#2a9d8f", lw=1.0, label="surface h(x)")
        except Exception:  # noqa: BLE001 - the profile is optional decoration
            pass
    if measured:
        from matplotlib.patches import Patch
        n_still = int((~moved).sum())
        handles = [Patch(fc="#264653", ec="k", lw=0.3, label=f"never moved ({n_still})"),
                   Patch(fc="#e9c46a", ec="k", lw=0.3, label="moved since measuring")]
        h0, _ = ax.get_legend_handles_labels()
        handles = handles + h0
    else:
        handles, _ = ax.get_legend_handles_labels()
    # below the x axis, so that it never hides grains
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.5 / h - 0.02), ncol=2,
              fontsize=7, frameon=False)
    ax.set_xlim(0, Lx)
    ax.set_ylim(-1.0, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    n_aval = len(_obs(run, "rho"))
    ax.set_title(f"N = {len(pos)}, $L_x$ = {Lx:g}, R = {R:g}, r = {r:.4g}; "
                 f"{n_aval} avalanches measured ({stage})", fontsize=8)
    name = name or f"fig1_snapshot_N{len(pos)}_Lx{Lx:g}_R{R:g}"
    return _save(fig, figdir, name)


# ---------------------------------------------------------------- fig 2

def _angle_panel(ax, p_init, p_steady, bin_deg, start_deg=0.0):
    n = len(p_steady if p_steady is not None else p_init)
    c = (start_deg + (np.arange(n) + 0.5) * bin_deg) % 360.0
    o = np.argsort(c)
    if p_init is not None:
        ax.plot(c[o], p_init[o], "o", ms=2.2 if bin_deg < 3 else 3.5, color="k", label="initial (BDRM)")
    if p_steady is not None:
        ax.plot(c[o], p_steady[o], "o", ms=3.0 if bin_deg < 3 else 4.5, mfc="none", mec="#d1495b",
                mew=0.8, label="steady state")
    ax.axhline(bin_deg / 360.0, color="0.5", lw=0.7, ls=":", label="uniform")
    ax.set_xlim(0, 360)
    ax.set_xticks(np.arange(0, 361, 60))
    ax.set_xlabel(r"$\phi$ (degrees)")
    ax.set_ylabel(r"$P(\phi)$")
    if start_deg:
        w = bin_deg
        ax.set_title(f"{w:g}° bins [{w:g}k{start_deg:+g}°, {w:g}k{start_deg + w:+g}°): "
                     f"centred on multiples of {w:g}°", fontsize=9)
    else:
        ax.set_title(f"{bin_deg:g}° bins", fontsize=9)
    ymax = max(np.max(p_init) if p_init is not None else 0, np.max(p_steady) if p_steady is not None else 0)
    ax.set_ylim(0, max(0.03 if bin_deg <= 1.0 else 0.0, 1.08 * ymax))


def fig_angles(group: RunGroup, figdir: Path, summary: dict | None = None) -> list[Path]:
    """Fig. 2: P(phi) of the initial deposit and of the steady state.

    Parameters
    ----------
    group : RunGroup
        Its ``angles_initial`` and steady-state ``angles`` histograms are summed.
    figdir : Path
        Folder of the figure (created).
    summary : dict, optional
        Receives ``summary["angles"][group.tag]``: peak tables
        (:func:`granclog.analysis.contact_angle_summary`) and the L1 distance
        between the two distributions, per bin width.

    Returns
    -------
    list of Path
        The PNG and PDF written; empty when neither histogram holds counts.

    Notes
    -----
    One panel at the stored bin width and, when it divides 5 deg, a second
    one rebinned to 5-deg bins centred on the multiples of 5.
    """
    init = group.hist_sum("angles_initial")
    steady = group.hist_sum("angles")
    samples = group.hist_sum("angles_samples")
    if steady is not None and (samples is not None and int(np.sum(samples)) == 0 or steady.sum() == 0):
        steady = None
    if init is not None and init.sum() == 0:
        init = None
    if init is None and steady is None:
        return []
    nb = len(init if init is not None else steady)
    bin_deg = float(group.cfg("measure", "angle_bin_deg", default=360.0 / nb))
    if abs(nb * bin_deg - 360) > 1e-6:
        bin_deg = 360.0 / nb
    panels = [(1, bin_deg, 0)]
    factor = int(round(5.0 / bin_deg))
    if factor > 1 and abs(factor * bin_deg - 5.0) < 1e-9 and nb % factor == 0:
        # groups centred (to half a fine bin) on the multiples of 5 deg
        panels.append((factor, 5.0, factor // 2))
    fig = _new_fig(5.0 * len(panels), 3.6)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    summ = {}
    for ax, (fac, bd, off) in zip(axes, panels):
        start = -(off + 0.5) * bin_deg   # engine bins are centred on multiples of bin_deg
        pi = an.rebin(init, fac, offset=off) if init is not None else None
        ps = an.rebin(steady, fac, offset=off) if steady is not None else None
        pi = pi / pi.sum() if pi is not None else None
        ps = ps / ps.sum() if ps is not None else None
        _angle_panel(ax, pi, ps, bd, start)
        entry = {"bin_start_deg": start}
        for lab, cnt in (("initial", pi), ("steady", ps)):
            if cnt is not None:
                s = an.contact_angle_summary(cnt, bd, start_deg=start)
                entry[lab] = {"baseline": s.baseline, "uniform": s.uniform, "peaks": s.table()}
        if pi is not None and ps is not None:
            entry["l1_initial_vs_steady"] = an.l1_distance(pi, ps)
        summ[f"{bd:g}deg"] = entry
    axes[0].legend(fontsize=7, loc="upper right")
    n_s = int(np.sum(samples)) if samples is not None else 0
    fig.suptitle(f"contact angles: N = {group.N}, $L_x$ = {group.Lx:g}, R = {group.R:g}; "
                 f"steady state averaged over {n_s} configurations, {len(group.runs)} run(s)",
                 fontsize=8)
    if summary is not None:
        summary.setdefault("angles", {})[group.tag] = summ
    return _save(fig, figdir, f"fig2_angles{_params([group])}")


# ---------------------------------------------------------------- fig 3

def _disp_density(group: RunGroup, name: str, zero_index: int):
    edges = group.disp_edges()
    counts = group.hist_sum(name)
    if edges is None or counts is None or counts.sum() == 0:
        return None
    zeros = group.hist_sum("disp_zero")
    nz = int(zeros[zero_index]) if zeros is not None and len(zeros) > zero_index else 0
    c, d, n = an.density_from_histogram(edges, counts, total=counts.sum() + nz)
    keep = c >= DISP_FLOOR * group.epsilon
    return c[keep], d[keep], n[keep], nz, int(n[~keep].sum())


def _disp_fit_range(group: RunGroup, disp_range):
    if disp_range is not None:
        return disp_range
    return (DISP_FIT_DECADES[0] * group.epsilon, DISP_FIT_DECADES[1] * 2 * group.r)


def _slope_with_seed_scatter(group, name, zi, xr, base_fit):
    """Error of the slope: the least-squares error of the pooled fit (from the
    scatter of the bins about the line, so it includes curvature; Poisson
    weights would ignore that displacements within an avalanche are
    correlated), or the standard error of the per-seed slopes when there are
    at least three seeds, whichever is larger."""
    err = base_fit.slope_err
    if len(group.runs) >= 3:
        slopes = []
        for r in group.runs:
            sub = RunGroup([r], group.key)
            dd = _disp_density(sub, name, zi)
            if dd is None:
                continue
            try:
                slopes.append(an.fit_loglog_slope(dd[0], dd[1], xr).slope)
            except ValueError:
                continue
        if len(slopes) >= 3:
            err = max(err, float(np.std(slopes, ddof=1) / math.sqrt(len(slopes))))
    return err


def fig_displacements(groups, figdir: Path, summary: dict | None = None,
                      disp_range=None, power: float = -0.5) -> list[Path]:
    """Fig. 3: P(Delta s) for the family of sizes, slopes, and their L^power extrapolation.

    Groups with displacement histograms are split into families of equal hole,
    grain radius and dynamics (differing in N and Lx); each family gets its own
    figure pair (``fig3_displacements_<params>``, ``fig3_components_<params>``:
    the parameters of N, Lx, R that are one value over the family). The
    extrapolation needs two or more distinct Lx.

    Parameters
    ----------
    groups : list of RunGroup
        Groups without displacement histograms are skipped.
    figdir : Path
        Folder of the figures (created).
    summary : dict, optional
        Receives ``summary["displacements"]``: per group the slopes, their
        errors and fit ranges, and the extrapolation.
    disp_range : (float, float), optional
        Fit range of the slopes; default :data:`DISP_FIT_DECADES`, from
        ``100 epsilon`` to ``0.1`` grain diameter.
    power : float
        Exponent of the finite-size correction (``L**power``).

    Returns
    -------
    list of Path
        The files written (PNG and PDF of each figure).
    """
    fams: dict = {}
    for g in groups:
        dd = _disp_density(g, "disp_s", 0)
        if dd is None:
            continue
        key = (g.R, g.r, g.cfg("hole", "edge"), g.cfg("dynamics", "delta"), g.epsilon)
        fams.setdefault(key, []).append((g, dd))
    written: list[Path] = []
    allsumm = {}
    for key in sorted(fams, key=lambda k: tuple(map(str, k))):
        fam = sorted(fams[key], key=lambda t: (t[0].Lx, t[0].N))
        suffix = _params([g for g, _ in fam])
        w, summ = _fig_displacements_family(fam, figdir, suffix, disp_range, power)
        written += w
        allsumm.update(summ if len(fams) == 1 else {f"R{key[0]:g}": summ})
    if summary is not None and allsumm:
        summary["displacements"] = allsumm
    return written


def _size_label(g, fam_groups):
    lab = f"N = {g.N}, $L_x$ = {g.Lx:g}"
    if len({x.R for x in fam_groups}) > 1:
        lab += f", R = {g.R:g}"
    return lab


def _fig_displacements_family(fam, figdir, suffix, disp_range, power):
    written: list[Path] = []
    summ = {}
    fam_groups = [g for g, _ in fam]
    fig = _new_fig(9.0, 4.0)
    ax, ax2 = fig.subplots(1, 2, width_ratios=[1.6, 1.0])
    Ls, slopes, errs = [], [], []
    for i, (g, (c, d, n, nz, nfloor)) in enumerate(fam):
        col, mk = _COLORS[i % len(_COLORS)], _MARKERS[i % len(_MARKERS)]
        m = n > 0
        xr = _disp_fit_range(g, disp_range)
        lab = _size_label(g, fam_groups)
        entry = {"N": g.N, "Lx": g.Lx, "R": g.R, "runs": len(g.runs), "avalanches": g.n_avalanches,
                 "displacements": int(n.sum()), "zeros": nz, "below_floor": nfloor,
                 "fit_range": list(xr)}
        try:
            f = an.fit_loglog_slope(c, d, xr)
            err = _slope_with_seed_scatter(g, "disp_s", 0, xr, f)
            lab += f": slope {_fmt(f.slope, err)}"
            xx = np.geomspace(*xr, 20)
            ax.plot(xx, 10 ** f(np.log10(xx)), "-", color="k", lw=2.2, zorder=4)
            ax.plot(xx, 10 ** f(np.log10(xx)), "-", color=col, lw=1.2, zorder=5)
            Ls.append(g.Lx)
            slopes.append(-f.slope)
            errs.append(err)
            entry.update(slope=f.slope, slope_err=err, chi2=f.chi2, dof=f.dof)
        except ValueError:
            pass
        ax.plot(c[m], d[m], mk, ms=3, color=col, mfc="none", mew=0.8, label=lab)
        summ[g.tag] = entry
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\Delta s$")
    ax.set_ylabel(r"$P(\Delta s)$")
    ax.legend(fontsize=7, loc="lower left")
    xr0 = _disp_fit_range(fam[0][0], disp_range)
    ax.set_title(f"R = {fam[0][0].R:g}, r = {fam[0][0].r:.4g}; lines: least squares over "
                 f"{xr0[0]:.0e} ≤ Δs ≤ {xr0[1]:.2g}", fontsize=8)
    ax2.set_xlabel(rf"$L_x^{{{power:g}}}$")
    ax2.set_ylabel(r"$-$slope of $P(\Delta s)$")
    if len(Ls) >= 1:
        Lp = np.asarray(Ls) ** power
        ax2.errorbar(Lp, slopes, yerr=errs, fmt="o", color="k", ms=4, capsize=2, label="measured")
        for L, x, y in zip(Ls, Lp, slopes):
            ax2.annotate(f"{L:g}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ext = None
    if len(set(Ls)) >= 2:
        try:
            ext = an.extrapolate_finite_size(Ls, slopes, errs if all(e > 0 and np.isfinite(e) for e in errs)
                                             else None, power=power)
        except ValueError:
            ext = None
    if ext is not None:
        xx = np.linspace(0, max(np.asarray(Ls) ** power) * 1.1, 50)
        ax2.plot(xx, ext.fit(xx), "-", color="#d1495b", lw=1)
        ax2.errorbar([0], [ext.value], yerr=[ext.value_err] if np.isfinite(ext.value_err) else None,
                     fmt="s", color="#d1495b", ms=5, capsize=3,
                     label=rf"$L\to\infty$: {_fmt(ext.value, ext.value_err)}")
        summ["extrapolation"] = {"power": power, "value": ext.value, "value_err": ext.value_err,
                                 "slope": ext.fit.slope, "slope_err": ext.fit.slope_err,
                                 "chi2": ext.fit.chi2, "dof": ext.fit.dof}
    ax2.axhline(0.97, color="0.4", lw=0.8, ls="--", label="paper: 0.97 ± 0.05")
    ax2.axhspan(0.92, 1.02, color="0.85", zorder=0)
    ax2.set_xlim(left=-0.01)
    ax2.legend(fontsize=7, loc="best")
    ax2.set_title("finite-size extrapolation", fontsize=8)
    written += _save(fig, figdir, "fig3_displacements" + suffix)

    # components |dx|, |dy|
    comp = [(g, _disp_density(g, "disp_x", 1), _disp_density(g, "disp_y", 2)) for g, _ in fam]
    comp = [t for t in comp if t[1] is not None or t[2] is not None]
    if comp:
        fig = _new_fig(9.0, 3.8)
        axes = fig.subplots(1, 2, sharey=True)
        for j, (lab, sym) in enumerate((("x", r"|\Delta x|"), ("y", r"|\Delta y|"))):
            a = axes[j]
            for i, t in enumerate(comp):
                g, dd = t[0], t[1 + j]
                if dd is None:
                    continue
                c, d, n = dd[:3]
                col, mk = _COLORS[i % len(_COLORS)], _MARKERS[i % len(_MARKERS)]
                xr = _disp_fit_range(g, disp_range)
                txt = _size_label(g, fam_groups)
                try:
                    f = an.fit_loglog_slope(c, d, xr)
                    txt += f": slope {_fmt(f.slope, f.slope_err)}"
                    summ[g.tag][f"slope_{lab}"] = f.slope
                    summ[g.tag][f"slope_{lab}_err"] = f.slope_err
                except ValueError:
                    pass
                a.plot(c[n > 0], d[n > 0], mk, ms=3, color=col, mfc="none", mew=0.8, label=txt)
            a.set_xscale("log")
            a.set_yscale("log")
            a.set_xlabel(f"${sym}$")
            a.set_ylabel(f"$P({sym})$")
            a.legend(fontsize=7, loc="lower left")
        written += _save(fig, figdir, "fig3_components" + suffix)
    return written, summ


# ---------------------------------------------------------------- fig 4 and laws

def _families(groups):
    fams: dict = {}
    for g in groups:
        rho = g.rho()
        if len(rho) == 0 or rho.max() <= 1:   # R < r: only the deleted grain leaves
            continue
        fams.setdefault((g.N, g.Lx, g.r, g.cfg("hole", "edge")), []).append(g)
    return [sorted(v, key=lambda g: g.R) for _, v in sorted(fams.items(), key=lambda kv: kv[0][:2])]


def _tail_fit(rho, min_n=50):
    """ML tail fit; its alpha_err is the larger of the ML error (independent
    samples) and the delete-one-batch jackknife (correlated avalanches)."""
    if len(rho) < min_n or len(np.unique(rho)) < 3:
        return None
    try:
        f = an.fit_tail(rho, discrete=True)
    except ValueError:
        return None
    jk = an.tail_alpha_jackknife(rho, f.xmin)
    if np.isfinite(jk) and jk > f.alpha_err:
        f = dataclasses.replace(f, alpha_err=jk)
    return f


def fig_outflow(groups, figdir: Path, summary: dict | None = None, fits: dict | None = None) -> list[Path]:
    """Fig. 4: P(rho) on log-log axes for each R family, with tail fits.

    A family is the groups of equal N, Lx, r and edge model; groups whose
    outflow never exceeds 1 (no grain passes the hole) are left out.

    Parameters
    ----------
    groups : list of RunGroup
    figdir : Path
        Folder of the figures (created).
    summary : dict, optional
        Receives ``summary["outflow"]``: per group the number of avalanches,
        P(1), the mean and the tail fit.
    fits : dict, optional
        Receives the tail fit (:class:`granclog.analysis.TailFit`, or None
        when none could be made) by group tag, for :func:`fig_laws`.

    Returns
    -------
    list of Path
        The files written (PNG and PDF per family).
    """
    written = []
    fams = _families(groups)
    for fam in fams:
        fig = _new_fig(6.4, 4.6)
        ax = fig.add_subplot()
        summ = {}
        dmin, dmax = np.inf, 0.0
        for i, g in enumerate(fam):
            rho = g.rho()
            col, mk = _COLORS[i % len(_COLORS)], _MARKERS[i % len(_MARKERS)]
            c, d, n = an.log_binned_density(rho, bins_per_decade=10, discrete=True)
            m = n > 0
            dmin, dmax = min(dmin, d[m].min()), max(dmax, d[m].max())
            f = _tail_fit(rho)
            if fits is not None:
                fits[g.tag] = f
            lab = f"R = {g.R:g} (R/r = {g.R / g.r:.2f})"
            entry = {"R": g.R, "R_over_r": g.R / g.r, "avalanches": int(len(rho)), "runs": len(g.runs),
                     "P1": float(np.mean(rho == 1)), "mean": float(np.mean(rho))}
            if f is not None:
                lab += (rf": $\sigma$ = {_fmt(f.alpha, f.alpha_err)}, $\rho_{{min}}$ = {f.xmin:g}; "
                        f"LR {f.R:+.1f} (p = {f.p:.2g})")
                entry["tail"] = f.as_dict()
                # fitted laws, scaled to the fraction of samples in the tail
                frac = f.n_tail / len(rho)
                k = np.unique(np.round(np.geomspace(f.xmin, max(rho.max(), f.xmin + 1), 40)))
                from scipy.special import zeta
                pl = frac * k ** (-f.alpha) / zeta(f.alpha, f.xmin)
                ax.plot(k, pl, "-", color=col, lw=1.0)
                q = math.exp(-f.lam)
                geo = frac * (1 - q) * q ** (k - f.xmin)
                ax.plot(k, geo, ":", color=col, lw=1.0)
            ax.plot(c[m], d[m], mk, ms=3.5, color=col, mfc="none", mew=0.9, label=lab)
            summ[g.tag] = entry
        ax.set_xscale("log")
        ax.set_yscale("log")
        if dmin < np.inf:
            ax.set_ylim(0.2 * dmin, 2.0 * dmax)
        ax.set_xlabel(r"$\rho$")
        ax.set_ylabel(r"$P(\rho)$")
        g0 = fam[0]
        ax.set_title(f"N = {g0.N}, $L_x$ = {g0.Lx:g}, r = {g0.r:.4g}\n"
                     r"solid: power law above $\rho_{min}$, dotted: geometric (ML fits); "
                     "LR > 0 favours the power law", fontsize=8)
        ax.legend(fontsize=7, loc="lower left")
        name = f"fig4_outflow{_params(fam)}"
        written += _save(fig, figdir, name)
        if summary is not None:
            summary.setdefault("outflow", {}).update(summ)
    return written


def fig_laws(groups, figdir: Path, summary: dict | None = None, fits: dict | None = None) -> list[Path]:
    """<rho> vs R/r with exp(alpha (R/r-1)), sigma vs R/r with a line, P(1) vs R/r.

    One figure per family of :func:`fig_outflow` with at least two hole sizes
    of two or more avalanches each; the alternative laws of
    :data:`granclog.analysis.MEAN_LAWS` are drawn too.

    Parameters
    ----------
    groups : list of RunGroup
    figdir : Path
        Folder of the figures (created).
    summary : dict, optional
        Receives ``summary["laws"][family_tag]``: the means with their
        intervals, P(1), the tail exponents and the fits.
    fits : dict, optional
        Tail fits by group tag from :func:`fig_outflow`; missing ones are fitted here.

    Returns
    -------
    list of Path
        The files written.
    """
    written = []
    fams = [f for f in _families(groups) if len({g.R for g in f}) >= 2]
    for fam in fams:
        x, mean, lo, hi, err, p1, p1e, methods, run_means, r1s = [], [], [], [], [], [], [], [], [], []
        xs, sig, sige = [], [], []
        for g in fam:
            rho = g.rho()
            if len(rho) < 2:
                continue
            # batch means within each run (avalanches of one run are correlated for
            # hundreds of avalanches), and the scatter between runs when there are >= 3
            s = an.outflow_stats([r for r in g.rho_per_run() if len(r)])
            x.append(g.R / g.r)
            mean.append(s.mean)
            lo.append(s.mean_lo)
            hi.append(s.mean_hi)
            err.append(s.mean_err)
            p1.append(s.p1)
            p1e.append(s.p1_err)
            methods.append(s.method)
            run_means.append(list(s.run_means))
            r1s.append([s.batch_r1, s.batch_r1_limit])
            f = fits.get(g.tag) if fits is not None and g.tag in fits else _tail_fit(rho)
            if f is not None:
                xs.append(g.R / g.r)
                sig.append(f.alpha)
                sige.append(f.alpha_err)
        if len(x) < 2:
            continue
        x, mean, lo, hi, err = map(np.asarray, (x, mean, lo, hi, err))
        fig = _new_fig(11.0, 4.0)
        a1, a2, a3 = fig.subplots(1, 3)
        a1.errorbar(x, mean, yerr=[mean - lo, hi - mean], fmt="o", color="k", ms=4, capsize=2,
                    label=f"measured (95% CI, {' / '.join(sorted(set(methods)))})")
        entry = {"R_over_r": x.tolist(), "mean_rho": mean.tolist(), "ci_lo": lo.tolist(),
                 "ci_hi": hi.tolist(), "ci_method": methods,
                 "run_means": run_means, "batch_r1_and_limit": r1s, "P1": p1, "P1_err": p1e,
                 "sigma_R_over_r": xs, "sigma": sig, "sigma_err": sige}
        try:
            ef = an.fit_mean_outflow(x, mean, np.where(err > 0, err, np.max(err[err > 0], initial=1.0)))
            xx = np.linspace(min(1.0, x.min()), x.max() * 1.03, 100)
            a1.plot(xx, ef(xx), "-", color="#d1495b",
                    label=rf"$A\,e^{{\alpha(R/r-1)}}$, $\alpha$ = {_fmt(ef.alpha, ef.alpha_err)}"
                          + (rf", $\chi^2$/dof = {ef.chi2:.1f}/{ef.dof}" if ef.dof > 0 else ""))
            entry["exp_fit"] = {"alpha": ef.alpha, "alpha_err": ef.alpha_err, "A": ef.A,
                                "A_err": ef.A_err, "chi2": ef.chi2, "dof": ef.dof}
        except (ValueError, RuntimeError):
            pass
        # beyond the paper: the outlet-area law and a divergence at a critical R/r
        e1 = np.where(err > 0, err, np.max(err[err > 0], initial=1.0))
        for law, style, color, label in (
                ("area", "--", "#2e86ab", r"$A\,e^{{C (R/r)^2}}$, $C$ = {C}"),
                ("divergence", ":", "#3d8b37", r"$A\,(x_c - R/r)^{{-\gamma}}$, $x_c$ = {xc}, $\gamma$ = {gamma}")):
            try:
                lf = an.fit_mean_law(x, mean, e1, law)
            except (ValueError, RuntimeError):
                continue
            xx = np.linspace(min(1.0, x.min()), x.max() * 1.03, 100)
            pv = {k: _fmt(v, lf.errors[k]) for k, v in lf.params.items()}
            a1.plot(xx, lf(xx), style, color=color,
                    label=label.format(**pv) + (rf", $\chi^2$/dof = {lf.chi2:.1f}/{lf.dof}" if lf.dof > 0 else ""))
            entry.setdefault("mean_laws", {})[law] = {
                "formula": lf.formula, "params": lf.params, "errors": lf.errors,
                "chi2": lf.chi2, "dof": lf.dof}
        a1.set_yscale("log")
        _plain_log_ticks(a1.yaxis)
        a1.set_xlabel(r"$R/r$")
        a1.set_ylabel(r"$\langle\rho\rangle$")
        a1.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
        a1.set_title(r"paper: $\alpha$ = 0.7", fontsize=8)
        if xs:
            a2.errorbar(xs, sig, yerr=sige, fmt="o", color="k", ms=4, capsize=2, label="ML tail fit")
            if len(xs) >= 2:
                try:
                    lf = an.fit_linear(xs, sig, sige)
                    xx = np.linspace(min(xs) * 0.97, max(xs) * 1.03, 10)
                    a2.plot(xx, lf(xx), "-", color="#d1495b",
                            label=rf"$\sigma = k\,R/r + \sigma_0$: $k$ = {_fmt(lf.slope, lf.slope_err)}, "
                                  rf"$\sigma_0$ = {_fmt(lf.intercept, lf.intercept_err)}"
                                  + (rf", $\chi^2$/dof = {lf.chi2:.1f}/{lf.dof}" if lf.dof > 0 else ""))
                    entry["sigma_fit"] = {"k": lf.slope, "k_err": lf.slope_err, "intercept": lf.intercept,
                                          "intercept_err": lf.intercept_err, "chi2": lf.chi2, "dof": lf.dof}
                except ValueError:
                    pass
            a2.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
        a2.set_xlabel(r"$R/r$")
        a2.set_ylabel(r"$\sigma$")
        a2.set_title(r"$P(\rho)\sim\rho^{-\sigma}$; paper: $\sigma = k\,R/r$, $k$ = 1.6", fontsize=8)
        a3.errorbar(x, p1, yerr=p1e, fmt="o", color="k", ms=4, capsize=2)
        a3.set_xlabel(r"$R/r$")
        a3.set_ylabel(r"$P(1)$")
        a3.set_title("paper: P(1) decreases with R", fontsize=8)
        name = f"laws_outflow{_params(fam)}"
        written += _save(fig, figdir, name)
        if summary is not None:
            summary.setdefault("laws", {})[fam[0].family_tag] = entry
    return written


def _plain_log_ticks(axis):
    """Plain numbers (2, 5, 10, ...) instead of 2x10^0 on a log axis of small range."""
    from matplotlib.ticker import FuncFormatter

    def minor(v, _):
        m = v / 10 ** math.floor(math.log10(v) + 1e-9) if v > 0 else 0
        return f"{v:g}" if round(m) in (2, 3, 5) and abs(m - round(m)) < 1e-6 else ""

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(FuncFormatter(minor))


# ---------------------------------------------------------------- arches

def _arch_arrays(run):
    """Per-arch (grains, span) records, wherever the run keeps them: the
    measured observables ``arch_size``/``arch_span``, else the engine state."""
    for src in (getattr(run, "observables", None) or {}, getattr(run, "engine_state", None) or {}):
        if "arch_size" in src and "arch_span" in src:
            a, b = np.asarray(src["arch_size"]), np.asarray(src["arch_span"], dtype=float)
            if a.size and a.size == b.size:
                return a, b
    return None


def _arch_data(groups):
    data = []
    for g in groups:
        arrs = [_arch_arrays(r) for r in g.runs]
        arrs = [(a[0][a[0] > 0], a[1][a[0] > 0]) for a in arrs if a is not None]
        if sum(a[0].size for a in arrs) < 2:
            continue
        data.append((g, arrs))
    data.sort(key=lambda t: t[0].R)
    return data


def _arches_figure(data):
    """The arch figure of ``_arch_data`` (non-empty) and its summary entries."""
    fig = _new_fig(12.0, 3.8)
    a1, a2, a3 = fig.subplots(1, 3)
    summ = {}
    x, ms, mse, sp, spe, hole, radii, methods = [], [], [], [], [], [], set(), set()
    for i, (g, arrs) in enumerate(data):
        size = np.concatenate([a[0] for a in arrs])
        span = np.concatenate([a[1] for a in arrs])
        col, mk = _COLORS[i % len(_COLORS)], _MARKERS[i % len(_MARKERS)]
        k = np.arange(size.min(), size.max() + 1)
        pk = np.array([(size == v).mean() for v in k])
        a1.plot(k[pk > 0], pk[pk > 0], mk + "-", ms=3.5, color=col, mfc="none", lw=0.7,
                label=f"R/r = {g.R / g.r:.2f}")
        # successive arches of one run are correlated: batch means, or the scatter
        # between runs when there are >= 3 (analysis.runs_mean_ci)
        _, lo, hi, _, how = an.runs_mean_ci([a[0] for a in arrs])
        _, slo, shi, _, span_how = an.runs_mean_ci([a[1] for a in arrs])
        methods |= {how, span_how}
        x.append(g.R / g.r)
        ms.append(size.mean())
        mse.append((lo, hi))
        sp.append(span.mean())
        spe.append((slo, shi))
        hole.append(2 * g.R)
        radii.add(g.r)
        summ[g.tag] = {"R_over_r": g.R / g.r, "arches": int(size.size), "mean_grains": float(size.mean()),
                       "mean_grains_ci": [lo, hi], "mean_span": float(span.mean()),
                       "mean_span_ci": [slo, shi]}
    a1.set_yscale("log")
    a1.set_xlabel("grains per arch")
    a1.set_ylabel("P(grains per arch)")
    a1.legend(fontsize=7)
    x = np.asarray(x)
    ms, sp, hole = np.asarray(ms), np.asarray(sp), np.asarray(hole)
    mse, spe = np.asarray(mse, dtype=float), np.asarray(spe, dtype=float)
    a2.errorbar(x, ms, yerr=[ms - mse[:, 0], mse[:, 1] - ms], fmt="o", color="k", ms=4, capsize=2)
    a2.set_xlabel(r"$R/r$")
    a2.set_ylabel("mean grains per arch")
    a2.set_title(f"95% CI ({' / '.join(sorted(methods))})", fontsize=8)
    a3.errorbar(x, sp, yerr=[sp - spe[:, 0], spe[:, 1] - sp], fmt="s", color="k", ms=4, capsize=2,
                mfc="none", label="mean span")
    # the hole width, across the whole panel (also for a single R), inside the y range
    pad = 0.06 * (x.max() - x.min()) if x.max() > x.min() else 0.1 * max(x.max(), 0.1)
    xlim = (x.min() - pad, x.max() + pad)
    if len(radii) == 1:            # 2R = 2 r (R/r): a straight line across the panel
        hx = np.asarray(xlim)
        hole = 2 * radii.pop() * hx
        a3.plot(hx, hole, ":", color="0.4", lw=1.4, label="hole width 2R")
    else:                          # grains of several sizes: 2R at each point
        a3.plot(x, hole, ":", marker="_", ms=10, color="0.4", lw=1.4, label="hole width 2R")
    a2.set_xlim(*xlim)                # the two panels against R/r share their x range
    a3.set_xlim(*xlim)
    ys = np.concatenate([sp, spe.ravel(), hole])
    ys = ys[np.isfinite(ys)]
    y0, y1 = float(ys.min()), float(ys.max())
    m = 0.08 * (y1 - y0) if y1 > y0 else 0.1 * max(abs(y1), 1.0)
    a3.set_ylim(y0 - m, y1 + m)
    a3.set_xlabel(r"$R/r$")
    a3.set_ylabel("mean arch span")
    a3.legend(fontsize=7, loc="best")
    return fig, summ


def fig_arches(groups, figdir: Path, summary: dict | None = None) -> list[Path]:
    """Arch statistics: P(grains per arch) and mean grains / span against R/r,
    with the hole width 2R for comparison.

    Parameters
    ----------
    groups : list of RunGroup
        Groups with at least two arch records (``arch_size`` > 0, from the
        observables or the engine state) are drawn.
    figdir : Path
        Folder of the figure (created).
    summary : dict, optional
        Receives ``summary["arches"]``: per group the number of arches and
        the mean grains and span with their 95% intervals.

    Returns
    -------
    list of Path
        The PNG and PDF written; empty without arch records.
    """
    data = _arch_data(groups)
    if not data:
        return []
    fig, summ = _arches_figure(data)
    if summary is not None:
        summary["arches"] = summ
    return _save(fig, figdir, f"arches_stats{_params([g for g, _ in data])}")


# ---------------------------------------------------------------- driver

def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return o


FIGURES = ("fig1", "fig2", "fig3", "fig4", "laws", "arches")


def _check_only(only):
    want = set(FIGURES if not only else only)
    unknown = want - set(FIGURES)
    if unknown:
        raise ValueError(f"unknown figure(s) {sorted(unknown)}; choose from {', '.join(FIGURES)}")
    return want


def plot_runs(runs, figdir: Path, only=None, quiet: bool = True) -> list[Path]:
    """Draw every figure the runs allow into ``figdir`` (or only those named in
    ``only``, a subset of :data:`FIGURES`); return the files written.

    The figures are drawn into a hidden folder inside ``figdir`` first. When
    something was drawn, the files of ``figdir`` that this function owns
    (:func:`owned_files`: the figures it names and ``summary.json``) are deleted
    and the new ones moved in, so that no figure of earlier data is left beside
    the new summary; nothing else in ``figdir`` is touched. When nothing could
    be drawn (or drawing fails), ``figdir`` is left as it was. With
    ``quiet=False``, progress goes to stderr (granclog.runner.progress).

    Parameters
    ----------
    runs : list
        Loaded runs (:class:`granclog.store.RunData`); grouped by
        :func:`group_runs`.
    figdir : Path
        The figure folder (created; removed again if it was new and stays empty).
    only : iterable of str, optional
        Names of :data:`FIGURES` to draw; default all.
    quiet : bool
        No progress report.

    Returns
    -------
    list of Path
        The files written, in drawing order, ``summary.json`` last; empty
        when nothing could be drawn.

    Raises
    ------
    ValueError
        An unknown name in ``only``.
    """
    import shutil
    import tempfile

    from granclog.runner.progress import Progress

    figdir = Path(figdir)
    want = _check_only(only)
    groups = group_runs(runs)
    summary: dict = {"groups": {g.tag: {"runs": [str(getattr(r, "path", "")) for r in g.runs],
                                        "avalanches": g.n_avalanches, "truncated": g.n_truncated}
                                for g in groups}}
    existed = figdir.exists()
    stage = None
    fits: dict = {}
    steps = []                       # in drawing order: fig4 fills the fits that laws uses
    for g in groups:
        if "fig1" in want:
            steps.append(lambda g=g: fig_snapshot(g.first, stage, name=f"fig1_snapshot{_params([g])}"))
        if "fig2" in want:
            steps.append(lambda g=g: fig_angles(g, stage, summary))
    if "fig3" in want:
        steps.append(lambda: fig_displacements(groups, stage, summary))
    if "fig4" in want:
        steps.append(lambda: fig_outflow(groups, stage, summary, fits))
    if "laws" in want:
        steps.append(lambda: fig_laws(groups, stage, summary, fits))
    if "arches" in want:
        steps.append(lambda: fig_arches(groups, stage, summary))
    try:
        figdir.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".granclog-plot-", dir=figdir))
        drawn: list[Path] = []
        with warnings.catch_warnings(), Progress("drawing figures", len(steps), unit="step",
                                                 quiet=quiet) as bar:
            warnings.simplefilter("ignore", RuntimeWarning)
            for step in steps:
                drawn += step()
                bar.update(1)
        if not drawn:
            return []
        (stage / "summary.json").write_text(json.dumps(_jsonable(summary), indent=1))
        drawn.append(stage / "summary.json")
        for p in owned_files(figdir):
            p.unlink()
        written: list[Path] = []
        for p in dict.fromkeys(drawn):       # in drawing order, each file once
            written.append(p.replace(figdir / p.name))
        return written
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        if not existed and figdir.is_dir() and next(figdir.iterdir(), None) is None:
            figdir.rmdir()


def plot_paths(paths, figdir: Path, loader=None, only=None, quiet: bool = True) -> list[Path]:
    """Draw every figure the data in ``paths`` allow (``only``: just these of
    :data:`FIGURES`); return the files written.

    Each path is a run file or a folder searched recursively for ``*.h5`` run
    files (e.g. a sweep folder ``DIR/R=1.25/seed=3.h5``); a folder without any
    is a :class:`granclog.errors.FileFormatError`. Runs that differ only in the
    seed are combined. ``loader`` (default :func:`granclog.store.load_run`)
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
        Names of :data:`FIGURES` to draw; default all.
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
        warning, see :func:`collect_runs`).
    ModelVersionError
        The runs were made by more than one model version.
    """
    _check_only(only)
    for p in map(Path, paths):
        if p.is_dir() and next(p.rglob("*.h5"), None) is None:
            from granclog.errors import FileFormatError

            raise FileFormatError(f"{p}: a folder without run files (*.h5)")
    runs = collect_runs(paths, loader, quiet=quiet)
    if not runs:
        return []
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
    return plot_runs(runs, Path(figdir), only, quiet=quiet)


# ---------------------------------------------------------------- speed/accuracy

def _readable_log_xticks(ax, max_ticks: int = 5):
    """A few labelled ticks on a log x axis, as plain numbers (45, 100, 2000),
    never the crowded 4.4x10^1 4.6x10^1 ... that matplotlib puts on the minor
    ticks when the data span less than a decade or two. Below a decade: the
    most (up to ``max_ticks``, none closer than 1/7 of the axis) of 1-2-5 steps
    or round values evenly spaced in x; then 1-2-5 steps while they are at most
    seven (about two decades); beyond, whole decades, thinned to
    ``max_ticks`` + 1. Minor ticks (unlabelled) only on axes beyond a decade."""
    from matplotlib.ticker import (FixedLocator, FuncFormatter, LogLocator, MaxNLocator,
                                   NullFormatter, NullLocator)

    lo, hi = ax.get_xlim()
    if not (lo > 0 and hi > lo):
        return
    ax.set_xlim(lo, hi)                         # freeze: the ticks are for these limits
    ratio = hi / lo
    k = np.arange(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
    one_two_five = (10.0 ** k[:, None] * np.array([1.0, 2.0, 5.0])).ravel()
    one_two_five = one_two_five[(one_two_five >= lo) & (one_two_five <= hi)]
    if ratio < 10:
        # the most ticks, up to max_ticks, no two closer than 1/7 of the axis, of:
        # 1-2-5 steps, or round values evenly spaced in x (which crowd to the right
        # on a log axis)
        span = math.log10(ratio)

        def fits(t):
            return len(t) <= max_ticks and (len(t) < 2 or np.diff(np.log10(t)).min() >= span / 7)

        cands = [one_two_five]
        for nb in range(max_ticks + 1, 0, -1):
            t = MaxNLocator(nbins=nb, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
            cands.append(t[(t >= lo) & (t <= hi)])
        ax.xaxis.set_major_locator(FixedLocator(max((t for t in cands if fits(t)), key=len,
                                                    default=np.zeros(0))))
        ax.xaxis.set_minor_locator(NullLocator())
    else:
        if len(one_two_five) <= 7:          # 1-2-5 steps, short labels (two decades or so)
            ax.xaxis.set_major_locator(FixedLocator(one_two_five))
        else:
            ax.xaxis.set_major_locator(LogLocator(base=10, numticks=max_ticks + 1))
        ax.xaxis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10) * 1.0, numticks=12))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.4g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())


def fig_tradeoff(rows: list[dict], path: Path, panels) -> Path:
    """Cost (CPU time per avalanche, drawn in ms) against the error of each observable, relative to
    its delta -> 0 limit, for a `granclog tradeoff` study (rows of tradeoff.summarise).
    ``panels`` lists (column stem, label) pairs. Written as PNG to ``path``.

    Parameters
    ----------
    rows : list of dict
        One row per (delta, epsilon) point, from ``tradeoff.summarise``.
    path : Path
        The PNG file (its folder is created).
    panels : sequence of (str, str)
        Column stem and label of each panel (up to six).

    Returns
    -------
    Path
        ``path``.
    """
    fig = _tradeoff_figure(rows, panels)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _tradeoff_figure(rows: list[dict], panels) -> Figure:
    fig = Figure(figsize=(13, 7.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3)
    eps_vals = sorted({r["epsilon"] for r in rows})
    markers = "osd^v<>"
    for ax, (stem, label) in zip(axes.ravel(), panels):
        for ie, eps in enumerate(eps_vals):
            pts = sorted((r for r in rows if r["epsilon"] == eps), key=lambda r: r["delta"])
            x = np.array([r["cpu_per_aval"] * 1e3 for r in pts])
            if stem == "l1_phi":
                y = np.array([r["l1_phi"] for r in pts])
                lo = np.array([r["l1_phi_lo"] for r in pts])
                hi = np.array([r["l1_phi_hi"] for r in pts])
            else:
                ref = np.array([r[f"{stem}_extrap"] for r in pts])
                y = np.array([r[stem] for r in pts]) - ref
                lo = np.array([r[f"{stem}_lo"] for r in pts]) - ref
                hi = np.array([r[f"{stem}_hi"] for r in pts]) - ref
            ok = np.isfinite(x) & (x > 0) & np.isfinite(y) & np.isfinite(lo) & np.isfinite(hi)
            if not ok.any():
                continue
            pts = [r for r, k in zip(pts, ok) if k]
            x, y, lo, hi = x[ok], y[ok], lo[ok], hi[ok]
            ax.errorbar(x, y, yerr=[np.maximum(y - lo, 0), np.maximum(hi - y, 0)],
                        marker=markers[ie % len(markers)], ls="-", capsize=3,
                        label=f"eps={eps:g}")
            for xi, yi, r in zip(x, y, pts):
                ax.annotate(f"{r['delta']:g}", (xi, yi), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        if stem == "l1_phi":
            noise = [r["l1_noise"] for r in rows if math.isfinite(r["l1_noise"])]
            if noise:
                ax.axhline(float(np.median(noise)), color="k", ls=":", lw=1,
                           label="noise level")
            ax.set_ylabel("L1 distance")
        else:
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_ylabel(f"{label} - (delta->0 limit)")
        if any(not isinstance(c, type(None)) and c.get_label().startswith("eps=")
               for c in ax.containers):
            ax.set_xscale("log")
            _readable_log_xticks(ax)
        else:
            ax.text(0.5, 0.5, "no reference (needs 2 deltas)", ha="center",
                    transform=ax.transAxes, fontsize=8)
        ax.set_xlabel("cost: CPU ms per avalanche")
        ax.set_title(label, fontsize=10)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("granclog: cost against error (labels: delta; bars: 95% CI)")
    fig.tight_layout()
    return fig
