"""Load and validate a YAML config file into :class:`~companiond.config.schema.Config`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from companiond.config.schema import Config
from companiond.errors import UsageError


class ConfigError(UsageError):
    """A config that cannot be used; ``errors`` holds one line per problem, each naming the key.

    Reported by ``cli.main`` as one line per problem, ``<file>: <key>: <problem>`` (exit 2).
    """

    names_its_subject = True

    def __init__(self, source: str, errors: Sequence[str]) -> None:
        self.source = source
        self.errors = list(errors)
        super().__init__(lines=[f"{source}: {e}" for e in self.errors])


def _field_range(model: type[BaseModel], loc: tuple[int | str, ...]) -> str | None:
    """The allowed range of the field at ``loc`` (e.g. "[0.3, 50.0]"), from its constraints."""
    current: Any = model
    info = None
    for part in loc:
        if isinstance(part, int):
            continue
        fields = getattr(current, "model_fields", None)
        if fields is None or part not in fields:
            return None
        info = fields[part]
        ann = info.annotation
        args = getattr(ann, "__args__", ()) or ()
        nested = [a for a in (ann, *args) if isinstance(a, type) and issubclass(a, BaseModel)]
        current = nested[0] if nested else None
    if info is None:
        return None
    lo = hi = None
    lo_open = hi_open = False
    for m in info.metadata:
        if getattr(m, "ge", None) is not None:
            lo = m.ge
        if getattr(m, "gt", None) is not None:
            lo, lo_open = m.gt, True
        if getattr(m, "le", None) is not None:
            hi = m.le
        if getattr(m, "lt", None) is not None:
            hi, hi_open = m.lt, True
    if lo is None and hi is None:
        return None
    left = ("(" if lo_open else "[") + ("-inf" if lo is None else f"{lo:g}")
    right = ("inf" if hi is None else f"{hi:g}") + (")" if hi_open else "]")
    return f"{left}, {right}"


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def format_validation_error(exc: ValidationError, model: type[BaseModel] = Config) -> list[str]:
    """One line per problem: ``<key path>: <problem>; allowed range [..] (got <value>)``."""
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        path = ".".join(str(p) for p in loc) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "required key is missing"
        rng = _field_range(model, loc)
        extra = f"; allowed range {rng}" if rng and err["type"] not in ("missing",) else ""
        got = "" if err["type"] == "missing" else f" (got {_short(err.get('input'))})"
        lines.append(f"{path}: {msg}{extra}{got}")
    return lines


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Config:
    """Validate a parsed mapping; raises :class:`ConfigError` listing every problem."""
    if not isinstance(data, Mapping):
        raise ConfigError(source, [f"top level must be a mapping, got {type(data).__name__}"])
    try:
        return Config.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(source, format_validation_error(exc)) from None


def load_config(path: str | Path) -> Config:
    """Read, parse and validate a YAML config file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), [f"cannot read: {exc.strerror or exc}"]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(str(p), [f"not valid YAML: {exc}"]) from None
    if data is None:
        raise ConfigError(str(p), ["file is empty"])
    return config_from_dict(data, source=str(p))
