"""``av4ev campaign --plot``: one page of a campaign's rows (matplotlib, Agg, imported in the functions only).

Top: the lap-time distribution and the RMS and max cross-track error, one row of the page per scenario (per
track and scenario with several tracks), each run a dot over the box. Below, for each ``vary`` key: the lap
time, the RMS cross-track error and the off-track rate per value, with each scenario's mean as a line. A header
says the runs, the failed and the off-track rate. :func:`plot_data` (pure) gathers the arrays;
:func:`plot_bytes` draws them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.campaign.runs import Plan
from av4ev_cli.campaign.summary import off_track_rate

NO_LAPS = "no finished laps (the runs were shorter than a lap, or failed)"
NO_RUNS = "no finished runs"


@dataclass(frozen=True)
class Figures:
    """The arrays of some rows: every lap time (s) of the finished runs, and one RMS and one max cross-track
    error (m) per finished run; ``off_track_rate``: runs with an off-track event over the finished runs."""

    runs: int
    failed: int
    off_track_rate: float | None
    lap_times_s: np.ndarray
    rms_cross_track_error_m: np.ndarray
    max_cross_track_error_m: np.ndarray


@dataclass(frozen=True)
class PlotData:
    """What the page shows. ``groups``: label -> figures, in the spec's order (a label is the scenario, or
    ``track: scenario`` with several tracks); ``by_value``: vary key -> value (as text) -> figures of all its
    runs; ``by_value_group``: vary key -> group label -> value -> figures."""

    title: str
    planned: int
    interrupted: bool
    all: Figures
    groups: dict[str, Figures]
    by_value: dict[str, dict[str, Figures]]
    by_value_group: dict[str, dict[str, dict[str, Figures]]]


def _numbers(values: Sequence[Any]) -> np.ndarray:
    """The finite numbers of ``values`` (None and NaN dropped) as an array."""
    out = np.array([v for v in values if v is not None], dtype=float)
    return out[np.isfinite(out)]


def figures(rows: Sequence[dict[str, Any]]) -> Figures:
    """The figures of ``rows`` (a failed row adds to ``failed`` only)."""
    done = [r for r in rows if not r["failed"]]
    return Figures(len(rows), len(rows) - len(done), off_track_rate(rows),
                   _numbers([t for r in done for t in r["lap_times_s"] or ()]),
                   _numbers([r["rms_cross_track_error_m"] for r in done]),
                   _numbers([r["max_cross_track_error_m"] for r in done]))


def _title(plan: Plan, name: str) -> str:
    spec = plan.spec
    each = f"{spec.laps} lap{'s' if spec.laps > 1 else ''}" if spec.duration_s is None else f"{spec.duration_s:g} s"
    return (f"av4ev campaign {name}: {spec.mode} on {', '.join(spec.tracks)}, {len(spec.seeds)} seeds, "
            f"{each} a run")


def plot_data(rows: Sequence[dict[str, Any]], plan: Plan, planned: int, interrupted: bool = False,
              name: str = "") -> PlotData:
    """The page's arrays from the finished ``rows`` (``planned``: the campaign's number of runs; ``name``: the
    spec's, for the title). Groups and values with no row are left out."""
    spec = plan.spec
    several = len(spec.tracks) > 1
    keys = [(t, s) for t in spec.tracks for s in spec.faults]
    labels = {k: f"{k[0]}: {k[1]}" if several else k[1] for k in keys}
    members = {k: [r for r in rows if (r["track"], r["scenario"]) == k] for k in keys}
    groups = {labels[k]: figures(members[k]) for k in keys if members[k]}
    by_value: dict[str, dict[str, Figures]] = {}
    by_value_group: dict[str, dict[str, dict[str, Figures]]] = {}
    for key, values in spec.vary.items():
        by_value[key] = {str(v): figures(ofv) for v in values if (ofv := [r for r in rows if r[key] == v])}
        by_value_group[key] = {labels[k]: {str(v): figures(ofv) for v in values
                                           if (ofv := [r for r in members[k] if r[key] == v])}
                               for k in keys if members[k]}
    return PlotData(_title(plan, name), planned, interrupted, figures(rows), groups, by_value, by_value_group)


def _runs(n: int) -> str:
    return f"{n} run" if n == 1 else f"{n} runs"


def _header(data: PlotData) -> str:
    """The page's second title line: runs done, failed, off-track rate, the laps' mean, p5 and p95."""
    a = data.all
    line = f"{a.runs} of {_runs(data.planned)}" + (" (interrupted)" if data.interrupted else "")
    line += f", {a.failed} failed"
    if a.off_track_rate is None:
        return f"{line}; {NO_RUNS}"
    line += f", off track in {100 * a.off_track_rate:.0f} % of the finished runs"
    laps = a.lap_times_s
    if not len(laps):
        return f"{line}; {NO_LAPS}"
    return (f"{line}; {len(laps)} laps: mean {laps.mean():.2f} s, p5 {np.percentile(laps, 5):.2f} s, "
            f"p95 {np.percentile(laps, 95):.2f} s")


