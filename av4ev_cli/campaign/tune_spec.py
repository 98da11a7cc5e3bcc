"""A tune spec (YAML, docs/tune.md): a campaign spec without ``vary``, plus the ranges to search and the trials.

    mode: pursuit
    tracks: [purdue-gp]
    seeds: 0..4
    faults: [none, camera-freeze@30:0.5]
    laps: 2
    config: configs/drive.yaml          # the base; optional
    params:                             # drive config keys (dotted) and their ranges
      pursuit.kp: [1.0, 3.0]            # float ends: a float; int ends ([1, 5]): an integer
      pursuit.lmin_m: [0.5, 4.0, log]   # a third word "log": sampled on a log scale (ends > 0)
    trials: 40

Read through :func:`av4ev_cli.config.load_model` (unknown keys refused, one line). ``vary`` is refused: a tune
searches ``params``; a fixed value goes in the base config. Whether the ends are values the drive config takes
is checked against the base config (:func:`check_params`), where the config is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, field_validator, model_validator

from av4ev_cli.campaign.spec import CampaignSpec
from av4ev_cli.config import load_model

MAX_TRIALS = 100_000
LOG = "log"


@dataclass(frozen=True)
class ParamRange:
    """One searched key: ``low`` .. ``high`` (both in), integers if both ends are, on a log scale if ``log``."""

    low: float | int
    high: float | int
    is_int: bool
    log: bool

    def suggest(self, trial: Any, key: str) -> float | int:
        """The trial's value of ``key`` (an ``optuna.Trial``)."""
        if self.is_int:
            return int(trial.suggest_int(key, int(self.low), int(self.high), log=self.log))
        return float(trial.suggest_float(key, float(self.low), float(self.high), log=self.log))


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def parse_range(value: Any) -> ParamRange:
    """``[lo, hi]`` or ``[lo, hi, log]`` -> the range (ValueError naming what was expected)."""
    expected = "a range [low, high] or [low, high, log] of numbers"
    if not isinstance(value, list) or len(value) not in (2, 3):
        raise ValueError(f"expected {expected}, got {value!r}")
    low, high, *scale = value
    if not (_number(low) and _number(high)):
        raise ValueError(f"expected {expected}, got {value!r}")
    if scale and scale[0] != LOG:
        raise ValueError(f"the third word of a range is {LOG!r} (a log scale), got {scale[0]!r}")
    if low >= high:
        raise ValueError(f"expected low < high, got {value!r}")
    if scale and low <= 0:
        raise ValueError(f"a log range needs low > 0, got {value!r}")
    return ParamRange(low, high, isinstance(low, int) and isinstance(high, int), bool(scale))


def _config_leaf(key: str) -> str | None:
    """Why ``key`` is not a numeric key of the drive config (None if it is)."""
    from pydantic import BaseModel

    from av4ev_cli.drive.drive_config import DriveConfig

    model: Any = DriveConfig
    parts = key.split(".")
    for i, part in enumerate(parts):
        fields = model.model_fields if isinstance(model, type) and issubclass(model, BaseModel) else {}
        if part not in fields:
            where = ".".join(parts[:i]) or "the drive config"
            return f"{key!r} is not a drive config key ({where} has {', '.join(sorted(fields)) or 'no keys'})"
        model = fields[part].annotation
    if isinstance(model, type) and issubclass(model, BaseModel):
        return f"{key!r} is a section of the drive config, expected one of its keys ({key}.NAME)"
    return None


class TuneSpec(CampaignSpec):
    """The campaign keys (no ``vary``), ``params`` (key -> range) and ``trials`` (how many the study ends with)."""

    params: Annotated[dict[str, list[Any]], Field(min_length=1)]
    trials: Annotated[int, Field(strict=True, gt=0, le=MAX_TRIALS)]

    @model_validator(mode="before")
    @classmethod
    def _no_vary(cls, data: Any) -> Any:
        if isinstance(data, dict) and "vary" in data:
            raise ValueError("a tune spec has no vary: give the key a range in params, or fix its value in the "
                             "base config")
        return data

    @field_validator("params")
    @classmethod
    def _ranges(cls, params: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, value in params.items():
            why = _config_leaf(key)
            if why is not None:
                raise ValueError(why)
            try:
                parse_range(value)
            except ValueError as exc:
                raise ValueError(f"{key}: {exc}") from None
        return params

    def ranges(self) -> dict[str, ParamRange]:
        """The searched keys and their ranges, in the spec's order."""
        return {key: parse_range(value) for key, value in self.params.items()}


def load_tune_spec(path: Path) -> TuneSpec:
    """The spec at ``path``, validated (InputError, one line, on a bad one)."""
    return load_model(TuneSpec, Path(path))


def check_params(spec: TuneSpec, base: Any, where: str) -> None:
    """Both ends of every range are values the base drive config takes (InputError naming the key)."""
    from av4ev_cli.errors import InputError

    for key, r in spec.ranges().items():
        for end in (r.low, r.high):
            try:
                base.with_overrides({key: end}, f"{where}: params")
            except InputError:
                if r.is_int or not all(float(e).is_integer() for e in (r.low, r.high)):
                    raise
                base.with_overrides({key: int(end)}, f"{where}: params")  # it takes whole numbers only
                raise InputError(f"{key}: takes whole numbers: write the range's ends without a point "
                                 f"([{int(r.low)}, {int(r.high)}])", f"{where}: params") from None
