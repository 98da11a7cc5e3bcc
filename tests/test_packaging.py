"""A non-editable install carries tracks/ and calibrations/ and finds them from any folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from av4ev_cli.errors import ExitStatus

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    try:
        import hatchling  # noqa: F401
    except ImportError:
        pytest.skip("hatchling (the build backend) is not installed")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out),
                    str(REPO)], check=True, capture_output=True)
    (whl,) = out.glob("av4ev_cli-*.whl")
    return whl


def test_wheel_contains_shipped_files(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "av4ev_cli/_shipped/tracks/purdue-gp.yaml" in names
    assert "av4ev_cli/_shipped/calibrations/av4ev-gokart.yaml" in names


def test_installed_wheel_runs_from_another_folder(wheel, tmp_path):
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = dict(os.environ, PYTHONPATH=str(site), AV4EV_CONFIG_DIR=str(tmp_path / "cfg"))
    r = subprocess.run([sys.executable, "-m", "av4ev_cli", "track", "show", "purdue-gp", "--json"], cwd=elsewhere,
                       env=env, capture_output=True, text=True)
    assert r.returncode == ExitStatus.OK, r.stderr
    j = json.loads(r.stdout)
    assert j["closed"] is True and abs(j["length_m"] - 434) / 434 < 0.05
    assert str(site) in j["path"]  # found in the installed package, not the source tree
    for args in (["--help"], ["optimize-raceline", "--help"], ["record-waypoints", "--help"]):  # lazy commands load
        r = subprocess.run([sys.executable, "-m", "av4ev_cli", *args], cwd=elsewhere, env=env, capture_output=True,
                           text=True)
        assert r.returncode == ExitStatus.OK and "Usage: av4ev" in r.stdout, (args, r.stderr)