def _horizontal() -> dict[str, Any]:
    """boxplot's keyword for horizontal boxes (``orientation`` from matplotlib 3.10, ``vert`` before)."""
    import inspect

    from matplotlib.axes import Axes

    if "orientation" in inspect.signature(Axes.boxplot).parameters:
        return {"orientation": "horizontal"}
    return {"vert": False}


def _boxes(ax: Any, arrays: Sequence[np.ndarray], horizontal: bool) -> bool:
    """A box (quartiles, whiskers to 1.5 IQR, the median) per array at 0, 1, ...; False if all are empty."""
    at = [i for i, a in enumerate(arrays) if len(a)]
    if not at:
        return False
    grey = {"color": "0.35"}
    ax.boxplot([arrays[i] for i in at], positions=at, widths=0.6, showfliers=False, manage_ticks=False,
               medianprops={"color": "k"}, boxprops=grey, whiskerprops=grey, capprops=grey,
               **(_horizontal() if horizontal else {}))
    return True


def _dots(ax: Any, arrays: Sequence[np.ndarray], horizontal: bool, colour: Any, seed: int = 0) -> None:
    """Each array's values as dots around its position (0, 1, ...), spread across it (a fixed jitter)."""
    rng = np.random.default_rng(seed)
    for i, a in enumerate(arrays):
        across = i + rng.uniform(-0.2, 0.2, len(a))
        x, y = (a, across) if horizontal else (across, a)
        ax.scatter(x, y, s=14, color=colour, alpha=0.75, zorder=3, linewidths=0)


def _empty(ax: Any, text: str) -> None:
    """A panel with nothing to draw says why (and has no scale)."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.3", wrap=True)
    ax.tick_params(labelbottom=False, labelleft=False, length=0)


def _group_label(label: str, f: Figures) -> str:
    """A scenario's label: its name, then its runs, failed and off-track rate."""
    failed = f", {f.failed} failed" if f.failed else ""
    rate = "" if f.off_track_rate is None else f", off track {100 * f.off_track_rate:.0f} %"
    return f"{label}\n{_runs(f.runs)}{failed}{rate}"


EMPTY = np.zeros(0)


def _value_colours(n: int) -> list[Any]:
    from matplotlib import colormaps

    return [colormaps["viridis"](x) for x in np.linspace(0.05, 0.85, n)] if n > 1 else ["tab:blue"]


def _scenario_dots(ax: Any, data: PlotData, get: Any, colour: str) -> list[Any]:
    """The groups' values as dots, coloured by the first vary key's value (the legend's handles) or ``colour``."""
    from matplotlib.lines import Line2D

    key = next((k for k in data.by_value if data.by_value[k]), None)
    if key is None:
        _dots(ax, [get(f) for f in data.groups.values()], True, colour)
        return []
    handles = []
    for j, (value, c) in enumerate(zip(data.by_value[key], _value_colours(len(data.by_value[key])), strict=True)):
        by = data.by_value_group[key]
        _dots(ax, [get(by[g][value]) if value in by[g] else EMPTY for g in data.groups], True, c, seed=j)
        handles.append(Line2D([], [], marker="o", ls="", color=c, label=f"{key} {value}"))
    return handles


PANELS = ((lambda f: f.lap_times_s, "lap time [s]", "lap time (each dot a lap)", NO_LAPS, "no laps", "tab:blue"),
          (lambda f: f.rms_cross_track_error_m, "RMS cross-track error [m]", "RMS cross-track error (each dot a run)",
           NO_RUNS, "no finished run", "tab:orange"),
          (lambda f: f.max_cross_track_error_m, "max cross-track error [m]", "max cross-track error (each dot a run)",
           NO_RUNS, "no finished run", "tab:red"))


def _by_scenario(axes: Sequence[Any], data: PlotData) -> None:
    """Lap time, RMS and max cross-track error, one row per group (the first at the top); the axes share y."""
    labels, groups = list(data.groups), list(data.groups.values())
    legend = True
    for ax, (get, unit, title, empty, none_here, colour) in zip(axes, PANELS, strict=True):
        arrays = [get(f) for f in groups]
        if not _boxes(ax, arrays, True):
            _empty(ax, empty if groups else NO_RUNS)
            continue
        handles = _scenario_dots(ax, data, get, colour)
        if handles and legend:
            ax.legend(handles=handles, fontsize=7, loc="best", framealpha=0.8)
            legend = False
        for i in (i for i, a in enumerate(arrays) if not len(a)):
            ax.text(0.02, i, none_here, va="center", transform=ax.get_yaxis_transform(), fontsize=8, color="0.4")
        ax.set_xlabel(unit)
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis="x", alpha=0.4)
    if groups:
        axes[0].set_yticks(range(len(groups)), [_group_label(k, f) for k, f in zip(labels, groups, strict=True)],
                           fontsize=8)
        axes[0].set_ylim(len(groups) - 0.5, -0.5)
        axes[0].tick_params(axis="y", labelleft=True, length=3.5)
    for ax in axes[1:]:
        ax.tick_params(labelleft=False)


