"""The run files of a trade-off study and its description file.

A study folder ``OUT`` holds one ordinary run file per (setting, seed index)
and ``OUT/tradeoff.toml``, which describes the study and is checked on every
rerun like a sweep's ``sweep.toml`` (:func:`granclog.runner.sweep_plan.check_sweep_file`)::

    OUT/tradeoff.toml                       axes, settings, reference, seeds, runs, the full config
    OUT/<label>/seed=<k>.h5                 e.g. delta=0.1_eps=1e-06/, N=500_Lx=20.0/

``<label>`` is the setting's (:class:`~.axes.Setting`): a study of delta,
epsilon and eta alone keeps the names of before, ``delta=<d>_eps=<e>`` and
``_eta=<h>`` for a given eta, so that its folders made by earlier versions are
found and resume.  Seed index ``k`` has the seed
:func:`granclog.runner.sweep_plan.derive_seed` ``(root, k)`` in every setting, as
every hole size of a sweep has (:func:`granclog.runner.sweep_plan.plan_grid`,
the grid of both).

:func:`read_study_file` reads the study back from ``OUT/tradeoff.toml`` (its
config, axes, settings and reference), for what extends it (``granclog plan``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from granclog.config import RESUME_EXEMPT
from granclog.errors import ConfigError

from ..sweep_plan import SweepRun, check_sweep_file
from ..sweep_plan import plan_grid
from .axes import STEP_KEYS, axes_of, settings_of

__all__ = ["STUDY_FILE", "StudyFile", "plan_study", "check_study_file", "read_study_file", "write_study_file"]

STUDY_FILE = "tradeoff.toml"


def plan_study(cfg, settings, seeds: int, outdir) -> list[SweepRun]:
    """Every (setting, seed index) of the study as a run: setting by setting, k = 0 .. seeds-1.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config; its seed is the root seed.
    settings : list of Setting
        :func:`~.axes.settings_of`, each with one hole size.
    seeds : int
        Seeds per setting.
    outdir : str or Path
        The study folder (nothing is written).

    Returns
    -------
    list of SweepRun
        Each with its ``setting`` label, its config and ``OUT/<label>/seed=<k>.h5``.

    Raises
    ------
    ConfigError
        ``--seeds`` below 1, a list of hole sizes (``hole.R``), a refused setting.
    """
    for s in settings:
        s.cfg.engine_params()  # one hole size: a ConfigError naming hole.R for a list
    return plan_grid([(s.label, s.cfg, s.label) for s in settings], seeds, outdir, cfg.seed)


def _exempt(axes) -> frozenset:
    """The keys a rerun may change: what a resume may change, and the keys every label
    names (the axis keys; delta, epsilon and eta in a study of the step alone)."""
    keys = {k for a in axes for k in a.keys}
    return RESUME_EXEMPT | keys | (set(STEP_KEYS) if all(a.step for a in axes) else set())


def check_study_file(cfg, outdir, axes=()) -> None:
    """Refuse a folder that holds another study (ConfigError naming the first differing key).

    The settings, the seeds and what a resume may change (``protocol.avalanches``,
    which extends the finished runs, the checkpoint cadence, the invariant
    checks) may differ from ``OUT/tradeoff.toml``; nothing else may.  The
    settings are the axis keys (``axes``; none: delta, epsilon and eta), whose
    values every label names, so that another value is another folder.
    """
    check_sweep_file(cfg, Path(outdir), name=STUDY_FILE, exempt=_exempt(axes), what="tradeoff study")


def write_study_file(cfg, axes, settings, reference, default, runs, seeds: int, outdir) -> None:
    """Write ``OUT/tradeoff.toml`` (atomically): seeds, the axes, the settings, the reference,
    the default, the runs, the config."""
    from granclog.config import dump_toml
    from granclog.store import write_text_atomic

    outdir = Path(outdir)
    data = {
        "seeds": int(seeds),
        "root_seed": int(cfg.seed),
        "reference": reference.label,
        "default": default.label,
        "axes": [{"keys": list(a.keys), "values": [list(p) for p in a.points]} for a in axes],
        "settings": [{"label": s.label, "delta": s.delta, "epsilon": s.epsilon, "eta": s.eta,
                      "eta_used": s.eta_used, "values": dict(s.values)} for s in settings],
        "runs": [{"setting": r.setting, "index": int(r.index), "seed": int(r.seed),
                  "path": r.path.relative_to(outdir).as_posix()} for r in runs],
        "config": cfg.to_dict(),
    }
    outdir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(outdir / STUDY_FILE, "# granclog tradeoff: one run file per (setting, seed index); "
                      "rerunning the same command resumes it\n" + dump_toml(data))


@dataclass(frozen=True)
class StudyFile:
    """A study as ``OUT/tradeoff.toml`` describes it (:func:`read_study_file`).

    Attributes
    ----------
    cfg : granclog.config.Config
        The study's config: its seed the root seed, its values of the axis keys the default setting.
    axes : list of Axis
        Its axes (:func:`~.axes.axes_of`), ties included.
    settings : list of Setting
        :func:`~.axes.settings_of` ``(cfg, axes)``: the settings the file lists, in its order.
    reference : Setting
        The setting the file names as its reference.
    seeds : int
        Seeds per setting it lists.
    """

    cfg: Any
    axes: list
    settings: list
    reference: Any
    seeds: int


def _step_items(cfg, settings) -> list:
    """The axes of a file of the earlier layout, which lists settings but no axes: its settings
    were the product of its deltas and epsilons (and etas, when given: an eta other than the config's)."""
    vals = {k: list(dict.fromkeys(float(s[k.split(".")[1]]) for s in settings)) for k in STEP_KEYS}
    items = [(k, vals[k], "--" + k.split(".")[1]) for k in STEP_KEYS[:2]]
    if vals["dynamics.eta"] != [float(cfg.dynamics.eta)]:
        items.append(("dynamics.eta", vals["dynamics.eta"], "--eta"))
    return items


def read_study_file(outdir) -> StudyFile:
    """The study of ``OUT/tradeoff.toml``: its config, its axes and ties (a file of the earlier
    layout, without axes: delta, epsilon and eta, :func:`_step_items`), its settings from them
    and its reference.

    Raises
    ------
    ConfigError
        Keyed by the file: unreadable, not such a file, its axes make other settings than it
        lists, or its reference is none of them; an axis or setting the config refuses.
    """
    from granclog.config import dump_toml, parse_config, tomllib

    p = Path(outdir) / STUDY_FILE
    try:
        d = tomllib.loads(p.read_text(encoding="utf-8"))
        cfg = parse_config(dump_toml(d["config"]), origin=str(p))
        listed = [s["label"] for s in d["settings"]]
        if "axes" in d:
            items = [(k, list(v), "--axis") for a in d["axes"] for k, v in zip(a["keys"], zip(*a["values"]))]
            ties = [a["keys"] for a in d["axes"] if len(a["keys"]) > 1]
        else:
            items, ties = _step_items(cfg, d["settings"]), []
        seeds, reference = int(d["seeds"]), d["reference"]
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(str(p), f"not a granclog tradeoff study file ({exc})") from None
    axes = axes_of(items, ties)
    settings = settings_of(cfg, axes)
    if [s.label for s in settings] != listed:
        raise ConfigError(str(p), f"lists the settings {', '.join(listed)}, but its axes make "
                          f"{', '.join(s.label for s in settings)}")
    ref = next((s for s in settings if s.label == reference), None)
    if ref is None:
        raise ConfigError(str(p), f"its reference {reference} is none of its settings")
    return StudyFile(cfg, axes, settings, ref, seeds)
