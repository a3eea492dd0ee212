"""Run configuration: TOML -> frozen dataclasses, with defaults and validation.

Every error is a :class:`granclog.errors.ConfigError` whose ``key`` is the
dotted name of the offending key (``"hole.R"``, ``"dynamics.delta"``, ...).

The defaults of every key are the values of the built-in default scene
(``granclog/configs/default.toml``, the paper's Fig. 1), so an empty config is
the default scene.  ``hole.R`` may be a list of floats: such a config describes
a sweep (see :meth:`Config.expand`); a single run needs one value.

Keys beyond the core contract of the README (all optional):

``measure.angle_bin_deg``
    contact-angle histogram bin width in degrees (default 1.0, in (0, 90], must divide 360).
``measure.arches``
    collect arch statistics (default false).
``measure.contact_angles_every``
    measured avalanches between two steady-state ``P(phi)`` samples taken by
    the engine (default 100, >= 1).
``output.keep_burnin``
    store the burn-in records under ``/observables/burnin/<name>`` (default true).
``dynamics.check``
    verify the invariants of the resting pile after every avalanche (no
    overlap, every grain inside the bin and at rest by the rule, none hanging;
    ``granclog.engine.invariants``) and stop the run at the first violation, leaving
    the last checkpoint as it was (default false).
``dynamics.check_every``
    with ``dynamics.check``: also check every pair of grains by brute force,
    without the cell grid, every K avalanches (default 0: never).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from granclog.errors import ConfigError

__all__ = [
    "Config",
    "load_config",
    "parse_config",
    "parse_set",
    "default_config_text",
    "dump_toml",
    "shipped_configs",
    "shipped_config_text",
    "DEFAULT_CONFIG_NAME",
]

DEFAULT_CONFIG_NAME = "default.toml"
#: package folder of the shipped configs (the built-in scene and the paper's configs)
CONFIGS_PACKAGE_DIR = "configs"

#: keys that may differ between a file and the config that resumes it: the
#: checkpoint interval, the avalanche target (raising it extends a finished
#: run; it may not fall below the avalanches already measured), and the
#: invariant checks (they change no trajectory)
RESUME_EXEMPT = frozenset({"output.checkpoint_every_s", "protocol.avalanches", "dynamics.check",
                           "dynamics.check_every"})


# --------------------------------------------------------------------------
# sections


@dataclass(frozen=True)
class BinConfig:
    Lx: float = 50.0
    Ly: float = 120.0


@dataclass(frozen=True)
class GrainsConfig:
    N: int = 2000
    radius: float = 0.7071067811865476  # 1/sqrt(2)


@dataclass(frozen=True)
class HoleConfig:
    R: float | tuple[float, ...] = 1.5
    edge: str = "corner"


@dataclass(frozen=True)
class DynamicsConfig:
    delta: float = 0.1
    epsilon: float = 1e-6
    schedule: str = "active"
    max_steps: int = 1_000_000
    check: bool = False
    check_every: int = 0


@dataclass(frozen=True)
class ProtocolConfig:
    burnin_avalanches: int = 200
    burnin_outflow: int = 0
    avalanches: int = 3000


@dataclass(frozen=True)
class MeasureConfig:
    contact_angles: bool = True
    displacements: bool = False
    snapshot_every: int = 1000
    angle_bin_deg: float = 1.0
    arches: bool = False
    contact_angles_every: int = 100


@dataclass(frozen=True)
class OutputConfig:
    checkpoint_every_s: float = 60.0
    keep_burnin: bool = True


SECTIONS: dict[str, type] = {
    "bin": BinConfig,
    "grains": GrainsConfig,
    "hole": HoleConfig,
    "dynamics": DynamicsConfig,
    "protocol": ProtocolConfig,
    "measure": MeasureConfig,
    "output": OutputConfig,
}

# value kinds: "int", "float", "bool", "str", "R" (float or non-empty list of floats)
KINDS: dict[str, str] = {
    "seed": "int",
    "bin.Lx": "float",
    "bin.Ly": "float",
    "grains.N": "int",
    "grains.radius": "float",
    "hole.R": "R",
    "hole.edge": "str",
    "dynamics.delta": "float",
    "dynamics.epsilon": "float",
    "dynamics.schedule": "str",
    "dynamics.max_steps": "int",
    "dynamics.check": "bool",
    "dynamics.check_every": "int",
    "protocol.burnin_avalanches": "int",
    "protocol.burnin_outflow": "int",
    "protocol.avalanches": "int",
    "measure.contact_angles": "bool",
    "measure.displacements": "bool",
    "measure.snapshot_every": "int",
    "measure.angle_bin_deg": "float",
    "measure.arches": "bool",
    "measure.contact_angles_every": "int",
    "output.checkpoint_every_s": "float",
    "output.keep_burnin": "bool",
}

CHOICES = {
    "hole.edge": ("corner", "line"),
    "dynamics.schedule": ("active", "sweep"),
}

#: packing fraction assumed for the "pile fits in Ly" check (same bound as the engine's)
PACKING_BOUND = 0.80
#: refuse cell grids larger than this (memory)
MAX_CELLS = 50_000_000


@dataclass(frozen=True)
class Config:
    """A complete, validated run configuration (immutable).

    Attributes
    ----------
    seed : int
        Root seed of the run, in ``[0, 2**63)``.
    bin, grains, hole, dynamics, protocol, measure, output
        One frozen dataclass per TOML section (:data:`SECTIONS`), one field
        per key; ``hole.R`` is a float, or a tuple of floats for a sweep.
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
            d = {}
            for f in fields(sec):
                v = getattr(sec, f.name)
                d[f.name] = list(v) if isinstance(v, tuple) else v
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
            for k, v in vals.items():
                out[f"{sec}.{k}"] = v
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
        """A copy with some dotted keys replaced, validated.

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
            An unknown key or an invalid value (no engine checks).
        """
        data = self.to_dict()
        for key, value in dotted.items():
            _set_dotted(data, key, value)
        return _build(data, self.source_toml)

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

    def _single_R(self) -> float:
        if self.is_sweep:
            raise ConfigError(
                "hole.R",
                f"a list of {len(self.hole.R)} values makes a sweep; run it with "
                "`granclog sweep`, or pick one value with --set hole.R=...",
            )
        return float(self.hole.R)

    def engine_params(self):
        """The engine's :class:`~granclog.engine.EngineParams` of this config.

        Returns
        -------
        EngineParams
            Not validated (see :meth:`validate_physics`).

        Raises
        ------
        ConfigError
            Keyed ``hole.R`` when it is a list (a sweep).
        """
        from granclog.engine import EngineParams

        return EngineParams(
            Lx=float(self.bin.Lx),
            Ly=float(self.bin.Ly),
            N=int(self.grains.N),
            radius=float(self.grains.radius),
            R=self._single_R(),
            edge=self.hole.edge,
            delta=float(self.dynamics.delta),
            epsilon=float(self.dynamics.epsilon),
            max_steps=int(self.dynamics.max_steps),
            schedule=self.dynamics.schedule,
        )

    def measure_spec(self):
        """The engine's :class:`~granclog.engine.MeasureSpec` (section ``measure``).

        Returns
        -------
        MeasureSpec
            ``displacements``, ``contact_angles``, ``angle_bin_deg``,
            ``contact_angles_every`` and ``arches`` of this config; not
            validated.
        """
        from granclog.engine import MeasureSpec

        return MeasureSpec(
            displacements=bool(self.measure.displacements),
            contact_angles=bool(self.measure.contact_angles),
            angle_bin_deg=float(self.measure.angle_bin_deg),
            contact_angles_every=int(self.measure.contact_angles_every),
            arches=bool(self.measure.arches),
        )

    def validate_physics(self) -> None:
        """Run the engine's own consistency checks for every expanded config.

        Raises
        ------
        ConfigError
            From :meth:`granclog.engine.EngineParams.validate`, for the first
            value of ``hole.R`` that fails.
        """
        for c in self.expand():
            c.engine_params().validate()

    def blocked_R(self) -> tuple[float, ...]:
        """The hole sizes of this config through which no grain can pass.

        In the ``corner`` edge model a grain passes between the edges only if
        ``|x - xc| <= R - r``, so none passes when ``R < r``; in the ``line``
        model any ``R > 0`` lets grains leave, so only ``R = 0`` blocks the hole.
        At such a size every avalanche has ``rho = 1`` (only the deleted foot
        leaves).

        Returns
        -------
        tuple of float
            The blocking values of ``hole.R`` (empty for a hole that lets grains pass).
        """
        r = self.grains.radius
        if self.hole.edge == "line":
            return tuple(R for R in self.R_values if R <= 0)
        return tuple(R for R in self.R_values if R < r)

    def hole_warning(self) -> str | None:
        """One line saying that no grain can pass the hole, or None.

        Returns
        -------
        str or None
            E.g. ``"hole.R = 0.5 < grains.radius = 0.707: no grain can pass the
            hole; every avalanche has rho = 1"`` (one line for all the blocking
            values of a sweep), None when every hole size lets grains pass.
        """
        bad = self.blocked_R()
        if not bad:
            return None
        vals = ", ".join(f"{R:g}" for R in bad)
        what = "avalanche has" if len(bad) == len(self.R_values) else "avalanche there has"
        if self.hole.edge == "line":
            why = f"hole.R = {vals} with hole.edge = 'line'"
        else:
            why = f"hole.R = {vals} < grains.radius = {self.grains.radius:.3g}"
        return f"{why}: no grain can pass the hole; every {what} rho = 1"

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


