"""Reading race line CSV files: every form the tools write or take, in one reader.

* the TUM trajectory that ``optimize-raceline -o`` writes (``# s_m; x_m; y_m; psi_rad; kappa_radpm;
  vx_mps; ax_mps2``), with or without its header;
* a TUM racetrack-database line (``# x_m,y_m[,...]``): columns found by their header names;
* the original stack's ``x,y,v`` rows (no header), or ``x,y``; a first line of names without ``#``
  (``x,y,v`` from a spreadsheet) is a header too.

Columns named in a ``#`` header (``x_m``, ``y_m``, and ``vx_mps`` or ``v_mps`` for the speed)
win; without one, seven ``;``-separated columns are a TUM trajectory and anything else is
``x, y[, v]``. Every value must be a finite number; an error names the file and line. Frame:
the track's local ENU metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.files import read_input_text
from av4ev_cli.schema import MAX_MAGNITUDE

MAX_LINE_BYTES = 64 * 1024 * 1024  # refused as no race line: 20 km at a 1 m step is about 1.5 MB
TUM_COLUMNS = ("s_m", "x_m", "y_m", "psi_rad", "kappa_radpm", "vx_mps", "ax_mps2")
SPEED_NAMES = ("vx_mps", "v_mps")
EXPECTED = "a TUM CSV (s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2) or x,y[,v] rows"


@dataclass(frozen=True)
class LineCsv:
    """The points (M, 2) in metres and their speeds (M,) in m/s when the file has them."""

    xy_m: np.ndarray
    v_mps: np.ndarray | None


_SHORT_NAMES = {"x": "x_m", "y": "y_m", "v": "v_mps", "vx": "vx_mps", "s": "s_m"}


def _header(line: str) -> list[str] | None:
    """Column names of a header line (``# x_m,y_m``, or a spreadsheet's ``x,y,v``), or None."""
    names = [n.strip().lower() for n in line.lstrip("#").replace(";", ",").split(",")]
    names = [_SHORT_NAMES.get(n, n) for n in names]
    return names if "x_m" in names and "y_m" in names else None


def read_line_csv(path: Path | str) -> LineCsv:
    """Points and speeds of a race line CSV; InputError (one line, file and line number) for anything else."""
    path = Path(path)
    text = read_input_text(path, "a race line CSV", MAX_LINE_BYTES)
    header: list[str] | None = None
    rows: list[list[float]] = []
    semicolons = False
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            header = _header(line) or header
            continue
        semicolons = semicolons or ";" in line
        cells = [c.strip() for c in line.replace(";", ",").split(",")]
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            if not rows and header is None and _header(line) is not None:  # a header without '#'
                header = _header(line)
                continue
            raise InputError(f"not a row of numbers: {raw[:60]!r} (expected {EXPECTED})", f"{path}:{no}") from None
        want = len(header) if header is not None else None
        if (want is not None and len(vals) != want) or len(vals) < 2 or not all(
                math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in vals):
            raise InputError(f"expected {want or '2 or more'} finite numbers (|x| ≤ {MAX_MAGNITUDE:g}), got "
                             f"{raw[:60]!r}", f"{path}:{no}")
        rows.append(vals)
    if not rows:
        raise InputError(f"no points, expected {EXPECTED}", str(path))
    if len({len(r) for r in rows}) != 1:
        raise InputError("rows have different numbers of columns", str(path))
    a = np.asarray(rows, float)
    names = header
    if names is None:
        width = a.shape[1]
        names = list(TUM_COLUMNS) if semicolons and width == len(TUM_COLUMNS) else ["x_m", "y_m", "v_mps"][:width]
    if len(names) < a.shape[1]:
        names = names + [f"col{i}" for i in range(len(names), a.shape[1])]
    ix, iy = names.index("x_m"), names.index("y_m")
    iv = next((names.index(n) for n in SPEED_NAMES if n in names), None)
    return LineCsv(a[:, [ix, iy]], None if iv is None else a[:, iv])
