"""Shared field types for every validated file (tracks, vehicles, calibrations, recorder settings).

Numbers are strict (``"1"`` is not a number) and finite (NaN and inf are refused); a model
derived from :class:`Strict` refuses unknown keys, so a misspelt key is an error, not a default.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
NonNeg = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]


class Strict(BaseModel):
    """A file section: unknown keys are refused."""

    model_config = ConfigDict(extra="forbid")
