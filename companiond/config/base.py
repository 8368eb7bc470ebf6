"""Base model for every config section: frozen, strict types, unknown keys rejected."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """A frozen config section. Strict: ``"2"`` is not a number; unknown keys are errors.

    NaN and infinity are refused everywhere (``.nan``/``.inf`` in YAML): a NaN bound compares
    false with everything and would silently switch a check off.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)
