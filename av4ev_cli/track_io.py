"""The one track YAML writer: a whole track file, or only its ``raceline:`` block.

Numbers are rounded to 0.1 mm (:data:`av4ev_cli.track.REPEAT_TOL_M` keeps importers consistent
with that). :func:`replace_raceline` changes a file's ``raceline:`` block and nothing else, byte
for byte, so hand-written comments, key order and indentation outside it survive.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from av4ev_cli.config import compose_yaml, validate_text
from av4ev_cli.errors import InputError
from av4ev_cli.files import atomic_write_text, read_input_text
from av4ev_cli.track import Track
from av4ev_cli.track_schema import TrackFile

FILE_HEADER = "# AV4EV track file, see docs/files.md. Local metres: x east, y north.\n"
RACELINE_KEY = "raceline:  # x, y in metres, v in m/s"


def _num(v: float) -> str:
    r = round(float(v), 4)
    return repr(0.0 if r == 0 else r)


def raceline_lines(raceline_xyv: np.ndarray) -> list[str]:
    """The ``raceline:`` block as lines (no line ends): the key, then one flow mapping per point."""
    rl = np.asarray(raceline_xyv, dtype=float)
    if rl.ndim != 2 or rl.shape[1] != 3 or not np.isfinite(rl).all():
        raise InputError("race line must be finite M x 3 (x, y, v)", "raceline")
    return [RACELINE_KEY] + [f"  - {{x: {_num(x)}, y: {_num(y)}, v: {_num(v)}}}" for x, y, v in rl]


def track_to_yaml(track: Track) -> str:
    """YAML text of a track (coordinates rounded to 0.1 mm)."""
    q = json.dumps  # a JSON string is a valid double-quoted YAML scalar
    lines = [FILE_HEADER.rstrip("\n"), f"name: {q(track.name)}", f"closed: {'true' if track.closed else 'false'}"]
    lines.append(f"source: {q(track.source)}")
    if track.license:
        lines.append(f"license: {q(track.license)}")
    if track.origin is not None:
        o = track.origin
        alt = "" if o.alt_m is None else f", alt: {_num(o.alt_m)}"  # unknown: left out, never a made-up 0
        lines.append(f"origin: {{lat: {o.lat_deg!r}, lon: {o.lon_deg!r}{alt}}}")
    lines.append(f"projection: {track.projection}")
    lines.append("# Centre line in driving order; the first point is the start/finish line.")
    lines.append("# w_right / w_left: metres from the centre line to the right / left edge.")
    lines.append("centerline:")
    for (x, y), wr, wl in zip(track.xy_m, track.w_right_m, track.w_left_m, strict=True):
        lines.append(f"  - {{x: {_num(x)}, y: {_num(y)}, w_right: {_num(wr)}, w_left: {_num(wl)}}}")
    for key, poly in (("left", track.left_m), ("right", track.right_m)):
        if poly is not None:
            lines.append(f"{key}:  # measured {key} boundary, [x, y] metres")
            lines.extend(f"  - [{_num(x)}, {_num(y)}]" for x, y in poly)
    if track.sectors_m is not None:
        lines.append("sectors:  # sector lines, metres along the centre line from the start/finish line")
        lines.extend(f"  - {_num(s)}" for s in track.sectors_m)
    if track.raceline is not None:
        lines.extend(raceline_lines(track.raceline))
    return "\n".join(lines) + "\n"


def save_track(track: Track, path: Path) -> None:
    """Write a track YAML file atomically (check the output with files.check_output first)."""
    atomic_write_text(Path(path), track_to_yaml(track))


def _block_span(text: str, where: str) -> tuple[list[str], int, int]:
    """(lines with ends, first, end) of the top-level ``raceline:`` block; first == end == len if absent."""
    lines = text.splitlines(keepends=True)
    root = compose_yaml(text, where)
    if root is None or root.tag != "tag:yaml.org,2002:map":
        raise InputError("top level must be a mapping", where)
    if root.flow_style:
        raise InputError("the file is one {...} flow mapping; storing a race line needs a block mapping", where)
    keys = [k for k, _ in root.value]
    for i, k in enumerate(keys):
        if getattr(k, "value", None) == "raceline":
            first = k.start_mark.line
            end = keys[i + 1].start_mark.line if i + 1 < len(keys) else len(lines)
            # comments and blank lines at column 0 before the next key belong to that key
            while end > first + 1 and (not lines[end - 1].strip() or lines[end - 1].startswith("#")):
                end -= 1
            return lines, first, end
    return lines, len(lines), len(lines)


def replace_raceline(text: str, raceline_xyv: np.ndarray, where: str) -> str:
    """``text`` of a track file with its ``raceline:`` block replaced (or appended), all else byte for byte.

    The result is validated as a track file before it is returned (InputError if not).
    """
    lines, first, end = _block_span(text, where)
    nl = "\r\n" if lines and lines[0].endswith("\r\n") else "\n"
    block = [ln + nl for ln in raceline_lines(raceline_xyv)]
    head = lines[:first]
    if head and not head[-1].endswith(("\n", "\r")):
        head[-1] += nl
    out = "".join(head + block + lines[end:])
    validate_text(TrackFile, out, where)
    return out


def check_updatable(path: Path) -> None:
    """InputError now, before any work, if a race line could not be stored in ``path`` later."""
    _block_span(read_input_text(path, "a YAML file"), str(path))


def updated_track_text(path: Path, raceline_xyv: np.ndarray) -> str:
    """The text ``path`` would have with this race line stored in it (nothing else changed)."""
    return replace_raceline(read_input_text(path, "a YAML file"), raceline_xyv, str(path))


def write_raceline(path: Path, raceline_xyv: np.ndarray) -> None:
    """Store a race line (M x 3: x_m, y_m, v_mps) in an existing track file, keeping all else byte for byte."""
    atomic_write_text(Path(path), updated_track_text(Path(path), raceline_xyv))
