"""A campaign spec (YAML, docs/campaign.md): the matrix of simulated ``drive`` runs.

    mode: pursuit                # or reactive
    tracks: [purdue-gp]          # names or files
    seeds: 0..99                 # a range (both ends in), or a list
    faults: [none, gnss-dropout@20:2, camera-freeze@30:0.5]   # scenarios; "+" joins faults of one scenario
    laps: 3
    config: configs/drive.yaml   # the base drive config; optional
    vary: {pursuit.kp: [1.5, 2.0, 2.5]}   # a grid over drive config keys; optional

Read through :func:`av4ev_cli.config.load_model`: unknown keys are refused in one line. A campaign only runs the
simulator: a spec naming a backend or a device is refused.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from av4ev_cli.config import load_model
from av4ev_cli.schema import Strict

NO_FAULT = "none"
FAIL_ON = ("off-track", "stop", "geofence")  # what --fail-on may gate on
MAX_SEEDS = 1_000_000
# keys of drive's kart side: a campaign refuses them by name (the simulator only, never a device)
DEVICE_KEYS = ("backend", "mcs_port", "gnss_port", "gnss_baud", "gpsd", "imu_port", "camera", "rtcm_port", "ntrip",
               "arm", "input", "device", "port")
_RANGE = re.compile(r"^\s*(\d+)\s*\.\.\s*(\d+)\s*$")
Seconds = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=86400.0)]
Value = int | float | str | bool


def _seeds(value: Any) -> Any:
    """``A..B`` (both ends in) or a list of seeds -> the list."""
    if isinstance(value, str):
        m = _RANGE.match(value)
        if m is None:
            raise ValueError(f"expected a range A..B (e.g. 0..99) or a list of seeds, got {value!r}")
        first, last = int(m.group(1)), int(m.group(2))
        if last < first or last - first >= MAX_SEEDS:
            raise ValueError(f"expected A..B with A <= B and at most {MAX_SEEDS} seeds, got {value!r}")
        return list(range(first, last + 1))
    return value


def scenario_faults(scenario: str) -> tuple[str, ...]:
    """A scenario's ``--sim-fault`` specs: ``none`` -> (), ``a+b`` -> (a, b)."""
    return () if scenario == NO_FAULT else tuple(s.strip() for s in scenario.split("+"))


class CampaignSpec(Strict):
    """The whole spec; paths as written (relative ones from the folder the campaign runs in, as drive reads them)."""

    mode: Literal["pursuit", "reactive"]
    tracks: Annotated[list[str], Field(min_length=1)]
    seeds: Annotated[list[Annotated[int, Field(strict=True, ge=0)]], Field(min_length=1)]
    faults: Annotated[list[str], Field(min_length=1)] = [NO_FAULT]
    laps: Annotated[int, Field(strict=True, gt=0, le=1000)] = 3
    duration_s: Seconds | None = None  # stop each run after this many simulated seconds instead of laps
    timeout_s: Seconds | None = None  # a run taking longer (wall clock) is a failed row
    vehicle: str = "av4ev-gokart"
    config: Path | None = None
    vary: dict[str, Annotated[list[Value], Field(min_length=1)]] = {}

    @model_validator(mode="before")
    @classmethod
    def _simulator_only(cls, data: Any) -> Any:
        for key in data if isinstance(data, dict) else ():
            if key in DEVICE_KEYS:
                raise ValueError(f"a campaign only runs the simulator: no backend or device ({key!r})")
        return data

    _parse_seeds = field_validator("seeds", mode="before")(_seeds)

    @field_validator("seeds")
    @classmethod
    def _distinct(cls, seeds: list[int]) -> list[int]:
        if len(set(seeds)) != len(seeds):
            raise ValueError("a seed is listed twice")
        return seeds

    @field_validator("tracks")
    @classmethod
    def _no_device_track(cls, tracks: list[str]) -> list[str]:
        for t in tracks:
            if t.startswith("/dev/"):
                raise ValueError(f"a campaign only runs the simulator: a track is a name or a file, got {t!r}")
        if len(set(tracks)) != len(tracks):
            raise ValueError("a track is listed twice")
        return tracks

    @field_validator("faults")
    @classmethod
    def _faults(cls, faults: list[str]) -> list[str]:
        from av4ev_cli.sim.faults import parse_fault

        for scenario in faults:
            for spec in scenario_faults(scenario):
                try:
                    parse_fault(spec)
                except ValueError as exc:
                    raise ValueError(f"{getattr(exc, 'detail', exc)} (or none)") from None
        if len(set(faults)) != len(faults):
            raise ValueError("a scenario is listed twice")
        return faults

    def grid(self) -> list[dict[str, Value]]:
        """Every combination of the ``vary`` values ([{}] without a grid), in the spec's order."""
        keys = list(self.vary)
        return [dict(zip(keys, values, strict=True)) for values in itertools.product(*self.vary.values())]


def load_spec(path: Path) -> CampaignSpec:
    """The spec at ``path``, validated (InputError, one line, on a bad one)."""
    return load_model(CampaignSpec, Path(path))
