"""Race line files: the TUM trajectory CSV and the original AV4EV ``x,y,v`` CSV.

TUM (``global_racetrajectory_optimization`` export convention)::

    # s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2

``;``-separated; ``psi_rad`` is the heading measured counter-clockwise from
north (+y), as TUM defines it (``geo.yaw_to_tum_psi``); internally yaw is
counter-clockwise from east (+x). A closed line repeats its first point at the
end with ``s_m`` = lap length, as TUM's closed export does; ``ax_mps2`` of a
row is the constant acceleration of the segment that starts there.

AV4EV (``--format av4ev``): ``x,y,v`` rows, no header, the last row repeating
the first for a closed line (like the 2024 waypoint files).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from av4ev_cli.files import atomic_write_text
from av4ev_cli.geo import yaw_to_tum_psi
from av4ev_cli.polyline import loop

TUM_HEADER = "# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2"
FORMATS = ("tum", "av4ev")


def tum_table(s_m: np.ndarray, xy_m: np.ndarray, yaw_rad: np.ndarray, kappa_radpm: np.ndarray,
              v_mps: np.ndarray, ax_mps2: np.ndarray, length_m: float, closed: bool) -> np.ndarray:
    """(M, 7) rows s, x, y, psi, kappa, vx, ax in TUM's convention."""
    s = np.append(s_m, length_m) if closed else s_m
    cols = [loop(c, closed) for c in (xy_m[:, 0], xy_m[:, 1], yaw_to_tum_psi(yaw_rad), kappa_radpm,
                                               v_mps, ax_mps2)]
    return np.column_stack([s] + cols)


def tum_csv_text(table: np.ndarray) -> str:
    """The text of a TUM trajectory CSV for the rows of :func:`tum_table`."""
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter="; ", fmt=["%.4f", "%.4f", "%.4f", "%.6f", "%.7f", "%.4f", "%.4f"],
               header=TUM_HEADER[2:], comments="# ")
    return buf.getvalue()


def av4ev_csv_text(xy_m: np.ndarray, v_mps: np.ndarray, closed: bool) -> str:
    """The text of the original stack's ``x,y,v`` CSV (no header; a closed line repeats its first row)."""
    rows = np.column_stack([loop(xy_m, closed), loop(v_mps, closed)])
    buf = io.StringIO()
    np.savetxt(buf, rows, delimiter=",", fmt="%.4f")
    return buf.getvalue()


def write_tum_csv(path: Path, table: np.ndarray) -> None:
    """Write a TUM trajectory CSV atomically."""
    atomic_write_text(Path(path), tum_csv_text(table))


def write_av4ev_csv(path: Path, xy_m: np.ndarray, v_mps: np.ndarray, closed: bool) -> None:
    """Write the original stack's ``x,y,v`` CSV (no header) atomically."""
    atomic_write_text(Path(path), av4ev_csv_text(xy_m, v_mps, closed))


def read_tum_csv(path: Path) -> np.ndarray:
    """Read back a TUM trajectory CSV as (M, 7)."""
    return np.loadtxt(Path(path), delimiter=";", comments="#", ndmin=2)
