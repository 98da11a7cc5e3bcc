"""All 25 TUM racetrack-database tracks with the race car (slow: ~40 s). Not collected by default;
run with: pytest tests/benchmarks/test_raceline_sweep.py"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "raceline"))
from test_tracks import check_tum_track  # noqa: E402

TRACKS = sorted(p.stem for p in Path("/work/shared/data/tum-racetrack-database/tracks").glob("*.csv"))


@pytest.mark.parametrize("name", TRACKS or ["Monza"])
def test_every_tum_track(shared_data, name):
    check_tum_track(shared_data, name)
