"""Run configuration: TOML -> frozen dataclasses, with defaults and validation.

Every error is a :class:`granclog.errors.ConfigError` whose ``key`` is the
dotted name of the offending key (``"hole.R"``, ``"dynamics.delta"``, ...).
The keys, their types, defaults and docs are :data:`granclog.config.schema.SCHEMA`
(``granclog config --keys`` lists them); the physical limits are the engine's
own (:mod:`granclog.engine.params`), reported under the key that feeds the
parameter.

The defaults of every key are the values of the built-in default scene
(``granclog/configs/default.toml``, the paper's Fig. 1), so an empty config is
the default scene.  ``hole.R`` may be a list of floats: such a config describes
a sweep (see :meth:`Config.expand`); a single run needs one value.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

from granclog.engine.params import EngineParams, MeasureSpec
from granclog.errors import ConfigError, ParamError

from .hole import edge_gap, hole_passes
from .schema import KEYS, PARAM_KEYS, RESUME_EXEMPT, SCHEMA, SECTIONS, coerce, type_name

BinConfig, GrainsConfig, HoleConfig, SceneConfig, DynamicsConfig, ProtocolConfig, MeasureConfig, OutputConfig = (
    SECTIONS[s] for s in ("bin", "grains", "hole", "scene", "dynamics", "protocol", "measure", "output"))


@dataclass(frozen=True)
class Config:
    """A complete, validated run configuration (immutable).

    Attributes
    ----------
    seed : int
        Root seed of the run, in ``[0, 2**63)``.
    bin, grains, hole, scene, dynamics, protocol, measure, output
        One frozen dataclass per TOML section (:data:`SECTIONS`), one field
        per key; ``hole.R`` is a float, or a tuple of floats for a sweep;
        ``scene.fixed`` a tuple of ``(x, y)`` pairs, and the keys of the
        sub-tables ``[scene.obstacle]`` and ``[scene.hopper]`` are the fields
        ``obstacle_height``, ``obstacle_diameter`` and ``hopper_angle_deg``.
    source_toml : str
        The TOML text the config was read from (before ``--set``); not
        compared.

    Notes
    -----
    :func:`load_config` and :func:`parse_config` build and validate configs;
    the constructor itself checks nothing.
    """

    seed: int = 1
    bin: BinConfig = field(default_factory=BinConfig)
    grains: GrainsConfig = field(default_factory=GrainsConfig)
    hole: HoleConfig = field(default_factory=HoleConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    measure: MeasureConfig = field(default_factory=MeasureConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    #: the TOML text this config was read from (before ``--set``), for provenance
    source_toml: str = field(default="", compare=False, repr=False)

    # ---------------------------------------------------------------- views
    @property
    def is_sweep(self) -> bool:
        """True when ``hole.R`` is a list of values (a sweep)."""
        return isinstance(self.hole.R, tuple)

    @property
    def R_values(self) -> tuple[float, ...]:
        """The hole sizes: ``hole.R`` as a tuple of floats (one value for a single run)."""
        return self.hole.R if isinstance(self.hole.R, tuple) else (self.hole.R,)

    def to_dict(self) -> dict[str, Any]:
        """The config as a nested plain dict.

        Returns
        -------
        dict
            ``{"seed": int, section: {key: value}}`` for every section and
            key; ``hole.R`` is a float or a list.  ``source_toml`` is left out.
        """
        out: dict[str, Any] = {"seed": self.seed}
        for name in SECTIONS:
            sec = getattr(self, name)
            d: dict[str, Any] = {}
            for k in SCHEMA:
                if k.section != name:
                    continue
                v = getattr(sec, k.name)
                if k.kind == "points":
                    v = [{"x": x, "y": y} for x, y in v]
                elif isinstance(v, tuple):
                    v = list(v)
                sub = d
                for part in k.dotted.split(".")[1:-1]:   # a sub-table: [scene.obstacle]
                    sub = sub.setdefault(part, {})
                sub[k.dotted.split(".")[-1]] = v
            out[name] = d
        return out

    def flat(self) -> dict[str, Any]:
        """The config as a flat dict of dotted keys.

        Returns
        -------
        dict
            ``{"seed": int, "section.key": value}``, in the order of
            :meth:`to_dict`.
        """
        d = self.to_dict()
        out: dict[str, Any] = {"seed": d.pop("seed")}
        for sec, vals in d.items():
            out.update(flatten_table(sec, vals))
        return out

    def to_toml(self) -> str:
        """The full config as TOML text.

        Returns
        -------
        str
            Every key, written by :func:`dump_toml` (``tomli-w``), so that
            ``parse_config(cfg.to_toml()) == cfg``.
        """

        return dump_toml(self.to_dict())

    def with_values(self, **dotted: Any) -> "Config":
        """A copy with some dotted keys replaced, validated as :func:`build` validates.

        Parameters
        ----------
        **dotted
            New values by dotted key (``cfg.with_values(**{"hole.R": 1.0})``,
            ``cfg.with_values(seed=2)``).

        Returns
        -------
        Config
            With the same ``source_toml``.

        Raises
        ------
        ConfigError
            An unknown key, an invalid value, or a scene the engine refuses
            (:meth:`EngineParams.validate` for every hole size,
            :meth:`MeasureSpec.validate`), named by its key.
        """
        data = self.to_dict()
        for key, value in dotted.items():
            set_dotted(data, key, value)
        return build(data, self.source_toml)

    def replace_seed(self, seed: int) -> "Config":
        """A copy with another ``seed`` (:meth:`with_values`; ConfigError if out of range)."""
        return self.with_values(seed=seed)

    def expand(self) -> list["Config"]:
        """One config per value of every list-valued key (``hole.R``).

        Returns
        -------
        list of Config
            For a sweep, one copy per value of ``hole.R`` in the listed order,
            each with that single float; otherwise ``[self]``.
        """
        if not self.is_sweep:
            return [self]
        return [replace(self, hole=replace(self.hole, R=float(R))) for R in self.hole.R]

    def single_R(self) -> float:
        """``hole.R`` of a single run; a ConfigError naming ``hole.R`` for a sweep's list."""
        if self.is_sweep:
            raise ConfigError(
                "hole.R",
                f"a list of {len(self.hole.R)} values makes a sweep; run it with "
                "`granclog sweep`, or pick one value with --set hole.R=...",
            )
        return float(self.hole.R)

    def engine_params(self) -> EngineParams:
        """The engine's :class:`~granclog.engine.EngineParams` of this config (not validated).

        Raises
        ------
        ConfigError
            Keyed ``hole.R`` when it is a list (a sweep).
        """
        return EngineParams(**self._params(EngineParams), R=self.single_R())

    def measure_spec(self) -> MeasureSpec:
        """The engine's :class:`~granclog.engine.MeasureSpec` (section ``measure``; not validated)."""
        return MeasureSpec(**self._params(MeasureSpec))

    def _params(self, cls) -> dict[str, Any]:
        names = {f.name for f in fields(cls)} - {"R"}
        return {k.param: getattr(getattr(self, k.section), k.name) for k in SCHEMA
                if k.param in names}

    def blocked_R(self) -> tuple[float, ...]:
        """The hole sizes of this config through which no grain can pass.

        The kernels' own rule, in floating point (:mod:`granclog.config.hole`, on
        the numpy twins of the engine's floor and edge tests, ``engine.space_np``):
        in the ``corner`` edge model a grain passes between the edges, at
        ``xc -+ R``, when they are at least ``2r`` apart, or rolls past one it
        overlaps by less than eta; so ``R`` a rounding step below ``r`` lets
        grains out, and the hole blocks from about ``R = r - eta/2`` down. In
        the ``line`` model any ``R > 0`` lets grains leave. At a blocking size
        every avalanche has ``rho = 1`` (only the deleted foot leaves).

        Returns
        -------
        tuple of float
            The blocking values of ``hole.R`` (empty for a hole that lets grains pass).
        """
        return tuple(c.hole.R for c in self.expand() if not hole_passes(c.engine_params()))

    def hole_warning(self) -> str | None:
        """One line saying that no grain can pass the hole, or None.

        Returns
        -------
        str or None
            E.g. ``"hole.R = 0.5 < grains.radius = 0.707107: the hole's edges
            are 1 apart, narrower than a grain (2 grains.radius = 1.41421): no
            grain can pass the hole; every avalanche has rho = 1"`` (one line
            for all the blocking values of a sweep; numbers that would print
            alike are given with more digits), None when every hole size lets
            grains pass.
        """
        bad = self.blocked_R()
        if not bad:
            return None
        r = self.grains.radius
        what = "avalanche has" if len(bad) == len(self.R_values) else "avalanche there has"
        if self.hole.edge == "line":
            return (f"hole.R = {', '.join(_distinct(*bad))} with hole.edge = 'line': "
                    f"no grain can pass the hole; every {what} rho = 1")
        *Rs, rs = _distinct(*bad, r)
        gap = max(edge_gap(self.bin.Lx, R) for R in bad)
        gs, ds = _distinct(gap, 2 * r)
        rel = "<" if max(bad) < r else "with"
        return (f"hole.R = {', '.join(Rs)} {rel} grains.radius = {rs}: the hole's edges are "
                f"{'at most ' if len(bad) > 1 else ''}{gs} apart, narrower than a grain "
                f"(2 grains.radius = {ds}): no grain can pass the hole; every {what} rho = 1")

    def diff(self, other: "Config", exempt=RESUME_EXEMPT) -> list[str]:
        """Dotted keys whose values differ between ``self`` and ``other``.

        Parameters
        ----------
        other : Config
            The config to compare with.
        exempt : collection of str
            Keys to ignore; default :data:`RESUME_EXEMPT`, the keys a resume
            may change.

        Returns
        -------
        list of str
            In the order of :meth:`flat`; empty when the configs agree.
        """
        a, b = self.flat(), other.flat()
        return [k for k in a if k not in exempt and a[k] != b.get(k)]