# --------------------------------------------------------------------------
# parsing


def default_config_text() -> str:
    """The TOML text of the built-in default scene.

    Returns
    -------
    str
        The content of the package file ``granclog/configs/default.toml``
        (the paper's Fig. 1).
    """
    return resources.files("granclog").joinpath(CONFIGS_PACKAGE_DIR, DEFAULT_CONFIG_NAME).read_text(
        encoding="utf-8")


def _configs_dir():
    return resources.files("granclog").joinpath(CONFIGS_PACKAGE_DIR)


def shipped_configs() -> dict[str, str]:
    """The configs shipped inside the package, by name.

    They are the built-in scene (``default``) and one config per figure of
    the paper with its ``*_quick`` variant (``fig1``, ``fig2``,
    ``fig3_N{300,625,2500,10000}``, ``fig4``, ``fig4_wide``, ``arches``).
    A bare name that is not a file (``granclog run fig2_quick``) loads one.

    Returns
    -------
    dict of str to str
        ``{name: description}``, sorted by name; the description is the
        comment block that opens the file, without its ``#``.
    """
    out = {}
    for f in sorted(_configs_dir().iterdir(), key=lambda f: f.name):
        if not f.name.endswith(".toml"):
            continue
        head = []
        for line in f.read_text(encoding="utf-8").lstrip("\ufeff").splitlines():
            if not line.startswith("#"):
                break
            head.append(line.lstrip("#").strip())
        out[f.name[: -len(".toml")]] = " ".join(x for x in head if x)
    return out


