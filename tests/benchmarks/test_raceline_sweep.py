"""All 25 TUM racetrack-database tracks with the race car (slow: ~40 s). Not collected by default;
run with: pytest tests/benchmarks/test_raceline_sweep.py"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(TESTS), str(TESTS / "raceline")]
from conftest import SHARED  # noqa: E402  (../shared/data beside the repository, as every test finds it)
from test_tracks import check_tum_track  # noqa: E402

TRACKS = sorted(p.stem for p in (SHARED / "tum-racetrack-database" / "tracks").glob("*.csv"))


@pytest.mark.parametrize("name", TRACKS or ["Monza"])
def test_every_tum_track(shared_data, name):
    check_tum_track(shared_data, name)
