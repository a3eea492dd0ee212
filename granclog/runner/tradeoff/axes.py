"""The axes of a trade-off study and its settings: any config key, alone or tied.

An *axis* is one config key with its values (``--axis grains.N=500,1000``;
``--delta``, ``--epsilon`` and ``--eta`` are short forms of
``--axis dynamics.delta=...`` and so on).  Axes named together by ``--tie``
vary together, point by point (``--tie grains.N,bin.Lx``: the first N with the
first Lx, ...); they need as many values each.  The settings are the product of
the untied axes and the ties, the first axis outermost.  Every value is read
and checked like a ``--set`` value, and every setting like a config with its
values (:meth:`granclog.config.Config.with_values`: the engine's checks, a bin
too low for its N grains included), before anything runs.

Settings whose values differ only in the *step keys* (:data:`STEP_KEYS`:
delta, epsilon, eta) have the same *scene*: their seeds deposit the same kind
of pile, they pair by seed and share timing piles.  Any other key makes
another scene (:attr:`Setting.scene`).

The *reference*, which stands for the limit, is the setting of
:func:`reference_of`: for each axis (or tie) that holds another key than the
step keys, its last value; among those, the smallest delta, then epsilon, then
the eta used (the finest).  ``--reference KEY=VALUE,...`` fixes some axes
instead.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

from granclog.config import RESUME_EXEMPT, parse_set
from granclog.config.core import unknown_key_message
from granclog.config.schema import KEYS, coerce
from granclog.engine.params import ETA_DERIVED, eta_of
from granclog.errors import ConfigError

from ..sweep_plan import format_R

__all__ = ["STEP_KEYS", "Axis", "Setting", "axes_of", "axis_options", "default_of", "parse_keys", "parse_pairs",
           "parse_values", "reference_of", "reference_options", "settings_of"]

#: the keys of the step: settings that differ only in these share their scene
STEP_KEYS = ("dynamics.delta", "dynamics.epsilon", "dynamics.eta")
#: their names in a setting's label (a study of them only keeps the labels of before)
_SHORT = {"dynamics.delta": "delta", "dynamics.epsilon": "eps", "dynamics.eta": "eta"}


def _not_an_axis(key: str) -> str | None:
    """Why ``key`` cannot be an axis, or None."""
    if key == "seed":
        return "the seeds are --seeds, not an axis"
    if key == "protocol.avalanches":
        return "every setting measures the same avalanches (--avalanches), not an axis"
    if key in RESUME_EXEMPT or key.startswith("output."):
        return "changes no result of a run, not an axis"
    return None


def short_name(key: str) -> str:
    """A key's name in a label: ``delta``, ``eps``, ``eta``, else its last part (``N``, ``Lx``)."""
    return _SHORT.get(key, key.split(".")[-1])


def value_text(v: Any) -> str:
    """A value as a label writes it: floats as Python prints them (``20.0``, ``1e-06``)."""
    if isinstance(v, bool):
        return str(v).lower()
    return format_R(v) if isinstance(v, float) else str(v)


def parse_values(key: str, text: str) -> list:
    """``"500,1000"`` as the values of ``key``, each read like ``--set key=value``.

    Raises
    ------
    ConfigError
        Naming the key: unknown, no values, or a value ``--set`` refuses.
    """
    items = [x.strip() for x in text.strip().strip("[]").split(",")]
    if not any(items):
        raise ConfigError(key, f"no values in {text!r}")
    return [parse_set(f"{key}={x}")[1] for x in items]


def parse_axis(text: str) -> tuple[str, list]:
    """``--axis KEY=V1,V2,...`` as ``(key, values)`` (:func:`parse_values`)."""
    key, eq, values = text.partition("=")
    if not eq or not key.strip():
        raise ConfigError("--axis", f"expected KEY=VALUE,VALUE,..., got {text!r}")
    return key.strip(), parse_values(key.strip(), values)


def parse_keys(text: str) -> tuple[str, ...]:
    """``--tie grains.N,bin.Lx`` as its keys."""
    keys = tuple(k.strip() for k in text.split(",") if k.strip())
    if len(keys) < 2:
        raise ConfigError("--tie", f"needs two keys or more, e.g. --tie grains.N,bin.Lx; got {text!r}")
    return keys


def parse_pairs(option: str, text: str | None) -> list[tuple[str, str]]:
    """``"KEY=VALUE,KEY=VALUE"`` as pairs of text (``--reference``, ``--tolerance``); a key
    given twice is refused."""
    out = []
    for part in (p.strip() for p in (text or "").split(",") if p.strip()):
        name, eq, value = (x.strip() for x in part.partition("="))
        if not eq or not name:
            raise ConfigError(option, f"expected NAME=VALUE, got {part!r}")
        if name in dict(out):
            raise ConfigError(option, f"{name} given twice ({dict(out)[name]} and {value}); give each once")
        out.append((name, value))
    return out


