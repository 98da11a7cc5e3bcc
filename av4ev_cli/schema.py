"""Shared field types for every validated file (tracks, vehicles, calibrations, recorder settings).

Numbers are strict (``"1"`` is not a number), finite (NaN and inf are refused) and at most
``MAX_MAGNITUDE`` in size (1e308 is no width, speed or gain); a model
derived from :class:`Strict` refuses unknown keys, so a misspelt key is an error, not a default.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer

from av4ev_cli.geo import Origin

MAX_MAGNITUDE = 1e9  # no number in an av4ev file is larger (metres of a local frame, gains, masses, pixels)

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=MAX_MAGNITUDE)]
NonNeg = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=MAX_MAGNITUDE)]


class Strict(BaseModel):
    """A file section: unknown keys are refused."""

    model_config = ConfigDict(extra="forbid")


# A WGS84 origin as files write it, ``{lat: .., lon: .., alt: ..}``, validated into the one
# origin type :class:`av4ev_cli.geo.Origin` (which holds the one latitude/longitude range check).
OriginField = Annotated[Origin, BeforeValidator(Origin.from_mapping), PlainSerializer(Origin.as_mapping)]
