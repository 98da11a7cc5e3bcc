"""Schema of a track YAML file (docs/files.md), validated by :func:`av4ev_cli.config.load_model`.

Frame: local ENU metres, x east, y north; ``w_right``/``w_left`` in metres, ``v`` in m/s.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from av4ev_cli.schema import Finite, NonNeg, OriginField, Positive, Strict


class CenterPoint(Strict):
    x: Finite
    y: Finite
    w_right: Positive
    w_left: Positive


class RacePoint(Strict):
    x: Finite
    y: Finite
    v: NonNeg


class TrackFile(Strict):
    """Schema of a track YAML file."""

    name: Annotated[str, Field(min_length=1, strict=True)]
    closed: Annotated[bool, Field(strict=True)]
    source: Annotated[str, Field(strict=True)] = ""
    license: Annotated[str, Field(strict=True)] | None = None
    origin: OriginField | None = None
    projection: Literal["enu", "equirectangular"] = "enu"
    centerline: list[CenterPoint]
    left: list[tuple[Finite, Finite]] | None = None
    right: list[tuple[Finite, Finite]] | None = None
    raceline: list[RacePoint] | None = None
    sectors: list[Positive] | None = None  # sector lines, m along the centre line (checked on the track)