@dataclass(frozen=True)
class Axis:
    """One axis of a study, or several tied ones.

    Attributes
    ----------
    keys : tuple of str
        Its config keys (more than one: tied).
    points : tuple of tuple
        Its values, one tuple (a value per key) per point, in the order given.
    options : tuple of str
        The option that gave each key (``--axis``, ``--delta``, ...), for the messages.
    """

    keys: tuple
    points: tuple
    options: tuple = field(default=(), compare=False)

    @property
    def step(self) -> bool:
        """Whether it varies only the step (:data:`STEP_KEYS`)."""
        return all(k in STEP_KEYS for k in self.keys)


def _checked(key: str, values, option: str) -> tuple:
    why = _not_an_axis(key)
    if key not in KEYS:
        raise ConfigError(key, unknown_key_message(key))
    if why:
        raise ConfigError(key, f"{why} ({option})")
    if not values:
        raise ConfigError(key, f"no values ({option})")
    out = []
    for v in values:
        if isinstance(v, (list, tuple)):
            raise ConfigError(key, f"one value per setting, got {list(v)!r}; list the values on the axis")
        try:
            v = coerce(KEYS[key], v)
        except ConfigError as exc:
            raise ConfigError(key, f"{exc.message} ({option})") from None
        if v in out:
            raise ConfigError(key, f"value {v!r} given twice ({option}); give each value once")
        out.append(v)
    return tuple(out)


def axes_of(items, ties=()) -> list[Axis]:
    """The axes of a study from its keys and values, and its ties.

    Parameters
    ----------
    items : sequence of (str, sequence, str)
        Each axis: its key, its values (TOML values) and the option that gave it
        (``"--axis"``, ``"--delta"``: for the messages).
    ties : sequence of sequence of str
        Keys that vary together; each a key of ``items``.

    Returns
    -------
    list of Axis
        In the order of ``items``; a tie at the place of its first key.

    Raises
    ------
    ConfigError
        Naming the key: given twice, no axis (``seed``, ``protocol.avalanches``,
        keys that change no result), a value of the wrong type or given twice,
        a tie of a key that has no values or is in two ties, tied axes of
        different lengths.
    """
    values, given = {}, {}
    for key, vals, option in items:
        if key in given:
            raise ConfigError(key, f"given twice ({given[key]} and {option}); give each key once")
        given[key] = option
        values[key] = _checked(key, vals, option)
    tie_of = {}
    for tie in ties:
        for k in tie:
            if k not in values:
                raise ConfigError(k, "--tie names a key without values: give them with --axis")
            if k in tie_of:
                raise ConfigError(k, "in two ties (or twice in one); tie each key once")
            tie_of[k] = tuple(tie)
        lengths = {len(values[k]) for k in tie}
        if len(lengths) > 1:
            counts = ", ".join(f"{k} has {len(values[k])}" for k in tie)
            raise ConfigError(tie[0], f"tied axes need as many values each: {counts}")
    out, done = [], set()
    for key in values:
        keys = tie_of.get(key, (key,))
        if key not in done:
            out.append(Axis(keys, tuple(zip(*(values[k] for k in keys))), tuple(given[k] for k in keys)))
            done.update(keys)
    if not out:
        raise ConfigError("--axis", "no settings to run: give --axis KEY=VALUES, --delta or --epsilon")
    return out


@dataclass(frozen=True)
class Setting:
    """One point of a study.

    Attributes
    ----------
    values : tuple of (str, object)
        Its value of every axis key, in the order of the axes.
    label : str
        Its name in the folder, the table, the CSV and the figure: the axis
        values (``N=500_Lx=20.0``); a study of step keys alone writes
        ``delta=<d>_eps=<e>`` and ``_eta=<h>`` for an eta other than 0, as it
        always did.
    cfg : granclog.config.Config
        The study's config with these values (validated); not compared.
    parts : tuple of (str, str, str)
        The label's pieces: (key, short name, value text).
    """

    values: tuple
    label: str
    cfg: Any = field(compare=False, repr=False)
    parts: tuple = field(default=(), compare=False, repr=False)

    def value(self, key: str):
        """Its value of ``key`` (an axis key or any other key of its config)."""
        return dict(self.values)[key] if key in dict(self.values) else self.cfg.flat()[key]

    @property
    def delta(self) -> float:
        return float(self.cfg.dynamics.delta)

    @property
    def epsilon(self) -> float:
        return float(self.cfg.dynamics.epsilon)

    @property
    def eta(self) -> float:
        """``dynamics.eta`` (0: derived from epsilon)."""
        return float(self.cfg.dynamics.eta)

    @property
    def eta_used(self) -> float:
        """The shortest move the engine makes with this setting (:func:`eta_of`)."""
        return eta_of(self.epsilon, self.eta)

    @property
    def scene(self) -> tuple:
        """Its values of the keys other than the step's: equal for settings with the same kind of pile."""
        return tuple((k, v) for k, v in self.values if k not in STEP_KEYS)

    @property
    def fineness(self) -> tuple:
        """``(delta, epsilon, eta used)``: the least is the finest."""
        return self.delta, self.epsilon, self.eta_used


