"""``av4ev drive --plot``: the driven path over the track edges and race line, coloured by speed, with the
lap and sector times, beside cross-track error and speed against distance. Written atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from av4ev_cli.drive.loop import RunResult
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.plotting import _pyplot, draw_track, save_figure
from av4ev_cli.polyline import loop
from av4ev_cli.track import Track


def plot_run(result: RunResult, track: Track, line: RaceLine, out: Path) -> None:
    plt = _pyplot()
    tr = result.trace
    x, y, v = np.asarray(tr.x_m), np.asarray(tr.y_m), np.asarray(tr.speed_mps)
    d = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))]) if len(x) else np.zeros(0)
    fig = plt.figure(figsize=(14, 7), dpi=100)
    ax = fig.add_subplot(1, 2, 1)
    draw_track(ax, track)
    rl = loop(line.xy_m, line.closed)
    ax.plot(rl[:, 0], rl[:, 1], "-", color="tab:purple", lw=0.8, label="race line")
    sc = ax.scatter(x, y, c=v, s=2, cmap="viridis", label="driven path")
    fig.colorbar(sc, ax=ax, label="speed [m/s]", shrink=0.7)
    s = result.summary
    laps = ", ".join(f"{t:.2f}" for t in s["lap_times_s"])
    sectors = "; ".join("/".join(f"{v_:.1f}" for v_ in lap) for lap in s["sector_times_s"])
    title = f"{s['mode']} on {track.name}: " + (f"laps {laps} s\nsectors {sectors} s" if laps else "no lap completed")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="best", fontsize=7)
    a1 = fig.add_subplot(2, 2, 2)
    a1.plot(d, tr.xte_m, lw=0.8)
    a1.set_ylabel("cross-track error [m]")
    a1.grid(True, alpha=0.4)
    a1.set_title(f"RMS {s['rms_cross_track_error_m']} m, max {s['max_cross_track_error_m']} m", fontsize=9)
    a2 = fig.add_subplot(2, 2, 4, sharex=a1)
    a2.plot(d, v, lw=0.8, color="tab:green")
    for stop in s["stops"]:
        i = int(np.searchsorted(tr.t_s, stop["t_s"]))
        if i < len(d):
            a2.axvline(d[i], color="tab:red", lw=0.8)
    a2.set_xlabel("distance driven [m]")
    a2.set_ylabel("speed [m/s]")
    a2.grid(True, alpha=0.4)
    fig.tight_layout()
    save_figure(fig, out)  # png, svg or pdf by the suffix
