"""A sweep's plan: its runs (hole size x seed index), their seeds, folder and ``sweep.toml``.

:func:`plan_grid` is the grid of settings times seeds that a sweep (its hole
sizes) and a trade-off study (its settings) share.

Layout of a sweep folder ``DIR`` (``granclog plot DIR`` reads it)::

    DIR/sweep.toml             the sweep: seeds, the run list and the full config
    DIR/R=<R>/seed=<k>.h5      one run file per (R, seed index k = 0 .. K-1)

``<R>`` is :func:`format_R`; ``k`` is the seed *index*, and the run's own seed is
:func:`derive_seed` ``(root, k)``.  :func:`check_sweep_file` refuses a folder that
holds another sweep (or another trade-off study), before anything runs.
Nothing here runs anything: :mod:`granclog.runner.sweep` does.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from granclog.config import RESUME_EXEMPT
from granclog.errors import ConfigError

__all__ = ["SweepRun", "derive_seed", "format_R", "plan_grid", "plan_sweep", "sweep_toml", "check_sweep_file",
           "SWEEP_FILE"]

SWEEP_FILE = "sweep.toml"

#: keys a sweep folder may change between calls: hole.R (a sweep may gain R values) and
#: what a single run may change on resume (config.RESUME_EXEMPT: the checkpoint cadence,
#: the avalanche target, which extends finished runs, and the invariant checks)
_SWEEP_EXEMPT = RESUME_EXEMPT | {"hole.R"}


def derive_seed(root: int, k: int) -> int:
    """The seed of seed index ``k`` of a sweep with root seed ``root``.

    ``k = 0`` returns ``root`` itself; ``k >= 1`` a deterministic 63-bit hash of
    ``(root, k)`` (numpy ``SeedSequence``), so every (root, k) has its own stream.

    Parameters
    ----------
    root : int
        The config's seed, in ``[0, 2**63)``.
    k : int
        Seed index, >= 0.

    Returns
    -------
    int
        A seed in ``[0, 2**63)``.

    Raises
    ------
    ConfigError
        Keyed ``seed``, for a root out of range.
    ValueError
        A negative ``k``.
    """
    root, k = int(root), int(k)
    if not 0 <= root < 2**63:
        raise ConfigError("seed", f"must be in [0, 2^63), got {root}")
    if k < 0:
        raise ValueError(f"seed index must be >= 0, got {k}")
    if k == 0:
        return root
    import numpy as np

    words = np.random.SeedSequence([root, k]).generate_state(2, np.uint32)
    return ((int(words[0]) << 32) | int(words[1])) & (2**63 - 1)


def format_R(R: float) -> str:
    """Folder-name form of a hole size: the shortest text that reads back exactly.

    Parameters
    ----------
    R : float
        A hole size.

    Returns
    -------
    str
        ``repr(float(R))``, e.g. ``"1.0"``, ``"1.25"`` (as in ``R=1.25/``).
    """
    return repr(float(R))


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: hole size, seed index and derived seed, config, file.

    Attributes
    ----------
    R : float
        The hole size.
    index : int
        Seed index k (0 .. seeds-1).
    seed : int
        The run's seed, :func:`derive_seed` ``(root, index)``.
    cfg : granclog.config.Config
        The run's config: a single ``hole.R`` and this seed.
    path : Path
        Its run file, ``DIR/R=<R>/seed=<index>.h5``.
    setting : str
        What the run's folder stands for when it is not the hole size (a
        trade-off study's ``"delta=0.1_eps=1e-06"``); empty in a sweep.
    """

    R: float
    index: int
    seed: int
    cfg: Any  # granclog.config.Config with a single R and the derived seed
    path: Path
    setting: str = ""

    @property
    def where(self) -> str:
        """``"R=<R>"``, or the setting when there is one: the run's folder."""
        return self.setting or f"R={format_R(self.R)}"

    @property
    def name(self) -> str:
        """``"R=<R>/seed=<index>"`` (or ``"<setting>/seed=<index>"``), the run's place in its folder."""
        return f"{self.where}/seed={self.index}"


def plan_grid(points, seeds: int, outdir, root_seed: int) -> list[SweepRun]:
    """A grid of settings times seeds: every (point, seed index) as a run, point by point,
    then k = 0 .. seeds-1.  A sweep's points are its hole sizes, a trade-off
    study's its settings (:func:`granclog.runner.tradeoff.plan_study`).

    Parameters
    ----------
    points : sequence of (str, Config, str)
        Each point's folder in ``outdir``, its config (one hole size) and its
        ``SweepRun.setting`` (empty in a sweep).
    seeds : int
        Seeds per point; seed index k has the seed :func:`derive_seed` ``(root_seed, k)``
        at every point.
    outdir : str or Path
        The folder (nothing is written): run ``k`` of a point is ``outdir/<folder>/seed=<k>.h5``.
    root_seed : int
        The config's seed.

    Returns
    -------
    list of SweepRun

    Raises
    ------
    ConfigError
        Keyed ``--seeds`` when ``seeds < 1``; a seed out of range.
    """
    if int(seeds) < 1:
        raise ConfigError("--seeds", f"must be >= 1, got {seeds}")
    outdir = Path(outdir)
    runs = []
    for folder, c, setting in points:
        for k in range(int(seeds)):
            s = derive_seed(root_seed, k)
            runs.append(SweepRun(R=float(c.hole.R), index=k, seed=s, cfg=c.replace_seed(s),
                                 path=outdir / folder / f"seed={k}.h5", setting=setting))
    return runs