def shipped_config_text(name: str) -> str:
    """The TOML text of the shipped config ``name`` (with or without ``.toml``).

    Parameters
    ----------
    name : str
        A name listed by :func:`shipped_configs`.

    Raises
    ------
    ConfigError
        If no shipped config has that name.
    """
    stem = _stem(name)
    if stem not in shipped_configs():
        raise ConfigError(name, _not_found_message(name))
    return _configs_dir().joinpath(stem + ".toml").read_text(encoding="utf-8")


def _stem(name: str) -> str:
    return name[: -len(".toml")] if name.endswith(".toml") else name


def _is_bare_name(path: str) -> bool:
    """A name without a folder part (``fig2_quick``, ``fig2_quick.toml``)."""
    return bool(path) and "/" not in path and os.sep not in path and path not in (".", "..")


def _not_found_message(path: str) -> str:
    if not _is_bare_name(path):
        return "config file not found"
    names = ", ".join(n for n in shipped_configs() if n != "default")
    return f"config file not found, and not the name of a shipped config ({names}; see `granclog configs`)"


def parse_toml_text(text: str, origin: str = "config") -> dict:
    """Parse TOML text (a leading UTF-8 byte-order mark is allowed).

    Raises
    ------
    ConfigError
        Keyed ``origin`` when the text is not valid TOML.
    """
    if text.startswith("\ufeff"):  # a BOM, as some editors save UTF-8
        text = text[1:]
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(origin, f"not valid TOML: {exc}") from None


