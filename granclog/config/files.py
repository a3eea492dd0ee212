"""Config text: the shipped configs, TOML parsing, ``--set`` overrides (the TOML writer, ``dump_toml``, is in :mod:`granclog.config.core`)."""

from __future__ import annotations

import os
import sys
from importlib import resources
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from granclog.errors import ConfigError

from .core import Config, build, set_dotted, unknown_key_message
from .schema import KEYS

DEFAULT_CONFIG_NAME = "default.toml"
#: package folder of the shipped configs (the built-in scene and the paper's configs)
CONFIGS_PACKAGE_DIR = "configs"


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
    if key not in KEYS:
        raise ConfigError(key, unknown_key_message(key))
    if raw == "":
        raise ConfigError(key, "empty value in --set")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def parse_config(text: str, overrides: list[str] | tuple[str, ...] = (), origin: str = "config") -> Config:
    """Parse and validate TOML text and ``--set`` overrides, with the engine's checks.

    Validation is that of :func:`build`: the schema's types and ranges, then
    :meth:`EngineParams.validate` for every hole size and
    :meth:`MeasureSpec.validate`, each failure reported under the config key
    that feeds the parameter.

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
        Naming the offending key: text that is not TOML (keyed by ``origin``),
        an unknown key, a wrong type or range, or a scene the engine refuses.
    """
    data = parse_toml_text(text, origin)
    for item in overrides:
        key, value = parse_set(item)
        set_dotted(data, key, value)
    return build(data, text)


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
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
    return parse_config(text, overrides, origin)

