"""The settings of a recording, validated once (command line and journal headers alike).

Lengths in metres, speeds in m/s, times in seconds. The defaults here are the only ones: the
command's help texts read them from :class:`RecorderSettings`.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Any, Literal

from pydantic import ConfigDict, StrictBool, field_serializer, field_validator, model_validator

from av4ev_cli.geo import Origin
from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.schema import NonNeg, Positive, Strict


class MinFix(StrEnum):
    """The worst fix quality accepted."""

    RTK_FIXED = "rtk-fixed"
    RTK_FLOAT = "rtk-float"
    DGPS = "dgps"
    GPS = "gps"

    @property
    def quality(self) -> FixQuality:
        return FixQuality.parse(self.value)


class What(StrEnum):
    """What the kart follows while recording."""

    CENTERLINE = "centerline"
    LEFT = "left"
    RIGHT = "right"


class RecorderSettings(Strict):
    """Options of a recording. Exactly one of ``spacing_m`` and ``period_s`` is set."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    min_fix: MinFix = MinFix.RTK_FLOAT
    spacing_m: Positive | None = 0.5  # None when recording by period
    period_s: Positive | None = None
    what: What = What.CENTERLINE
    half_width_m: Positive = 1.8
    origin: Origin | None = None  # None: the first accepted fix
    projection: Literal["enu", "equirectangular"] = "enu"
    auto_close: StrictBool = False
    min_length_m: Positive = 50.0
    close_radius_m: Positive = 3.0
    max_speed_mps: Positive = 7.5  # kart top speed with a margin
    min_speed_mps: NonNeg = 0.3

    @field_validator("origin", mode="before")
    @classmethod
    def _origin(cls, v: Any) -> Any:
        """``[lat, lon, alt]`` (journal headers; ``alt`` null or left out: unknown) or ``{lat_deg, lon_deg,
        alt_m}`` -> Origin."""
        if v is None or isinstance(v, Origin):
            return v
        if isinstance(v, dict):
            v = [v.get("lat_deg"), v.get("lon_deg"), v.get("alt_m")]
        if not isinstance(v, (list, tuple)) or len(v) not in (2, 3):
            raise ValueError("must be [lat_deg, lon_deg, alt_m]")
        v = list(v) + [None] * (3 - len(v))
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                   for x in v if x is not None) or v[0] is None or v[1] is None:
            raise ValueError(f"must be finite numbers [lat_deg, lon_deg, alt_m], got {v}")
        # its own range check raises ValueError (InputError)
        return Origin(float(v[0]), float(v[1]), None if v[2] is None else float(v[2]))

    @field_serializer("origin")
    def _origin_out(self, v: Origin | None) -> list[float | None] | None:
        return None if v is None else [v.lat_deg, v.lon_deg, v.alt_m]

    @model_validator(mode="after")
    def _one_rule(self) -> RecorderSettings:
        if (self.spacing_m is None) == (self.period_s is None):
            raise ValueError("give exactly one of spacing_m and period_s")
        return self

    @property
    def min_quality(self) -> FixQuality:
        return self.min_fix.quality

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values (the journal header)."""
        return self.model_dump(mode="json")

    def updated(self, **changes: Any) -> RecorderSettings:
        """A copy with ``changes``, validated like the original; InputError whose ``where`` is the field."""
        from pydantic import ValidationError

        from av4ev_cli.config import format_validation_error
        from av4ev_cli.errors import InputError

        try:
            return type(self).model_validate({**self.model_dump(), **changes})
        except ValidationError as exc:
            loc = exc.errors(include_url=False)[0].get("loc") or ()
            msg = format_validation_error(exc)
            field = str(loc[0]) if loc else None
            if field and msg.startswith(f"{field}: "):
                msg = msg[len(field) + 2:]
            raise InputError(msg, field) from None

    @classmethod
    def from_dict(cls, d: Any, where: str) -> RecorderSettings:
        """Settings of a journal header; InputError naming the bad field (``spacing_m: must be > 0``)."""
        from av4ev_cli.config import validate  # the one formatter of validation errors
        from av4ev_cli.errors import InputError

        try:
            return validate(cls, d if isinstance(d, dict) else {}, where)
        except InputError as exc:
            raise InputError(f"journal header has invalid settings: {exc.detail}", where) from None


def default(name: str) -> Any:
    """The default of a setting, for help texts."""
    return RecorderSettings.model_fields[name].default
