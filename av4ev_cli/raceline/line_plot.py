"""Plot of a race line (png, svg or pdf): plan view coloured by speed, curvature and speed over s."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from av4ev_cli.plotting import _pyplot, draw_track, plot_format, save_figure
from av4ev_cli.polyline import loop

if TYPE_CHECKING:
    from av4ev_cli.raceline import RacelineResult


def plot_raceline(res: RacelineResult, out: Path) -> None:
    """Write boundaries, centre line and race line (colour = speed), plus kappa(s) and v(s), atomically."""
    plot_format(out)
    save_figure(raceline_figure(res), out)


def raceline_figure(res: RacelineResult) -> Any:
    """The race-line figure (matplotlib)."""
    from matplotlib.collections import LineCollection

    plt = _pyplot()
    ln, cl = res.line, res.centerline
    fig = plt.figure(figsize=(9, 11), dpi=110)
    grid = fig.add_gridspec(3, 1, height_ratios=[3, 1, 1])
    ax = fig.add_subplot(grid[0])
    draw_track(ax, res.track)
    xy, v = loop(ln.xy_m, res.ref.closed), loop(ln.v_mps, res.ref.closed)
    segs = np.stack([xy[:-1], xy[1:]], axis=1)
    lc = LineCollection(list(segs), cmap="viridis", linewidths=2.2, label="race line")
    lc.set_array(0.5 * (v[:-1] + v[1:]))
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label="speed [m/s]", shrink=0.7)
    ax.set_title(f"{res.track.name}: {res.method}, lap {ln.lap_time_s:.2f} s "
                 f"(centre line {cl.lap_time_s:.2f} s)")
    ax.legend(loc="best", fontsize=8)
    ak = fig.add_subplot(grid[1])
    ak.plot(cl.s_m, cl.kappa_radpm, color="tab:blue", lw=0.8, label="centre line")
    ak.plot(ln.s_m, ln.kappa_radpm, color="tab:red", lw=1.0, label="race line")
    ak.set_ylabel("curvature [1/m]")
    ak.grid(True, alpha=0.4)
    ak.legend(loc="best", fontsize=8)
    av = fig.add_subplot(grid[2], sharex=ak)
    av.plot(cl.s_m, cl.v_mps, color="tab:blue", lw=0.8, label="centre line")
    av.plot(ln.s_m, ln.v_mps, color="tab:red", lw=1.0, label="race line")
    av.set_xlabel("s [m] (along each line)")
    av.set_ylabel("speed [m/s]")
    av.grid(True, alpha=0.4)
    fig.tight_layout()
    return fig