def _make(cfg, axes, values: tuple) -> Setting:
    """The setting of ``values`` (key, value pairs) of ``axes``, its config checked."""
    keys = [k for a in axes for k in a.keys]
    try:
        c = cfg.with_values(**dict(values))
    except ConfigError as exc:
        option = dict(zip(keys, (o for a in axes for o in a.options))).get(exc.key)
        what = ", ".join(f"{k}={value_text(v)}" for k, v in values)
        raise ConfigError(exc.key, f"{exc.message} ({option + '; ' if option else ''}setting {what})") from None
    if all(a.step for a in axes):
        d = c.dynamics
        parts = [("dynamics.delta", "delta", format_R(d.delta)), ("dynamics.epsilon", "eps", format_R(d.epsilon))]
        if d.eta != ETA_DERIVED:
            parts.append(("dynamics.eta", "eta", format_R(d.eta)))
    else:
        parts = [(k, short_name(k), value_text(v)) for k, v in values]
    label = "_".join(f"{s}={t}" for _, s, t in parts)
    flat = c.flat()
    return Setting(tuple((k, tuple(flat[k]) if isinstance(flat[k], list) else flat[k]) for k in keys),
                   label, c, tuple(parts))


def settings_of(cfg, axes) -> list[Setting]:
    """Every setting of ``axes`` (their product, the first axis outermost), each checked.

    Raises
    ------
    ConfigError
        A setting the config or the engine refuses (a bin too low for its N
        grains: ``bin.Ly``), named by its key, with the setting's label.
    """
    out = []
    for combo in itertools.product(*(a.points for a in axes)):
        out.append(_make(cfg, axes, tuple(kv for a, p in zip(axes, combo) for kv in zip(a.keys, p))))
    return out


def default_of(cfg, axes) -> Setting:
    """The config's own setting: its values of the axis keys (the unit of cost)."""
    return _make(cfg, axes, tuple((k, cfg.flat()[k]) for a in axes for k in a.keys))


def reference_of(settings, axes=(), given=()) -> Setting:
    """The setting that stands for the limit (module docstring).

    Parameters
    ----------
    settings : list of Setting
        The study's.
    axes : list of Axis
        Its axes (none: the finest setting).
    given : sequence of (str, str)
        ``--reference`` as key, value text (:func:`parse_pairs`): those axes are fixed.

    Raises
    ------
    ConfigError
        Keyed ``--reference``: a key that is no axis, or values no setting has.
    """
    keys = {k for a in axes for k in a.keys}
    fixed = {}
    for k, text in given:
        if k not in keys:
            raise ConfigError("--reference", f"{k} is no axis of the study ({', '.join(sorted(keys))})")
        fixed[k] = coerce(KEYS[k], parse_set(f"{k}={text}")[1])
    cands = [s for s in settings if all(s.value(k) == v for k, v in fixed.items())]
    if not cands:
        raise ConfigError("--reference", "no setting has " + ", ".join(f"{k}={v!r}" for k, v in fixed.items()))
    for a in axes:
        if a.step or set(a.keys) & set(fixed):
            continue
        last = next(p for p in reversed(a.points) if any(_point(s, a) == p for s in cands))
        cands = [s for s in cands if _point(s, a) == last]
    return min(cands, key=lambda s: s.fineness)


def axis_options(axes) -> list[str]:
    """The command-line arguments that give ``axes`` again: ``--axis KEY=V1,V2,...`` for
    every key in order (values as labels write them, :func:`value_text`, which
    :func:`parse_axis` reads back), then ``--tie KEY,KEY,...`` for every tie (unquoted)."""
    out = []
    for a in axes:
        for i, k in enumerate(a.keys):
            out += ["--axis", f"{k}=" + ",".join(value_text(p[i]) for p in a.points)]
    for a in axes:
        if len(a.keys) > 1:
            out += ["--tie", ",".join(a.keys)]
    return out


def reference_options(settings, axes, reference: Setting) -> list[str]:
    """``["--reference", "KEY=VALUE,..."]`` that makes :func:`reference_of` pick ``reference``
    (every axis key's value), or none when it picks it unasked."""
    if reference_of(settings, axes) == reference:
        return []
    return ["--reference", ",".join(f"{k}={value_text(v)}" for k, v in reference.values)]


def _point(s: Setting, axis: Axis) -> tuple:
    return tuple(s.value(k) for k in axis.keys)
