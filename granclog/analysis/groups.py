"""Runs grouped by their physical parameters, and families of groups.

Pure data: reading run files (:func:`collect_runs`), combining the runs that
differ only in the seed (:func:`group_runs`, :class:`RunGroup`) and sorting
groups into the families that one figure compares (:func:`outflow_families`:
the hole sizes of one bin; :func:`size_families`: the bin sizes of one hole).
No plotting here, nor anything that imports matplotlib or numba.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granclog.config.schema import KEYS

__all__ = ["RunGroup", "group_runs", "collect_runs", "outflow_families", "size_families",
           "config_value", "observable", "histogram"]


def config_value(run, *keys, default=None):
    """The run's config value at ``keys`` (``config_value(run, "hole", "R")``), or ``default``."""
    d = run.config
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def histogram(run, name):
    """The run's histogram ``name`` as an array, or None when it holds none."""
    h = getattr(run, "histograms", None) or {}
    v = h.get(name)
    return None if v is None else np.asarray(v)


def observable(run, name):
    """The run's per-avalanche record ``name`` (measured avalanches), empty when absent."""
    v = (getattr(run, "observables", None) or {}).get(name)
    return np.zeros(0) if v is None else np.asarray(v)


def _freeze(x):
    if isinstance(x, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in x.items()))
    if isinstance(x, (list, tuple)):
        return tuple(_freeze(v) for v in x)
    return x


def _complete_rho(run):
    """Outflow of the complete avalanches of one run (truncated ones are cut
    at max_steps, so their outflow is incomplete: left out)."""
    rho = observable(run, "rho").astype(np.int64)
    tr = observable(run, "truncated")
    if tr.size == rho.size and tr.size:
        rho = rho[tr == 0]
    return rho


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
        return config_value(self.first, *keys, default=default)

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

    def rho(self):
        """Outflow of the complete measured avalanches of all runs, concatenated
        (int64; avalanches cut at ``max_steps`` are left out)."""
        parts = self.rho_per_run()
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)

    def rho_per_run(self):
        """As :meth:`rho`, one array per run."""
        return [_complete_rho(r) for r in self.runs]

    @property
    def n_truncated(self):
        """Measured avalanches cut at ``max_steps``, over all runs."""
        return int(sum(int(np.count_nonzero(observable(r, "truncated"))) for r in self.runs))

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
        arrs = [histogram(r, name) for r in self.runs]
        arrs = [a for a in arrs if a is not None]
        if not arrs:
            return None
        if any(a.shape != arrs[0].shape for a in arrs):
            raise ValueError(f"histogram {name!r} differs in shape between seeds of {self.tag}")
        return np.sum(arrs, axis=0)

    def disp_edges(self):
        """The displacement bin edges of the first run that stores them, or None."""
        for r in self.runs:
            e = histogram(r, "disp_edges")
            if e is not None:
                return e
        return None

    @property
    def n_avalanches(self):
        """Measured avalanche records over all runs (truncated ones included)."""
        return int(sum(len(observable(r, "rho")) for r in self.runs))


_PHYSICS_KEYS = {"bin": None, "grains": None, "hole": None,
                 "dynamics": ("delta", "epsilon", "eta"),
                 "protocol": ("burnin_avalanches", "burnin_outflow")}


def _physics_key(run):
    """The config keys that set the physics and the steady state: not the seed,
    the scheduler (exact either way), the run length or output options."""
    keep = {}
    for sect, names in _PHYSICS_KEYS.items():
        d = run.config.get(sect)
        if not isinstance(d, dict):
            continue
        # a key an older run file lacks (dynamics.eta) counts as its default, as on resume
        keep[sect] = dict(d) if names is None else {k: d.get(k, KEYS[f"{sect}.{k}"].default)
                                                    for k in names}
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


def outflow_families(groups) -> list[list[RunGroup]]:
    """The families of hole sizes: groups of equal N, Lx, grain radius and edge model.

    Groups whose outflow never exceeds 1 (R < r: only the deleted grain
    leaves) are left out.

    Parameters
    ----------
    groups : iterable of RunGroup

    Returns
    -------
    list of list of RunGroup
        Families sorted by (N, Lx), each sorted by R.
    """
    fams: dict = {}
    for g in groups:
        rho = g.rho()
        if len(rho) == 0 or rho.max() <= 1:
            continue
        fams.setdefault((g.N, g.Lx, g.r, g.cfg("hole", "edge")), []).append(g)
    return [sorted(v, key=lambda g: g.R) for _, v in sorted(fams.items(), key=lambda kv: kv[0][:2])]


def size_families(groups) -> list[list[RunGroup]]:
    """The families of bin sizes: groups of equal hole, grain radius and dynamics.

    Parameters
    ----------
    groups : iterable of RunGroup
        The groups to sort (e.g. those with displacement histograms).

    Returns
    -------
    list of list of RunGroup
        Families sorted by (R, r, edge, delta, epsilon) as text, each sorted
        by (Lx, N); they differ in N and Lx only.
    """
    fams: dict = {}
    for g in groups:
        key = (g.R, g.r, g.cfg("hole", "edge"), g.cfg("dynamics", "delta"), g.epsilon)
        fams.setdefault(key, []).append(g)
    return [sorted(fams[k], key=lambda g: (g.Lx, g.N))
            for k in sorted(fams, key=lambda k: tuple(map(str, k)))]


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
    with ``quiet=False``, report progress on stderr (granclog.progress).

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
    from granclog.progress import Progress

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
