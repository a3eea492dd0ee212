"""The settings of a trade-off study, its run files and its description file.

A study folder ``OUT`` holds one ordinary run file per (setting, seed index)
and ``OUT/tradeoff.toml``, which describes the study and is checked on every
rerun like a sweep's ``sweep.toml`` (:func:`granclog.runner.sweep.check_sweep_file`)::

    OUT/tradeoff.toml                       settings, seeds, runs, the full config
    OUT/delta=<d>_eps=<e>[_eta=<h>]/seed=<k>.h5

``<d>``, ``<e>``, ``<h>`` are written as Python prints the float
(``delta=0.1_eps=1e-06``); ``_eta=<h>`` only for a given eta (not the one
derived from epsilon).  Seed index ``k`` has the seed
:func:`granclog.runner.sweep.derive_seed` ``(root, k)`` in every setting, as
every hole size of a sweep has.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from granclog.config import RESUME_EXEMPT
from granclog.engine.params import ETA_DERIVED, eta_of
from granclog.errors import ConfigError

from ..sweep import SweepRun, check_sweep_file, derive_seed

__all__ = ["STUDY_FILE", "Setting", "settings_of", "reference_of", "plan_study", "check_study_file",
           "write_study_file"]

STUDY_FILE = "tradeoff.toml"

#: keys a study folder may change between calls: the settings (every run file still
#: checks its own config) and what a single run may change on resume
_STUDY_EXEMPT = RESUME_EXEMPT | {"dynamics.delta", "dynamics.epsilon", "dynamics.eta"}


@dataclass(frozen=True)
class Setting:
    """One point of the study: step, tolerance and shortest move.

    Attributes
    ----------
    delta, epsilon : float
        ``dynamics.delta`` and ``dynamics.epsilon``.
    eta : float
        ``dynamics.eta``; 0 derives it from epsilon.
    """

    delta: float
    epsilon: float
    eta: float = ETA_DERIVED

    @property
    def label(self) -> str:
        """``"delta=0.1_eps=1e-06"`` (``"_eta=1e-09"`` added for a given eta): its folder."""
        text = f"delta={float(self.delta)!r}_eps={float(self.epsilon)!r}"
        return text + (f"_eta={float(self.eta)!r}" if self.eta != ETA_DERIVED else "")

    @property
    def eta_used(self) -> float:
        """The shortest move the engine makes with this setting (:func:`eta_of`)."""
        return eta_of(self.epsilon, self.eta)

    def config(self, cfg):
        """``cfg`` with this setting's ``dynamics.delta``, ``epsilon`` and ``eta`` (validated).

        Raises
        ------
        ConfigError
            Naming the key the engine refuses for this setting.
        """
        return cfg.with_values(**{"dynamics.delta": float(self.delta), "dynamics.epsilon": float(self.epsilon),
                                  "dynamics.eta": float(self.eta)})

    @classmethod
    def of(cls, cfg) -> "Setting":
        """The setting of a config: the study's default, against which costs are measured."""
        d = cfg.dynamics
        return cls(float(d.delta), float(d.epsilon), float(d.eta))


def settings_of(cfg, deltas, epsilons, etas=None) -> list[Setting]:
    """Every (delta, epsilon, eta) of the lists, in that order, without repeats; each checked.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config; without ``etas`` every setting takes its ``dynamics.eta``.
    deltas, epsilons : sequence of float
        The values of ``--delta`` and ``--epsilon``.
    etas : sequence of float, optional
        The values of ``--eta`` (0: derived from epsilon).

    Returns
    -------
    list of Setting

    Raises
    ------
    ConfigError
        No settings, or a setting the engine refuses (named by its key).
    """
    etas = [float(cfg.dynamics.eta)] if etas is None else [float(h) for h in etas]
    out = list(dict.fromkeys(Setting(float(d), float(e), h) for d in deltas for e in epsilons for h in etas))
    if not out:
        raise ConfigError("--delta", "no settings to run")
    for s in out:
        s.config(cfg)
    return out


def reference_of(settings) -> Setting:
    """The finest setting, which stands for the ``delta -> 0``, ``epsilon -> 0`` limit:
    the smallest delta, then the smallest epsilon, then the smallest eta used."""
    return min(settings, key=lambda s: (s.delta, s.epsilon, s.eta_used))


def plan_study(cfg, settings, seeds: int, outdir) -> list[SweepRun]:
    """Every (setting, seed index) of the study as a run: setting by setting, k = 0 .. seeds-1.

    Parameters
    ----------
    cfg : granclog.config.Config
        The study's config (one hole size); its seed is the root seed.
    settings : list of Setting
        :func:`settings_of`.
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
    if int(seeds) < 1:
        raise ConfigError("--seeds", f"must be >= 1, got {seeds}")
    cfg.engine_params()  # one hole size: a ConfigError naming hole.R for a list
    outdir = Path(outdir)
    runs = []
    for s in settings:
        c = s.config(cfg)
        for k in range(int(seeds)):
            seed = derive_seed(cfg.seed, k)
            runs.append(SweepRun(R=float(c.hole.R), index=k, seed=seed, cfg=c.replace_seed(seed),
                                 path=outdir / s.label / f"seed={k}.h5", setting=s.label))
    return runs


def check_study_file(cfg, outdir) -> None:
    """Refuse a folder that holds another study (ConfigError naming the first differing key).

    The settings, the seeds and what a resume may change (``protocol.avalanches``,
    which extends the finished runs, the checkpoint cadence, the invariant
    checks) may differ from ``OUT/tradeoff.toml``; nothing else may.
    """
    check_sweep_file(cfg, Path(outdir), name=STUDY_FILE, exempt=_STUDY_EXEMPT, what="tradeoff study")


def write_study_file(cfg, settings, runs, seeds: int, outdir) -> None:
    """Write ``OUT/tradeoff.toml`` (atomically): seeds, the settings, the runs, the reference, the config."""
    from granclog.config import dump_toml
    from granclog.store import write_text_atomic

    outdir = Path(outdir)
    data = {
        "seeds": int(seeds),
        "root_seed": int(cfg.seed),
        "reference": reference_of(settings).label,
        "default": Setting.of(cfg).label,
        "settings": [{"label": s.label, "delta": s.delta, "epsilon": s.epsilon, "eta": s.eta,
                      "eta_used": s.eta_used} for s in settings],
        "runs": [{"setting": r.setting, "index": int(r.index), "seed": int(r.seed),
                  "path": r.path.relative_to(outdir).as_posix()} for r in runs],
        "config": cfg.to_dict(),
    }
    outdir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(outdir / STUDY_FILE, "# granclog tradeoff: one run file per (setting, seed index); "
                      "rerunning the same command resumes it\n" + dump_toml(data))
