"""Run configuration: the parameter schema, the validated ``Config`` and config files.

- :mod:`~granclog.config.schema`: every key with its type, default, check and doc;
- :mod:`~granclog.config.core`: the frozen :class:`Config`, its validation and its TOML text;
- :mod:`~granclog.config.files`: shipped configs, TOML reading, ``--set``.
"""
from .core import Config, dump_toml
from .files import (
    DEFAULT_CONFIG_NAME,
    default_config_text,
    load_config,
    parse_config,
    parse_set,
    parse_toml_text,
    shipped_config_text,
    shipped_configs,
    tomllib,
)
from .schema import PARAM_KEYS, RESUME_EXEMPT, SCHEMA, describe_keys

__all__ = [
    "Config", "DEFAULT_CONFIG_NAME", "PARAM_KEYS", "RESUME_EXEMPT", "SCHEMA", "default_config_text",
    "describe_keys", "dump_toml", "load_config", "parse_config", "parse_set", "parse_toml_text",
    "shipped_config_text", "shipped_configs", "tomllib",
]