def parse_set(item: str) -> tuple[str, Any]:
    """Parse one ``--set key=value``; the value is read as a TOML value.

    A value that is not valid TOML (``--set hole.edge=line``) is taken as a
    bare string, so quoting is optional for strings.

    Parameters
    ----------
    item : str
        ``key=value``; spaces around the key and the value are stripped.

    Returns
    -------
    (str, object)
        The dotted key and its value (not yet checked against the key's type).

    Raises
    ------
    ConfigError
        No ``=``, an empty key or value, or an unknown key (with the closest
        known key as a hint).
    """
    if "=" not in item:
        raise ConfigError(item.strip() or "--set", "expected --set key=value")
    key, _, raw = item.partition("=")
    key = key.strip()
    raw = raw.strip()
    if not key:
        raise ConfigError("--set", f"missing key in {item!r}")
    if key not in KINDS:
        raise ConfigError(key, _unknown_key_message(key))
    if raw == "":
        raise ConfigError(key, "empty value in --set")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def parse_config(text: str, overrides: list[str] | tuple[str, ...] = (), origin: str = "config") -> Config:
    """Parse and validate TOML text and ``--set`` overrides (no engine checks).

    Parameters
    ----------
    text : str
        TOML text; a leading byte-order mark is ignored.
    overrides : sequence of str
        ``key=value`` items (:func:`parse_set`), applied in order.
    origin : str
        What the text was read from, the key of a "not valid TOML" error.

    Returns
    -------
    Config
        Its ``source_toml`` is ``text``.

    Raises
    ------
    ConfigError
        Naming the offending key.
    """
    data = parse_toml_text(text, origin)
    for item in overrides:
        key, value = parse_set(item)
        _set_dotted(data, key, value)
    return _build(data, text)


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = (), *,
                physics: bool = True) -> Config:
    """Read a config, apply ``--set`` overrides and validate everything.

    Parameters
    ----------
    path : str, Path or None
        A TOML file (UTF-8, with or without a byte-order mark); a bare name
        that is not a file, such as ``"fig2_quick"`` or ``"fig2_quick.toml"``,
        names a shipped config (:func:`shipped_configs`); None is the built-in
        default scene.
    overrides : sequence of str
        ``key=value`` items, as given to ``--set``.
    physics : bool
        Also run the engine's own checks (:meth:`Config.validate_physics`).

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        Naming the offending key (or the file, when it is missing or not TOML).
    """
    if path is None:
        text = default_config_text()
        origin = f"<built-in {DEFAULT_CONFIG_NAME}>"
    else:
        p = Path(path)
        if not p.is_file() and _is_bare_name(str(path)) and _stem(str(path)) in shipped_configs():
            text = shipped_config_text(str(path))
            origin = f"<shipped {_stem(str(path))}.toml>"
        else:
            try:
                text = p.read_text(encoding="utf-8-sig")
            except FileNotFoundError:
                raise ConfigError(str(path), _not_found_message(str(path))) from None
            except IsADirectoryError:
                raise ConfigError(str(path), "is a folder, not a config file") from None
            except (OSError, UnicodeDecodeError) as exc:
                raise ConfigError(str(path), f"cannot read config file: {exc}") from None
            origin = str(path)
    cfg = parse_config(text, overrides, origin)
    if physics:
        cfg.validate_physics()
    return cfg


# --------------------------------------------------------------------------
# internals


def _unknown_key_message(key: str) -> str:
    import difflib

    close = difflib.get_close_matches(key, list(KINDS), n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    return "unknown key" + hint


def _set_dotted(data: dict, key: str, value: Any) -> None:
    if key not in KINDS:
        raise ConfigError(key, _unknown_key_message(key))
    parts = key.split(".")
    d = data
    for p in parts[:-1]:
        sub = d.setdefault(p, {})
        if not isinstance(sub, dict):
            raise ConfigError(p, "must be a table")
        d = sub
    d[parts[-1]] = value


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, int):
        return "integer"
    if isinstance(v, float):
        return "float"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "array"
    if isinstance(v, dict):
        return "table"
    return type(v).__name__


