"""Base model for every config section: frozen, strict types, unknown keys rejected."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """A frozen config section. Strict: ``"2"`` is not a number; unknown keys are errors."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)