MAX_LINES = 8  # above this many groups the per-value panels show the pooled boxes only


def _means(ax: Any, data: PlotData, key: str, get: Any) -> None:
    """Each group's mean per value of ``key`` as a line (values with nothing to average skipped)."""
    values = list(data.by_value[key])
    per_group = data.by_value_group[key]
    if len(per_group) < 2 or len(per_group) > MAX_LINES:
        return
    for g, (label, by) in enumerate(per_group.items()):
        x = [i for i, v in enumerate(values) if v in by and get(by[v]) is not None]
        dodge = 0.06 * (g - (len(per_group) - 1) / 2)  # so that equal means stay visible side by side
        ax.plot(np.add(x, dodge), [get(by[values[i]]) for i in x], "o-", lw=1.2, ms=4, label=label, zorder=4)


def _mean(a: np.ndarray) -> float | None:
    return float(a.mean()) if len(a) else None


def _rate_pct(f: Figures) -> float | None:
    return None if f.off_track_rate is None else 100 * f.off_track_rate


def _by_value(axes: Sequence[Any], data: PlotData, key: str) -> None:
    """For one vary key: lap time, RMS cross-track error and off-track rate per value (all runs' box or bar, and
    each group's mean as a line)."""
    values, pooled = list(data.by_value[key]), list(data.by_value[key].values())
    ax_lap, ax_xte, ax_off = axes
    for ax, get, empty in ((ax_lap, lambda f: f.lap_times_s, NO_LAPS),
                           (ax_xte, lambda f: f.rms_cross_track_error_m, NO_RUNS)):
        if _boxes(ax, [get(f) for f in pooled], False):
            _dots(ax, [get(f) for f in pooled], False, "0.55")
            _means(ax, data, key, lambda f, get=get: _mean(get(f)))
        else:
            _empty(ax, empty)
    rates = [_rate_pct(f) for f in pooled]
    at = [i for i, r in enumerate(rates) if r is not None]
    bars = ax_off.bar(at, [rates[i] for i in at], width=0.6, color="0.85", edgecolor="0.35")
    ax_off.bar_label(bars, fmt="%.0f %%", fontsize=8, padding=2)
    _means(ax_off, data, key, _rate_pct)
    ax_off.set_ylim(0, 112)
    for ax, unit, what in ((ax_lap, "lap time [s]", "lap time"), (ax_xte, "RMS cross-track error [m]",
                                                                   "RMS cross-track error"),
                           (ax_off, "runs off track [%]", "runs off track (bar: all scenarios)")):
        ax.set_xticks(range(len(values)), values)
        ax.set_xlim(-0.5, len(values) - 0.5)
        ax.set_xlabel(key)
        ax.set_ylabel(unit)
        ax.set_title(f"{what} per {key}", fontsize=10)
        ax.grid(True, axis="y", alpha=0.4)
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best", title="mean per scenario", title_fontsize=7, framealpha=0.8)
            break


def page(data: PlotData) -> Any:
    """The figure: the header, the per-scenario row, a row per vary key."""
    from av4ev_cli.plotting import _pyplot

    plt = _pyplot()
    keys = [k for k in data.by_value if data.by_value[k]]
    top_in = max(2.6, 0.55 * len(data.groups) + 1.4)
    fig = plt.figure(figsize=(15, 1.0 + top_in + 3.6 * len(keys)), dpi=100, layout="constrained")
    grid = fig.add_gridspec(1 + len(keys), 3, height_ratios=[top_in, *[3.6] * len(keys)])
    first = fig.add_subplot(grid[0, 0])
    _by_scenario([first, fig.add_subplot(grid[0, 1], sharey=first), fig.add_subplot(grid[0, 2], sharey=first)],
                 data)
    for row, key in enumerate(keys, start=1):
        _by_value([fig.add_subplot(grid[row, col]) for col in range(3)], data, key)
    fig.suptitle(f"{data.title}\n{_header(data)}", fontsize=11)
    return fig


def plot_bytes(rows: Sequence[dict[str, Any]], plan: Plan, planned: int, out: Path, interrupted: bool = False,
               name: str = "") -> bytes:
    """The page of ``rows`` rendered in memory in the format of ``out``'s suffix (png, svg or pdf)."""
    from av4ev_cli.plotting import figure_bytes

    return figure_bytes(page(plot_data(rows, plan, planned, interrupted, name)), out)