def _check_float(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(key, f"expected a number, got {_type_name(v)} {v!r}")
    try:
        f = float(v)
    except OverflowError:
        raise ConfigError(key, f"number too large: {v!r}") from None
    if not math.isfinite(f):
        raise ConfigError(key, f"must be finite, got {v!r}")
    return f


def _coerce(key: str, kind: str, v: Any) -> Any:
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(key, f"expected an integer, got {_type_name(v)} {v!r}")
        if not -(2**63) <= v < 2**63:
            raise ConfigError(key, f"out of the 64-bit integer range: {v}")
        return int(v)
    if kind == "float":
        return _check_float(key, v)
    if kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(key, f"expected true or false, got {_type_name(v)} {v!r}")
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise ConfigError(key, f"expected a string, got {_type_name(v)} {v!r}")
        return v
    if kind == "R":
        if isinstance(v, list):
            if not v:
                raise ConfigError(key, "an empty list of values")
            vals = tuple(_check_float(key, x) for x in v)
            if len(set(vals)) != len(vals):
                raise ConfigError(key, f"repeated values in {list(vals)}")
            return vals
        return _check_float(key, v)
    raise AssertionError(kind)  # pragma: no cover


def _build(data: dict, source: str) -> Config:
    if not isinstance(data, dict):  # pragma: no cover
        raise ConfigError("config", "must be a table")
    kwargs: dict[str, Any] = {}
    for top, value in data.items():
        if top == "seed":
            kwargs["seed"] = _coerce("seed", "int", value)
            continue
        if top not in SECTIONS:
            raise ConfigError(top, _unknown_key_message(top) if top in KINDS else "unknown key or section")
        if not isinstance(value, dict):
            raise ConfigError(top, f"must be a table [{top}], got {_type_name(value)}")
        sec_kwargs = {}
        for k, v in value.items():
            key = f"{top}.{k}"
            if key not in KINDS:
                raise ConfigError(key, _unknown_key_message(key))
            sec_kwargs[k] = _coerce(key, KINDS[key], v)
        kwargs[top] = SECTIONS[top](**sec_kwargs)
    cfg = Config(**kwargs, source_toml=source)
    _validate(cfg)
    return cfg


def _validate(c: Config) -> None:
    def bad(key, msg):
        raise ConfigError(key, msg)

    if not 0 <= c.seed < 2**63:
        bad("seed", f"must be in [0, 2^63), got {c.seed}")
    Lx, Ly = c.bin.Lx, c.bin.Ly
    if Lx <= 0:
        bad("bin.Lx", f"must be > 0, got {Lx}")
    if Ly <= 0:
        bad("bin.Ly", f"must be > 0, got {Ly}")
    N, r = c.grains.N, c.grains.radius
    if N < 1:
        bad("grains.N", f"must be >= 1, got {N}")
    if r <= 0:
        bad("grains.radius", f"must be > 0, got {r}")
    if 2 * r >= Lx:
        bad("grains.radius", f"a grain of diameter {2 * r:g} does not fit in bin.Lx = {Lx:g}")
    if 2 * r >= Ly:
        bad("grains.radius", f"a grain of diameter {2 * r:g} does not fit in bin.Ly = {Ly:g}")
    for R in c.R_values:
        if R < 0:
            bad("hole.R", f"must be >= 0, got {R}")
        if R >= Lx / 2:
            bad("hole.R", f"hole half-width {R:g} must be < bin.Lx/2 = {Lx / 2:g}")
    for key, choices in CHOICES.items():
        sec, k = key.split(".")
        v = getattr(getattr(c, sec), k)
        if v not in choices:
            bad(key, f"must be one of {', '.join(map(repr, choices))}, got {v!r}")
    d = c.dynamics
    if d.delta <= 0:
        bad("dynamics.delta", f"must be > 0, got {d.delta}")
    if d.epsilon <= 0:
        bad("dynamics.epsilon", f"must be > 0, got {d.epsilon}")
    if d.epsilon > 0.1 * r:
        bad("dynamics.epsilon", f"must be <= 0.1 * grains.radius = {0.1 * r:g}, got {d.epsilon:g}")
    if d.max_steps < 1:
        bad("dynamics.max_steps", f"must be >= 1, got {d.max_steps}")
    if d.check_every < 0:
        bad("dynamics.check_every", f"must be >= 0 (0: no brute-force check), got {d.check_every}")
    # cell grid (docs/model.md): ncols = floor(Lx sqrt2 / (2r - eps)) + 1, nrows = ceil(Ly / side) + 1,
    # stencil 5x5.  A huge bin (bin.Ly = 1e308) is sized in logarithms: no huge integers, no overflow.
    log_cols = math.log10(Lx) + math.log10(math.sqrt(2.0) / (2 * r - d.epsilon))
    if log_cols < 12:
        ncols = math.floor(Lx * math.sqrt(2.0) / (2 * r - d.epsilon)) + 1
        side = Lx / ncols
        log_cols = math.log10(ncols)
    else:
        side = 10 ** (math.log10(Lx) - log_cols)
    log_rows = math.log10(Ly) - math.log10(side)
    if log_rows < 12:
        log_rows = math.log10(math.ceil(Ly / side) + 1)
    if log_cols + log_rows > math.log10(MAX_CELLS) + 1e-12:
        # blame the key that grew the grid most against the default scene (cells ~ Lx Ly / r^2)
        d0b, d0g = BinConfig(), GrainsConfig()
        growth = {"grains.radius": 2 * (math.log(d0g.radius) - math.log(r)),
                  "bin.Lx": math.log(Lx / d0b.Lx), "bin.Ly": math.log(Ly / d0b.Ly)}
        key = max(growth, key=growth.get)
        why = {"grains.radius": f"radius {r:g} is too small for the cell grid",
               "bin.Lx": f"a bin {Lx:g} wide is too wide for the cell grid at grains.radius = {r:g}",
               "bin.Ly": f"a bin {Ly:g} high is too high for the cell grid at grains.radius = {r:g}"}[key]
        bad(key, f"{why}: {_count(log_cols)} x {_count(log_rows)} = {_count(log_cols + log_rows)} "
            f"cells exceed {MAX_CELLS:,}")
    if 2 * r + d.delta + d.epsilon >= 2 * side:
        bad("dynamics.delta", f"delta = {d.delta:g} is too large for the 5x5 neighbour stencil: need "
            f"2r + delta + epsilon < 2 x cell side = {2 * side:g}")
    # does the pile fit?  (the engine's bound: a loose pile has packing fraction >= PACKING_BOUND)
    height = N * math.pi * r * r / (PACKING_BOUND * Lx) + 2 * r
    if height > Ly:
        bad("bin.Ly", f"{Ly:g} too low for grains.N = {N} grains (the pile needs about {height:.4g})")
    p = c.protocol
    for k in ("burnin_avalanches", "burnin_outflow", "avalanches"):
        v = getattr(p, k)
        if v < 0:
            bad(f"protocol.{k}", f"must be >= 0, got {v}")
    m = c.measure
    if m.snapshot_every < 0:
        bad("measure.snapshot_every", f"must be >= 0, got {m.snapshot_every}")
    if m.contact_angles_every < 1:
        bad("measure.contact_angles_every", f"must be >= 1, got {m.contact_angles_every}")
    b = m.angle_bin_deg
    if not 0 < b <= 90:
        bad("measure.angle_bin_deg", f"must be in (0, 90], got {b}")
    nb = 360.0 / b
    if abs(nb - round(nb)) > 1e-9 * nb:
        bad("measure.angle_bin_deg", f"must divide 360 into whole bins, got {b}")
    if c.output.checkpoint_every_s < 0:
        bad("output.checkpoint_every_s", f"must be >= 0, got {c.output.checkpoint_every_s}")


def _count(log10: float) -> str:
    """A count given by its log10, readably: ``12,345,678`` or ``1.4e+308`` (never 300 digits)."""
    if log10 < 9:
        return f"{round(10 ** log10):,}"
    e = math.floor(log10)
    m = round(10 ** (log10 - e), 1)
    if m >= 10:
        m, e = 1.0, e + 1
    return f"{m:.2g}e+{e}"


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
