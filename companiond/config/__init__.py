"""The one typed, frozen configuration object, and its YAML loader.

Each section lives in its own module; :class:`Config` composes them. Load with
:func:`load_config` (file and schema) or :func:`load_flight_config` (also the files the config
refers to: what ``check-config`` and ``run`` use); every error names the file, the key path and
the allowed range.
"""

from companiond.config.load import ConfigError, config_from_dict, load_config, load_flight_config
from companiond.config.overrides import with_overrides
from companiond.config.schema import Config

__all__ = [
    "Config",
    "ConfigError",
    "config_from_dict",
    "load_config",
    "load_flight_config",
    "with_overrides",
]
