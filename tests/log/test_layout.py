"""docs/foxglove-layout.json against the viewer's rules and the drive's logs: every panel configured is placed in
the layout tree (a panel only in ``configById`` never shows), and every topic a panel names is one a drive log
writes (a misspelt topic leaves the panel empty)."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import REPO

from av4ev_cli.errors import ExitStatus

LAYOUT = REPO / "docs" / "foxglove-layout.json"


def _placed(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict) and {"first", "second", "direction"} <= node.keys(), node
    return _placed(node["first"]) + _placed(node["second"])


def _topics(config: dict) -> set[str]:
    """The topics a panel's config names (3D ``topics``, Image ``cameraTopic`` or ``imageMode.imageTopic``, Map
    ``topicColors``, Plot paths)."""
    out = set(config.get("topics", {})) | set(config.get("topicColors", {}))
    if "imageMode" in config:
        out.add(config["imageMode"]["imageTopic"])
    if "cameraTopic" in config:
        out.add(config["cameraTopic"])
    out |= {p["value"].split(".")[0] for p in config.get("paths", [])}
    return out


def _log_topics(path: Path) -> set[str]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {c.topic for c in summary.channels.values()}


def test_every_panel_is_placed_once():
    layout = json.loads(LAYOUT.read_text())
    placed = _placed(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"]) and len(set(placed)) == len(placed)


def test_every_topic_a_panel_names_is_in_a_drive_log(cli, tmp_path):
    written: set[str] = set()
    for mode in ("pursuit", "reactive"):
        r = cli("drive", "--mode", mode, "--duration", "1", "--log", tmp_path / f"{mode}.mcap", "--json")
        assert r.code == ExitStatus.OK, r.err
        written |= _log_topics(tmp_path / f"{mode}.mcap")
    named = set().union(*(_topics(c) for c in json.loads(LAYOUT.read_text())["configById"].values()))
    assert named and named <= written, sorted(named - written)