def flatten_table(prefix: str, table: dict) -> dict[str, Any]:
    """The dotted keys of a section's table, its sub-tables (``[scene.obstacle]``)
    opened; a value that is a key of its own (``scene.fixed``) is kept whole."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}.{k}"
        if isinstance(v, dict) and key not in KEYS:
            out.update(flatten_table(key, v))
        else:
            out[key] = v
    return out


def _distinct(*values: float) -> list[str]:
    """The values with 6 significant digits, or as many more as tell unequal ones apart."""
    for digits in range(6, 18):
        out = [f"{v:.{digits}g}" for v in values]
        if len(set(out)) == len(set(values)):
            return out
    return [repr(v) for v in values]


def unknown_key_message(key: str) -> str:
    """"unknown key", with the closest known key as a hint."""
    import difflib

    close = difflib.get_close_matches(key, list(KEYS), n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    return "unknown key" + hint


def set_dotted(data: dict, key: str, value: Any) -> None:
    if key not in KEYS:
        raise ConfigError(key, unknown_key_message(key))
    parts = key.split(".")
    d = data
    for p in parts[:-1]:
        sub = d.setdefault(p, {})
        if not isinstance(sub, dict):
            raise ConfigError(p, "must be a table")
        d = sub
    d[parts[-1]] = value


def build(data: dict, source: str) -> Config:
    """A validated Config from a nested dict of TOML values (``source``: its text).

    Raises
    ------
    ConfigError
        An unknown key or section, a value of the wrong type or out of range,
        or a scene the engine refuses (:meth:`EngineParams.validate`,
        :meth:`MeasureSpec.validate`), named by its key.
    """
    if not isinstance(data, dict):  # pragma: no cover
        raise ConfigError("config", "must be a table")
    kwargs: dict[str, Any] = {}
    for top, value in data.items():
        if top in KEYS:  # the top-level key: seed
            kwargs[top] = coerce(KEYS[top], value)
            continue
        if top not in SECTIONS:
            raise ConfigError(top, "unknown key or section")
        if not isinstance(value, dict):
            raise ConfigError(top, f"must be a table [{top}], got {type_name(value)}")
        sec_kwargs = {}
        for key, v in flatten_table(top, value).items():
            if key not in KEYS:
                raise ConfigError(key, unknown_key_message(key))
            sec_kwargs[KEYS[key].name] = coerce(KEYS[key], v)
        kwargs[top] = SECTIONS[top](**sec_kwargs)
    cfg = Config(**kwargs, source_toml=source)
    try:  # the engine's own checks, for every hole size, under the key that feeds the parameter
        for c in cfg.expand():
            c.engine_params().validate()
        cfg.measure_spec().validate()
    except ParamError as exc:
        raise ConfigError(PARAM_KEYS[exc.param], exc.message) from None
    return cfg


def dump_toml(data: dict) -> str:
    """TOML text of a nested dict of TOML values, written by ``tomli-w``.

    Any string is escaped as TOML requires (newlines, quotes, control
    characters), so ``tomllib.loads(dump_toml(d)) == d`` for every dict of
    strings, booleans, integers, finite floats, lists and tables.

    Parameters
    ----------
    data : dict
        Top-level keys first, tables (dicts) after them, as TOML orders them.

    Returns
    -------
    str
    """
    import tomli_w

    return tomli_w.dumps(data)
