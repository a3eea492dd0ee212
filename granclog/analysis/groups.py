"""Runs grouped by their setting, and families of groups.

Pure data: reading run files (:func:`collect_runs`), combining the runs that
agree on every key of :data:`MODEL_KEYS`, whatever else differs (the seed, the
run length, the measure and output options, ...: :func:`group_runs`,
:class:`RunGroup`; runs that differ in a key of :data:`MODEL_KEYS` are never
combined) and sorting
groups into the families that one figure compares (:func:`outflow_families`:
the hole sizes of one setting; :func:`size_families`: the bin sizes of one
setting), and the names that tell groups and families apart
(:func:`distinct_suffixes`, :func:`family_names`). No plotting here, nor
anything that imports matplotlib or numba.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from granclog.config.schema import KEYS

__all__ = ["MODEL_KEYS", "NAME_KEYS", "SIZE_KEYS", "RunGroup", "group_runs", "collect_runs",
           "outflow_families", "size_families", "families", "family_names", "distinct_suffixes",
           "common_setting", "setting_of", "suffix_items", "name_params", "value_text",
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
    """Runs of one setting (they agree on every key of :data:`MODEL_KEYS`).

    Attributes
    ----------
    runs : list
        The runs (:class:`granclog.store.RunData`, or objects with the same
        attributes).
    key : tuple
        The setting they share (:func:`group_runs`).
    suffix : str
        ``_<key>=<value>`` of the keys that tell the group apart from others of
        the same N, Lx and R (:func:`distinct_suffixes`); "" when none does.
    """

    runs: list
    key: tuple = field(repr=False)
    suffix: str = ""

    @property
    def first(self):
        """The first run; its config stands for the group's."""
        return self.runs[0]

    @cached_property
    def setting(self) -> dict:
        """The values of :data:`MODEL_KEYS` (:func:`setting_of` of the first run)."""
        return setting_of(self.first)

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
        """``"N<N>_Lx<Lx>_R<R>"`` and :attr:`suffix`: the group's name in file names
        and summary.json."""
        return name_params(self.setting)[1:] + self.suffix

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


#: The keys of the model and of its steady state, by the short name that figure
#: names and summary.json use: runs that differ in any of them are never pooled.
MODEL_KEYS = {"N": "grains.N", "Lx": "bin.Lx", "Ly": "bin.Ly", "radius": "grains.radius",
              "R": "hole.R", "edge": "hole.edge", "delta": "dynamics.delta",
              "epsilon": "dynamics.epsilon", "eta": "dynamics.eta", "max_steps": "dynamics.max_steps",
              "burnin_avalanches": "protocol.burnin_avalanches",
              "burnin_outflow": "protocol.burnin_outflow",
              # the fixed grains (docs/model.md, "Fixed grains"): a rough wall, a hopper, an
              # obstacle or listed grains make another scene
              "walls": "scene.walls", "fixed": "scene.fixed",
              "obstacle_height": "scene.obstacle.height", "obstacle_diameter": "scene.obstacle.diameter",
              "hopper_angle_deg": "scene.hopper.angle_deg"}

#: The keys that every name carries when they have one value over what it names,
#: written ``N<N>_Lx<Lx>_R<R>``, in this order.
NAME_KEYS = ("N", "Lx", "R")


def setting_of(run) -> dict:
    """The run's values of :data:`MODEL_KEYS`, by short name; a key an older run
    file lacks counts as its default (as on resume), ``N`` as its grain count."""
    out = {}
    for name, dotted in MODEL_KEYS.items():
        v = config_value(run, *dotted.split("."))
        if v is None:
            v = len(run.positions) if name == "N" else KEYS[dotted].default
        if KEYS[dotted].kind == "points":     # hashable, and () for files before the key
            v = tuple((float(t["x"]), float(t["y"])) if isinstance(t, dict) else tuple(t) for t in v)
        out[name] = v
    return out


def value_text(v) -> str:
    """A key's value in a name: ``0.05``, ``1e-06``, ``line``; a float that
    ``{:g}`` would round is written in full; a list of fixed grains by its count
    and a short hash of its centres (``3grains-1a2b3c``)."""
    if isinstance(v, tuple):
        import hashlib

        digest = hashlib.sha256(repr(v).encode()).hexdigest()[:6]
        return f"{len(v)}grains-{digest}"
    if isinstance(v, float) and float(f"{v:g}") != v:
        return repr(v)
    return f"{v:g}" if isinstance(v, float) else str(v)


def _name_param(key, v) -> str:
    return f"N{int(v)}" if key == "N" else f"{key}{float(v):g}"


def name_params(setting) -> str:
    """``_N<N>_Lx<Lx>_R<R>`` of those :data:`NAME_KEYS` that ``setting`` holds ("" for none)."""
    return "".join(f"_{_name_param(k, setting[k])}" for k in NAME_KEYS if k in setting)


