"""The one way to derive a config from another: dotted-key overrides, validated again.

``with_overrides(cfg, {"control.law": "paper", "service.log.directory": "/tmp/x"})`` returns a new
frozen object of the same type; a value that is a mapping replaces the whole section it names.
A bad override raises :class:`~companiond.config.load.ConfigError` naming the key, exactly as a
bad config file does.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from companiond.config.load import ConfigError, config_from_dict, format_validation_error
from companiond.config.schema import Config

M = TypeVar("M", bound=BaseModel)


def set_dotted(d: dict[str, Any], key: str, value: Any) -> None:
    """``d["a"]["b"]["c"] = value`` for ``key`` "a.b.c", creating the mappings on the way."""
    parts = key.split(".")
    sub = d
    for part in parts[:-1]:
        nxt = sub.get(part)
        if not isinstance(nxt, dict):
            nxt = {} if nxt is None else dict(nxt)
            sub[part] = nxt
        sub = nxt
    sub[parts[-1]] = value


def with_overrides(cfg: M, overrides: Mapping[str, Any], source: str = "overrides") -> M:
    """``cfg`` with every dotted key of ``overrides`` set (see the module docstring)."""
    d = cfg.model_dump(mode="python")
    for key, value in overrides.items():
        set_dotted(d, key, value)
    if isinstance(cfg, Config):
        return config_from_dict(d, source=source)  # type: ignore[return-value]
    try:
        return type(cfg).model_validate(d)
    except ValidationError as exc:
        raise ConfigError(source, format_validation_error(exc, type(cfg))) from None