def plan_sweep(cfg, outdir, seeds: int = 1) -> list[SweepRun]:
    """Every (R, seed index) of the sweep, in order: R as listed, then k = 0 .. seeds-1
    (:func:`plan_grid` over the hole sizes, each in ``R=<R>/``).

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config (``hole.R`` a value or a list); its seed is the root seed.
    outdir : str or Path
        The sweep folder (nothing is written).
    seeds : int
        Seeds per hole size.

    Returns
    -------
    list of SweepRun
        ``len(cfg.R_values) * seeds`` runs.

    Raises
    ------
    ConfigError
        Keyed ``--seeds`` when ``seeds < 1``; a seed of a run out of range.
    """
    return plan_grid([(f"R={format_R(c.hole.R)}", c, "") for c in cfg.expand()], seeds, outdir, cfg.seed)


# --------------------------------------------------------------------------- sweep.toml


def sweep_toml(cfg, runs: list[SweepRun], seeds: int, outdir: Path) -> str:
    """The text of ``DIR/sweep.toml``: seeds, the runs and the full (list-valued) config.

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config (``hole.R`` may be a list).
    runs : list of SweepRun
        :func:`plan_sweep` ``(cfg, outdir, seeds)``.
    seeds : int
        Seeds per hole size.
    outdir : Path
        The sweep folder; run paths are written relative to it.

    Returns
    -------
    str
        TOML (written by ``tomli-w``): ``seeds``, ``root_seed``, ``runs`` (one
        table per run: ``R``, ``index``, ``seed``, ``path``) and ``[config]``.
    """
    from granclog.config import dump_toml

    data = {
        "seeds": int(seeds),
        "root_seed": int(cfg.seed),
        "runs": [{"R": float(r.R), "index": int(r.index), "seed": int(r.seed),
                  "path": r.path.relative_to(outdir).as_posix()} for r in runs],
        "config": cfg.to_dict(),
    }
    return ("# granclog sweep: one run file per (R, seed index); rerunning the same sweep resumes it\n"
            + dump_toml(data))


def check_sweep_file(cfg, outdir: Path, *, name: str = SWEEP_FILE, exempt=_SWEEP_EXEMPT,
                     what: str = "sweep") -> None:
    """Refuse a sweep folder made by a different sweep (ConfigError naming the key).

    All keys but those of ``exempt`` must match; ``--seeds`` may change
    too (seed k's seed depends only on the root seed and k).  A key the stored
    config lacks (written before the key existed) counts as its default.

    Parameters
    ----------
    cfg : granclog.config.Config
        The sweep's config.
    outdir : Path
        The sweep folder; a folder without its ``name`` file passes.
    name : str
        The folder's description file (``sweep.toml``; a trade-off study's
        ``tradeoff.toml``), holding the full config as ``[config]``.
    exempt : collection of str
        The keys that may differ (default: ``hole.R`` and what a resume may change).
    what : str
        What the folder holds, for the messages.

    Raises
    ------
    ConfigError
        Keyed by the path of the file when it cannot be read, is not
        TOML or holds no ``[config]``; else keyed by the first key whose
        value differs.
    """
    from granclog.config import tomllib
    from granclog.config.core import flatten_table
    from granclog.config.schema import KEYS

    p = Path(outdir) / name
    if not p.exists():
        return
    try:
        stored = tomllib.loads(p.read_text())["config"]
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise ConfigError(str(p), f"not a granclog {what} file ({exc}); use a new -o DIR") from None
    flat_stored = {"seed": stored.get("seed")}
    for sec, vals in stored.items():
        if isinstance(vals, dict):
            flat_stored.update(flatten_table(sec, vals))
    mine = cfg.flat()
    for key in list(mine) + [k for k in flat_stored if k not in mine]:
        if key in exempt:
            continue
        a = mine.get(key)
        b = flat_stored.get(key, KEYS[key].toml_default if key in KEYS else None)
        if a != b:
            raise ConfigError(key, f"{a!r} differs from {b!r} in {p}: that folder holds another "
                              f"{what}; rerun with the same config, or use a new -o DIR")
