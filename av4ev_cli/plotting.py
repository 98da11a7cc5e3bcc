"""Plots with matplotlib (Agg backend, no display). Metric axes, equal aspect.

A figure is rendered to memory and written with the atomic writer (files.py), so a full disk
leaves the earlier plot as it was. The format comes from the file name: png, svg or pdf.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.files import atomic_write_bytes
from av4ev_cli.polyline import loop
from av4ev_cli.track import Track

PLOT_FORMATS = ("png", "svg", "pdf")


def plot_format(path: Path | str, where: str = "plot") -> str:
    """The plot format from the file name's suffix; InputError (at ``where``) if not png, svg or pdf."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in PLOT_FORMATS:
        got = f".{suffix}" if suffix else "no suffix"
        raise InputError(f"plot file must end in .png, .svg or .pdf, got {got}", where)
    return suffix


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_bytes(fig: Any, out: Path | str) -> bytes:
    """``fig`` rendered in memory in the format of ``out``'s suffix; the figure is closed."""
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=plot_format(out))
    finally:
        _pyplot().close(fig)
    return buf.getvalue()


def save_figure(fig: Any, out: Path) -> None:
    """Render ``fig`` to memory, close it, and write it to ``out`` atomically."""
    atomic_write_bytes(Path(out), figure_bytes(fig, out))


def draw_track(ax, track: Track) -> None:
    """Boundaries (measured if present, else from widths), centre line and start marker."""
    left, right = track.edges()
    for edge, label in ((left, "left edge"), (right, "right edge")):
        e = loop(edge, track.closed)
        ax.plot(e[:, 0], e[:, 1], "-", color="0.25", lw=1.2, label=label)
    c = loop(track.xy_m, track.closed)
    ax.plot(c[:, 0], c[:, 1], "--", color="tab:blue", lw=0.8, label="centre line")
    ax.plot(*track.xy_m[0], "o", color="tab:green", label="start/finish")
    t0 = track.tangents[0] * max(track.length_m / 60, 1.0)
    ax.annotate("", xy=track.xy_m[0] + t0, xytext=track.xy_m[0], arrowprops={"arrowstyle": "->", "color": "tab:green"})
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.4)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")


def track_figure(track: Track) -> Any:
    """A plan view of the track (a matplotlib figure)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    draw_track(ax, track)
    ax.set_title(f"{track.name}: {track.length_m:.0f} m, {'closed' if track.closed else 'open'}")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def plot_track(track: Track, out: Path) -> None:
    """Write a plan view of the track to ``out`` (png, svg or pdf), atomically."""
    plot_format(out)
    save_figure(track_figure(track), out)