def distinct_suffixes(settings) -> list[str]:
    """For each setting (a dict of model keys that have one value over what it
    names), ``_<key>=<value>`` of the keys that tell it apart from the others.

    Two settings whose :func:`name_params` do not tell them apart (N, Lx and R,
    those both hold, read alike) would be confused; the keys they both hold
    with different values are the distinguishing ones. Every setting is given
    every distinguishing key it holds, in the order of :data:`MODEL_KEYS`, so
    that the names of a split read alike; "" when nothing is confused.
    """
    keys = set()
    for i, a in enumerate(settings):
        for b in settings[i + 1:]:
            shared = a.keys() & b.keys()
            if all(_name_param(k, a[k]) == _name_param(k, b[k]) for k in NAME_KEYS if k in shared):
                keys |= {k for k in shared if a[k] != b[k]}
    order = [k for k in MODEL_KEYS if k in keys]
    return ["".join(f"_{k}={value_text(s[k])}" for k in order if k in s) for s in settings]


def suffix_items(name: str) -> list[tuple[str, str]]:
    """The ``(key, value)`` pairs of the ``_<key>=<value>`` parts of a name
    (:func:`distinct_suffixes`, :func:`family_names`), as text, in order."""
    return re.findall(r"_([A-Za-z][A-Za-z_]*?)=([^_]+)", name)


def common_setting(groups) -> dict:
    """The model keys that have one value over ``groups``, with that value."""
    settings = [g.setting for g in groups]
    return {k: v for k, v in settings[0].items() if all(s[k] == v for s in settings[1:])}


def family_names(families) -> list[str]:
    """The name of each family (a list of groups) of one figure:
    ``_N<N>_Lx<Lx>_R<R>`` of the name keys with one value over the family, then
    the keys that tell it apart from the other families (:func:`distinct_suffixes`)."""
    common = [common_setting(f) for f in families]
    return [name_params(c) + s for c, s in zip(common, distinct_suffixes(common))]


def families(groups, vary) -> list[list[RunGroup]]:
    """The groups that agree on every model key but those named in ``vary``, in
    the order of their first group."""
    fams: dict = {}
    for g in groups:
        fams.setdefault(tuple((k, v) for k, v in g.setting.items() if k not in vary), []).append(g)
    return list(fams.values())


def group_runs(runs) -> list[RunGroup]:
    """Group the runs of one setting: those that agree on every key of :data:`MODEL_KEYS`.

    Runs go together when they agree on every key of :data:`MODEL_KEYS` (the
    model, the bin, the hole and the burn-in); any other key may differ: the
    seed, the run length, the schedule and the checks of the dynamics, the
    measure and output options. Groups that N, Lx and R do
    not tell apart carry the keys that do in their :attr:`RunGroup.tag`
    (:func:`distinct_suffixes`), so that no two share a name.

    Parameters
    ----------
    runs : iterable
        Loaded runs (:class:`granclog.store.RunData`).

    Returns
    -------
    list of RunGroup
        Sorted by (N, Lx, R), then the other keys as text; runs keep their
        order within a group.
    """
    groups: dict = {}
    for r in runs:
        groups.setdefault(tuple(setting_of(r).items()), []).append(r)
    out = [RunGroup(v, k) for k, v in groups.items()]
    for g, suffix in zip(out, distinct_suffixes([g.setting for g in out])):
        g.suffix = suffix
    out.sort(key=lambda g: (g.N, g.Lx, g.R, tuple(value_text(v) for v in g.setting.values())))
    return out


def outflow_families(groups) -> list[list[RunGroup]]:
    """The families of hole sizes: groups that agree on every model key but R.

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
    flowing = [g for g in groups if len(rho := g.rho()) and rho.max() > 1]
    return [sorted(f, key=lambda g: g.R) for f in sorted(families(flowing, ("R",)),
                                                          key=lambda f: (f[0].N, f[0].Lx))]


#: The keys that change with the size of the bin within a family of sizes.
SIZE_KEYS = ("N", "Lx", "Ly", "burnin_avalanches", "burnin_outflow")


def size_families(groups) -> list[list[RunGroup]]:
    """The families of bin sizes: groups that agree on every model key but those
    of :data:`SIZE_KEYS` (the bin and the burn-in that scales with it).

    Parameters
    ----------
    groups : iterable of RunGroup
        The groups to sort (e.g. those with displacement histograms).

    Returns
    -------
    list of list of RunGroup
        Families sorted by R, each sorted by (Lx, N).
    """
    return [sorted(f, key=lambda g: (g.Lx, g.N))
            for f in sorted(families(groups, SIZE_KEYS), key=lambda f: f[0].R)]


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
