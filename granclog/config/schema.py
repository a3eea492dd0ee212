"""The one parameter schema: every config key with its type, default, check and doc.

From :data:`SCHEMA` come the section dataclasses (:data:`SECTIONS`), the key
and type checks of :mod:`granclog.config.core`, the TOML writer's key order and
``granclog config --keys``. Physical limits are not written here: a key that
feeds the engine names its parameter (``Key.param``), and the engine's own
checks (:mod:`granclog.engine.params`) judge it; :data:`PARAM_KEYS` maps the
parameter back to the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, make_dataclass
from typing import Any

from granclog.engine.params import EDGES, SCHEDULES, WALLS, EngineParams, MeasureSpec
from granclog.errors import ConfigError

_TYPES = {"int": int, "float": float, "bool": bool, "str": str, "R": "float | tuple[float, ...]",
          "points": "tuple[tuple[float, float], ...]"}


@dataclass(frozen=True)
class Key:
    """One config key.

    Attributes
    ----------
    dotted : str
        ``"section.name"`` (``"seed"`` for the one top-level key).
    kind : {"int", "float", "bool", "str", "R", "points"}
        The TOML type; ``"R"`` is a float or a non-empty list of floats (a sweep);
        ``"points"`` an array of tables ``{x = ..., y = ...}`` (``[[scene.fixed]]``).
    default : object
        The value of the built-in default scene.
    doc : str
        One line for ``granclog config --keys``.
    minimum : int or float, optional
        The smallest value allowed (keys that do not feed the engine).
    choices : tuple of str
        The allowed strings, for the key list (empty: any). The engine checks
        them (every such key feeds it); the error is reported under the key.
    param : str, optional
        The :class:`~granclog.engine.EngineParams` or
        :class:`~granclog.engine.MeasureSpec` field the key feeds.
    """

    dotted: str
    kind: str
    default: Any
    doc: str
    minimum: float | None = None
    choices: tuple = ()
    param: str | None = None

    @property
    def section(self) -> str | None:
        return self.dotted.split(".")[0] if "." in self.dotted else None

    @property
    def toml_default(self) -> Any:
        """The default as a TOML value, as :meth:`Config.flat` gives it (a list of
        ``{x, y}`` tables for ``"points"``)."""
        if self.kind == "points":
            return [{"x": x, "y": y} for x, y in self.default]
        return self.default

    @property
    def name(self) -> str:
        """The field of the section's dataclass: the dotted name after the section,
        dots as underscores (``scene.obstacle.height``: ``obstacle_height``)."""
        return "_".join(self.dotted.split(".")[1:]) if "." in self.dotted else self.dotted


#: the defaults of the keys that feed the engine are the engine's own
_ENGINE_DEFAULTS = {f.name: f.default for cls in (EngineParams, MeasureSpec) for f in fields(cls)}


def _engine_key(dotted: str, kind: str, param: str, doc: str, **kw) -> Key:
    return Key(dotted, kind, _ENGINE_DEFAULTS[param], doc, param=param, **kw)


SCHEMA: tuple[Key, ...] = (
    Key("seed", "int", 1, "root of every random number, in [0, 2^63)", minimum=0),
    _engine_key("bin.Lx", "float", "Lx", "width of the bin, periodic in x"),
    _engine_key("bin.Ly", "float", "Ly", "height of the bin; it only has to hold the pile"),
    _engine_key("grains.N", "int", "N", "number of grains"),
    _engine_key("grains.radius", "float", "radius", "grain radius r"),
    _engine_key("hole.R", "R", "R", "half-width of the hole, centred at Lx/2; a list of values makes a sweep"),
    _engine_key("hole.edge", "str", "edge", "model of the hole's edges", choices=EDGES),
    _engine_key("scene.walls", "str", "walls",
                "the bin's side: the paper's periodic bin, a rough wall (a zigzag column of touching "
                "fixed grains on the seam, x = 0), or smooth walls (frictionless lines at x = 0 and "
                "x = Lx)", choices=WALLS),
    _engine_key("scene.fixed", "points", "fixed",
                "fixed grains listed one by one: [[scene.fixed]] tables of x = ..., y = ..."),
    _engine_key("scene.obstacle.height", "float", "obstacle_height",
                "height of the obstacle's lowest point above the floor"),
    _engine_key("scene.obstacle.diameter", "float", "obstacle_diameter",
                "outer diameter of a ring of touching fixed grains centred above the hole (0: no obstacle)"),
    _engine_key("scene.hopper.angle_deg", "float", "hopper_angle_deg",
                "angle to the horizontal of two rows of touching fixed grains rising from the hole's edges "
                "(0: no hopper)"),
    _engine_key("dynamics.delta", "float", "delta", "length of one move"),
    _engine_key("dynamics.epsilon", "float", "epsilon", "contact tolerance"),
    _engine_key("dynamics.eta", "float", "eta",
                "shortest move made; 0: derived from epsilon, max(1e-3 epsilon, 1e-12); else in [1e-12, epsilon]"),
    _engine_key("dynamics.schedule", "str", "schedule",
                "scheduler: woken grains only, or the full random sweep (the reference)", choices=SCHEDULES),
    _engine_key("dynamics.max_steps", "int", "max_steps", "time steps after which an avalanche is cut"),
    Key("dynamics.check", "bool", False,
        "verify the invariants after every avalanche; stop at the first violation"),
    Key("dynamics.check_every", "int", 0,
        "with check: also check every pair of grains by brute force every K avalanches (0: never)",
        minimum=0),
    Key("protocol.burnin_avalanches", "int", 200, "burn-in avalanches (the opening flow is one of them)",
        minimum=0),
    Key("protocol.burnin_outflow", "int", 0, "grains that must flow out during the burn-in", minimum=0),
    Key("protocol.avalanches", "int", 3000, "measured avalanches", minimum=0),
    _engine_key("measure.contact_angles", "bool", "contact_angles", "sample the steady-state contact angles"),
    _engine_key("measure.displacements", "bool", "displacements",
                "accumulate the per-avalanche displacement histograms"),
    Key("measure.snapshot_every", "int", 1000, "avalanches between stored configurations (0: none)",
        minimum=0),
    _engine_key("measure.angle_bin_deg", "float", "angle_bin_deg",
                "contact-angle bin width in degrees, dividing 360"),
    _engine_key("measure.arches", "bool", "arches", "record the size and span of the arch before each avalanche"),
    _engine_key("measure.contact_angles_every", "int", "contact_angles_every",
                "measured avalanches between two contact-angle samples"),
    Key("output.checkpoint_every_s", "float", 60.0, "seconds between checkpoints", minimum=0),
    Key("output.keep_burnin", "bool", True, "store the burn-in records under /observables/burnin"),
    Key("output.author", "str", "",
        "author recorded in a new run file (empty: $GRANCLOG_AUTHOR, else the login name)"),
)

KEYS: dict[str, Key] = {k.dotted: k for k in SCHEMA}
#: the config key of each engine parameter (and of the seed)
PARAM_KEYS: dict[str, str] = {"seed": "seed", **{k.param: k.dotted for k in SCHEMA if k.param}}

#: keys that may differ between a file and the config that resumes it: the
#: checkpoint interval, the avalanche target (raising it extends a finished
#: run; it may not fall below the avalanches already measured), and the
#: invariant checks (they change no trajectory), and the author (written when the file is made)
RESUME_EXEMPT = frozenset({"output.checkpoint_every_s", "protocol.avalanches", "dynamics.check",
                           "dynamics.check_every", "output.author"})


def _section_class(section: str):
    keys = [k for k in SCHEMA if k.section == section]
    name = section.capitalize() + "Config"
    return make_dataclass(name, [(k.name, _TYPES[k.kind], field(default=k.default)) for k in keys],
                          frozen=True, namespace={"__doc__": f"The [{section}] table of a config."})


#: one frozen dataclass per TOML section, one field per key, in schema order
SECTIONS: dict[str, type] = {s: _section_class(s) for s in dict.fromkeys(k.section for k in SCHEMA if k.section)}


def describe_keys() -> str:
    """Every key with its type, default and doc, one per line (``granclog config --keys``)."""
    w = max(len(k.dotted) for k in SCHEMA)
    lines = []
    for k in SCHEMA:
        kind = "|".join(map(repr, k.choices)) if k.choices else {"R": "float or list", "points": "array of {x, y}"}.get(k.kind, k.kind)
        default = str(k.default).lower() if k.kind == "bool" else repr(k.default)
        lines.append(f"{k.dotted:<{w}}  {kind:<16} {default:<20} {k.doc}")
    return "\n".join(lines)


# ------------------------------------------------------------------ values


def type_name(v: Any) -> str:
    """The TOML name of a value's type, for error messages."""
    for t, name in ((bool, "boolean"), (int, "integer"), (float, "float"), (str, "string"),
                    (list, "array"), (dict, "table")):
        if isinstance(v, t):
            return name
    return type(v).__name__


