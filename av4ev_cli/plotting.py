"""PNG plots with matplotlib (Agg backend, no display). Metric axes, equal aspect."""

from __future__ import annotations

from pathlib import Path

from av4ev_cli.polyline import loop
from av4ev_cli.track import Track


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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


def plot_track(track: Track, out: Path) -> None:
    """Write a plan view of the track to ``out`` (PNG)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    draw_track(ax, track)
    ax.set_title(f"{track.name}: {track.length_m:.0f} m, {'closed' if track.closed else 'open'}")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
