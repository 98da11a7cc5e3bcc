"""Shared field types for every validated file (tracks, vehicles, calibrations, recorder settings).

Numbers are strict (``"1"`` is not a number) and finite (NaN and inf are refused); a model
derived from :class:`Strict` refuses unknown keys, so a misspelt key is an error, not a default.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer

from av4ev_cli.geo import Origin

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
NonNeg = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]


class Strict(BaseModel):
    """A file section: unknown keys are refused."""

    model_config = ConfigDict(extra="forbid")


# A WGS84 origin as files write it, ``{lat: .., lon: .., alt: ..}``, validated into the one
# origin type :class:`av4ev_cli.geo.Origin` (which holds the one latitude/longitude range check).
OriginField = Annotated[Origin, BeforeValidator(Origin.from_mapping), PlainSerializer(Origin.as_mapping)]