def _check_float(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(key, f"expected a number, got {type_name(v)} {v!r}")
    try:
        f = float(v)
    except OverflowError:
        raise ConfigError(key, f"number too large: {v!r}") from None
    if not math.isfinite(f):
        raise ConfigError(key, f"must be finite, got {v!r}")
    return f


def coerce(key: Key, v: Any) -> Any:
    """A TOML value checked against its key's type, choices and minimum.

    Raises
    ------
    ConfigError
        Naming the key.
    """
    d = key.dotted
    if key.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(d, f"expected an integer, got {type_name(v)} {v!r}")
        if not -(2**63) <= v < 2**63:
            raise ConfigError(d, f"out of the 64-bit integer range: {v}")
    elif key.kind == "float":
        v = _check_float(d, v)
    elif key.kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(d, f"expected true or false, got {type_name(v)} {v!r}")
    elif key.kind == "str":
        if not isinstance(v, str):
            raise ConfigError(d, f"expected a string, got {type_name(v)} {v!r}")
    elif key.kind == "points":
        if not isinstance(v, (list, tuple)):
            raise ConfigError(d, f"expected an array of tables {{x = ..., y = ...}}, got {type_name(v)} {v!r}")
        pts = []
        for i, t in enumerate(v):
            if not isinstance(t, dict) or set(t) != {"x", "y"}:
                raise ConfigError(d, f"entry {i}: expected a table {{x = ..., y = ...}}, got {t!r}")
            pts.append((_check_float(d, t["x"]), _check_float(d, t["y"])))
        v = tuple(pts)
    elif isinstance(v, list):  # "R": a sweep over values
        if not v:
            raise ConfigError(d, "an empty list of values")
        v = tuple(_check_float(d, x) for x in v)
        if len(set(v)) != len(v):
            raise ConfigError(d, f"repeated values in {list(v)}")
    else:
        v = _check_float(d, v)
    if key.minimum is not None and v < key.minimum:
        raise ConfigError(d, f"must be >= {key.minimum:g}, got {v}")
    return v
